"""Retiming against toppra, in one run: the same spline paths, samples and limits.

    python benchmarks/retime.py [--paths 1000] [--toppra-paths 40] [--json benchmarks/retime.json]

(`make bench` runs it as a section of `run.py`, `make peers` at the end of `peers.py`.)

Paths: random C² splines through 8 waypoints inside the iiwa 14's limits (90% of each range),
1,001 samples on s in [0, 1]; limits: the iiwa 14's `qd_max` and `qdd_max` = 4 rad/s². toppra
(`TOPPRA` with its joint velocity and acceleration constraints on the same grid, its default
interpolation discretisation, `ParametrizeConstAccel`) retimes the first `--toppra-paths` one at
a time (its per-path time is the median); cobot-ik retimes all `--paths` in one call (median of
`ROUNDS` calls after the first, each after a fifth of toppra's paths, so that the load of a
shared machine falls on both alike) and one path at a time (median of 20). Printed as a
markdown table with the durations' agreement and the limits' largest ratio at the samples.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import cobot_ik as ck  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from common import machine_info  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
import helpers  # noqa: E402  (the tests' random spline paths)

ROBOT = ck.IIWA14
QDD_MAX = np.full(7, 4.0)
SAMPLES = 1001


def spline_paths(count: int, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    return helpers.spline_paths(ROBOT, count, SAMPLES, seed)


def toppra_available() -> bool:
    try:
        import toppra  # noqa: F401
    except ImportError:
        return False
    return True


def toppra_run(q: np.ndarray, s: np.ndarray) -> tuple[list, list]:
    """toppra on each path of `q`: its durations and the seconds each took."""
    import toppra
    import toppra.algorithm
    import toppra.constraint

    toppra.setup_logging("WARNING")
    vmax = np.asarray(ROBOT.qd_max)
    durations, times = [], []
    for path in q:
        start = time.perf_counter()
        instance = toppra.algorithm.TOPPRA(
            [
                toppra.constraint.JointVelocityConstraint(np.stack([-vmax, vmax], 1)),
                toppra.constraint.JointAccelerationConstraint(np.stack([-QDD_MAX, QDD_MAX], 1)),
            ],
            toppra.SplineInterpolator(s, path),
            gridpoints=s,
            parametrizer="ParametrizeConstAccel",
        )
        durations.append(instance.compute_trajectory(0, 0).duration)
        times.append(time.perf_counter() - start)
    return durations, times


def ours(paths, s):
    out = ck.retime(ROBOT, paths, s=s, qdd_max=QDD_MAX)
    np.asarray(out.duration)
    return out


def timed(fn, *args) -> tuple[float, object]:
    start = time.perf_counter()
    out = fn(*args)
    return time.perf_counter() - start, out


def markdown(report: dict) -> str:
    ours, peer, m = report["cobot_ik"], report["toppra"], report["machine"]
    n_ours = ours["paths"]
    per_path = ours["batch_s"] / n_ours
    lines = [
        "## Retiming: cobot-ik and toppra on the same paths",
        "",
        f"{m['cpu']}, {m['cores']} cores; commit {m.get('commit', '?')}, {report['date']}. Spline"
        f" paths through 8 waypoints, {SAMPLES} samples each; the iiwa 14's qd_max, qdd_max ="
        f" 4 rad/s². The batch call (median of {report.get('rounds', 3)}) and toppra (median of"
        " its paths) in turns, in one run; one path a call: median of 20.",
        "",
        "| | time per path | paths per second | largest qd / qd_max, qdd / qdd_max |",
        "|---|---:|---:|---|",
        f"| cobot-ik, {n_ours} paths in one call | {per_path * 1e3:.3f} ms"
        f" | {1 / per_path:,.0f} | {ours['qd_ratio']:.9f}, {ours['qdd_ratio']:.9f} |",
        f"| cobot-ik, one path a call | {ours['one_path_s'] * 1e3:.2f} ms"
        f" | {1 / ours['one_path_s']:,.0f} | |",
    ]
    if peer:
        n = len(peer["durations"])
        ratio = np.asarray(ours["durations"][:n]) / np.asarray(peer["durations"]) - 1
        lines += [
            f"| toppra 0.6.10, one path a call ({n} paths) | {peer['per_path_s'] * 1e3:.1f} ms"
            f" | {1 / peer['per_path_s']:,.0f} | |",
            "",
            f"Durations, cobot-ik / toppra - 1 over the {n} paths: largest"
            f" {np.max(np.abs(ratio)):.1e}, mean {np.mean(ratio):+.1e}. The per-path rate of"
            f" {n_ours} paths in one call, against toppra's: {peer['per_path_s'] / per_path:.0f}x."
            f" The first call of cobot-ik ({n_ours} paths, compiling or loading its program):"
            f" {ours['first_s']:.1f} s.",
        ]
    else:
        lines += ["", "toppra is not installed here (`pip install toppra`): no comparison."]
    return "\n".join(lines)


ROUNDS = 5
"""The batch call and toppra take turns: `ROUNDS` rounds of toppra on a fifth of its paths and
one batch call each, so that the shared machine's load falls on both alike."""


def measure(paths: int = 1000, toppra_paths: int = 40) -> dict:
    """The report of one run: toppra on the first `toppra_paths` (where installed) and cobot-ik
    on all `paths` in one call, in turns (`ROUNDS`), then cobot-ik one path a call (median of
    20); `make bench` and `make peers` call it."""
    q, s = spline_paths(max(paths, toppra_paths))
    batch = q[:paths]
    first, result = timed(ours, batch, s)
    peer = {"durations": [], "times": []} if toppra_available() else None
    steady = []
    for k in range(ROUNDS):
        if peer is not None:
            part = q[:toppra_paths][k::ROUNDS]
            durations, times = toppra_run(part, s)
            peer["durations"] += list(zip(range(k, toppra_paths, ROUNDS), durations, strict=True))
            peer["times"] += times
        seconds, result = timed(ours, batch, s)
        steady.append(seconds)
    ours(q[0], s)
    single = [timed(ours, q[k % len(q)], s)[0] for k in range(20)]
    qd, qdd = np.asarray(result.qd), np.asarray(result.qdd)
    if peer is not None:
        peer = {
            "durations": [d for _, d in sorted(peer["durations"])],
            "per_path_s": statistics.median(peer["times"]),
        }
    return {
        "machine": machine_info(),
        "date": time.strftime("%Y-%m-%d"),
        "rounds": ROUNDS,
        "toppra": peer,
        "cobot_ik": {
            "paths": len(batch),
            "first_s": first,
            "batch_s": statistics.median(steady),
            "batch_all_s": steady,
            "one_path_s": statistics.median(single),
            "durations": np.asarray(result.duration).tolist(),
            "ok": bool(np.all(np.asarray(result.ok))),
            "qd_ratio": float(np.max(np.abs(qd) / np.asarray(ROBOT.qd_max))),
            "qdd_ratio": float(np.max(np.abs(qdd) / QDD_MAX)),
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--paths", type=int, default=1000)
    parser.add_argument("--toppra-paths", type=int, default=40)
    parser.add_argument("--json", default=os.path.join(os.path.dirname(__file__), "retime.json"))
    args = parser.parse_args()
    report = measure(args.paths, args.toppra_paths)
    print(markdown(report), flush=True)
    with open(args.json, "w") as f:
        json.dump(report, f, indent=1)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
