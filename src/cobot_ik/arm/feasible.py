"""The exact set of swivel angles at which a pose is reached inside the joint limits.

Each of the six DH angles that depend on θ is, in closed form (`closed_form`), of tangent type
(t1, t3, t5, t7: `atan2(N(θ), D(θ))`) or cosine type (t2, t6: `cos t = C(θ)`), with N, D, C of
the form `a sin θ + b cos θ + c`, and t4 does not depend on θ. A joint reaches a limit where an
equation `a sin θ + b cos θ + c = 0` holds, with two closed-form roots (then one Newton step);
the equation is the same for all eight branches, so the 24 roots of one pose cut the circle into
arcs on which no joint of any branch crosses a limit. The closed form at the middle of each arc
classifies the arc for every branch at once, and adjacent feasible arcs are merged into
intervals. The ends are exact (roots of the closed form), never the result of sampling.

A joint can also jump without crossing a limit where its `atan2` has a zero numerator and
denominator at once (e.g. the elbow passing through the z0 axis at some θ): such θ occur only
on a set of poses of measure zero, and are not treated separately.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..core import _math
from ..core import _vec as v
from ..core._batch import aligned_call
from ..core._programs import program
from ..core._stacks import first_min0, scan0, shift, sort0
from . import _checks
from ._limit_roots import limit_roots
from ._srs import BRANCH_VARIANT, PI
from .closed_form import (
    ROOTS,
    Coefficients,
    coefficients,
    dh_angles_at,
    inside_limits,
    joint_variants,
)
from .robot import Robot
from .status import Status

__all__ = ["MAX_INTERVALS", "SwivelIntervals", "feasible_swivel"]

MAX_INTERVALS = ROOTS // 2
"""Interval slots per pose (12): a feasible interval starts at a root and ends at another."""
FAR = 4 * PI
"""Where a breakpoint that does not exist is sorted (after every real one, in [-π, π))."""


class SwivelIntervals(NamedTuple):
    """Intervals of the swivel circle, `MAX_INTERVALS` (12) slots per pose.

    Attributes:
        lo: `(..., 12)` start of each interval, rad, in [-π, π).
        hi: `(..., 12)` end, rad, `lo < hi <= lo + 2π` (so `hi` may exceed π).
        valid: `(..., 12)` bool, which slots hold an interval (the valid ones come first).
        whole: `(...)` bool, the interval is the whole circle (then `lo = -π`, `hi = π`).
    """

    lo: jax.Array
    hi: jax.Array
    valid: jax.Array
    whole: jax.Array

    @property
    def empty(self) -> jax.Array:
        """`(...)` bool: no swivel angle is feasible."""
        return ~jnp.any(self.valid, axis=-1)

    @property
    def measure(self) -> jax.Array:
        """`(...)` total length of the intervals, rad."""
        return jnp.sum(jnp.where(self.valid, self.hi - self.lo, 0), axis=-1)

    def contains(self, swivel, margin=0.0) -> jax.Array:
        """Whether `swivel` (broadcast with the batch shape) lies in an interval shrunk by
        `margin` rad at each end; `(...)` bool."""
        swivel = jnp.asarray(swivel)[..., None]
        offset = jnp.mod(swivel - self.lo, 2 * PI)
        inside = (offset >= margin) & (offset <= self.hi - self.lo - margin)
        return jnp.any(self.valid & (inside | self.whole[..., None]), axis=-1)


class Arcs(NamedTuple):
    """The circle of one pose cut at its limit roots, sorted: arrays `(ROOTS, ...)` (24, then
    the batch axes). Arc k runs from `start[k]` to `end[k]` (k < n; `end[n-1]` is
    `start[0] + 2π`); arcs k >= n do not exist (their start is `FAR`). With no root at all
    (n = 0) arc 0 is the whole circle. `flip[k]` is the joint variant `2 j + v` that crosses
    its limit at `start[k]` (see `_limit_roots.limit_roots`), -1 for none."""

    start: jax.Array
    end: jax.Array
    middle: jax.Array
    flip: jax.Array
    n: jax.Array


def _rows(x: jax.Array) -> jax.Array:
    """`0 .. len - 1` along axis 0 of `x`, shaped to broadcast against it."""
    return jnp.arange(x.shape[0], dtype=jnp.int32).reshape((-1,) + (1,) * (x.ndim - 1))


def arcs(robot: Robot, k: Coefficients) -> Arcs:
    """The sorted limit roots of the coefficients' poses and the arcs between them."""
    roots, flips = limit_roots(robot, k)
    r, flip = sort0(jnp.where(flips >= 0, roots, FAR), flips.astype(jnp.int8))
    n = jnp.sum(r < FAR, axis=0, dtype=jnp.int32)
    i = _rows(r)
    end = jnp.where(i + 1 < n, shift(r, -1, FAR), r[:1] + 2 * PI)
    middle = jnp.where(i < n, 0.5 * (r + end), 0.0)
    return Arcs(*v.materialize((r, end, middle, flip, n)))


