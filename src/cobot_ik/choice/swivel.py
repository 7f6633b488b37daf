"""Choosing the swivel angle: the global solve over all branches, one branch, and dense grids.

The analytic IK leaves one free parameter per branch, the swivel angle θ (see `analytic`). For
an objective `f(robot, q)` (see `objectives`) and a pose `T`, `solve` minimises
`F_b(θ) = f(robot, ik(robot, T, θ, b).q)` over the eight branches b and the part of the circle
where the IK is feasible, which `feasible_swivel` gives exactly; `optimize_swivel` does the same
on one given branch. Both run on the closed form of every joint in θ (`closed_form`): the limit
roots, the objective on a dense ring of angles and at the middle of every arc between roots for
all branches from one evaluation, and a safeguarded Newton polish of the best starts with
closed-form derivatives, projected onto the exact feasible interval (`_search`). The answer is
then the analytic IK at the angle and branch found, so it is as exact as `ik`.

With `objective=None`, `solve` returns any in-limit configuration: the middle of the widest
feasible interval over the eight branches (the largest swivel margin), from the limit roots
alone, without an objective.

Gradients of the result with respect to the pose (and the robot, and the objective's numbers)
are by implicit differentiation of the optimum, not through the search: at an interior optimum
`dθ*/dT = -F_θT / F_θθ`, at an optimum on an interval end the derivative of that end (a
closed-form root, see `feasible`). Both are exact at an exact optimum. They are the `custom_jvp`
rules of `solve` and `optimize_swivel` (forward and reverse mode): the search runs on the primal
values, the tangents are a small program of their own (`_implicit`), so differentiating never
traces the search.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..arm._srs import PI, wrap
from ..arm.analytic import ik_one_branch
from ..arm.closed_form import coefficients
from ..arm.feasible import arc_states, arcs, reached, widest_run
from ..arm.robot import Robot
from ..arm.status import Status
from ..core._batch import aligned_call, map_in_chunks
from ..core._math import tolerances
from ..core._programs import program
from ..core._vec import staged_at_every_size
from ..objectives import limit_cost
from . import _implicit, _search
from ._objective_args import join_objective, per_pose_numbers, split_objective
from ._swivel_types import Solution, SwivelGrid, SwivelOptimum

__all__ = [
    "DEFAULT_GRID",
    "DEFAULT_RESTARTS",
    "DEFAULT_STEPS",
    "Solution",
    "SwivelGrid",
    "SwivelOptimum",
    "optimize_swivel",
    "solve",
    "swivel_grid",
]

DEFAULT_GRID = 48
"""Swivel angles of the ring the search evaluates (7.5° apart), besides the arc middles."""
DEFAULT_RESTARTS = 3
"""Starts polished by Newton steps (over all branches together)."""
DEFAULT_STEPS = 9
"""Newton steps from each start (in float64: six in float32, then three in float64)."""
WIDEST_CHUNK = 2048
"""Poses per chunk of `solve(objective=None)`: 0.89x the time of chunks of 512 and 0.69x that
of one chunk of 10^4 (same-process A/B on the development machine)."""


# --- the implicit derivative of the optimum -----------------------------------------------------


def _answer(robot, T, found: _search.Found):
    """The analytic IK at the angle and branch found."""
    theta = found.swivel
    sol = ik_one_branch(robot, T, theta, found.branch)
    # At an interval end a joint sits on its limit, and the IK there can put it past the limit
    # by rounding, amplified near a singularity (1.4e-13 rad seen with sin q6 = 2.5e-3): clamp
    # a joint past by at most `0.01 sqrt(eps)` (1.5e-10 rad in float64; FK moves by as
    # little) and count the pose as inside the limits.
    past = jnp.maximum(sol.q - robot.q_max, 0) + jnp.maximum(robot.q_min - sol.q, 0)
    limit_only = sol.status == int(Status.OUTSIDE_LIMITS)
    close = (
        found.feasible & limit_only & (jnp.max(past, axis=-1) <= tolerances(sol.q.dtype).end_slack)
    )
    ok = sol.ok | close
    q = jnp.where(ok[..., None], jnp.clip(sol.q, robot.q_min, robot.q_max), sol.q)
    status = jnp.where(close, 0, sol.status).astype(sol.status.dtype)
    return theta, sol._replace(q=q, ok=ok, status=status)


# --- solve and optimize_swivel ------------------------------------------------------------------


def _check_settings(grid, restarts, steps) -> None:
    for name, value, least in (("grid", grid, 4), ("restarts", restarts, 1), ("steps", steps, 0)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {value!r}.")


def _prepare(T):
    T = _checks.pose(T, "T")
    if _checks.is_concrete(T):
        _checks.pose_values(T, "T")
    return T


def _checked(out, T):
    """`out` (a `Solution` or `SwivelOptimum` of poses `T`); outside `jit`, a `ValueError` that
    says what is wrong where the computation flagged a pose INVALID_INPUT (its values are
    checked in the graph, as `ik` does, instead of by a pass over `T` before it: that pass cost
    more than a tenth of `solve(objective=None)`)."""
    if _checks.is_concrete(out.status):
        _checks.explain_flagged(out.status, T)
    elif _checks.is_concrete(T):  # concrete poses, traced answer (a derivative in the robot)
        _checks.pose_values(T, "T")
    return out


def _found(robot, T, dynamic, key, branch, grid, restarts, steps) -> _search.Found:
    """The search on the concrete values (no derivatives through it)."""
    fixed = jax.lax.stop_gradient((robot, T, dynamic))
    objective = join_objective(fixed[2], key)
    per_pose = per_pose_numbers(objective, T.shape[:-2])
    return _search.search(fixed[0], fixed[1], objective, branch, grid, restarts, steps, per_pose)


def _unfolded(*inputs):
    """`inputs` (the robot, the poses, ...), hidden from XLA's optimiser: under an outer `jit`
    that closes over a concrete robot, folding its numbers into the expressions changed their
    rounding, which moved the search's stopping point (an accepted Newton trial must lower F,
    which rounding decides within about 1e-9 rad of the optimum), so the result depended on how
    the call was wrapped (a `sharded` call differed from the plain one by 1.4e-9 rad). The
    same holds for the poses and branches, whose padding (`_bucketed`) an outer `jit` would
    fuse into the search: behind the barrier the search is the program of a plain call."""
    return jax.lax.optimization_barrier(inputs)


def _bucketed(fn, T, objective, *extra):
    """`fn(T, objective, *extra)` with T's batch flattened and padded to a bucket length
    (`_batch.bucket_length`), the objective's per-pose numbers and the `extra` per-pose arrays
    (scalars per pose) with it, and the answer cut back to T's batch shape. Outside the jitted
    search: every batch of 1 to 16 poses runs the same compiled program, and a pose gets the
    same bits in a batch of any length (whole vector loops, see `_batch`). One unbatched pose
    is solved as it is, for latency."""
    per_pose = () if objective is None else per_pose_numbers(objective, T.shape[:-2])
    leaves, rebuild = per_pose if per_pose else ((), None)

    def run(T, *rest):
        obj = rebuild(rest[len(extra) :]) if rebuild else objective
        return fn(T, obj, *rest[: len(extra)])

    cores = (2,) + (0,) * len(extra) + (1,) * len(leaves)
    return aligned_call(run, (T, *extra, *leaves), cores, bucket=True)


class _Interval(NamedTuple):
    """The optimum found (not wrapped), its branch and its feasible interval."""

    swivel: jax.Array
    branch: jax.Array
    lo: jax.Array
    hi: jax.Array


class _Widest(NamedTuple):
    """The widest feasible interval of `_widest`'s answer."""

    lo: jax.Array
    hi: jax.Array
    bounded: jax.Array  # a feasible interval that is not the whole circle


