"""The `cobot-ik` command's parser (`build_parser`): its commands, their options and the types
that check them; a usage error is one line on stderr (exit status 2). `cobot_ik.cli.main` runs
what it parses."""

from __future__ import annotations

import argparse
import math

from .._version import __version__
from ..arm.robot import PRESETS
from ..objectives import NAMED
from ..paths.integrators import INTEGRATORS
from ..paths.tracking import DEFAULT_GAIN
from ._commands import (
    IK_CHUNK,
    NULL_SPACE,
    SOLVE_CHUNK,
    TRACK_CHUNK,
    run_cache,
    run_retime,
    run_solve,
    run_track,
    run_view,
)
from ._help import RETIME_EPILOG, ROBOT_HELP, SOLVE_EPILOG, TRACK_EPILOG


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr (exit status 2)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _finite(kind: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value) or (kind == "positive" and value <= 0):
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a {'positive' if kind == 'positive' else 'finite'} number"
            )
        return value

    parse.__name__ = f"{kind} number"
    return parse


def _positive_int(text: str) -> int:
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive integer")
    return value


def _common(p: argparse.ArgumentParser, chunk_help: str) -> None:
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="output file")
    p.add_argument("--robot", default="paper", metavar="NAME|FILE", help=ROBOT_HELP)
    _robot_file_options(p)
    p.add_argument("--chunk", type=_positive_int, default=None, metavar="N", help=chunk_help)
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="a progress bar on stderr (default: when stderr is a terminal and the job runs"
        " longer than a second)",
    )


def _robot_file_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--tip",
        default=None,
        metavar="NAME",
        help="with a URDF or MJCF --robot: the link (URDF), site or body (MJCF) whose pose the"
        " poses are (default: the chain's last link)",
    )
    p.add_argument(
        "--tolerance",
        type=_finite("positive"),
        default=None,
        metavar="TOL",
        help="with a URDF or MJCF --robot: how far (m, rad) the file's axes may miss an SRS arm;"
        " beyond 1e-9 it loads as the nearest SRS arm, with a warning (default 1e-9)",
    )