def arc_states(robot: Robot, k: Coefficients, a: Arcs) -> jax.Array:
    """`(ROOTS, ...)` int32 masks: bit `2 j + v` of `states[k]` is set where, on arc k, variant
    v of joint j lies within its limits (see `branch_states`).

    The closed form is evaluated once, at the middle of the longest arc (at least 2π / 24 from
    every root, so that the limit test there is clear); every other arc's state follows by the
    parity of the crossings between the two arcs (each root flips one variant's bit).
    """
    i = _rows(a.start)
    _, longest = first_min0(-jnp.where(i < a.n, a.end - a.start, -1.0))
    longest = longest[None]
    ref = jnp.where(a.n == 0, 0.0, jnp.take_along_axis(a.middle, longest, axis=0)[0])
    s, c = _math.sincos(ref)
    inside = inside_limits(robot, joint_variants(robot, dh_angles_at(k, c, s)))
    bits = [
        x.astype(jnp.int32) << (2 * j + w)
        for j, pair in enumerate(inside)
        for w, x in enumerate(pair)
    ]
    ref_state = functools.reduce(jnp.bitwise_or, bits)
    # Crossings in roots 1..k (root 0 separates arc n - 1 from arc 0).
    flip = a.flip.astype(jnp.int32)
    crossing = jnp.where((flip >= 0) & (i > 0), jnp.left_shift(1, jnp.maximum(flip, 0)), 0)
    parity = scan0(jnp.bitwise_xor, crossing, 0)
    at_ref = jnp.take_along_axis(parity, longest, axis=0)
    return v.materialize(parity ^ at_ref ^ ref_state[None])


def _branch_masks() -> np.ndarray:
    """`(8,)` int32: the bits of `arc_states` that branch b needs (its seven variants)."""
    return np.array(
        [sum(1 << (2 * j + int(BRANCH_VARIANT[b, j])) for j in range(7)) for b in range(8)],
        np.int32,
    )


def branch_states(states: jax.Array, branch=None) -> jax.Array:
    """Every joint of a branch within its limits on each arc, from `arc_states`' masks:
    `(ROOTS, 8, ...)` for all eight branches, or `(ROOTS, ...)` for `branch`, an int array of
    the batch."""
    masks = _branch_masks()
    if branch is None:
        need = masks.reshape((1, 8) + (1,) * (states.ndim - 1))
        return (states[:, None] & need) == need
    need = jnp.asarray(masks)[branch]
    return (states & need) == need