@program(static_argnums=(3, 4, 5, 6))
@staged_at_every_size
def _solve_jit(robot, T, dynamic, key, grid, restarts, steps) -> tuple[Solution, _Interval]:
    robot, T, dynamic = _unfolded(robot.astype(T.dtype), T, dynamic)

    objective = join_objective(dynamic, key)
    found = _found(robot, T, dynamic, key, None, grid, restarts, steps)
    theta, sol = _answer(robot, T, found)
    ok = found.feasible & sol.ok
    status = sol.status | jnp.where(ok, 0, int(Status.NO_FEASIBLE_SOLUTION))
    value = objective(robot, sol.q)
    out = Solution(sol.q, ok, status.astype(jnp.int32), wrap(theta), found.branch, value)
    return out, _Interval(found.swivel, found.branch, found.lo, found.hi)


@program
@staged_at_every_size
def _any_jit(robot, T, _=()) -> tuple[Solution, _Widest]:
    """The middle of the widest feasible interval over the eight branches (the third argument:
    the objective's numbers, none)."""
    robot, T = _unfolded(robot.astype(T.dtype), T)
    return map_in_chunks(lambda T: _widest(robot, T), (T,), (2,), chunk=WIDEST_CHUNK)


def _widest(robot, T) -> tuple[Solution, _Widest]:
    k = coefficients(robot, T)
    a = arcs(robot, k)
    w = widest_run(a, arc_states(robot, k, a), reached(k))
    half = jnp.where(w.whole, PI, 0.5 * w.width)  # (a whole circle: width 2π, θ = 0)
    lo, hi, branch = jnp.where(w.whole, -jnp.inf, w.lo), jnp.where(w.whole, jnp.inf, w.hi), w.branch
    feasible = half >= 0
    bounded = feasible & ~w.whole
    theta = jnp.where(bounded, 0.5 * (jnp.where(bounded, lo, 0) + jnp.where(bounded, hi, 0)), 0.0)
    sol = ik_one_branch(robot, T, theta, branch)
    ok = feasible & sol.ok
    status = sol.status | jnp.where(ok, 0, int(Status.NO_FEASIBLE_SOLUTION))
    q = jnp.where(ok[..., None], jnp.clip(sol.q, robot.q_min, robot.q_max), sol.q)
    out = Solution(q, ok, status.astype(jnp.int32), wrap(theta), branch, jnp.maximum(half, 0))
    return out, _Widest(lo, hi, bounded)


