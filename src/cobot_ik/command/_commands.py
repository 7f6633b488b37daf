"""The work of `cobot-ik solve`, `track` and `view`, after their arguments are parsed: read and
check the input completely, compute in chunks of fixed size (one compilation, bounded memory),
write the outputs atomically, and summarise on stdout."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import jax

from ..objectives import NAMED

NULL_SPACE = ("joint-limits", "manipulability")
SOLVE_CHUNK = 4_096  # ck.solve holds about 0.2 MB of intermediates per pose
IK_CHUNK = 100_000
TRACK_CHUNK = 10_000


def _objective(name: str):
    """The objective of an `--objective` name (see `objectives.NAMED`)."""
    return NAMED[name].make()


def _progress(args, **bar) -> dict | bool:
    """tqdm options, or False: a bar on stderr with --progress, or, by default, when stderr
    is a terminal and the job runs longer than a second."""
    wanted = sys.stderr.isatty() if args.progress is None else args.progress
    if not wanted:
        return False
    return {"file": sys.stderr, "delay": 0.0 if args.progress else 1.0, **bar}


class _Tally:
    """The poses solved so far: how many, how many ok, and the failed ones by status flag."""

    def __init__(self):
        from ..arm.status import Status

        self.n, self.ok, self.flags = 0, 0, {flag: 0 for flag in Status if flag}

    def add(self, ok, status) -> None:
        import numpy as np

        failed = ~np.asarray(ok)
        self.n, self.ok = self.n + len(failed), self.ok + int(np.sum(~failed))
        status = np.asarray(status)[failed]
        for flag in self.flags:
            self.flags[flag] += int(np.sum((status & int(flag)) != 0))

    def summary(self) -> str:
        counts = [f"{flag.name} {k}" for flag, k in self.flags.items() if k]
        return f"{self.n - self.ok} not ok" + (f" ({', '.join(counts)})" if counts else "")


def run_solve(args) -> int:
    """`cobot-ik solve`: read, check, solve in chunks, write."""
    from . import _io, _robot_file, _write

    sidecar = [_write.status_path(Path(args.out))] if args.out.lower().endswith(".npy") else []
    inputs = (args.poses, args.seed, args.robot)
    out = _write.check_output(args.out, (".npy", ".csv"), inputs, also=sidecar)
    robot = _robot_file.load_robot(args.robot, args.tip, args.tolerance)
    T = _io.read_poses(args.poses)
    seeds = None if args.seed is None else _io.read_joints(args.seed, len(T))

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from ..arm import analytic
    from ..choice import swivel
    from ..core.batching import solve_in_chunks

    n = len(T)
    if args.swivel is not None:
        theta, branch = args.swivel, args.branch

        def fn(T):
            return analytic.ik(robot, T, theta, branch)

        chunk, what = args.chunk or IK_CHUNK, f"ik at swivel {theta:g} rad, branch {branch}"
    elif args.seed is not None:
        from ..objectives import Nearest

        def fn(T, seed):
            return swivel.solve(robot, T, Nearest(seed))

        chunk, what = args.chunk or SOLVE_CHUNK, f"solve nearest to the seeds of {args.seed}"
    else:
        objective = _objective(args.objective)

        def fn(T):
            return swivel.solve(robot, T, objective)

        chunk, what = args.chunk or SOLVE_CHUNK, f"solve by the {args.objective} objective"
    bar = _progress(args, desc="cobot-ik solve", unit="pose")
    inputs = (T,) if seeds is None else (T, seeds)
    tally = _Tally()
    # The poses are read, solved and written a chunk at a time: memory is flat in their number.
    with _write.SolutionStream(out, n) as stream:

        def save(start: int, sol) -> None:
            if args.swivel is not None:
                swivels, branches = np.full(len(sol.q), theta), np.full(len(sol.q), branch)
            else:  # (wrapped into (-π, π])
                swivels, branches = np.pi - np.mod(np.pi - sol.swivel, 2 * np.pi), sol.branch
            stream.write(start, sol.q, sol.ok, sol.status, swivels, branches)
            tally.add(sol.ok, sol.status)

        solve_in_chunks(fn, *inputs, chunk=chunk, progress=bar, out=save)
    print(
        f"cobot-ik solve: {n} poses of the {robot.name} arm, {what}: {tally.ok} ok,"
        f" {tally.summary()}; wrote {', '.join(map(str, stream.paths))}"
    )
    return 0


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _Later:
    """`path` from time `t0` on: `pose(t) = path.pose(t0 + t)` (a pytree: `t0` is traced, so
    every segment of `_track_in_segments` runs the same compiled program)."""

    path: object
    t0: jax.Array
    duration: jax.Array

    def pose(self, t):
        return self.path.pose(self.t0 + t)


def _track_in_segments(robot, path, q0, steps: int, segment: int, progress, **options):
    """`ck.track(robot, path, q0, steps=steps, **options)` as NumPy arrays, run in segments
    of `segment` steps (bounded memory, a progress bar): each segment runs `segment + 1` steps
    from the state its predecessor reached, keeps the first `segment`, and hands the last on.
    Equal to one run up to rounding: the times are t0 + k dt instead of (k0 + k) dt, and a
    segment's first wrist solution is chosen next to the configuration it starts from rather
    than the one before (the same choice but exactly at the wrist singularity)."""
    import numpy as np

    from ..core.batching import progress_bar
    from ..paths.tracking import TrackResult, track

    dt = options["dt"]
    parts = []
    bar = progress_bar(progress, steps)
    try:
        for start in range(0, steps, segment):
            count = min(segment, steps - start)
            t0 = np.float64(start * dt)
            if steps <= segment:
                res = track(robot, path, q0, steps=steps, **options)
            else:
                later = _Later(path, t0, path.duration - t0)
                res = track(robot, later, q0, steps=segment + 1, **options)
            host = {f: np.asarray(getattr(res, f)) for f in TrackResult._fields}
            parts.append({f: x[:count] for f, x in host.items() if f != "t"})
            if start + count < steps:
                q0 = host["q"][count]
            if bar is not None:
                bar.update(count)
    finally:
        if bar is not None:
            bar.close()
    fields = {f: np.concatenate([p[f] for p in parts]) for f in parts[0]}
    return {"t": np.arange(steps, dtype=np.float64) * dt, **fields}


def run_track(args) -> int:
    """`cobot-ik track`: read and check the path, track it from the IK of its first pose."""
    from . import _io, _robot_file, _write

    out = _write.check_output(args.out, (".csv", ".npz"), (args.path, args.robot))
    robot = _robot_file.load_robot(args.robot, args.tip, args.tolerance)
    t, T = _io.read_path(args.path)

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from ..arm.analytic import ik
    from ..arm.status import describe
    from ..paths.tracking import JointLimitAvoidance, ManipulabilityIncrease
    from ..paths.trajectory import SampledPath

    path = SampledPath.from_poses(t - t[0], T)
    start = ik(robot, T[0], args.swivel, args.branch)
    if not bool(start.ok):
        flags = ", ".join(describe(int(start.status)))
        print(
            f"cobot-ik track: warning: the IK of the first pose at swivel {args.swivel:g} rad,"
            f" branch {args.branch} is not ok ({flags}); tracking from it anyway",
            file=sys.stderr,
        )
    null_space = {
        None: None,
        "joint-limits": JointLimitAvoidance,
        "manipulability": ManipulabilityIncrease,
    }[args.null_space]
    steps = round(float(t[-1] - t[0]) / args.dt) + 1
    fields = _track_in_segments(
        robot,
        path,
        np.asarray(start.q),
        steps,
        args.chunk or TRACK_CHUNK,
        _progress(args, desc="cobot-ik track", unit="step"),
        dt=args.dt,
        gain=args.gain,
        integrator=args.integrator,
        null_space=None if null_space is None else null_space(args.null_gain),
    )
    fields["t"] = fields["t"] + t[0]
    _write.write_track(out, fields)
    print(
        f"cobot-ik track: {len(t)} samples over {t[-1] - t[0]:g} s, {steps} steps of {args.dt:g}"
        f" s, the {robot.name} arm: position error max {fields['position_error'].max():.2e} m,"
        f" rotation error max {fields['rotation_error'].max():.2e} rad,"
        f" {_worst_speed(fields['qd'], robot.qd_max)}; wrote {out}"
    )
    return 0


def _worst_speed(qd, qd_max) -> str:
    """The largest `|q̇_i| / qd_max_i` over the steps and joints of `qd (..., 7)` (rad/s) and
    its joint (1..7), as the track report says it: "worst joint speed 1.37 x the limit of
    joint 4", or "no velocity limits"."""
    import numpy as np

    qd_max = np.asarray(qd_max, np.float64)
    if np.all(np.isinf(qd_max)):
        return "no velocity limits"
    ratio = np.abs(np.asarray(qd, np.float64)).reshape(-1, 7) / qd_max
    worst = np.unravel_index(np.argmax(np.where(np.isnan(ratio), np.inf, ratio)), ratio.shape)
    return f"worst joint speed {ratio[worst]:.2f} x the limit of joint {worst[1] + 1}"


