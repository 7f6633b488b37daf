"""The search's first stage (`_search`, steps 1-3 up to the starts): the arcs between the limit
roots, the objective on the ring of swivel angles, on stencils around the singular swivel angles
and at the arc middles, for all branches from one closed-form evaluation in float32, ranked
into the starts that the Newton polish takes (`Starts`).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..arm._limit_roots import singular_swivels
from ..arm._srs import BRANCH_VARIANT, PI
from ..arm.closed_form import (
    Coefficients,
    branch_joints,
    coefficients,
    dh_angles_at,
    inside_limits,
    joint_variants,
    select_branch,
)
from ..arm.feasible import ROOTS, arc_states, arcs, branch_states, reached, run_ends, runs
from ..arm.robot import Robot
from ..core import _math
from ..core import _vec as v
from ..core._stacks import first_min0
from ..objectives import joint_terms, of_joints

STENCIL = np.array([-4.0, -1.0, -0.25, 0.0, 0.25, 1.0, 4.0])
"""Offsets of the points around each singular swivel angle, in units of its width
(`_limit_roots.singular_swivels`): q1 and q3 (or q5 and q7) turn by about π across them."""
_STENCIL_GAP = np.array([3.0, 0.75, 0.25, 0.25, 0.25, 0.75, 3.0])  # to the nearer neighbour


class Starts(NamedTuple):
    """The grid stage's result per pose, for the polish: arrays `(c, K)` of the `K` starts
    (θ, its first trust radius, its feasible interval `[lo, hi]`, `F` there (inf: no start),
    its branch), the coefficients, and the point of least limit violation `(c,)` for poses
    with no feasible start."""

    theta: jax.Array
    radius: jax.Array
    lo: jax.Array
    hi: jax.Array
    value: jax.Array
    branch: jax.Array
    k: Coefficients
    fallback_theta: jax.Array
    fallback_branch: jax.Array


def _joints_of(variants, spec) -> list:
    """The seven joints of a branch: `spec` a Python int, or an int array of the batch."""
    if isinstance(spec, int):
        return branch_joints(variants, spec)
    return select_branch(variants, spec)


def _branch_sums(terms: list, branch) -> list:
    """`Σ_j terms[j][variant]` for each branch: the eight (`branch` None), sharing the partial
    sums of the joints that branches have in common (joints 1-4 take four combinations of
    variants over the eight branches, 5-7 four), or the one of `branch` (an int array)."""
    if branch is not None:
        return [functools.reduce(jnp.add, select_branch(terms, branch))]

    @functools.cache
    def head(key):  # joints 0 .. len(key) - 1 with variants `key`
        x = terms[len(key) - 1][key[-1]]
        return x if len(key) == 1 else head(key[:-1]) + x

    @functools.cache
    def tail(key):  # joints 7 - len(key) .. 6
        x = terms[7 - len(key)][key[0]]
        return x if len(key) == 1 else x + tail(key[1:])

    rows = [tuple(int(x) for x in BRANCH_VARIANT[b]) for b in range(8)]
    return [head(row[:4]) + tail(row[4:]) for row in rows]


def _violations(robot: Robot, variants: tuple) -> tuple:
    """`joint_variants`' shape: each joint value's squared limit violation relative to the half
    range, costed once for the two variants (a branch's total is the sum of its seven)."""

    def violation(j, q):
        half = jnp.maximum(0.5 * (robot.q_max[..., j] - robot.q_min[..., j]), 1e-3)
        over = jnp.maximum(q - robot.q_max[..., j], 0) + jnp.maximum(robot.q_min[..., j] - q, 0)
        return (over / half) ** 2

    return tuple(tuple(violation(j, q) for q in pair) for j, pair in enumerate(variants))


def find_starts(robot: Robot, T, objective, branch, grid: int, restarts: int) -> Starts:
    """Steps 1-3 up to the starts, for poses `T (c, 4, 4)`; `branch` None (all eight) or an
    int array `(c,)`."""
    dtype = T.dtype
    slots = tuple(range(8)) if branch is None else (branch,)
    k = coefficients(robot, T)
    reach = reached(k)

    # 1. The arcs between the limit roots and the feasible intervals of every slot's branch.
    a = arcs(robot, k)
    arc_ok = branch_states(arc_states(robot, k, a), branch) & reach
    run = runs(a, arc_ok if branch is None else arc_ok[:, None])  # (ROOTS, S, c)

    # 2. The closed form on the ring, at the middle of every arc (so that every feasible
    # interval has a start, however narrow) and at the four special angles, all branches at
    # once.
    ring = np.linspace(-np.pi, np.pi, grid, endpoint=False)
    singular, width = singular_swivels(k)  # (2, c)
    batch = singular.shape[1:]
    offsets = jnp.asarray(STENCIL, dtype).reshape((1, -1) + (1,) * len(batch))
    stencil = (singular[:, None] + width[:, None] * offsets).reshape((-1, *batch))  # (2 M, c)
    free = jnp.concatenate([a.middle, stencil])
    s_free, c_free = v.materialize(_math.sincos(free))  # (ROOTS + 2 M, c)
    const = lambda x: jnp.broadcast_to(  # noqa: E731
        jnp.asarray(x, dtype).reshape((-1,) + (1,) * len(batch)), (grid, *batch)
    )
    theta = jnp.concatenate([const(ring), free])  # (P, c): the ring, the middles, the special
    cos = jnp.concatenate([const(np.cos(ring)), c_free])
    sin = jnp.concatenate([const(np.sin(ring)), s_free])
    kk = jax.tree.map(lambda x: x[None], k)
    # The points only rank the starts, so they are evaluated in float32 where the poses are in
    # float64 (twice the vector lanes, and atan2 without a division); the starts' feasible
    # intervals, the polish and the answer are in T's dtype.
    low = jnp.float32 if dtype == jnp.float64 else dtype
    robot_g = robot.astype(low)
    k_g = jax.tree.map(lambda x: x.astype(low) if x.dtype == dtype else x, kk)
    # Stored: every branch reads each joint's two variants and their limit tests.
    variants = joint_variants(robot_g, dh_angles_at(k_g, cos.astype(low), sin.astype(low)))
    inside = inside_limits(robot_g, variants)
    variants, inside = v.materialize((variants, inside))
    joints = [_joints_of(variants, b) for b in slots]
    terms = [joint_terms(objective, robot_g, [pair[i] for pair in variants]) for i in (0, 1)]
    if terms[0] is not None:
        # A separable objective: each joint's two values are costed once (inf outside the
        # limits, and where the pose is out of reach), and the branches share partial sums.
        terms = [
            [jnp.where(inside[j][i] & (reach if j == 3 else True), terms[i][j], jnp.inf)
             for i in (0, 1)]
            for j in range(7)
        ]  # fmt: skip
        value = jnp.stack(jnp.broadcast_arrays(*_branch_sums(terms, branch)))
    else:
        ok = jnp.stack(
            [functools.reduce(jnp.logical_and, _joints_of(inside, b)) & reach for b in slots]
        )
        by_slot = [jnp.stack(jnp.broadcast_arrays(*x)) for x in zip(*joints, strict=True)]
        value = jnp.where(ok, of_joints(objective, robot_g, by_slot), jnp.inf)
    value = v.materialize(value)

    # 3. Starts: the local minima of the ring (on the circle), of each stencil (its ends
    # included) and the arc middles.
    ring_value = value[:, :grid]
    left, right = jnp.roll(ring_value, 1, axis=1), jnp.roll(ring_value, -1, axis=1)
    is_min = (ring_value <= left) & (ring_value <= right)
    m = len(STENCIL)
    around = value[:, grid + ROOTS :].reshape((len(slots), 2, m, *batch))
    edge = jnp.full_like(around[:, :, :1], jnp.inf)
    s_left = jnp.concatenate([edge, around[:, :, :-1]], axis=2)
    s_right = jnp.concatenate([around[:, :, 1:], edge], axis=2)
    s_min = ((around <= s_left) & (around <= s_right)).reshape((len(slots), 2 * m, *batch))
    # (The middles of arcs that do not exist, k >= n, repeat θ = 0: no starts.)
    real = jnp.arange(ROOTS).reshape((-1,) + (1,) * len(batch)) < a.n
    score = jnp.concatenate(
        [
            jnp.where(is_min, ring_value, jnp.inf),
            jnp.where(real, value[:, grid : grid + ROOTS], jnp.inf),
            jnp.where(s_min, value[:, grid + ROOTS :], jnp.inf),
        ],
        axis=1,
    )
    points = score.shape[1]
    # The `restarts` lowest scores, by repeated minima over the leading axis (elementwise
    # across the poses; XLA's CPU top_k sorts every row and cost more than the whole search).
    remaining = score.reshape((-1, *batch))  # (S P, c)
    rows = jnp.arange(remaining.shape[0], dtype=jnp.int32).reshape((-1,) + (1,) * len(batch))
    picked, lowest = [], []
    for _ in range(restarts):
        least, best = first_min0(remaining)
        picked.append(best)
        lowest.append(least)
        remaining = jnp.where(rows == best, jnp.inf, remaining)
    index, start_value = jnp.stack(picked), jnp.stack(lowest)  # (K, c)
    slot, point = index // points, index % points
    take = lambda x, i: jnp.take_along_axis(x.reshape((-1, *batch)), i, axis=0)  # noqa: E731
    theta0 = take(theta, point)
    # The first trust radius of each start: the ring spacing, or its stencil's point spacing.
    spacing = 2 * PI / grid
    gap = jnp.asarray(_STENCIL_GAP, dtype).reshape((1, -1) + (1,) * len(batch))
    radius = jnp.concatenate(
        [
            jnp.full((grid + ROOTS, *batch), spacing, dtype),
            (width[:, None] * gap).reshape((-1, *batch)),
        ]
    )
    radius0 = take(radius, point)
    # A start on the ring moves to the vertex of the parabola through its neighbours.
    on_ring = point < grid
    beside = [slot * points + jnp.where(on_ring, jnp.mod(point + d, grid), point) for d in (-1, 1)]
    left, right = take(value, beside[0]).astype(dtype), take(value, beside[1]).astype(dtype)
    start_value = start_value.astype(dtype)
    bend = left - 2 * start_value + right
    convex = on_ring & (bend > 0) & jnp.isfinite(bend)
    shift = jnp.where(convex, 0.5 * spacing * (left - right) / jnp.where(convex, bend, 1), 0)
    # The arc of each start: the last root at or below it (arc n - 1 wraps round).
    roots = jnp.arange(ROOTS).reshape((ROOTS, 1) + (1,) * len(batch))
    below = jnp.sum((a.start[:, None] <= theta0[None]) & (roots < a.n), axis=0, dtype=jnp.int32)
    counted = jnp.where(below == 0, jnp.maximum(a.n - 1, 0), below - 1)
    middle = (point >= grid) & (point < grid + ROOTS)
    arc = jnp.where(middle, point - grid, counted)
    at = arc * len(slots) + slot
    lo, hi = run_ends(a, take(run.first, at), take(run.last, at), take(run.whole[None], slot))
    start_value = jnp.where(take(run.ok, at), start_value, jnp.inf)
    theta0 = jnp.where(jnp.isfinite(lo), lo + jnp.mod(theta0 - lo, 2 * PI), theta0)
    theta0 = jnp.clip(theta0 + jnp.clip(shift, -spacing, spacing), lo, hi)
    branch_of_start = slot if branch is None else jnp.broadcast_to(branch, slot.shape)

    # No feasible start: the point of least limit violation.
    def fallback():
        terms = _violations(robot_g, variants)
        penalty = jnp.stack(
            jnp.broadcast_arrays(*(functools.reduce(jnp.add, _joints_of(terms, b)) for b in slots))
        )  # (S, P, c)
        _, best = first_min0(penalty.reshape((-1, *batch)))
        b_ = best // points if branch is None else branch
        return take(theta, (best % points)[None])[0], b_.astype(jnp.int32)

    # (Both branches' results made to vary with the poses, as the search's do: under
    # `shard_map` the branches of a `cond` must agree on that.)
    feasible = jnp.any(jnp.isfinite(start_value), axis=0)
    varying = lambda x: jnp.where(feasible, x, x)  # noqa: E731
    fb_theta, fb_branch = jax.lax.cond(
        jnp.all(feasible),
        lambda: (varying(theta0[0]), varying(branch_of_start[0].astype(jnp.int32))),
        lambda: tuple(map(varying, fallback())),
    )
    last = lambda x: jnp.moveaxis(x, 0, -1)  # noqa: E731 (c, K): the batch first, for chunks
    return Starts(
        *map(last, (theta0, radius0, lo, hi, start_value, branch_of_start.astype(jnp.int32))),
        k, fb_theta, fb_branch,
    )  # fmt: skip
