"""`solve` against a brute force, and its success on in-limit configurations (iiwa 14, float64).

    python benchmarks/solve_check.py [--poses 2000] [--success 20000] [--grid 3600]

Prints, for the limit objective and for `objectives.Nearest` (reference = the configuration the
pose came from plus N(0, 0.3 rad) noise per joint):
- the share of `--poses` poses whose value is within 1e-9 of a brute force: a `--grid`-point
  grid of swivel angles on each of the 8 branches, refined by golden section (60 iterations)
  on the two cells around every branch's best grid point; infeasible points count as +inf;
- every miss: the pose, both values, both branches and swivel angles, and the width of the
  feasible interval the brute force's optimum lies in (a narrow interval, or a minimum on an
  interval end the grid did not see, are the usual reasons);
- on `--success` poses, for the limit objective, `Nearest` and `objective=None`: the share of
  `ok`, of answers inside the limits, and the worst FK error (m and rad).
"""

from __future__ import annotations

import argparse
import os
import sys

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import cobot_ik as ck  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from common import machine, random_q  # noqa: E402

ROBOT = ck.IIWA14
NOISE = 0.3  # rad, on the reference of `Nearest`


def brute_force(robot, T, objective, n: int, chunk: int = 250, iterations: int = 60):
    """`(value, swivel, branch)` per pose: the best of `n` grid angles on each branch, refined
    by golden section around each branch's best grid point."""
    best_value = np.full(len(T), np.inf)
    best_swivel = np.zeros(len(T))
    best_branch = np.zeros(len(T), np.int32)
    ring = -np.pi + 2 * np.pi * np.arange(n) / n
    step = 2 * np.pi / n
    ratio = (np.sqrt(5) - 1) / 2
    for branch in range(8):
        for lo in range(0, len(T), chunk):
            part = T[lo : lo + chunk]
            obj = objective(lo, lo + chunk)
            grid = ck.swivel_grid(robot, part, n, obj, branch=branch)
            values = np.where(np.asarray(grid.ok), np.asarray(grid.value), np.inf)
            k = np.argmin(values, axis=-1)
            value = values[np.arange(len(k)), k]
            theta = ring[k]

            def f(t, part=part, obj=obj, branch=branch):
                sol = ck.ik(robot, part, jnp.asarray(t), branch)
                return np.where(np.asarray(sol.ok), np.asarray(obj(robot, sol.q)), np.inf)

            a, b = theta - step, theta + step
            c, d = b - ratio * (b - a), a + ratio * (b - a)
            fc, fd = f(c), f(d)
            for _ in range(iterations):
                left = fc < fd
                a, b = np.where(left, a, c), np.where(left, d, b)
                c, d = b - ratio * (b - a), a + ratio * (b - a)
                fc, fd = f(c), f(d)
            refined = np.minimum(fc, fd)
            better_refined = refined < value
            theta = np.where(better_refined, np.where(fc < fd, c, d), theta)
            value = np.minimum(value, refined)
            sl = slice(lo, lo + len(part))
            better = value < best_value[sl]
            best_value[sl] = np.where(better, value, best_value[sl])
            best_swivel[sl] = np.where(better, theta, best_swivel[sl])
            best_branch[sl] = np.where(better, branch, best_branch[sl])
    return best_value, best_swivel, best_branch


def interval_width(robot, T, swivel, branch) -> np.ndarray:
    """Width (rad) of the feasible interval of `branch` that contains `swivel`, per pose."""
    iv = ck.feasible_swivel(robot, T, branch)
    lo, hi, valid = (np.asarray(x) for x in (iv.lo, iv.hi, iv.valid))
    offset = np.mod(swivel[:, None] - lo, 2 * np.pi)
    inside = valid & (offset <= hi - lo + 1e-9)
    width = np.where(inside, hi - lo, 0).max(axis=-1)
    return np.where(np.asarray(iv.whole), 2 * np.pi, width)


def optimality(robot, T, q, name, objective, n, **settings):
    sol = ck.solve(robot, T, objective(0, len(T)), **settings)
    reference, ref_swivel, ref_branch = brute_force(robot, T, objective, n)
    value = np.asarray(sol.value)
    within = value <= reference + 1e-9
    print(
        f"{name}: {within.mean():.2%} of {len(T)} poses within 1e-9 of the brute force"
        f" ({np.sum(~within)} misses; better than it on {np.sum(value < reference - 1e-9)})"
    )
    misses = np.nonzero(~within)[0]
    if len(misses):
        widths = interval_width(robot, T[misses], ref_swivel[misses], ref_branch[misses])
        for i, w in zip(misses, widths, strict=True):
            print(
                f"  pose {i}: solve {value[i]:.12f} (branch {int(sol.branch[i])}, swivel"
                f" {float(sol.swivel[i]):+.6f}), brute force {reference[i]:.12f} (branch"
                f" {ref_branch[i]}, swivel {ref_swivel[i]:+.6f}, in an interval {w:.4f} rad"
                " wide)"
            )


def success(robot, T, name, objective):
    sol = ck.solve(robot, T, objective)
    q = np.asarray(sol.q)
    inside = np.all((q >= np.asarray(robot.q_min)) & (q <= np.asarray(robot.q_max)), axis=-1)
    reached = np.asarray(ck.fk(robot, sol.q))
    position = np.abs(reached[..., :3, 3] - np.asarray(T)[..., :3, 3]).max()
    rotation = np.asarray(ck.rotation_error(reached[..., :3, :3], np.asarray(T)[..., :3, :3])).max()
    print(
        f"{name}: ok {np.mean(np.asarray(sol.ok)):.4%} of {len(T)}, inside the limits"
        f" {inside.mean():.4%}, worst FK error {position:.1e} m / {rotation:.1e} rad"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=2000)
    parser.add_argument("--success", type=int, default=20_000)
    parser.add_argument("--grid", type=int, default=3600)
    parser.add_argument("--settings", default="", help="solve's grid,restarts,steps")
    args = parser.parse_args()
    settings = {}
    if args.settings:
        values = [int(x) for x in args.settings.split(",")]
        settings = dict(zip(("grid", "restarts", "steps"), values, strict=True))
    print(machine())
    rng = np.random.default_rng(5)
    q = random_q(ROBOT, args.poses, seed=3)
    T = ck.fk(ROBOT, q)
    reference = q + rng.normal(0.0, NOISE, q.shape)
    optimality(ROBOT, T, q, "limit_cost", lambda lo, hi: ck.limit_cost, args.grid, **settings)
    optimality(
        ROBOT,
        T,
        q,
        f"Nearest(q + N(0, {NOISE}))",
        lambda lo, hi: ck.objectives.Nearest(reference[lo:hi]),
        args.grid,
        **settings,
    )
    if args.success:
        q = random_q(ROBOT, args.success, seed=4)
        T = ck.fk(ROBOT, q)
        noisy = q + np.random.default_rng(6).normal(0.0, NOISE, q.shape)
        success(ROBOT, T, "limit_cost", ck.limit_cost)
        success(ROBOT, T, "Nearest", ck.objectives.Nearest(noisy))
        success(ROBOT, T, "objective=None", None)


if __name__ == "__main__":
    main()