class Runs(NamedTuple):
    """Each arc's feasibility and the feasible interval (run of feasible arcs) it belongs to:
    arrays `(ROOTS, ...)` with the axes of the arcs' feasibility given to `runs`.

    `start[k]` marks the arcs at which a run starts. `first[k]` and `last[k]` (int8) are the
    first and the last arc of arc k's run; `first < 0` where the run comes round from the end
    of the circle (its first arc is then `first + ROOTS`), `last >= ROOTS` where it goes round
    past the end (its last arc is `last - ROOTS`). `whole`: every swivel angle is feasible.
    Indices, not angles, so that the scans over the arcs move bytes (`run_ends` reads the
    angles where they are needed)."""

    ok: jax.Array
    start: jax.Array
    first: jax.Array
    last: jax.Array
    whole: jax.Array


class RunMarks(NamedTuple):
    """The arcs at which the feasible intervals (runs of feasible arcs) start and stop, arrays
    `(ROOTS, ...)` with the axes of the arcs' feasibility: `ok` (arcs k >= n False), `start`
    and `stop` (the first and the last arc of a run), `whole` (every swivel angle feasible:
    then no arc starts or stops a run)."""

    ok: jax.Array
    start: jax.Array
    stop: jax.Array
    whole: jax.Array


def run_marks(a: Arcs, arc_ok: jax.Array) -> RunMarks:
    """`RunMarks` from the feasibility of the arcs, `arc_ok (ROOTS, ...)` (arcs k >= n
    ignored; axes between the first and the batch axes, e.g. branches, allowed)."""
    extra = arc_ok.ndim - a.start.ndim
    n = a.n.reshape((1,) * extra + a.n.shape)
    i = _rows(arc_ok)
    ok = arc_ok & (i < jnp.maximum(n, 1))
    # Round the circle: arc 0 follows arc n - 1.
    last_arc = jnp.maximum(n - 1, 0)[None]
    ok_last = jnp.take_along_axis(ok, jnp.broadcast_to(last_arc, ok[:1].shape), axis=0)
    before = jnp.where(i == 0, ok_last & (n > 0), shift(ok, 1, False))
    after = jnp.where(i == n - 1, ok[:1], shift(ok, -1, False))
    starts, stops = ok & ~before, ok & ~after
    whole = ok[0] & (~jnp.any(starts, axis=0) | (n == 0))
    return RunMarks(ok, starts & ~whole, stops & ~whole, whole)


def runs(a: Arcs, arc_ok: jax.Array) -> Runs:
    """The feasible intervals from the feasibility of the arcs, `arc_ok (ROOTS, ...)` (arcs
    k >= n ignored; axes between the first and the batch axes, e.g. branches, allowed)."""
    m = run_marks(a, arc_ok)
    index = _rows(m.ok).astype(jnp.int8)
    first = scan0(jnp.maximum, jnp.where(m.start, index, -1).astype(jnp.int8), -1)
    last = scan0(jnp.minimum, jnp.where(m.stop, index, ROOTS).astype(jnp.int8), ROOTS, True)
    # Arcs before the first start belong to the run that comes round from the last start, and
    # arcs after the last stop to the run that goes round to the first stop.
    last_start, first_stop = first[-1:], last[:1]
    first = jnp.where(first < 0, last_start - ROOTS, first).astype(jnp.int8)
    last = jnp.where(last >= ROOTS, first_stop + ROOTS, last).astype(jnp.int8)
    return Runs(*v.materialize((m.ok, m.start, first, last, m.whole)))


def run_ends(a: Arcs, first: jax.Array, last: jax.Array, whole: jax.Array):
    """`(lo, hi)`, rad, of runs given by their `first` and `last` arcs (`Runs` fields, or
    entries of them, `(K, ...)` each): unwrapped, so that `lo <= hi <= lo + 2π`; -inf and inf
    where the whole circle is feasible."""

    def at(x, j):  # x (ROOTS, ...) at the indices j (K, [branches], ...)
        x = x.reshape(x.shape[:1] + (1,) * (j.ndim - x.ndim) + x.shape[1:])
        x = jnp.broadcast_to(x, x.shape[:1] + j.shape[1:])
        return jnp.take_along_axis(x, j.astype(jnp.int32), axis=0)

    lo = at(a.start, jnp.where(first < 0, first + ROOTS, first)) - jnp.where(first < 0, 2 * PI, 0)
    hi = at(a.end, jnp.where(last >= ROOTS, last - ROOTS, last)) + jnp.where(
        last >= ROOTS, 2 * PI, 0
    )
    return jnp.where(whole, -jnp.inf, lo), jnp.where(whole, jnp.inf, hi)


