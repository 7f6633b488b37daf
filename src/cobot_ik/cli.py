"""The `cobot-ik` command line.

    cobot-ik solve POSES [--swivel θ [--branch B] | --objective NAME | --seed SEEDS]
                   [--robot R [--tip NAME] [--tolerance TOL]] -o OUT
    cobot-ik track PATH [--swivel θ0] [--branch B] [--dt DT] [--robot R [--tip NAME]] -o OUT
    cobot-ik retime FILE --robot R [--qd-max V] [--qdd-max A] [--rate HZ] -o OUT
    cobot-ik demo [--robot NAME] [--n N] [--seed S] [--paths P] [--out DIR]
    cobot-ik cache [--clear]

`solve` solves the inverse kinematics of a file of poses: the analytic IK at one swivel angle
and branch (`--swivel`), or the best configuration inside the joint limits over all swivel
angles and branches by an objective (`ck.solve`). `track` follows a sampled path with the
paper's Jacobian method (`ck.track`). `retime` gives a joint path (the output of `track`) the
fastest timing within the joint velocity and acceleration limits (`ck.retime`). `demo` solves
the analytic IK for a batch of random reachable poses and prints the round-trip error and the
throughput, then tracks the paper's three experiments (batched, with perturbations), prints
their errors beside the paper's 2.5e-6 m and writes their figures and an animation into
`--out` (see `cobot_ik.command._demo`).
File formats: `cobot-ik solve --help`, `cobot-ik track --help`, `cobot-ik retime --help`.

Bad input (a missing or malformed file, a bad option) ends the command with exit status 1
(2 for a usage error) and one line on stderr, `cobot-ik: error: ...`; input is read and
checked before any JAX computation.
"""

from __future__ import annotations

import signal
import sys

from .command._parser import build_parser


def main(argv: list[str] | None = None) -> int:
    """The `cobot-ik` command. Returns the exit status: 0, 1 for bad input (one line on
    stderr, `cobot-ik: error: ...`), 2 for a usage error, 130 when interrupted."""
    args = build_parser().parse_args(argv)
    previous = _on_sigterm(_terminated)
    try:
        return args.run(args)
    except (ValueError, OSError) as err:  # _io.InputError, and the library's own checks
        message = " ".join(str(err).split()) or type(err).__name__
        print(f"cobot-ik: error: {message}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("cobot-ik: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print("cobot-ik: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    finally:
        _on_sigterm(previous)


class _Terminated(BaseException):
    """SIGTERM, raised where the command is, so that its `finally` clauses run (an output
    being written removes its temporary file)."""


def _terminated(signum, frame):
    raise _Terminated


def _on_sigterm(handler):
    """Install `handler` for SIGTERM and return the one before (None where signals cannot be
    set: not the main thread)."""
    if handler is None:
        return None
    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:
        return None


if __name__ == "__main__":
    sys.exit(main())
