"""This tree against an earlier revision, in one process: the headline figures, interleaved.

    python benchmarks/ab.py REV [--repeats 7] [--out benchmarks/ab.md]

Copies `src/cobot_ik` of git revision REV into a temporary folder as the package
`cobot_ik_ref`, then times the same calls on both (float64, iiwa 14 or the paper's arm):
fk and ik of one pose (`ONE_POSE_CALLS` calls a repeat), fk on 10^6 and ik on 10^4 and 10^6 poses,
ik_all on 10^5, solve on 10^4, 100 and one pose (limit objective and `objective=None`),
optimize_swivel on 1,000, track on 1,000 paths of 3,001 steps, and retime on 1,000 spline
paths of 1,001 samples and on one. Each repeat runs the new call and the reference's one after
the other, so that load on a shared machine hits both alike; medians
are reported, with the ratio of times (new / reference: below 1 is faster). A change is "within
5%" where every ratio is below 1.05. Also: a user's path class (`UserLine`, public names only,
rates by autodiff) against `LinePath` on the same 1,000 lines.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import cobot_ik as ck  # noqa: E402
from cobot_ik import paper  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from common import machine  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
from helpers import UserLine, spline_paths  # noqa: E402  (the tests' path class and paths)


def reference_package(rev: str):
    """`src/cobot_ik` at `rev`, imported as `cobot_ik_ref`."""
    folder = tempfile.mkdtemp(prefix="cobot-ik-ab-")
    archive = os.path.join(folder, "src.tar")
    root = pathlib.Path(__file__).resolve().parent.parent
    subprocess.run(["git", "archive", "-o", archive, rev, "src/cobot_ik"], cwd=root, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(folder, filter="data")
    os.rename(os.path.join(folder, "src", "cobot_ik"), os.path.join(folder, "cobot_ik_ref"))
    sys.path.insert(0, folder)
    import cobot_ik_ref

    return cobot_ik_ref


def lines(mod, n: int):
    """`n` perturbed copies of the paper's rectilinear path as `mod.LinePath`."""
    rng = np.random.default_rng(0)
    p = paper.rectilinear().path
    ends = (p.p_start, p.p_end, p.euler_start, p.euler_end)
    fields = [np.asarray(x + rng.uniform(-0.02, 0.02, (n, 3))) for x in ends]
    return mod.LinePath(*fields, np.full(n, paper.DURATION))


ONE_POSE_CALLS = 100
"""A one-pose row times this many calls in a row (each read back with `np.asarray`, as a user
reads it), so that a repeat is not one call of some 100 µs."""


def seconds(fn) -> float:
    start = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - start


