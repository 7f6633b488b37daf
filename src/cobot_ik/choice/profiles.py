"""Smooth swivel profiles θ(t) along a path: the analytic IK as a trajectory generator.

The swivel angle along the path is a natural cubic spline through `knots` values at equally
spaced times (C², so the joint trajectory `q(t) = ik(robot, path.pose(t), θ(t), branch).q` is
C² wherever the IK is regular). The knot values minimise, over `samples` equally spaced times,

    J = mean_t objective(q(t)) + barrier_weight · mean_t LimitBarrier(margin)(q(t))
        + velocity_weight · mean_t |q̇(t)|² + 100 · mean_t Σ_i max(|q̇_i(t)| - qd_max_i, 0)²

with q̇ exact by forward-mode autodiff in time (the path and the spline are both
differentiated) and qd_max_i joint i's velocity limit (rad/s): the robot's `Robot.qd_max` by
default, or `max_speed`; a joint without a limit (inf) has no speed term. The knots are found
by `steps` of an optax optimizer (Adam by default). The start is found globally: the best path
through a grid of 72 swivel angles at `4 (knots - 1) + 1` stage times (dynamic programming,
with the squared joint displacement between stages as the cost of a move, and moves at which a
joint turns faster than its limit excluded), fitted by the spline.

The result is the joint trajectory to compare with the DLS tracker's null-space resolution
(`track(..., null_space=JointLimitAvoidance(...))`) on the same path.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..arm.analytic import ik_one_branch
from ..arm.robot import Robot
from ..core import _spline as spline
from ..core._programs import program
from ..objectives import LimitBarrier, limit_cost
from ._objective_args import join_objective, split_objective

__all__ = ["SwivelProfile", "optimize_profile"]


class SwivelProfile(NamedTuple):
    """`optimize_profile`'s result, at the sample times.

    Attributes:
        times: `(S,)` s.
        swivel: `(S,)` θ(t), rad (continuous, not wrapped).
        q: `(S, 7)` joint angles, rad.
        q_dot: `(S, 7)` joint velocities, rad/s.
        ok: `(S,)` bool: the pose is reached inside the limits at each sample.
        knots: `(K,)` the spline's values at the knot times `linspace(0, duration, K)`, rad.
        cost: `()` the final J (see the module doc).
    """

    times: jax.Array
    swivel: jax.Array
    q: jax.Array
    q_dot: jax.Array
    ok: jax.Array
    knots: jax.Array
    cost: jax.Array


def _unwrap(theta: jax.Array) -> jax.Array:
    """`theta (K,)` with multiples of 2π added so that consecutive values differ by < π."""
    step = jnp.diff(theta)
    step = step - 2 * jnp.pi * jnp.round(step / (2 * jnp.pi))
    return jnp.concatenate([theta[:1], theta[0] + jnp.cumsum(step)])


_GRID = 72  # swivel angles of the dynamic-programming start (5° apart)
_MOVES = 4  # grid steps the start may move per stage, each way
_STAGES_PER_KNOT = 4  # stages of the dynamic programme per spline interval
_INFEASIBLE = 1e3  # node cost of an infeasible grid point in the start
_SPEED_WEIGHT = 100.0  # s²/rad², on the squared excess of a joint speed over its limit


def _spline_at(knot_times, values, t):
    """The natural cubic spline through `values (K,)` at `knot_times`, at `t` (any shape)."""
    second = spline.second_derivatives(knot_times, values[:, None])[:, 0]
    flat = jnp.ravel(t)
    out = jax.vmap(lambda t: spline.evaluate(knot_times, values, second, t))(flat)
    return out.reshape(jnp.shape(t))


def _grid_path(robot, path, branch, objective, barrier, times, barrier_weight, max_speed):
    """`(S,)` a continuous swivel path over a grid at the stage `times`: the minimum over grid
    paths (moving at most `_MOVES` grid steps per stage) of
    Σ_t [objective + barrier + infeasibility](q_t) + Σ_t |q_t - q_{t-1}|² / Δt, by dynamic
    programming (Viterbi); a move at which a joint turns faster than its limit (`max_speed`,
    `(7,)` rad/s, inf: none) costs as much as an infeasible point."""
    ring = jnp.linspace(-jnp.pi, jnp.pi, _GRID, endpoint=False, dtype=times.dtype)
    poses = jax.vmap(path.pose)(times)
    sol = ik_one_branch(robot, poses[:, None], ring[None, :], branch)
    node = objective(robot, sol.q) + barrier_weight * barrier(robot, sol.q)
    node = node + jnp.where(sol.ok, 0, _INFEASIBLE)
    dt = times[1] - times[0]
    moves = jnp.arange(-_MOVES, _MOVES + 1)
    neighbour = jnp.mod(jnp.arange(_GRID)[None, :] + moves[:, None], _GRID)  # (moves, G)

    def stage(previous_cost, inputs):
        q_prev, q, cost = inputs
        # Candidate predecessors g + m of every grid point g.
        dq = jnp.mod(q[None] - q_prev[neighbour] + jnp.pi, 2 * jnp.pi) - jnp.pi  # (moves, G, 7)
        too_fast = jnp.any(jnp.abs(dq) > max_speed * dt, axis=-1)
        total = previous_cost[neighbour] + jnp.sum(dq * dq, -1) / dt
        total = total + jnp.where(too_fast, _INFEASIBLE, 0)
        choice = jnp.argmin(total, axis=0)
        return jnp.min(total, axis=0) + cost, choice

    final, choices = jax.lax.scan(stage, node[0], (sol.q[:-1], sol.q[1:], node[1:]))

    def back(g, choice):
        previous = jnp.mod(g + moves[choice[g]], _GRID)
        return previous, g

    last = jnp.argmin(final)
    first, path_index = jax.lax.scan(back, last, choices, reverse=True)
    index = jnp.concatenate([first[None], path_index])
    return _unwrap(ring[index])


def _profile(robot, path, branch, dynamic, key, knots, samples, steps, weights, optimizer):
    objective = join_objective(dynamic, key)
    margin, barrier_weight, velocity_weight, max_speed = weights
    dtype = jnp.result_type(float)
    robot = robot.astype(dtype)
    max_speed = jnp.asarray(max_speed, dtype)  # (7,) rad/s, inf where a joint has no limit
    duration = jnp.asarray(path.duration, dtype)
    knot_times = jnp.linspace(0.0, 1.0, knots, dtype=dtype) * duration
    times = jnp.linspace(0.0, 1.0, samples, dtype=dtype) * duration
    barrier = LimitBarrier(margin)

    def trajectory(values):
        second = spline.second_derivatives(knot_times, values[:, None])[:, 0]

        def at(t):
            theta = spline.evaluate(knot_times, values, second, t)
            sol = ik_one_branch(robot, path.pose(t), theta, branch)
            return sol.q, (theta, sol.ok)

        def with_rate(t):
            q, q_dot, aux = jax.jvp(at, (t,), (jnp.ones_like(t),), has_aux=True)
            return q, q_dot, aux

        return jax.vmap(with_rate)(times)

    def cost(values):
        q, q_dot, _ = trajectory(values)
        return (
            jnp.mean(objective(robot, q))
            + barrier_weight * jnp.mean(barrier(robot, q))
            + velocity_weight * jnp.mean(jnp.sum(q_dot * q_dot, axis=-1))
            + _SPEED_WEIGHT * jnp.mean(jnp.sum(jnp.maximum(jnp.abs(q_dot) - max_speed, 0) ** 2, -1))
        )

    # Start: the best path through a grid of swivel angles by dynamic programming, fitted by
    # the spline (least squares: the spline is linear in its knot values).
    stage_times = jnp.linspace(0.0, 1.0, _STAGES_PER_KNOT * (knots - 1) + 1, dtype=dtype)
    stage_times = stage_times * duration
    path_theta = _grid_path(
        robot, path, branch, objective, barrier, stage_times, barrier_weight, max_speed
    )
    basis = jax.vmap(lambda e: _spline_at(knot_times, e, stage_times))(jnp.eye(knots, dtype=dtype))
    values = jnp.linalg.lstsq(basis.T, path_theta)[0]

    def step(_, carry):
        values, state = carry
        g = jax.grad(cost)(values)
        updates, state = optimizer.update(jnp.where(jnp.isfinite(g), g, 0), state, values)
        return optax.apply_updates(values, updates).astype(values.dtype), state

    values, _ = jax.lax.fori_loop(0, steps, step, (values, optimizer.init(values)))
    q, q_dot, (theta, ok) = trajectory(values)
    return SwivelProfile(times, theta, q, q_dot, ok, values, cost(values))


_profile_jit = program(_profile, static_argnums=(2, 4, 5, 6, 7, 9))


def _speed_limits(value, name: str):
    """`value` (a number or 7, rad/s, each > 0, inf allowed) as a `(7,)` array; checked where
    it is concrete (a one-line `ValueError`)."""
    if isinstance(value, jax.core.Tracer):
        return jnp.broadcast_to(value, (7,))
    try:
        limits = np.broadcast_to(np.asarray(value, dtype=np.float64), (7,))
    except (TypeError, ValueError):
        limits = None
    if limits is None or not np.all(limits > 0):  # (NaN fails too)
        raise ValueError(
            f"{name} must be a positive number or 7 of them (rad/s; inf for no limit),"
            f" got {' '.join(str(value).split())}."
        )
    return np.array(limits)


@functools.lru_cache(maxsize=8)
def _default_profile_optimizer(steps: int) -> optax.GradientTransformation:
    return optax.adam(optax.cosine_decay_schedule(0.01, max(steps, 1)))


def optimize_profile(
    robot: Robot,
    path,
    objective=limit_cost,
    *,
    branch: int = 0,
    knots: int = 12,
    samples: int = 301,
    steps: int = 200,
    margin: float = 0.1,
    barrier_weight: float = 10.0,
    velocity_weight: float = 0.01,
    max_speed=None,
    optimizer: optax.GradientTransformation | None = None,
) -> SwivelProfile:
    """A smooth swivel profile θ(t) for `path` and the joint trajectory it gives (module doc).

    Args:
        robot: the arm.
        path: a path object with `pose(t) -> (4, 4)` and a scalar `duration` (s), e.g.
            `LinePath`, `ArcPath`, `SampledPath` (one path; `jax.vmap` the result's inputs for
            several). The path must not cross the shoulder singularity (there θ itself jumps
            by π; use `track`).
        objective: `f(robot, q) -> (...)` averaged over the samples; default `limit_cost`.
        branch: the IK branch along the whole path, 0..7.
        knots: spline knots (>= 2), equally spaced in time.
        samples: times at which J is evaluated and the result reported.
        steps: optimizer steps.
        margin: of the `LimitBarrier` term, a fraction of each joint's half range.
        barrier_weight: weight of that barrier (dimensionless).
        velocity_weight: weight of the mean squared joint speed, s²/rad².
        max_speed: the joint velocity limits (rad/s) above which a penalty of weight
            100 s²/rad² on the squared excess applies: None (default) for the robot's
            per-joint `qd_max` (the iiwa presets': 1.3-3.1 rad/s, from the data sheet; inf,
            the paper arm's, is no limit and no penalty), or a number or `(7,)` array, > 0
            (inf allowed), in its place. The start never moves a joint faster than its limit
            between stages, where it can avoid it. An array (traced): other limits do not
            compile anew.
        optimizer: an optax transformation on the `(knots,)` vector; default Adam, learning
            rate 0.01 rad cosine-decayed over `steps`.

    Returns:
        `SwivelProfile(times, swivel, q, q_dot, ok, knots, cost)`.
    """
    for name, value, least in (("knots", knots, 2), ("samples", samples, 2), ("steps", steps, 0)):
        if not isinstance(value, int | np.integer) or value < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {value!r}.")
    if not isinstance(branch, int | np.integer) or not 0 <= branch <= 7:
        raise ValueError(f"branch must be an integer in 0..7, got {branch!r}.")
    if np.ndim(path.duration) != 0:
        raise ValueError("optimize_profile takes one path (a scalar duration); vmap for more.")
    optimizer = _default_profile_optimizer(steps) if optimizer is None else optimizer
    dynamic, key = split_objective(objective, jnp.result_type(float))
    if max_speed is None:
        limits = _speed_limits(robot.qd_max, "the robot's qd_max")
    else:
        limits = _speed_limits(max_speed, "max_speed")
    weights = (float(margin), float(barrier_weight), float(velocity_weight), limits)
    return _profile_jit(
        robot,
        path,
        int(branch),
        dynamic,
        key,
        int(knots),
        int(samples),
        int(steps),
        weights,
        optimizer,
    )
