"""What the objectives share: the checked input, parameters in the input's dtype, the joint
terms of separable objectives and the DH origins in the world frame."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from ..arm import _checks
from ..arm import _srs as srs
from ..arm.robot import Robot
from ..core import _vec as v


def prepare(robot: Robot, q) -> tuple[Robot, jax.Array]:
    """Checked `q` (shape `(..., 7)`) and the robot in its dtype."""
    q = _checks.joints(q)
    return robot.astype(q.dtype), q


def given(*xs) -> bool:
    """True when every argument is a value a user gives (Python numbers, lists, NumPy arrays).

    Only those are checked on construction: JAX arrays may be tracers, tangents or cotangents
    that JAX transformations put into a rebuilt objective.
    """
    return all(_checks.is_numeric(x) and not isinstance(x, jax.Array) for x in xs)


def param(x, dtype) -> jax.Array:
    return jnp.asarray(x, dtype)


def normalised(robot: Robot, q: jax.Array, j: int) -> jax.Array:
    """`(q - mid) / half_range` of joint j, 0 for a joint with `q_min = q_max` (no division by
    zero)."""
    q_min, q_max = robot.q_min[..., j], robot.q_max[..., j]
    mid = 0.5 * (q_min + q_max)
    half = 0.5 * (q_max - q_min)
    locked = half <= 0
    return jnp.where(locked, 0, (q - mid) / jnp.where(locked, 1, half))


def unstack_joints(q: jax.Array) -> list:
    """`q (..., 7)` as seven arrays `(...)` (struct of arrays)."""
    return [q[..., j] for j in range(7)]


def joint_terms(objective, robot: Robot, joints: list) -> list | None:
    """The seven per-joint terms `[c_1(q_1), ..., c_7(q_7)]` of a separable objective
    `objective(robot, q) = Σ_i c_i(q_i)` for `q` given as seven arrays of one shape, or None
    for an objective that is not such a sum.

    An objective is separable when it has a `joint_terms(robot, joints)` method returning the
    list (`limit_cost`, `LimitBarrier`, `Nearest`, and a `WeightedSum` of them; a user's
    objective may add one). The search over swivel angles then costs every joint's two values
    over the eight branches once, instead of every branch's seven (see `_search`).
    """
    direct = getattr(objective, "joint_terms", None)
    return None if direct is None else direct(robot, joints)


def of_joints(objective, robot: Robot, joints: list) -> jax.Array:
    """`objective(robot, q)` for `q` given as seven arrays of one shape (struct of arrays).

    A separable objective (see `joint_terms`), or one with an `of_joints(robot, joints)` method,
    is evaluated on the arrays as they are; any other on them stacked into `(..., 7)`. The
    first is what makes the search over swivel angles fast: XLA's CPU loops over a minor axis
    of 7 stacked values ran 17x slower than the seven separate arrays (measured on the
    development machine).
    """
    terms = joint_terms(objective, robot, joints)
    if terms is not None:
        return functools.reduce(jnp.add, terms)
    direct = getattr(objective, "of_joints", None)
    if direct is not None:
        return direct(robot, joints)
    return objective(robot, jnp.stack(jnp.broadcast_arrays(*joints), axis=-1))


def origins(robot: Robot, q: jax.Array, n: int) -> list[v.Vec]:
    """World-frame origins O1 .. On of the paper's DH frames (O1 = O2 the shoulder)."""
    chain = srs.paper_chain(robot, srs.dh_angles(robot, q), n)
    return [srs.world_point(robot, origin) for _, origin in chain]


def log_barrier(s2, eps) -> jax.Array:
    """`log((1 + eps²) / (s² + eps²))`: 0 at `s² = 1`, `log((1 + eps²) / eps²)` at `s = 0`."""
    e2 = eps * eps
    return jnp.log((1 + e2) / (s2 + e2))