def interleaved(calls: dict, repeats: int) -> dict:
    """Median seconds of each call, the calls run in turn in every repeat, in the reverse
    order every other repeat (after one call each to compile). Caution: on one-pose rows this
    tree comes out ahead of the reference even where both are the same code (`ik` of one pose
    0.69-0.72, `solve(None)` 0.78-0.81, `solve` 0.88-1.03 against HEAD with no change, in
    either order): compare such a row with a run against the unchanged code, or time the
    programs in separate processes."""
    for fn in calls.values():
        fn()
    times = {k: [] for k in calls}
    order = list(calls)
    for r in range(repeats):
        for k in order if r % 2 == 0 else order[::-1]:
            times[k].append(seconds(calls[k]))
    return {k: statistics.median(v) for k, v in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("rev", help="the reference revision (e.g. a commit or HEAD~3)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--out", default=None, help="also write the table here (Markdown)")
    parser.add_argument("--only", default="", help="only the cases whose name contains this")
    args = parser.parse_args()
    ref = reference_package(args.rev)
    rng = np.random.default_rng(0)
    robot, robot_ref = ck.IIWA14, ref.IIWA14
    q = rng.uniform(robot.q_min, robot.q_max, (1_000_000, 7))
    T, th = np.asarray(ck.fk(robot, q)), rng.uniform(-3, 3, 1_000_000)
    paths, paths_ref = lines(ck, 1000), lines(ref, 1000)
    retimed = spline_paths(robot, 1000, 1001, seed=7)  # (the retiming benchmark's paths)
    one = ONE_POSE_CALLS

    def repeated(call):  # (a one-pose call, `one` times in a row, each read back)
        return lambda m, r, p: [np.asarray(call(m, r)) for _ in range(one)]

    cases = {  # name: (calls on (module, robot, paths), elements)
        "fk, one configuration": (repeated(lambda m, r: m.fk(r, q[0])), one),
        "ik, one pose": (repeated(lambda m, r: m.ik(r, T[0], 0.3).q), one),
        "fk, 10^6 configurations": (lambda m, r, p: m.fk(r, q), 1e6),
        "ik, 10^4 poses": (lambda m, r, p: m.ik(r, T[:10_000], th[:10_000]), 1e4),
        "ik, 10^6 poses": (lambda m, r, p: m.ik(r, T, th), 1e6),
        "ik_all, 10^5 poses": (lambda m, r, p: m.ik_all(r, T[:100_000], th[:100_000]), 1e5),
        "solve, 10^4 poses": (lambda m, r, p: m.solve(r, T[:10_000]), 1e4),
        "solve(None), 10^4 poses": (lambda m, r, p: m.solve(r, T[:10_000], None), 1e4),
        "solve, one pose": (repeated(lambda m, r: m.solve(r, T[0]).q), one),
        "solve(None), one pose": (repeated(lambda m, r: m.solve(r, T[0], None).q), one),
        "solve, 100 poses": (lambda m, r, p: m.solve(r, T[:100]), 100),
        "optimize_swivel, 1,000 poses": (lambda m, r, p: m.optimize_swivel(r, T[:1000]), 1e3),
        "track, 1,000 paths x 3,001 steps": (lambda m, r, p: m.track(m.PAPER_ARM, p), 3.001e6),
        "retime, 1,000 paths x 1,001 samples": (
            lambda m, r, p: m.retime(r, retimed[0], s=retimed[1], qdd_max=np.full(7, 4.0)),
            1e3,
        ),
        "retime, one path": (
            lambda m, r, p: m.retime(r, retimed[0][0], s=retimed[1], qdd_max=np.full(7, 4.0)),
            1,
        ),
    }
    rows = [
        f"`python benchmarks/ab.py {args.rev}`, {machine()}; medians of {args.repeats}"
        " interleaved repeats, float64.\n",
        "| case | this tree (1/s) | reference (1/s) | time ratio |",
        "|---|---:|---:|---:|",
    ]
    for name, (call, n) in cases.items():
        if args.only not in name:
            continue
        m = interleaved(
            {
                "new": lambda call=call: call(ck, robot, paths),
                "ref": lambda call=call: call(ref, robot_ref, paths_ref),
            },
            args.repeats,
        )
        rows.append(
            f"| {name} | {n / m['new']:,.0f} | {n / m['ref']:,.0f} | {m['new'] / m['ref']:.3f} |"
        )
        print(rows[-1], flush=True)
    if args.only in "track":
        user = UserLine(paths.p_start, paths.p_end, paths.euler_start, paths.duration)
        same = paths.replace(euler_end=paths.euler_start)
        calls = {
            "line": lambda: ck.track(ck.PAPER_ARM, same),
            "user": lambda: ck.track(ck.PAPER_ARM, user),
        }
        m = interleaved(calls, args.repeats)
        rows.append(
            f"\nA user's path class (`UserLine`) against `LinePath` on the same 1,000 lines: "
            f"{3.001e6 / m['user']:,.0f} against {3.001e6 / m['line']:,.0f} trajectory-steps/s,"
            f" time ratio {m['user'] / m['line']:.3f}."
        )
        print(rows[-1])
    if args.out:
        pathlib.Path(args.out).write_text("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
