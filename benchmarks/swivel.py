"""Throughput and accuracy of the swivel-angle choice on the iiwa 14 (float64).

    python benchmarks/swivel.py [--poses 5000] [--solve 20000] [--repeats 3] [--check 1000]

Poses are FK of configurations drawn uniformly inside the limits. Prints, medians over the
repeats (compilation excluded):
- `optimize_swivel` (limit_cost, branch 0) poses/s, and the share of poses within 1e-6 of the
  minimum of a 3,600-point grid refined by golden section (the acceptance of issue 4);
- `swivel_grid` (3,600 angles) poses/s and angle evaluations/s;
- `feasible_swivel` poses/s (one branch);
- `solve` (8 branches) poses/s, with the share in the limits and the worst FK error;
- on `--check` poses: `solve` against the refined 3,600-point grid of all 8 branches, and the
  agreement of `feasible_swivel` with a `--samples`-angle sampling of θ, 8 branches.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import cobot_ik as ck  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from common import machine, random_q  # noqa: E402
from feasible_check import sampled_mismatches  # noqa: E402

ROBOT = ck.IIWA14


def poses(n: int, seed: int) -> jax.Array:
    return ck.fk(ROBOT, random_q(ROBOT, n, seed))


def timed(fn, repeats: int):
    out = jax.block_until_ready(fn())  # compile
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return out, float(np.median(times))


def refined_grid_minimum(T, n=3600, chunk=500, iterations=60, branch=0):
    values, oks = [], []
    for i in range(0, T.shape[0], chunk):
        g = ck.swivel_grid(ROBOT, T[i : i + chunk], n, branch=branch)
        values.append(np.asarray(g.value))
        oks.append(np.asarray(g.ok))
    ring = np.asarray(g.swivel)
    values = np.where(np.concatenate(oks), np.concatenate(values), np.inf)
    k = np.argmin(values, -1)
    best = values[np.arange(len(k)), k]

    def f(theta):
        sol = ck.ik(ROBOT, T, jnp.asarray(theta), branch)
        return np.where(np.asarray(sol.ok), np.asarray(ck.limit_cost(ROBOT, sol.q)), np.inf)

    a, b = ring[k] - 2 * np.pi / n, ring[k] + 2 * np.pi / n
    r = (np.sqrt(5) - 1) / 2
    c, d = b - r * (b - a), a + r * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        left = fc < fd
        a, b = np.where(left, a, c), np.where(left, d, b)
        c, d = b - r * (b - a), a + r * (b - a)
        fc, fd = f(c), f(d)
    return np.minimum(best, np.minimum(fc, fd)), np.isfinite(best)


def solve_global_gap(T):
    """Share of poses where `solve` is within 1e-6 of the best over the 8 branches of a
    3,600-point grid refined by golden section."""
    sol = ck.solve(ROBOT, T)
    reference = np.min([refined_grid_minimum(T, branch=b)[0] for b in range(8)], axis=0)
    return float(np.mean(np.asarray(sol.value) <= reference + 1e-6))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=5000)
    parser.add_argument("--solve", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--check", type=int, default=1000)
    parser.add_argument("--samples", type=int, default=100_000)
    args = parser.parse_args()
    print(machine())
    T = poses(args.poses, seed=0)

    out, seconds = timed(lambda: ck.optimize_swivel(ROBOT, T), args.repeats)
    reference, feasible = refined_grid_minimum(T)
    ok = np.asarray(out.ok)
    within = np.asarray(out.value)[feasible] <= reference[feasible] + 1e-6
    rows = [("optimize_swivel, limit_cost", args.poses, seconds)]
    _, g_seconds = timed(lambda: ck.swivel_grid(ROBOT, T[:500], 3600), args.repeats)
    rows.append(("swivel_grid, 3,600 angles", 500, g_seconds))
    _, f_seconds = timed(lambda: ck.feasible_swivel(ROBOT, T), args.repeats)
    rows.append(("feasible_swivel, one branch", args.poses, f_seconds))
    Ts = poses(args.solve, seed=1)
    sol, s_seconds = timed(lambda: ck.solve(ROBOT, Ts), 1)
    rows.append(("solve, 8 branches", args.solve, s_seconds))
    print("\n| operation (iiwa14, float64) | batch | time (s) | poses/s |")
    print("|---|---:|---:|---:|")
    for name, batch, t in rows:
        print(f"| {name} | {batch} | {t:.3f} | {batch / t:,.0f} |")
    print(
        f"\noptimize_swivel: {within.mean():.2%} of {feasible.sum()} feasible poses within 1e-6 of"
        f" the refined 3,600-grid minimum; ok False on {np.sum(~ok)} poses, of which"
        f" {np.sum(~ok & ~feasible)} have no feasible grid point"
    )
    qs = np.asarray(sol.q)
    inside = np.all((qs >= np.asarray(ROBOT.q_min)) & (qs <= np.asarray(ROBOT.q_max)), -1)
    reached = np.asarray(ck.fk(ROBOT, sol.q))
    position = np.abs(reached[..., :3, 3] - np.asarray(Ts)[..., :3, 3]).max()
    rotation = np.asarray(
        ck.rotation_error(reached[..., :3, :3], np.asarray(Ts)[..., :3, :3])
    ).max()
    print(
        f"solve: ok {np.mean(np.asarray(sol.ok)):.4%}, inside the limits {inside.mean():.4%},"
        f" worst FK error {position:.1e} m / {rotation:.1e} rad"
    )
    if args.check:
        share = solve_global_gap(poses(args.check, seed=3))
        print(f"solve: {share:.2%} of {args.check} poses within 1e-6 of the refined 8-branch grid")
        bad = sampled_mismatches(ROBOT, poses(args.check, seed=2), args.samples).sum()
        print(
            f"feasible_swivel vs {args.samples:,}-angle sampling, {args.check} poses x 8"
            f" branches: {bad} mismatching samples"
        )


if __name__ == "__main__":
    main()
