"""`feasible_swivel` against a dense sampling of the swivel circle, on every pose (float64).

    python benchmarks/feasible_check.py [--poses 20000] [--samples 100000] [--robot iiwa14]

The poses are FK of configurations drawn uniformly inside the limits (seed 1, the poses of the
`solve` line of `benchmarks/swivel.py`). For every pose and all 8 branches:
- sampling: `ik_all` at `--samples` angles evenly spaced on the circle; a sample mismatches when
  the IK's `ok` differs from `feasible_swivel(...).contains` (samples within 1e-9 rad of an
  interval end are skipped, where rounding decides);
- ends: at every end of every interval that is not the whole circle, `ik` is ok 1e-9 rad inside
  and not ok 1e-9 rad outside, and the distance of the nearest joint to its limit there.
The comparison runs inside `jit`, a few poses at a time; prints counts and the elapsed time.
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import cobot_ik as ck  # noqa: E402
from common import random_q  # noqa: E402

ROBOTS = {"paper": ck.PAPER_ARM, "iiwa7": ck.IIWA7, "iiwa14": ck.IIWA14}
STEP = 1e-9  # rad


def _wrapped(x):
    return jnp.abs(jnp.mod(x + jnp.pi, 2 * jnp.pi) - jnp.pi)


def _sample_block(robot, T, iv, theta):
    """Mismatches of one pose `T (4, 4)` with intervals `iv` of shape `(8, 12)` at the angles
    `theta (S,)`."""
    ok = ck.ik_all(robot, T[None], theta).ok  # (S, 8)
    inside = ck.SwivelIntervals(*(x[None] for x in iv)).contains(theta[:, None])  # (S, 8)
    t = theta[:, None, None]
    near = (_wrapped(t - iv.lo) < STEP) | (_wrapped(t - iv.hi) < STEP)
    near = jnp.any(iv.valid & ~iv.whole[:, None] & near, axis=-1)
    return jnp.sum((ok != inside) & ~near)


@jax.jit
def _sampled(robot, T, iv, theta_blocks):
    """Mismatching samples for each pose of `T (c, 4, 4)`, intervals `(c, 8, 12)`."""

    def one_pose(T, iv):
        count = jax.lax.map(lambda th: _sample_block(robot, T, iv, th), theta_blocks)
        return jnp.sum(count)

    return jax.vmap(one_pose)(T, iv)


@jax.jit
def _ends(robot, T, iv):
    """Per pose of `T (c, 4, 4)`: ends where the IK is not ok just inside, ends where it is ok
    just outside, and the largest distance of the nearest joint to a limit at an end."""
    branch = jnp.arange(8)[None, :, None]
    Tb = T[:, None, None]
    checked = iv.valid & ~iv.whole[..., None]

    def solve(theta):
        return ck.analytic._ik(robot, Tb, theta, branch)

    inward = [solve(iv.lo + STEP).ok, solve(iv.hi - STEP).ok]
    outward = [solve(iv.lo - STEP).ok, solve(iv.hi + STEP).ok]
    gap = []
    for end in (iv.lo, iv.hi):
        q = solve(end).q
        d = jnp.minimum(jnp.abs(q - robot.q_min), jnp.abs(q - robot.q_max)).min(-1)
        gap.append(jnp.where(checked, d, 0.0))
    not_in = sum(jnp.sum(checked & ~ok, axis=(1, 2)) for ok in inward)
    out = sum(jnp.sum(checked & ok, axis=(1, 2)) for ok in outward)
    return not_in, out, jnp.maximum(*gap).max(axis=(1, 2)), 2 * jnp.sum(checked, axis=(1, 2))


def intervals(robot, T) -> ck.SwivelIntervals:
    """`feasible_swivel` of the poses `T (n, 4, 4)` on all 8 branches: `(n, 8, 12)`."""
    T8 = jnp.broadcast_to(T[:, None], (T.shape[0], 8, 4, 4))
    return ck.feasible_swivel(robot, T8, jnp.arange(8))


def sampled_mismatches(robot, T, samples, iv=None, chunk=2, block=5_000, progress=False):
    """`(n,)` the samples of `samples` evenly spaced angles where `ik_all` and the intervals
    `iv` (default `intervals(robot, T)`) disagree, per pose of `T (n, 4, 4)`, all 8 branches
    (the samples within `STEP` of an interval end are skipped)."""
    iv = intervals(robot, T) if iv is None else iv
    block = min(block, samples)
    assert samples % block == 0, "samples must be a multiple of block"
    theta = -np.pi + 2 * np.pi * (np.arange(samples) + 0.5) / samples
    theta_blocks = jnp.asarray(theta.reshape(-1, block))
    n = T.shape[0]
    start = time.perf_counter()
    mismatches = np.zeros(n, np.int64)
    for i in range(0, n, chunk):
        part = slice(i, min(i + chunk, n))
        ivs = jax.tree.map(lambda x, part=part: x[part], iv)
        mismatches[part] = np.asarray(_sampled(robot, T[part], ivs, theta_blocks))
        if progress and i and i % (100 * chunk) == 0:
            left = (n - i) * (time.perf_counter() - start) / (i + chunk)
            bad = mismatches[:i].sum()
            print(f"  {i:,} poses, {bad} mismatches, ~{left:.0f} s left", flush=True)
    return mismatches


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=20_000)
    parser.add_argument("--samples", type=int, default=100_000)
    parser.add_argument("--robot", choices=sorted(ROBOTS), default="iiwa14")
    parser.add_argument("--chunk", type=int, default=2, help="poses per jitted call")
    parser.add_argument("--block", type=int, default=5_000, help="angles per block")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    robot = ROBOTS[args.robot]
    T = ck.fk(robot, random_q(robot, args.poses, args.seed))
    iv = intervals(robot, T)
    start = time.perf_counter()
    mismatches = sampled_mismatches(robot, T, args.samples, iv, args.chunk, args.block, True)
    sampled_seconds = time.perf_counter() - start
    not_in, out, gap, ends = (np.asarray(x) for x in _ends(robot, T, iv))

    print(f"{args.robot}, {args.poses:,} poses x 8 branches, {args.samples:,} angles each")
    print(
        f"sampling: {mismatches.sum()} mismatching samples on {np.sum(mismatches > 0)} poses"
        f" ({args.poses * 8 * args.samples:.2e} IK evaluations in {sampled_seconds:.0f} s)"
    )
    print(
        f"ends: {ends.sum():,} interval ends checked; not ok {STEP:g} rad inside: {not_in.sum()},"
        f" ok {STEP:g} rad outside: {out.sum()}; nearest joint to its limit at an end:"
        f" at most {gap.max():.1e} rad"
    )
    empty = np.asarray(iv.empty)
    print(
        f"intervals per pose and branch: up to {np.asarray(iv.valid).sum(-1).max()};"
        f" {np.mean(~empty):.2%} of (pose, branch) pairs have a feasible swivel angle"
    )


if __name__ == "__main__":
    main()