def solve(
    robot: Robot,
    T,
    objective=limit_cost,
    *,
    grid: int = DEFAULT_GRID,
    restarts: int = DEFAULT_RESTARTS,
    steps: int = DEFAULT_STEPS,
) -> Solution:
    """The best configuration that reaches `T` inside the joint limits, over all 8 branches
    and all feasible swivel angles (see the module doc).

    Args:
        robot: the arm.
        T: end-effector poses, `(..., 4, 4)`, metres, world frame.
        objective: `f(robot, q) -> (...)` to minimise, called with `q (..., 7)` of any leading
            axes (default the joint-limit cost `limit_cost`; `objectives.Nearest(q_seed)` for
            the nearest configuration to a seed, one per pose). `None`: any in-limit
            configuration, the middle of the widest feasible interval over the branches.
        grid: swivel angles of the ring the search evaluates (>= 4), besides the middles of
            the arcs between limit roots.
        restarts: starts polished by Newton steps, over all branches together.
        steps: Newton steps from each start; with T in float64 the last three run in float64,
            the others before them in float32 (`_search.FINE_STEPS`).

    Returns:
        `Solution(q, ok, status, swivel, branch, value)`: `q (..., 7)` rad, `swivel (...)` rad
        in (-π, π], `branch (...)` int32, `value (...)` the objective at `q` (with
        `objective=None`: the half-width of the interval, rad, the swivel margin on either
        side). Where no branch has a feasible swivel angle `ok` is False and `status` has
        `Status.NO_FEASIBLE_SOLUTION`; `q` is then finite (the candidate of least limit
        violation).

    Cost (iiwa 14, float64, batch 10^4, 2 CPU cores with AVX2; see `make bench`): about 31
    `ik` calls' worth per pose with `limit_cost` (140 k poses/s), 34 with `Nearest`, 11 without
    objective; one pose about 0.3 ms a call, some 5x a one-pose `ik` (the first-calls guide
    has the figures).

    Gradients with respect to `T` (and the robot and the objective's numbers) are those of the
    exact optimum, by implicit differentiation (see the module doc); zero where `ok` is False.
    """
    T = _checks.pose(T, "T")
    if objective is None:

        def widest(T, _):
            return _implicit.solved(_any_jit, None, (robot, T, ()))

        return _checked(_bucketed(widest, T, None), T)
    _check_settings(grid, restarts, steps)
    key = split_objective(objective)[1]
    settings = (key, int(grid), int(restarts), int(steps))

    def best(T, objective):
        inputs = (robot, T, split_objective(objective, T.dtype)[0])
        return _implicit.solved(_solve_jit, key, inputs, *settings)

    return _checked(_bucketed(best, T, objective), T)