def _branch_type(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer in 0..7") from None
    if not 0 <= value <= 7:
        raise argparse.ArgumentTypeError(f"{value} is not an integer in 0..7")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="cobot-ik", description="Inverse kinematics of 7-DOF SRS arms in JAX.")
    parser.add_argument("--version", action="version", version=f"cobot-ik {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    raw = argparse.RawDescriptionHelpFormatter

    objectives = "\n".join(f"  {k:21} {v.summary}" for k, v in NAMED.items())
    p = commands.add_parser(
        "solve",
        help="inverse kinematics of a file of poses",
        description="Joint angles for every pose of POSES: the analytic IK at one swivel angle\n"
        "and branch (--swivel), or else the best configuration inside the joint limits over\n"
        "all swivel angles and the 8 branches by an objective (cobot_ik.solve).",
        epilog=SOLVE_EPILOG.format(objectives=objectives),
        formatter_class=raw,
    )
    p.add_argument("poses", metavar="POSES", help="poses, .npy or .csv (see below)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--swivel",
        type=_finite("finite"),
        metavar="θ",
        help="the analytic IK at this swivel angle (rad) for every pose",
    )
    mode.add_argument(
        "--objective",
        choices=list(NAMED),
        default=None,  # not "limit": argparse would miss `--swivel θ --objective limit`
        metavar="NAME",
        help="minimise this objective over swivel angles and branches: "
        + ", ".join(NAMED)
        + " (default limit; see below)",
    )
    mode.add_argument(
        "--seed",
        metavar="SEEDS",
        default=None,
        help="a .npy file of (N, 7) joint angles (rad), one row per pose: the in-limit"
        " solution nearest to each (objectives.Nearest; for a motion planner's current state)",
    )
    p.add_argument(
        "--branch",
        type=_branch_type,
        default=None,
        metavar="B",
        help="with --swivel: the branch, 0..7 (default 0), 4 [t2 < 0] + 2 [t4 < 0] + [t6 < 0]",
    )
    _common(p, f"poses per call (default {IK_CHUNK:,} with --swivel, {SOLVE_CHUNK:,} without)")
    p.set_defaults(run=_solve_command, parser=p)

    p = commands.add_parser(
        "track",
        help="follow a sampled path with the Jacobian method",
        description="Track the sampled path PATH with the paper's decoupled DLS method\n"
        "(cobot_ik.track) and write the joint trajectory and its errors.",
        epilog=TRACK_EPILOG,
        formatter_class=raw,
    )
    p.add_argument("path", metavar="PATH", help="the path, .csv or .npz (see below)")
    p.add_argument(
        "--swivel",
        type=_finite("finite"),
        default=0.0,
        metavar="θ0",
        help="swivel angle (rad) of the start configuration (default 0)",
    )
    p.add_argument(
        "--branch",
        type=_branch_type,
        default=0,
        metavar="B",
        help="branch of the start configuration, 0..7 (default 0)",
    )
    p.add_argument("--dt", type=_finite("positive"), default=1e-3, help="time step, s (1e-3)")
    p.add_argument(
        "--gain",
        type=_finite("positive"),
        default=DEFAULT_GAIN,
        metavar="K",
        help=f"K of eq. 18, 1/s ({DEFAULT_GAIN:g})",
    )
    p.add_argument(
        "--integrator",
        choices=tuple(INTEGRATORS),
        default="euler",
        help="; ".join(f"{name}: {i.summary}" for name, i in INTEGRATORS.items()),
    )
    p.add_argument(
        "--null-space",
        choices=NULL_SPACE,
        default=None,
        help="a null-space term: joint-limit avoidance or manipulability increase (none)",
    )
    p.add_argument("--null-gain", type=_finite("positive"), default=1.0, help="its gain (1.0)")
    _common(p, f"time steps per compiled segment (default {TRACK_CHUNK:,})")
    p.set_defaults(run=run_track, parser=p)

    p = commands.add_parser(
        "retime",
        help="time a joint path as fast as the joint limits allow",
        description="The fastest timing of the joint path FILE within the joint velocity and\n"
        "acceleration limits (cobot_ik.retime, TOPP-RA), the path itself unchanged.",
        epilog=RETIME_EPILOG,
        formatter_class=raw,
    )
    p.add_argument("path", metavar="FILE", help="the joint path, .npz, .csv or .npy (see below)")
    p.add_argument(
        "--qd-max",
        default=None,
        metavar="V",
        help="velocity limits, rad/s: one number or 7, comma-separated (default the robot's)",
    )
    p.add_argument(
        "--qdd-max",
        default=None,
        metavar="A",
        help="acceleration limits, rad/s²: one number or 7 (default the robot's; the presets"
        " have none)",
    )
    p.add_argument(
        "--rate",
        type=_finite("positive"),
        default=None,
        metavar="HZ",
        help="sample the result at this rate (from 0 to the end, and the end) for a controller",
    )
    p.add_argument("--robot", required=True, metavar="NAME|FILE", help=ROBOT_HELP)
    _robot_file_options(p)
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="output, .csv or .npz")
    p.set_defaults(run=run_retime, parser=p)

    p = commands.add_parser(
        "demo",
        help="the paper's experiments, batched: errors, throughput, figures",
        description="Run the paper's experiments batched (what `make demo` runs): the analytic\n"
        "IK round trip on N random poses, the rectilinear, curvilinear and through-the-\n"
        "shoulder paths tracked with P perturbations each, and write their figures and an\n"
        "animation into DIR.",
        formatter_class=raw,
    )
    p.add_argument("--robot", choices=tuple(PRESETS), default="paper")
    p.add_argument("--n", type=int, default=100_000, help="number of poses")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--paths", type=int, default=64, help="perturbed paths per experiment")
    p.add_argument(
        "--out",
        default="figures",
        metavar="DIR",
        help="folder for the figures (PNG) and the animation (GIF); default ./figures",
    )
    p.set_defaults(run=_demo_command, parser=p)

    p = commands.add_parser(
        "view",
        help="an interactive 3-D view in the browser (the view extra: viser)",
        description="Serve an interactive view of the arm (cobot_ik.view) until Ctrl-C: a target\n"
        "frame to drag (solved live), the swivel angle and branch, the elbow circle with\n"
        "its feasible arcs, the other branches' hinges, the joints against their limits;\n"
        "with --track, a tracked path to play. A .urdf or .xml (MJCF) --robot is drawn\n"
        "with its own visual meshes where its mesh files are there.",
        formatter_class=raw,
    )
    p.add_argument("--robot", default="paper", metavar="NAME|FILE", help=ROBOT_HELP)
    _robot_file_options(p)
    p.add_argument("--track", default=None, metavar="FILE", help="a .npz or .csv of cobot-ik track")
    p.add_argument("--port", type=_positive_int, default=8080, help="the port (8080)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="the address to listen on (default 127.0.0.1: this machine only; 0.0.0.0 to let"
        " other machines connect)",
    )
    p.set_defaults(run=run_view, parser=p)

    p = commands.add_parser(
        "cache",
        help="where the compiled programs are kept, and how large; --clear empties it",
        description="The folder where cobot-ik keeps its compiled programs between processes\n"
        "(COBOT_IK_CACHE names another, COBOT_IK_CACHE=0 keeps none), its size and bound.",
        formatter_class=raw,
    )
    p.add_argument("--clear", action="store_true", help="delete every kept program")
    p.set_defaults(run=run_cache, parser=p)
    return parser


def _solve_command(args) -> int:
    if args.branch is not None and args.swivel is None:
        args.parser.error("--branch needs --swivel (the search tries all 8 branches)")
    args.branch = 0 if args.branch is None else args.branch
    args.objective = "limit" if args.objective is None else args.objective
    return run_solve(args)


def _demo_command(args) -> int:
    if args.n < 1 or args.paths < 1:
        args.parser.error("--n and --paths must be positive")
    from ._demo import demo

    return demo(args.robot, args.n, args.seed, args.paths, out=args.out)