def run_view(args) -> int:
    """`cobot-ik view`: serve the view of the robot (and a tracked path) until interrupted."""
    import time

    from ..files._file_kind import description_kind
    from . import _io, _robot_file

    robot = _robot_file.load_robot(args.robot, args.tip, args.tolerance)
    if args.track is not None and not Path(args.track).is_file():
        raise _io.InputError(f"track file {args.track}: no such file.")
    jax.config.update("jax_enable_x64", True)
    try:
        from ..figures import view

        is_file = description_kind(Path(args.robot)) is not None
        shown = view.show(
            robot, result=args.track, file=args.robot if is_file else None, tip=args.tip,
            host=args.host, port=args.port,
        )  # fmt: skip
    except ImportError as err:
        raise _io.InputError(str(err)) from None
    print(f"cobot-ik view: {shown.url} (Ctrl-C to stop)", flush=True)
    if shown.meshes_note:
        print(f"cobot-ik view: {shown.meshes_note}", file=sys.stderr, flush=True)
    try:
        while True:
            time.sleep(1.0)
    finally:
        shown.close()


# --- the parser ---------------------------------------------------------------------------------


def run_cache(args) -> int:
    """`cobot-ik cache`: the folder of the kept programs, its size and bound; `--clear`."""
    from ..core import _program_files as files

    base = files.root()
    if base is None:
        print(f"cobot-ik keeps no programs ({files.ENV}=0).")
        return 0
    if args.clear:
        print(f"cleared {base}: {files.clear() / 1e6:.1f} MB freed")
        return 0
    print(f"folder:  {base}  (set {files.ENV} to move it, {files.ENV}=0 to keep none)")
    print(f"this installation: {files.folder()}")
    print(f"size:    {files.size() / 1e6:.1f} MB of at most {files.MAX_BYTES / 2**30:.0f} GiB")
    print("clear:   cobot-ik cache --clear (or delete the folder)")
    return 0


