"""Choosing the swivel angle: dense grids, gradient descent with optax, and the full solve.

The analytic IK leaves one free parameter per branch, the swivel angle θ (see `analytic`). For
an objective `f(robot, q)` (see `objectives`) and a pose `T`, this module minimises
`F(θ) = f(robot, ik(robot, T, θ, branch).q)` over the part of the circle where the IK is
feasible, which `feasible_swivel` gives exactly:

1. a grid of `grid` swivel angles, each projected onto the nearest feasible interval, is
   evaluated in one batched IK; its local minima (on the circle) are the starting points, the
   `restarts` lowest of them, and four more: the swivel angles nearest to the elbow-on-axis
   and to the wrist singularity (closed form), where q1 and q3 (q5 and q7) turn fast with θ
   and an objective of q can have a minimum too sharp for any grid;
2. from each start, `steps` of an optax optimizer run on θ, projected back onto the start's
   interval after every step (projected gradient descent: the constraint is met exactly, and
   an optimum on the boundary of the feasible set is reached exactly);
3. four safeguarded Newton steps polish every result (exact second derivative by
   forward-over-reverse autodiff; the step at full, 1/4, 1/16 and 1/64 length tried at once,
   projected, the best kept only where the objective decreases);
4. the best result over the restarts (and over the branches, in `solve`) is returned.

Where no θ is feasible, the same descent runs on the whole circle with `F` plus a quadratic
penalty on the limit violation, and `ok` is False.

Gradients of the result with respect to the pose (and the robot, and the objective's numbers)
are by implicit differentiation of the optimum, not through the steps: at an interior optimum
`dθ*/dT = -F_θT / F_θθ`, at an optimum on an interval end the derivative of that end (a
closed-form root, see `feasible`). Both are exact at an exact optimum.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from . import _checks
from ._chunk import aligned_call
from .analytic import _ik_one_branch
from .feasible import SwivelIntervals, _feasible, _near_singular_swivels
from .objectives import limit_cost
from .robot import Robot, batch_shape
from .status import Status

__all__ = [
    "DEFAULT_GRID",
    "DEFAULT_STEPS",
    "Solution",
    "SwivelGrid",
    "SwivelOptimum",
    "default_optimizer",
    "optimize_swivel",
    "solve",
    "swivel_grid",
]

_PI = float(np.pi)
DEFAULT_GRID = 64
"""Swivel angles of the coarse grid that seeds the descent (5.6° apart)."""
DEFAULT_STEPS = 30
"""Optimizer steps from each start."""
_NEWTON_STEPS = 4
_MAX_STEP = 0.05  # rad
_HALVINGS = 0.25 ** np.arange(4)
_PENALTY = 100.0  # weight of the squared (normalised) limit violation where nothing is feasible


class SwivelGrid(NamedTuple):
    """`swivel_grid`'s result: the objective on a grid of swivel angles.

    Attributes:
        swivel: `(n,)` the grid, rad, `-π + 2π k / n`.
        value: `(..., n)` objective at each grid angle.
        q: `(..., n, 7)` the IK solutions, rad.
        ok: `(..., n)` bool, reached inside the limits.
    """

    swivel: jax.Array
    value: jax.Array
    q: jax.Array
    ok: jax.Array


class SwivelOptimum(NamedTuple):
    """`optimize_swivel`'s result.

    Attributes:
        swivel: `(...)` the optimal swivel angle, rad.
        q: `(..., 7)` the IK solution at it, rad.
        value: `(...)` the objective at `q` (without penalty).
        ok: `(...)` bool: the pose is reached inside the limits (False only where no swivel
            angle of the branch is feasible).
        status: `(...)` int32 `Status` flags of the IK at `swivel`.
    """

    swivel: jax.Array
    q: jax.Array
    value: jax.Array
    ok: jax.Array
    status: jax.Array


class Solution(NamedTuple):
    """`solve`'s result: the best configuration over the 8 branches.

    Attributes:
        q: `(..., 7)` joint angles, rad.
        ok: `(...)` bool: `q` reaches the pose inside the limits.
        status: `(...)` int32 `Status` flags; `NO_FEASIBLE_SOLUTION` where no branch and no
            swivel angle is feasible (then `q` is the least infeasible candidate).
        swivel: `(...)` its swivel angle, rad.
        branch: `(...)` int32 its branch, 0..7.
        value: `(...)` the objective at `q`.
    """

    q: jax.Array
    ok: jax.Array
    status: jax.Array
    swivel: jax.Array
    branch: jax.Array
    value: jax.Array


@functools.lru_cache(maxsize=16)
def default_optimizer(steps: int = DEFAULT_STEPS) -> optax.GradientTransformation:
    """The default optimizer: Adam with a cosine-decayed learning rate, 0.02 rad to 0 over
    `steps` (one grid spacing of `DEFAULT_GRID` is 0.098 rad). Cached, so that repeated calls
    reuse the compiled solver."""
    return optax.adam(optax.cosine_decay_schedule(0.02, max(steps, 1)))


# --- objectives as jit arguments ----------------------------------------------------------------


def _is_dynamic(leaf) -> bool:
    return isinstance(leaf, jax.Array | np.ndarray | float | int) and not isinstance(leaf, bool)


def _split(objective):
    """`(dynamic leaves, static key)` of an objective pytree: numbers are traced, anything else
    (plain functions) is part of the static key."""
    leaves, treedef = jax.tree.flatten(objective)
    dynamic = [leaf if _is_dynamic(leaf) else None for leaf in leaves]
    static = tuple(None if _is_dynamic(leaf) else leaf for leaf in leaves)
    return dynamic, (treedef, static)


def _join(dynamic, key):
    treedef, static = key
    leaves = [s if d is None else d for d, s in zip(dynamic, static, strict=True)]
    return jax.tree.unflatten(treedef, leaves)


# --- the pieces -------------------------------------------------------------------------------


def _violation(robot: Robot, q: jax.Array) -> jax.Array:
    """Σ of the squared limit violations, each relative to the half range."""
    half = jnp.maximum(0.5 * (robot.q_max - robot.q_min), 1e-3)
    over = jnp.maximum(q - robot.q_max, 0) + jnp.maximum(robot.q_min - q, 0)
    return jnp.sum((over / half) ** 2, axis=-1)


def _projection(theta: jax.Array, iv: SwivelIntervals):
    """Nearest feasible angle to `theta (..., G)` and the index of its interval `(..., G)`.

    The angle is returned inside `[lo, hi]` of that interval (not wrapped). Where nothing is
    feasible `theta` is returned unchanged (index 0)."""
    lo, hi = iv.lo[..., None, :], iv.hi[..., None, :]
    offset = jnp.mod(theta[..., None] - lo, 2 * _PI)
    length = hi - lo
    past_end, before_start = offset - length, 2 * _PI - offset
    dist = jnp.where(offset <= length, 0, jnp.minimum(past_end, before_start))
    dist = jnp.where(iv.valid[..., None, :], dist, jnp.inf)
    k = jnp.argmin(dist, axis=-1)

    def pick(x):
        return jnp.take_along_axis(x, k[..., None], axis=-1)[..., 0]

    offset_k, length_k = pick(offset), pick(length)
    lo_k, hi_k = pick(jnp.broadcast_to(lo, offset.shape)), pick(jnp.broadcast_to(hi, offset.shape))
    inside = offset_k <= length_k
    proj = jnp.where(
        inside, lo_k + offset_k, jnp.where(pick(past_end) <= pick(before_start), hi_k, lo_k)
    )
    return jnp.where(iv.empty[..., None], theta, proj), k


def _bounds(iv: SwivelIntervals, k: jax.Array):
    """`(lo, hi)` of interval `k (..., R)`; ±inf for the whole circle or no feasible set."""
    lo = jnp.take_along_axis(iv.lo, k, axis=-1)
    hi = jnp.take_along_axis(iv.hi, k, axis=-1)
    free = (iv.whole | iv.empty)[..., None]
    return jnp.where(free, -jnp.inf, lo), jnp.where(free, jnp.inf, hi)


def _lowest_local_minima(values: jax.Array, restarts: int):
    """Indices `(..., restarts)` of the lowest local minima of `values (..., G)` on the circle
    (then of the lowest other points, if there are fewer minima)."""
    left, right = jnp.roll(values, 1, axis=-1), jnp.roll(values, -1, axis=-1)
    is_min = (values <= left) & (values <= right)
    spread = jnp.max(values, axis=-1, keepdims=True) - jnp.min(values, axis=-1, keepdims=True)
    key = jnp.where(is_min, values, values + spread + 1)
    return jax.lax.top_k(-key, restarts)[1]


def _penalised(robot, T, branch, objective, feasible, theta):
    """`F(θ)`: the objective at `ik(T, θ, branch)`, plus the limit-violation penalty where no
    θ is feasible. `theta (..., R)` for `T (..., 4, 4)`."""
    sol = _ik_one_branch(robot, T[..., None, :, :], theta, branch[..., None])
    cost = objective(robot, sol.q)
    return jnp.where(feasible[..., None], cost, cost + _PENALTY * _violation(robot, sol.q))


def _optimize(robot, T, branch, dynamic, key, restarts, steps, grid, optimizer):
    """The batched optimisation behind `optimize_swivel` and `solve` (see the module doc)."""
    objective = _join(dynamic, key)
    robot = robot.astype(T.dtype)
    iv = _feasible(robot, T, branch)
    theta, curvature, lo, hi = _search(
        key, restarts, steps, grid, optimizer, robot, T, branch, dynamic, iv
    )
    penalised = functools.partial(_penalised, branch=branch, feasible=~iv.empty)
    theta = _implicit(penalised, robot, T, objective, iv, theta, curvature, lo, hi)
    sol = _ik_one_branch(robot, T[..., None, :, :], theta, branch[..., None])
    # Rounding can leave a joint 1e-16 rad past a limit at an interval end: clamp it (FK moves
    # by as little).
    q = jnp.where(sol.ok[..., None], jnp.clip(sol.q, robot.q_min, robot.q_max), sol.q)
    sol = sol._replace(q=q)
    value = objective(robot, sol.q)
    return SwivelOptimum(
        theta[..., 0], sol.q[..., 0, :], value[..., 0], sol.ok[..., 0], sol.status[..., 0]
    )


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1, 2, 3, 4))
def _search(key, restarts, steps, grid, optimizer, robot, T, branch, dynamic, iv):
    """Steps 1-4 of the module doc: `(theta, F_θθ, lo, hi)`, each `(..., 1)`, of the best start.

    Not differentiated (its JVP is zero, so AD never traces the loops): the derivatives of the
    optimum come from `_implicit`."""
    objective = _join(dynamic, key)
    feasible = ~iv.empty

    def F(theta):
        return _penalised(robot, T, branch, objective, feasible, theta)

    def grad_F(theta):
        g = jax.grad(lambda t: jnp.sum(F(t)))(theta)
        return jnp.where(jnp.isfinite(g), g, 0)

    # 1. Starts: the lowest local minima of the objective on a projected grid, and the angles
    # nearest to the elbow-on-axis and wrist singularities: there q1, q3 (q5, q7) swing fast,
    # and an objective of q can have a sharp minimum no grid resolves. (One IK for all.)
    ring = jnp.linspace(-_PI, _PI, grid, endpoint=False, dtype=T.dtype)
    ring = jnp.broadcast_to(ring, (*T.shape[:-2], grid))
    starts = jnp.concatenate([ring, _near_singular_swivels(robot, T)], axis=-1)
    starts, start_interval = _projection(starts, iv)
    start_values = F(starts)
    minima = _lowest_local_minima(start_values[..., :grid], restarts)
    sharp = jnp.broadcast_to(grid + jnp.arange(4, dtype=minima.dtype), (*minima.shape[:-1], 4))
    pick = jnp.concatenate([minima, sharp], axis=-1)
    theta0 = jnp.take_along_axis(starts, pick, axis=-1)
    value0 = jnp.take_along_axis(start_values, pick, axis=-1)
    lo, hi = _bounds(iv, jnp.take_along_axis(start_interval, pick, axis=-1))

    # 2. Projected descent from every start.
    def step(_, carry):
        theta, state = carry
        updates, state = optimizer.update(grad_F(theta), state, theta)
        theta_next = optax.apply_updates(theta, updates).astype(theta.dtype)
        return jnp.clip(theta_next, lo, hi), state

    theta, _ = jax.lax.fori_loop(0, steps, step, (theta0, optimizer.init(theta0)))
    value = F(theta)
    theta, value = jnp.where(value <= value0, theta, theta0), jnp.minimum(value, value0)

    # 3. Newton polish: first-order steps stall a little short of a sharp minimum. A few
    # safeguarded Newton steps (exact F'' by forward-over-reverse; the step, at most
    # `_MAX_STEP`, tried at full, 1/4, 1/16 and 1/64 length, the best kept where it lowers F)
    # finish the job.
    def newton(_, carry):
        theta, value = carry
        g, curvature = jax.jvp(grad_F, (theta,), (jnp.ones_like(theta),))
        full = jnp.where(curvature > 0, -g / jnp.where(curvature > 0, curvature, 1), -g)
        full = jnp.clip(full, -_MAX_STEP, _MAX_STEP)
        trials = jnp.clip(
            theta[..., None] + full[..., None] * _HALVINGS.astype(theta.dtype),
            lo[..., None],
            hi[..., None],
        )
        values = jax.vmap(F, in_axes=-1, out_axes=-1)(trials)
        best = jnp.argmin(values, axis=-1)[..., None]
        trial, trial_value = (jnp.take_along_axis(x, best, -1)[..., 0] for x in (trials, values))
        better = trial_value < value
        return jnp.where(better, trial, theta), jnp.where(better, trial_value, value)

    theta, value = jax.lax.fori_loop(0, _NEWTON_STEPS, newton, (theta, value))

    # 4. The best start.
    best = jnp.argmin(value, axis=-1)[..., None]
    theta = jnp.take_along_axis(theta, best, axis=-1)
    lo, hi = jnp.take_along_axis(lo, best, axis=-1), jnp.take_along_axis(hi, best, axis=-1)
    _, curvature = jax.jvp(grad_F, (theta,), (jnp.ones_like(theta),))
    return theta, curvature, lo, hi


@_search.defjvp
def _search_jvp(key, restarts, steps, grid, optimizer, primals, tangents):
    out = _search(key, restarts, steps, grid, optimizer, *primals)
    return out, tuple(jnp.zeros_like(x) for x in out)


def _implicit(penalised, robot, T, objective, iv, theta, curvature, lo, hi):
    """`theta (..., 1)` unchanged in value, with the derivative of the optimum: at an interval
    end (where the projection holds it) that end's derivative, elsewhere `-F_θx / F_θθ` for
    every input x (implicit function theorem on `F_θ(θ*, x) = 0`). `curvature` is F_θθ at
    `theta`, computed without derivatives."""
    theta = jax.lax.stop_gradient(theta)
    # F_θ by forward mode in θ (each pose's F depends on its own θ only), carrying the
    # derivatives with respect to robot, T and the objective: the caller's reverse pass is then
    # reverse-over-forward, the cheap second order.
    _, g = jax.jvp(
        lambda t: penalised(robot, T, objective=objective, theta=t),
        (theta,),
        (jnp.ones_like(theta),),
    )
    tiny = 64 * float(jnp.finfo(theta.dtype).eps)
    convex = curvature > tiny
    interior = theta - (g - jax.lax.stop_gradient(g)) / jnp.where(convex, curvature, jnp.inf)
    interior = jnp.where(jnp.isfinite(interior), interior, theta)
    # The live ends of the interval the optimum lies in (the same intervals, differentiable).
    k = jnp.argmin(jnp.abs(jax.lax.stop_gradient(iv.lo)[..., None, :] - lo[..., None]), axis=-1)
    live_lo = jnp.take_along_axis(iv.lo, k, axis=-1)
    k = jnp.argmin(jnp.abs(jax.lax.stop_gradient(iv.hi)[..., None, :] - hi[..., None]), axis=-1)
    live_hi = jnp.take_along_axis(iv.hi, k, axis=-1)
    at_lo = theta <= lo + tiny
    at_hi = theta >= hi - tiny
    moved = lambda end: theta + (end - jax.lax.stop_gradient(end))  # noqa: E731
    return jnp.where(at_lo, moved(live_lo), jnp.where(at_hi, moved(live_hi), interior))


_optimize_jit = jax.jit(_optimize, static_argnums=(4, 5, 6, 7, 8))


def _prepare(T, branch, restarts, steps, grid):
    T = _checks.pose(T, "T")
    if _checks.is_concrete(T):
        _checks.pose_values(T, "T")
    branch = _checks.branch(branch)
    for name, value, least in (("restarts", restarts, 1), ("steps", steps, 0), ("grid", grid, 2)):
        if not isinstance(value, int | np.integer) or value < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {value!r}.")
    if restarts > grid:
        raise ValueError(f"restarts ({restarts}) must not exceed grid ({grid}).")
    return T, branch


def optimize_swivel(
    robot: Robot,
    T,
    objective=limit_cost,
    *,
    branch=0,
    restarts: int = 8,
    steps: int = DEFAULT_STEPS,
    grid: int = DEFAULT_GRID,
    optimizer: optax.GradientTransformation | None = None,
) -> SwivelOptimum:
    """The swivel angle that minimises `objective(robot, ik(robot, T, θ, branch).q)` over the
    feasible θ, for a batch of poses at once.

    Args:
        robot: the arm.
        T: end-effector poses, `(..., 4, 4)`, metres, world frame.
        objective: `f(robot, q) -> (...)`, differentiable (see `cobot_ik.objectives`); a pytree
            such as `weighted_sum(...)` is traced, so changing its numbers does not recompile.
        branch: int 0..7, or an int array broadcastable with the batch.
        restarts: starts of the descent, the lowest local minima of the grid.
        steps: optimizer steps per start.
        grid: swivel angles of the seeding grid.
        optimizer: an optax transformation that acts elementwise (it sees the `(..., restarts)`
            array of swivel angles as one parameter: adam, sgd, ... — not one with global norms
            or line searches). Default `default_optimizer(steps)`. Pass the same object again
            to reuse the compiled solver.

    Returns:
        `SwivelOptimum(swivel, q, value, ok, status)`. The result is feasible whenever some θ
        is (θ never leaves the exact feasible intervals of `feasible_swivel`); `ok` is False
        only where none is, and `q` is then the least infeasible found.

    Gradients with respect to `T` (and the robot and the objective's numbers) are those of
    the exact optimum, by implicit differentiation (see the module doc); the steps are not
    differentiated.
    """
    T, branch = _prepare(T, branch, restarts, steps, grid)
    optimizer = default_optimizer(steps) if optimizer is None else optimizer
    branch = jnp.broadcast_to(branch, jnp.broadcast_shapes(branch.shape, T.shape[:-2]))
    T = jnp.broadcast_to(T, (*branch.shape, 4, 4))
    dynamic, key = _split(objective)

    def run(T, branch):
        return _optimize_jit(robot, T, branch, dynamic, key, restarts, steps, grid, optimizer)

    # Lane-aligned (`_chunk`), so that a pose's optimum is bit for bit the same in a batch of
    # any length, unless it is one unbatched pose or the robot or the objective's numbers carry
    # the batch axes.
    def aligned(T, branch):
        return aligned_call(run, (T, branch), (2, 0))

    if T.ndim == 2 or batch_shape(robot) or not _broadcasts(aligned, T, branch):
        return run(T, branch)
    return aligned(T, branch)


def _broadcasts(fn, *args) -> bool:
    """Whether `fn(*args)` traces (an objective with per-pose numbers does not on a padded
    batch); an abstract evaluation, nothing is compiled or run."""
    try:
        jax.eval_shape(fn, *args)
    except (TypeError, ValueError):
        return False
    return True


def solve(
    robot: Robot,
    T,
    objective=limit_cost,
    *,
    restarts: int = 4,
    steps: int = DEFAULT_STEPS,
    grid: int = DEFAULT_GRID,
    optimizer: optax.GradientTransformation | None = None,
) -> Solution:
    """The best configuration that reaches `T` inside the joint limits, over all 8 branches
    and all feasible swivel angles: `optimize_swivel` on every branch, then the best feasible.

    Args:
        robot: the arm.
        T: end-effector poses, `(..., 4, 4)`, metres, world frame.
        objective: `f(robot, q) -> (...)` to minimise; default the joint-limit cost
            `limit_cost`.
        restarts, steps, grid, optimizer: as in `optimize_swivel`, per branch.

    Returns:
        `Solution(q, ok, status, swivel, branch, value)`. Where no branch has a feasible
        swivel angle `ok` is False and `status` has `Status.NO_FEASIBLE_SOLUTION`.
    """
    T, _ = _prepare(T, 0, restarts, steps, grid)
    optimizer = default_optimizer(steps) if optimizer is None else optimizer
    dynamic, key = _split(objective)
    return _solve_jit(robot, T, dynamic, key, restarts, steps, grid, optimizer)


@functools.partial(jax.jit, static_argnums=(3, 4, 5, 6, 7))
def _solve_jit(robot, T, dynamic, key, restarts, steps, grid, optimizer) -> Solution:
    branches = jnp.broadcast_to(jnp.arange(8, dtype=jnp.int32), (*T.shape[:-2], 8))
    T8 = jnp.broadcast_to(T[..., None, :, :], (*T.shape[:-2], 8, 4, 4))
    out = _optimize(robot, T8, branches, dynamic, key, restarts, steps, grid, optimizer)
    rank = jnp.where(out.ok, out.value, jnp.inf)
    best = jnp.argmin(rank, axis=-1)[..., None]
    take = lambda x: jnp.take_along_axis(x, best, axis=-1)[..., 0]  # noqa: E731
    ok = jnp.any(out.ok, axis=-1)
    status = take(out.status) | jnp.where(ok, 0, int(Status.NO_FEASIBLE_SOLUTION))
    q = jnp.take_along_axis(out.q, best[..., None], axis=-2)[..., 0, :]
    return Solution(
        q, ok, status.astype(jnp.int32), take(out.swivel), best[..., 0], take(out.value)
    )


@functools.partial(jax.jit, static_argnums=(3, 5))
def _grid(robot, T, branch, n, dynamic, key):
    objective = _join(dynamic, key)
    robot = robot.astype(T.dtype)
    ring = jnp.linspace(-_PI, _PI, n, endpoint=False, dtype=T.dtype)
    sol = _ik_one_branch(robot, T[..., None, :, :], ring, branch[..., None])
    return SwivelGrid(ring, objective(robot, sol.q), sol.q, sol.ok)


def swivel_grid(robot: Robot, T, n: int, objective=limit_cost, *, branch=0) -> SwivelGrid:
    """`objective` and the IK on `n` swivel angles `-π + 2π k / n`, for every pose: the brute
    force to compare the optimiser with, and the data of swivel plots.

    Args:
        robot: the arm.
        T: poses `(..., 4, 4)`, metres, world frame.
        n: grid size (memory: `q` holds `7 n` numbers per pose).
        objective: `f(robot, q) -> (...)`.
        branch: int 0..7, or an int array broadcastable with the batch.

    Returns:
        `SwivelGrid(swivel (n,), value (..., n), q (..., n, 7), ok (..., n))`.
    """
    T, branch = _prepare(T, branch, 1, 0, 2)
    if not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}.")
    branch = jnp.broadcast_to(branch, jnp.broadcast_shapes(branch.shape, T.shape[:-2]))
    T = jnp.broadcast_to(T, (*branch.shape, 4, 4))
    dynamic, key = _split(objective)
    return _grid(robot, T, branch, int(n), dynamic, key)
