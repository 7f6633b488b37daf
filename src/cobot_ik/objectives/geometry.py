"""Costs of the arm's shape: manipulability, nearness to the shoulder, elbow and wrist
singularities, and where the elbow lies."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..arm import _srs as srs
from ..arm.robot import Robot
from ..core import _math
from ..core import _vec as v
from ._common import given, log_barrier, origins, param, prepare


@jax.jit
def _wrist_manipulability_cost(robot: Robot, q: jax.Array) -> jax.Array:
    chain = srs.paper_chain(robot, srs.dh_angles(robot, q[..., :4]), 4)
    # J5's columns in the paper frame without the joint signs: the signs and the base rotation
    # (J5_world = R_base J5) leave det(J5 J5ᵀ) unchanged.
    cols = srs.jacobian_columns(
        srs.joint_axes(chain, 4), srs.wrist_center(robot, *chain[3]), angular=False
    )
    return -v.safe_sqrt(v.det3(v.gram(cols)))


def wrist_manipulability_cost(robot: Robot, q) -> jax.Array:
    """Negative manipulability of the wrist centre, `-sqrt(det(J5 J5ᵀ))`.

    `J5 = ∂O5/∂(q1..q4)` is `wrist_jacobian(robot, q[..., :4])` (3 x 4, m/rad); the value is
    `-manipulability(robot, q[..., :4])`. 0 at the shoulder singularity (O5 on the z0 axis) and
    at the elbow singularity (sin t4 = 0, DH), where the gradient of the square root is set finite
    (`_vec.safe_sqrt`: 0 where det <= 0).

    Args:
        robot: the arm.
        q: `(..., 7)`, rad (only q1..q4 matter).

    Returns:
        `(...)`, m³, <= 0.
    """
    robot, q = prepare(robot, q)
    return _wrist_manipulability_cost(robot, q)


@jax.jit
def _manipulability_cost(robot: Robot, q: jax.Array) -> jax.Array:
    chain = srs.paper_chain(robot, srs.dh_angles(robot, q), 7)
    _, p = srs.apply_tool(robot, *chain[-1])  # the tool origin, paper frame
    # The columns of `kinematics.jacobian` in the paper's frame and without the joint signs:
    # J J^T changes by a rotation (det unchanged). The 21 entries of J J^T are formed as
    # scalars (measured: 30 % faster, in compiling and running, than stacking J first).
    cols = srs.jacobian_columns(srs.joint_axes(chain, 7), p)
    g = {}
    for i in range(6):
        for k in range(i + 1):
            g[i, k] = g[k, i] = sum(c[i] * c[k] for c in cols)
    flat = jnp.broadcast_arrays(*[g[i, k] for i in range(6) for k in range(6)])
    gram = jnp.stack(flat, axis=-1).reshape((*flat[0].shape, 6, 6))
    # jnp.linalg.det (LU) differentiates through a cofactor solve that stays finite for
    # singular matrices (measured: 3x faster gradients than an unrolled LDLᵀ); the square
    # root's derivative is guarded by safe_sqrt (0 where det <= 0, rounding included).
    return -v.safe_sqrt(jnp.linalg.det(gram))


def manipulability_cost(robot: Robot, q) -> jax.Array:
    """Negative manipulability of the tool, `-sqrt(det(J Jᵀ))` (Yoshikawa's measure).

    `J` is `kinematics.jacobian(robot, q)`, the 6 x 7 geometric Jacobian of the tool frame in
    the world frame (rows: linear velocity in m/rad, then angular velocity in rad/rad). 0 where
    `J` loses rank (e.g. the elbow stretched, q4 = 0); the gradient of the square root there is
    finite (`_vec.safe_sqrt`: 0 where det <= 0).

    Args:
        robot: the arm.
        q: `(..., 7)`, rad.

    Returns:
        `(...)`, m³ (the three linear rows carry metres), <= 0.
    """
    robot, q = prepare(robot, q)
    return _manipulability_cost(robot, q)


# --- singularities ----------------------------------------------------------------------------


def _shoulder_s2(robot: Robot, q: jax.Array) -> jax.Array:
    """`(ρ / (d3 + d5))²`, ρ the distance of O5 from the z0 axis of the paper's chain."""
    chain = srs.paper_chain(robot, srs.dh_angles(robot, q[..., :4]), 4)
    r5 = srs.wrist_center(robot, *chain[3])
    reach = robot.d3 + robot.d5
    return (r5[0] * r5[0] + r5[1] * r5[1]) / (reach * reach)


def _dh_sin(robot: Robot, q: jax.Array, i: int) -> jax.Array:
    return _math.sincos(srs.dh_angles(robot, q)[..., i])[0]


@jax.jit
def _shoulder_singularity_cost(robot: Robot, q: jax.Array, eps) -> jax.Array:
    return log_barrier(_shoulder_s2(robot, q), param(eps, q.dtype))


@functools.partial(jax.jit, static_argnums=3)
def _dh_singularity_cost(robot: Robot, q: jax.Array, eps, i: int) -> jax.Array:
    s = _dh_sin(robot, q, i)
    return log_barrier(s * s, param(eps, q.dtype))


def _check_eps(eps) -> None:
    if _checks.is_numeric(eps) and not np.all(np.asarray(eps) > 0):
        raise ValueError(f"eps must be positive, got {eps}.")


def shoulder_singularity_cost(robot: Robot, q, eps: float = 0.1) -> jax.Array:
    """Cost of nearness to the shoulder singularity (the wrist centre on the z0 axis),

        cost = log((1 + eps²) / (s² + eps²)),   s = ρ / (d3 + d5) in [0, 1],

    ρ = sqrt(x5² + y5²) the distance (m) of the wrist centre O5 from the z0 axis of the paper's
    chain (base removed). 0 at `s = 1` (arm stretched horizontally), `log((1 + eps²) / eps²)`
    (4.62 for the default eps = 0.1) on the axis; smooth in q everywhere (no square root:
    `s²` is a polynomial of the joint sines and cosines). It depends on q1..q4 only.

    Args:
        robot: the arm.
        q: `(..., 7)`, rad.
        eps: the softening, dimensionless, > 0.

    Returns:
        `(...)`, dimensionless, >= 0.
    """
    _check_eps(eps)
    robot, q = prepare(robot, q)
    return _shoulder_singularity_cost(robot, q, eps)


def elbow_singularity_cost(robot: Robot, q, eps: float = 0.1) -> jax.Array:
    """Cost of nearness to the elbow singularity (t4 = 0 or π, elbow stretched or folded),

        cost = log((1 + eps²) / (sin² t4 + eps²)),   t4 = dh_angles(robot, q)[..., 3],

    0 at a right-angled elbow, `log((1 + eps²) / eps²)` (4.62 for eps = 0.1) at the
    singularity; smooth everywhere.

    Args:
        robot: the arm.
        q: `(..., 7)`, rad.
        eps: the softening, dimensionless, > 0.

    Returns:
        `(...)`, dimensionless, >= 0.
    """
    _check_eps(eps)
    robot, q = prepare(robot, q)
    return _dh_singularity_cost(robot, q, eps, 3)


def wrist_singularity_cost(robot: Robot, q, eps: float = 0.1) -> jax.Array:
    """Cost of nearness to the wrist singularity (t6 = 0 or π, axes 5 and 7 aligned),

        cost = log((1 + eps²) / (sin² t6 + eps²)),   t6 = dh_angles(robot, q)[..., 5],

    0 at t6 = ±π/2, `log((1 + eps²) / eps²)` (4.62 for eps = 0.1) at the singularity; smooth.

    Args:
        robot: the arm.
        q: `(..., 7)`, rad.
        eps: the softening, dimensionless, > 0.

    Returns:
        `(...)`, dimensionless, >= 0.
    """
    _check_eps(eps)
    robot, q = prepare(robot, q)
    return _dh_singularity_cost(robot, q, eps, 5)


@jax.jit
def _singularity_distances(robot: Robot, q: jax.Array) -> jax.Array:
    shoulder = v.safe_sqrt(_shoulder_s2(robot, q))
    return v.stack((shoulder, jnp.abs(_dh_sin(robot, q, 3)), jnp.abs(_dh_sin(robot, q, 5))))


def singularity_distances(robot: Robot, q) -> jax.Array:
    """Plain measures of the distance to the three singularities, each in [0, 1].

    Returns `(..., 3)`: `(ρ / (d3 + d5), |sin t4|, |sin t6|)`, ρ the distance (m) of the wrist
    centre from the z0 axis of the paper's chain, `t = dh_angles(robot, q)`. 0 at the shoulder,
    elbow and wrist singularity respectively. Finite derivatives everywhere (the square root's
    is set to 0 at 0, the absolute values' is one-sided there), but not smooth at 0: use the
    `*_cost` functions for optimisation.
    """
    robot, q = prepare(robot, q)
    return _singularity_distances(robot, q)


# --- the elbow ------------------------------------------------------------------------------


_ELBOW_DELTA = 1e-6
"""Regulariser (m) of the elbow direction's norm in `ElbowPreference`."""


@jax.jit
def _elbow_preference(pref: ElbowPreference, robot: Robot, q: jax.Array) -> jax.Array:
    o2, _, o3, _, o5 = origins(robot, q, 5)
    u, w = v.sub(o3, o2), v.sub(o5, o2)
    w2, uw = v.dot(w, w), v.dot(u, w)
    ok = w2 > _math.tolerances(q.dtype).smallest
    k = jnp.where(ok, uw / jnp.where(ok, w2, 1), 0)
    e = v.sub(u, v.scale(k, w))  # the component of O3 - O2 orthogonal to O5 - O2
    direction = v.unstack(param(pref.direction, q.dtype))
    d_hat, _ = v.normalize_or(direction, (0.0, 0.0, 0.0), _math.tolerances(q.dtype).smallest)
    cos = v.dot(e, d_hat) * jax.lax.rsqrt(v.dot(e, e) + _ELBOW_DELTA**2)
    return 1 - cos


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True, eq=False)
class ElbowPreference:
    """Prefer the elbow on the side of `direction` of the shoulder-wrist line (a pytree).

        e    = u - (u · w / |w|²) w,      u = O3 - O2,  w = O5 - O2   (world frame, m),
        cost = 1 - (e · d̂) / sqrt(|e|² + δ²),   d̂ = direction / |direction|,  δ = 1e-6 m,

    i.e. `1 - cos` of the angle between `direction` and the unit vector from the shoulder-wrist
    line to the elbow, up to the regulariser δ (relative change below `δ² / (2 |e|²)`, 5e-7 for
    `|e|` = 1 mm). Where the elbow lies on that line (`e = 0`: elbow stretched, sin t4 = 0) the
    direction is undefined and the cost is 1 (the value halfway between "towards" (0) and
    "away" (2)), approached continuously; the gradient is bounded by about 1/δ. A zero
    `direction` gives 1 everywhere; `w = 0` is taken as `e = u`.

    Args:
        direction: `(3,)`, world frame, any length. Default `(0, 0, 1)`: elbow up.

    Call as `pref(robot, q)`: `q (..., 7)` rad -> `(...)`, dimensionless, in [0, 2].
    """

    direction: jax.Array | np.ndarray = dataclasses.field(
        default_factory=lambda: np.array([0.0, 0.0, 1.0])
    )

    def __post_init__(self) -> None:
        if given(self.direction):
            direction = np.asarray(self.direction, dtype=np.float64)
            if direction.shape[-1:] != (3,) or not np.all(np.isfinite(direction)):
                raise ValueError(
                    f"ElbowPreference direction must be a finite (3,) vector, got {direction}."
                )
            object.__setattr__(self, "direction", direction)

    def __call__(self, robot: Robot, q) -> jax.Array:
        robot, q = prepare(robot, q)
        return _elbow_preference(self, robot, q)


@jax.jit
def _elbow_height(obj: ElbowHeight, robot: Robot, q: jax.Array) -> jax.Array:
    z3 = origins(robot, q, 3)[2][2]
    dz = z3 - param(obj.height, q.dtype)
    return dz * dz


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True, eq=False)
class ElbowHeight:
    """Prefer the elbow at a height: `cost = (z_O3 - height)²` (a pytree).

    `z_O3` the world-frame z of the elbow O3 (m).

    Args:
        height: the target height, world frame, m.

    Call as `obj(robot, q)`: `q (..., 7)` rad -> `(...)`, m².
    """

    height: float | jax.Array

    def __call__(self, robot: Robot, q) -> jax.Array:
        robot, q = prepare(robot, q)
        return _elbow_height(self, robot, q)