@program(static_argnums=(4, 5, 6, 7))
@staged_at_every_size
def _optimize_jit(robot, T, dynamic, branch, key, grid, restarts, steps):
    robot, T, dynamic, branch = _unfolded(robot.astype(T.dtype), T, dynamic, branch)

    objective = join_objective(dynamic, key)
    found = _found(robot, T, dynamic, key, branch, grid, restarts, steps)
    theta, sol = _answer(robot, T, found)
    ok = found.feasible & sol.ok
    value = objective(robot, sol.q)
    out = SwivelOptimum(wrap(theta), sol.q, value, ok, sol.status)
    return out, _Interval(found.swivel, found.branch, found.lo, found.hi)


def optimize_swivel(
    robot: Robot,
    T,
    objective=limit_cost,
    *,
    branch=0,
    grid: int = DEFAULT_GRID,
    restarts: int = DEFAULT_RESTARTS,
    steps: int = DEFAULT_STEPS,
) -> SwivelOptimum:
    """The swivel angle that minimises `objective(robot, ik(robot, T, θ, branch).q)` over the
    feasible θ of one branch, for a batch of poses at once (`solve` on one branch).

    Args:
        robot: the arm.
        T: end-effector poses, `(..., 4, 4)`, metres, world frame.
        objective: `f(robot, q) -> (...)`, differentiable (see `cobot_ik.objectives`); a pytree
            such as `weighted_sum(...)` is traced, so changing its numbers does not recompile.
        branch: int 0..7, or an int array broadcastable with the batch.
        grid, restarts, steps: as in `solve`.

    Returns:
        `SwivelOptimum(swivel, q, value, ok, status)`. The result is feasible whenever some θ
        is (θ never leaves the exact feasible intervals of `feasible_swivel`); `ok` is False
        only where none is, and `q` is then the least infeasible found.

    Gradients with respect to `T` (and the robot and the objective's numbers) are those of
    the exact optimum, by implicit differentiation (see the module doc).
    """
    T = _checks.pose(T, "T")
    branch = _checks.branch(branch)
    _check_settings(grid, restarts, steps)
    branch = jnp.broadcast_to(branch, jnp.broadcast_shapes(branch.shape, T.shape[:-2]))
    T = jnp.broadcast_to(T, (*branch.shape, 4, 4))
    key = split_objective(objective)[1]
    settings = (key, int(grid), int(restarts), int(steps))

    def best(T, objective, branch):
        inputs = (robot, T, split_objective(objective, T.dtype)[0])
        return _implicit.solved(_optimize_jit, key, inputs, branch, *settings)

    return _checked(_bucketed(best, T, objective, branch), T)


# --- the brute force ----------------------------------------------------------------------------


@program(static_argnums=(3, 5))
@staged_at_every_size
def _grid(robot, T, branch, n, dynamic, key):
    objective = join_objective(dynamic, key)
    per_pose = per_pose_numbers(objective, T.shape[:-2])
    if per_pose:  # numbers per pose meet the configurations of their pose's grid
        leaves, rebuild = per_pose
        objective = rebuild([x[..., None, :] for x in leaves])
    (robot,) = _unfolded(robot.astype(T.dtype))
    ring = jnp.linspace(-PI, PI, n, endpoint=False, dtype=T.dtype)
    sol = ik_one_branch(robot, T[..., None, :, :], ring, branch[..., None])
    return SwivelGrid(ring, objective(robot, sol.q), sol.q, sol.ok)


def swivel_grid(robot: Robot, T, n: int, objective=limit_cost, *, branch=0) -> SwivelGrid:
    """`objective` and the IK on `n` swivel angles `-π + 2π k / n`, for every pose: the brute
    force to compare the optimiser with, and the data of swivel plots.

    Args:
        robot: the arm.
        T: poses `(..., 4, 4)`, metres, world frame.
        n: grid size (memory: `q` holds `7 n` numbers per pose).
        objective: `f(robot, q) -> (...)`; numbers per pose (`objectives.Nearest`) apply to
            all `n` configurations of their pose.
        branch: int 0..7, or an int array broadcastable with the batch.

    Returns:
        `SwivelGrid(swivel (n,), value (..., n), q (..., n, 7), ok (..., n))`.
    """
    T = _checks.pose(T, "T")
    branch = _checks.branch(branch)
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}.")
    branch = jnp.broadcast_to(branch, jnp.broadcast_shapes(branch.shape, T.shape[:-2]))
    T = jnp.broadcast_to(T, (*branch.shape, 4, 4))
    per_pose_numbers(objective, T.shape[:-2])  # checks the per-pose numbers (shape, finite)
    dynamic, key = split_objective(objective, T.dtype)
    return _grid(robot, T, branch, int(n), dynamic, key)