class Widest(NamedTuple):
    """The widest feasible interval of each pose over the eight branches (`widest_run`),
    arrays of the batch shape: `width` (rad; -1 where none is feasible), its ends `lo < hi`
    (rad, unwrapped as `SwivelIntervals`'; meaningful where `width >= 0` and not `whole`), its
    `branch` (int32) and `whole`: some branch is feasible at every swivel angle (then `branch`
    is the first such)."""

    width: jax.Array
    lo: jax.Array
    hi: jax.Array
    branch: jax.Array
    whole: jax.Array


def widest_run(a: Arcs, states: jax.Array, live: jax.Array) -> Widest:
    """The widest run of feasible arcs over the eight branches, from `arc_states`' masks
    (`(ROOTS, ...)`) and `live` (`(...)` bool, the pose is reached at all).

    One pass over the arcs in order, carrying for each branch the start of the current run
    and the widest run so far (arrays of `(8, ...)`, never `(ROOTS, 8, ...)`): a run is
    measured at its last arc, from its first arc's start to the last arc's end. The run
    through arc 0 may come round from the end of the circle; it is measured after the pass,
    when the last run start is known. Of equally wide runs the first in the order (last arc,
    branch) is taken, as `run_marks` would mark them.
    """
    n = a.n
    shape = (8, *n.shape)
    need = jnp.asarray(_branch_masks()).reshape((8,) + (1,) * n.ndim)

    def ok_at(i):  # (8, ...): every joint of each branch within its limits on arc i
        if i >= ROOTS:
            return jnp.zeros(shape, bool)
        return ((states[i] & need) == need) & (live & (i < jnp.maximum(n, 1)))

    ok0 = ok_at(0)
    start = jnp.full(shape, -jnp.inf, a.start.dtype)  # of the current run (arcs 1.. only)
    width, lo, last = jnp.full(shape, -1.0, a.start.dtype), jnp.zeros(shape, a.start.dtype), 0
    head, head_hi, head_last = ok0, jnp.zeros(shape, a.start.dtype), 0  # the run through arc 0
    started, ok_last = jnp.zeros(shape, bool), ok0
    before, ok = ok0, ok0
    for i in range(ROOTS):
        after = ok_at(i + 1)
        stop = ok & ~jnp.where(i == n - 1, ok0, after)  # (arc n - 1 is followed by arc 0)
        if i > 0:
            begins = ok & ~before
            started = started | begins
            start = jnp.where(begins, a.start[i], start)
            ok_last = jnp.where(i == n - 1, ok, ok_last)
        head_stop = stop & head
        head_hi = jnp.where(head_stop, a.end[i], head_hi)
        head_last = jnp.where(head_stop, i, head_last)
        wider = stop & ~head & (a.end[i] - start > width)
        head = head & ~stop
        width = jnp.where(wider, a.end[i] - start, width)
        lo = jnp.where(wider, start, lo)
        last = jnp.where(wider, i, last)
        before, ok = ok, after
    # The run through arc 0 starts there, unless the last arc is feasible too: then it comes
    # round from the last run start (less 2π). With no other start, the circle is whole.
    first_start = ok0 & ~(ok_last & (n > 0))
    whole = ok0 & ((~first_start & ~started) | (n == 0))
    head_lo = jnp.where(first_start, a.start[0], start - 2 * PI)
    wider = ok0 & ~head & (head_hi - head_lo >= width)  # (its last arc comes first)
    width = jnp.where(wider, head_hi - head_lo, width)
    lo = jnp.where(wider, head_lo, lo)
    last = jnp.where(wider, head_last, last)
    # Over the branches: the widest, the first (last arc, branch) of equals.
    widest = jnp.max(width, axis=0)
    order = last * 8 + _rows(width)
    best = jnp.min(jnp.where(width == widest, order, 8 * ROOTS), axis=0)
    branch = best % 8
    lo = jnp.take_along_axis(lo, branch[None], axis=0)[0]
    hi = jnp.take_along_axis(a.end, (best // 8)[None], axis=0)[0]
    any_whole = jnp.any(whole, axis=0)
    _, whole_branch = first_min0(jnp.where(whole, 0, 1).astype(jnp.int8))
    branch = jnp.where(any_whole, whole_branch, branch).astype(jnp.int32)
    return Widest(widest, lo, hi, branch, any_whole)


def intervals(a: Arcs, r: Runs) -> SwivelIntervals:
    """The runs as `SwivelIntervals`: one slot per run, in the order of their starts."""
    _, hi = run_ends(a, r.first, r.last, r.whole)
    slot = scan0(jnp.add, r.start.astype(jnp.int8), 0) - 1  # (ROOTS, ...)
    j = jnp.arange(MAX_INTERVALS, dtype=jnp.int8).reshape((MAX_INTERVALS,) + (1,) * slot.ndim)
    here = r.start[None] & (slot[None] == j)  # (12, ROOTS, ...)
    lo = jnp.sum(jnp.where(here, a.start[None], 0.0), axis=1)
    hi = jnp.sum(jnp.where(here, hi[None], 0.0), axis=1)
    valid = j[:, 0] <= slot[-1]
    first = j[:, 0] == 0
    move = lambda x: jnp.moveaxis(x, 0, -1)  # noqa: E731
    return SwivelIntervals(
        move(jnp.where(r.whole, -PI, lo)),
        move(jnp.where(r.whole, PI, hi)),
        move(jnp.where(r.whole, first, valid)),
        r.whole,
    )


@program
@v.staged_at_every_size
def _feasible(robot: Robot, T: jax.Array, branch: jax.Array) -> SwivelIntervals:
    robot = robot.astype(T.dtype)
    k = coefficients(robot, T)
    a = arcs(robot, k)
    ok = branch_states(arc_states(robot, k, a), branch) & reached(k)
    return intervals(a, runs(a, ok))


def reached(k: Coefficients) -> jax.Array:
    """`(...)` bool: the pose is valid and within reach (else no swivel angle is feasible)."""
    return (
        k.flags & int(Status.UNREACHABLE_FAR | Status.UNREACHABLE_NEAR | Status.INVALID_INPUT)
    ) == 0


def feasible_swivel(robot: Robot, T, branch=0) -> SwivelIntervals:
    """The exact set of swivel angles at which `ik(robot, T, θ, branch)` is `ok`.

    Args:
        robot: the arm (its `q_min`, `q_max` are the limits).
        T: end-effector poses, `(..., 4, 4)`, metres, world frame.
        branch: int in 0..7, or an int array broadcastable with the batch.

    Returns:
        `SwivelIntervals` with up to 12 intervals per pose; empty where the pose is out of reach
        or no swivel angle keeps every joint within its limits. The ends are the closed-form
        roots of `q_i(θ) = q_min_i` or `q_max_i` (Shimizu et al. 2008; see the module doc),
        exact to rounding, and differentiable in `T`.

    A batch is padded to a bucket length (`_batch.bucket_length`) outside the compiled
    program: batches of 1 to 16 poses share one program (a new one compiles for 5-9 s), and
    any batch up to 4,096 poses one of 46 more.
    """
    T = _checks.pose(T, "T")
    branch = _checks.branch(branch)
    if _checks.is_concrete(T):
        _checks.pose_values(T, "T")
    branch = jnp.broadcast_to(branch, T.shape[:-2])
    return aligned_call(functools.partial(_feasible, robot), (T, branch), (2, 0), bucket=True)