def _joint_limits(text: str | None, default, what: str):
    """`--qd-max` / `--qdd-max`: one number for every joint or 7 comma-separated (inf: no
    limit); None: the robot's."""
    import numpy as np

    from ._io import InputError

    if text is None:
        return np.asarray(default, np.float64)
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise InputError(
            f"{what} must be one number or 7 numbers, comma-separated: {text!r}"
        ) from None
    if len(values) not in (1, 7) or not all(v > 0 for v in values):  # (NaN fails)
        raise InputError(f"{what} must be one or 7 positive numbers (inf: no limit): {text!r}")
    return np.broadcast_to(np.asarray(values, np.float64), (7,)).copy()


def run_retime(args) -> int:
    """`cobot-ik retime`: the fastest timing of a joint path within the robot's limits."""
    from . import _io, _robot_file, _write

    out = _write.check_output(args.out, (".csv", ".npz"), (args.path, args.robot))
    robot = _robot_file.load_robot(args.robot, args.tip, args.tolerance)
    t, q = _io.read_joint_path(args.path)
    qd_max = _joint_limits(args.qd_max, robot.qd_max, "--qd-max")
    qdd_max = _joint_limits(args.qdd_max, robot.qdd_max, "--qdd-max")

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from ..paths.retiming import retime

    r = retime(robot, q, s=t, qd_max=qd_max, qdd_max=qdd_max)
    if not bool(r.ok):
        from ..paths.retiming import RetimeStatus

        flags = [f.name for f in RetimeStatus if f and f & int(r.status)]
        raise _io.InputError(
            f"{args.path}: no timing within the limits ({', '.join(flags)}): a zero limit on a"
            " joint that moves, or an end speed the limits cannot reach."
        )
    duration = float(r.duration)
    if args.rate is None:
        fields = {f: np.asarray(getattr(r, f)) for f in ("t", "s", "sd", "sdd", "q", "qd", "qdd")}
    else:
        times = np.arange(int(np.floor(duration * args.rate + 1e-9)) + 1) / args.rate
        if times[-1] < duration:
            times = np.append(times, duration)
        q_t, qd_t, qdd_t = (np.asarray(x) for x in r.at(times))
        fields = {"t": times, "q": q_t, "qd": qd_t, "qdd": qdd_t}
    fields["duration"] = np.float64(duration)
    _write.write_retimed(out, fields)
    before = "" if t is None else f" (the path took {t[-1] - t[0]:g} s)"
    rate = "" if args.rate is None else f", sampled at {args.rate:g} Hz ({len(fields['t'])} rows)"
    print(
        f"cobot-ik retime: {len(q)} samples, the {robot.name} arm: {duration:.6g} s{before},"
        f" {_worst_speed(fields['qd'], qd_max)}{rate}; wrote {out}"
    )
    return 0
