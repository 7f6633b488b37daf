"""Differentiable costs of a configuration, to choose the swivel angle by minimisation.

Every objective is called as `objective(robot, q) -> cost` with `q` of shape `(..., 7)` (rad,
robot convention, any leading batch axes) and returns `(...)` in the dtype of `q` (float32 or
float64). Values and gradients with respect to `q` are finite everywhere: at the shoulder,
elbow and wrist singularities, outside the joint limits and at (or inside) an obstacle. All of
them work under `jax.jit`, `jax.vmap` and `jax.grad`, also with `robot` a traced pytree.

Plain functions: `limit_cost`, `wrist_manipulability_cost`, `manipulability_cost`,
`shoulder_singularity_cost`, `elbow_singularity_cost`, `wrist_singularity_cost`.
Objectives with parameters are frozen dataclasses registered as pytrees (their numbers are
leaves): `LimitBarrier`, `Nearest`, `ElbowPreference`, `ElbowHeight`, `SphereObstacles`;
`weighted_sum` combines any of them into a `WeightedSum`. Plain measures: `singularity_distances`,
`clearance`.

Parameters given as Python numbers or NumPy arrays are checked on construction (`ValueError`
naming the field); JAX arrays are taken as they are (they may be tracers, or the tangents and
cotangents that JAX transformations rebuild an objective with).

Points named below are the origins of the paper's DH frames in the world frame
(`link_frames`): O2 the shoulder, O3 the elbow, O5 the wrist centre, O7 the flange.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
from collections.abc import Callable
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from . import _checks, _math
from . import _srs as srs
from . import _vec as v
from .robot import Robot

__all__ = [
    "ElbowHeight",
    "ElbowPreference",
    "LimitBarrier",
    "Nearest",
    "SphereObstacles",
    "WeightedSum",
    "clearance",
    "elbow_singularity_cost",
    "joint_terms",
    "limit_cost",
    "manipulability_cost",
    "of_joints",
    "shoulder_singularity_cost",
    "singularity_distances",
    "weighted_sum",
    "wrist_manipulability_cost",
    "wrist_singularity_cost",
]

_ELBOW_DELTA = 1e-6
"""Regulariser (m) of the elbow direction's norm in `ElbowPreference`."""


# --- helpers ----------------------------------------------------------------------------------


def _prepare(robot: Robot, q) -> tuple[Robot, jax.Array]:
    """Checked `q` (shape `(..., 7)`) and the robot in its dtype."""
    q = _checks.joints(q)
    return robot.astype(q.dtype), q


def _given(*xs) -> bool:
    """True when every argument is a value a user gives (Python numbers, lists, NumPy arrays).

    Only those are checked on construction: JAX arrays may be tracers, tangents or cotangents
    that JAX transformations put into a rebuilt objective.
    """
    return all(_checks.is_numeric(x) and not isinstance(x, jax.Array) for x in xs)


def _param(x, dtype) -> jax.Array:
    return jnp.asarray(x, dtype)


def _normalised(robot: Robot, q: jax.Array, j: int) -> jax.Array:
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
    list (`limit_cost`, `LimitBarrier`, `Nearest`, and `WeightedSum`s of them; a user's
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


def _origins(robot: Robot, q: jax.Array, n: int) -> list[v.Vec]:
    """World-frame origins O1 .. On of the paper's DH frames (O1 = O2 the shoulder)."""
    chain = srs.paper_chain(robot, srs.dh_angles(robot, q), n)
    return [srs.world_point(robot, origin) for _, origin in chain]


def _log_barrier(s2, eps) -> jax.Array:
    """`log((1 + eps²) / (s² + eps²))`: 0 at `s² = 1`, `log((1 + eps²) / eps²)` at `s = 0`."""
    e2 = eps * eps
    return jnp.log((1 + e2) / (s2 + e2))


# --- joint limits -----------------------------------------------------------------------------


def _limit_cost_terms(robot: Robot, joints: list) -> list:
    return [x * x for x in (_normalised(robot, q, j) for j, q in enumerate(joints))]


@jax.jit
def _limit_cost(robot: Robot, q: jax.Array) -> jax.Array:
    return of_joints(limit_cost, robot, unstack_joints(q))


def limit_cost(robot: Robot, q) -> jax.Array:
    """Joint-limit cost of Liégeois, `H(q) = Σ_i ((q_i - mid_i) / half_range_i)²`.

    `mid = (q_min + q_max) / 2`, `half_range = (q_max - q_min) / 2` (rad), sum over the seven
    joints. Dimensionless: 0 at the middle of every range, 1 per joint at a limit; quadratic (and
    finite) beyond. A joint with `q_min = q_max` contributes 0.

    Args:
        robot: the arm.
        q: `(..., 7)`, rad.

    Returns:
        `(...)`, dimensionless.
    """
    robot, q = _prepare(robot, q)
    return _limit_cost(robot, q)


limit_cost.joint_terms = _limit_cost_terms  # separable: see `joint_terms`


def _barrier_phi(h, delta) -> jax.Array:
    """The barrier profile of `LimitBarrier` for the band depth `h >= 0` (see there)."""
    hc = jnp.minimum(h, 1)
    u = hc / (1 + delta)
    inside = -jnp.log1p(-u) - u  # finite: u <= 1 / (1 + delta) < 1
    slope = 1 / (delta * (1 + delta))  # phi'(1)
    curvature = 1 / (delta * delta)  # phi''(1)
    beyond = h - hc  # 0 up to the limit
    return inside + beyond * (slope + 0.5 * curvature * beyond)


def _limit_barrier_terms(barrier: LimitBarrier, robot: Robot, joints: list) -> list:
    dtype = joints[0].dtype
    margin = jnp.maximum(_param(barrier.margin, dtype), _math.tolerances(dtype).smallest)
    delta = jnp.maximum(_param(barrier.delta, dtype), _math.tolerances(dtype).eps)
    depth = lambda j, q: jnp.maximum(jnp.abs(_normalised(robot, q, j)) - (1 - margin), 0) / margin  # noqa: E731
    return [_barrier_phi(depth(j, q), delta) for j, q in enumerate(joints)]


@jax.jit
def _limit_barrier(barrier: LimitBarrier, robot: Robot, q: jax.Array) -> jax.Array:
    return of_joints(barrier, robot, unstack_joints(q))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True, eq=False)
class LimitBarrier:
    """Smooth joint-limit barrier, zero away from the limits (a pytree; fields are leaves).

    With `x_i = (q_i - mid_i) / half_range_i` (±1 at the limits, as in `limit_cost`) and the
    depth into the band next to the limits `h_i = max(0, |x_i| - (1 - margin)) / margin`
    (0 at the band's inner edge, 1 at the limit, > 1 beyond it), the cost is

        cost = Σ_i φ(h_i),
        φ(h) = -log(1 - h / (1 + δ)) - h / (1 + δ)                       for 0 <= h <= 1,
        φ(h) = φ(1) + φ'(1) (h - 1) + φ''(1) (h - 1)² / 2                 for h > 1,

    with `φ(1) = log((1 + δ) / δ) - 1 / (1 + δ)`, `φ'(1) = 1 / (δ (1 + δ))`,
    `φ''(1) = 1 / δ²`. A log barrier whose pole sits `δ` band widths past the limit, continued
    by its second-order Taylor polynomial from the limit on: 0 with zero slope at the band's
    edge (C¹ there, C² at the limit), steep towards the limit, finite (quadratic) beyond it.
    Defaults: φ(1) = 2.09 per joint at the limit, slope 19, curvature 400.

    Args:
        margin: width of the band, a fraction of the half range, in (0, 1]. Default 0.1.
        delta: δ above, > 0 (smaller: steeper). Default 0.05.

    Call as `barrier(robot, q)`: `q (..., 7)` rad -> `(...)`, dimensionless. A joint with
    `q_min = q_max` contributes 0.
    """

    margin: float | jax.Array = 0.1
    delta: float | jax.Array = 0.05

    def __post_init__(self) -> None:
        if _given(self.margin) and not np.all(
            (np.asarray(self.margin) > 0) & (np.asarray(self.margin) <= 1)
        ):
            raise ValueError(f"LimitBarrier margin must lie in (0, 1], got {self.margin}.")
        if _given(self.delta) and not np.all(np.asarray(self.delta) > 0):
            raise ValueError(f"LimitBarrier delta must be positive, got {self.delta}.")

    def __call__(self, robot: Robot, q) -> jax.Array:
        robot, q = _prepare(robot, q)
        return _limit_barrier(self, robot, q)

    def joint_terms(self, robot: Robot, joints: list) -> list:
        """The seven per-joint terms (see `objectives.joint_terms`)."""
        return _limit_barrier_terms(self, robot, joints)


# --- the nearest configuration --------------------------------------------------------------


def _nearest_terms(obj: Nearest, joints: list) -> list:
    dtype = joints[0].dtype
    reference = _param(obj.reference, dtype)
    weights = None if obj.weights is None else _param(obj.weights, dtype)
    terms = []
    for j, q in enumerate(joints):
        d = q - reference[..., j]
        terms.append(d * d if weights is None else weights[..., j] * d * d)
    return terms


@jax.jit
def _nearest(obj: Nearest, q: jax.Array) -> jax.Array:
    return of_joints(obj, None, unstack_joints(q))


def _joint_array(x, name: str, least=None) -> np.ndarray:
    """A user's `(..., 7)` array of numbers, checked (`ValueError` naming it)."""
    try:
        x = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"Nearest {name} must be an array of numbers.") from err
    if x.ndim < 1 or x.shape[-1] != 7:
        raise ValueError(f"Nearest {name} must have shape (..., 7), got {x.shape}.")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"Nearest {name} must be finite (found NaN or inf).")
    if least is not None and np.any(x < least):
        raise ValueError(f"Nearest {name} must be >= {least}, got {x}.")
    return x


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True, eq=False)
class Nearest:
    """The nearest configuration to a reference (TRAC-IK's "Distance" mode; a pytree):

        cost = Σ_i w_i (q_i - reference_i)²,

    the joint values compared as they are, not modulo 2π (the limits make them unique). With
    `solve(robot, T, Nearest(q_now))` the in-limit configuration reaching each pose nearest to
    the current one, the call a motion planner makes.

    Args:
        reference: `(..., 7)` rad, robot convention: one per pose (its leading axes broadcast
            with the batch of poses or configurations), or one for all.
        weights: `(..., 7)`, >= 0 (rad⁻²), broadcast likewise; default None: all 1.

    Call as `nearest(robot, q)`: `q (..., 7)` rad -> `(...)`, rad² (weighted).
    """

    reference: jax.Array | np.ndarray
    weights: jax.Array | np.ndarray | None = None
    per_pose_fields: ClassVar[tuple[str, ...]] = ("reference", "weights")
    """Fields that carry the batch axes of the poses (`(..., 7)` each): `solve` cuts them into
    its chunks with the poses."""

    def __post_init__(self) -> None:
        if _given(self.reference):
            object.__setattr__(self, "reference", _joint_array(self.reference, "reference"))
        if self.weights is not None and _given(self.weights):
            object.__setattr__(self, "weights", _joint_array(self.weights, "weights", 0.0))

    def __call__(self, robot: Robot, q) -> jax.Array:
        q = _checks.joints(q)
        return _nearest(self, q)

    def joint_terms(self, robot: Robot, joints: list) -> list:
        """The seven per-joint terms (see `objectives.joint_terms`)."""
        return _nearest_terms(self, joints)


# --- manipulability ---------------------------------------------------------------------------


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
    robot, q = _prepare(robot, q)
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
    robot, q = _prepare(robot, q)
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
    return _log_barrier(_shoulder_s2(robot, q), _param(eps, q.dtype))


@functools.partial(jax.jit, static_argnums=3)
def _dh_singularity_cost(robot: Robot, q: jax.Array, eps, i: int) -> jax.Array:
    s = _dh_sin(robot, q, i)
    return _log_barrier(s * s, _param(eps, q.dtype))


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
    robot, q = _prepare(robot, q)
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
    robot, q = _prepare(robot, q)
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
    robot, q = _prepare(robot, q)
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
    robot, q = _prepare(robot, q)
    return _singularity_distances(robot, q)


# --- the elbow ------------------------------------------------------------------------------


@jax.jit
def _elbow_preference(pref: ElbowPreference, robot: Robot, q: jax.Array) -> jax.Array:
    o2, _, o3, _, o5 = _origins(robot, q, 5)
    u, w = v.sub(o3, o2), v.sub(o5, o2)
    w2, uw = v.dot(w, w), v.dot(u, w)
    ok = w2 > _math.tolerances(q.dtype).smallest
    k = jnp.where(ok, uw / jnp.where(ok, w2, 1), 0)
    e = v.sub(u, v.scale(k, w))  # the component of O3 - O2 orthogonal to O5 - O2
    direction = v.unstack(_param(pref.direction, q.dtype))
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
    |e| = 1 mm). Where the elbow lies on that line (`e = 0`: elbow stretched, sin t4 = 0) the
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
        if _given(self.direction):
            direction = np.asarray(self.direction, dtype=np.float64)
            if direction.shape[-1:] != (3,) or not np.all(np.isfinite(direction)):
                raise ValueError(
                    f"ElbowPreference direction must be a finite (3,) vector, got {direction}."
                )
            object.__setattr__(self, "direction", direction)

    def __call__(self, robot: Robot, q) -> jax.Array:
        robot, q = _prepare(robot, q)
        return _elbow_preference(self, robot, q)


@jax.jit
def _elbow_height(obj: ElbowHeight, robot: Robot, q: jax.Array) -> jax.Array:
    z3 = _origins(robot, q, 3)[2][2]
    dz = z3 - _param(obj.height, q.dtype)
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
        robot, q = _prepare(robot, q)
        return _elbow_height(self, robot, q)


# --- obstacles --------------------------------------------------------------------------------


def _segment_distance(a: v.Vec, b: v.Vec, c: v.Vec) -> jax.Array:
    """Distance from the points `c` to the segments `a b` (broadcast), finite gradient at 0."""
    ab, ac = v.sub(b, a), v.sub(c, a)
    ab2 = v.dot(ab, ab)
    ok = ab2 > _math.tolerances(ab2.dtype).smallest
    t = jnp.clip(jnp.where(ok, v.dot(ac, ab) / jnp.where(ok, ab2, 1), 0), 0, 1)
    d = v.sub(ac, v.scale(t, ab))
    return v.safe_sqrt(v.dot(d, d))


def _clearance_core(robot: Robot, q, centers, radii, link_radius) -> jax.Array:
    o = _origins(robot, q, 7)
    points = [tuple(x[..., None] for x in o[k]) for k in (0, 2, 4, 6)]  # O2, O3, O5, O7
    c = v.unstack(centers)
    dist = [_segment_distance(a, b, c) for a, b in itertools.pairwise(points)]
    return jnp.minimum(jnp.minimum(dist[0], dist[1]), dist[2]) - radii - link_radius


@jax.jit
def _clearance(robot: Robot, q, centers, radii, link_radius) -> jax.Array:
    dtype = q.dtype
    return _clearance_core(
        robot, q, _param(centers, dtype), _param(radii, dtype), _param(link_radius, dtype)
    )


def _obstacle_arrays(centers, radii, name: str) -> tuple[np.ndarray, np.ndarray]:
    centers = np.asarray(centers, dtype=np.float64)
    radii = np.asarray(radii, dtype=np.float64)
    if centers.ndim < 2 or centers.shape[-1] != 3:
        raise ValueError(f"{name} centers must have shape (K, 3), got {centers.shape}.")
    if radii.shape != centers.shape[:-1]:
        raise ValueError(
            f"{name} radii must have shape {centers.shape[:-1]} (one per centre), got"
            f" {radii.shape}."
        )
    if not (np.all(np.isfinite(centers)) and np.all(np.isfinite(radii))):
        raise ValueError(f"{name} centers and radii must be finite.")
    return centers, radii


def clearance(robot: Robot, q, centers, radii, link_radius=0.05) -> jax.Array:
    """Signed clearance between the arm's links and spheres.

    The links are capsules of radius `link_radius` around the segments O2-O3 (upper arm),
    O3-O5 (forearm) and O5-O7 (wrist to flange), world frame. For sphere k,

        clearance_k = min over the three segments of dist(center_k, segment)
                      - radii_k - link_radius,

    `dist` the Euclidean distance from a point to a segment (parameter clamped to [0, 1]).
    Negative where a sphere and a capsule overlap. The distance's gradient at 0 is set to 0.

    Args:
        robot: the arm.
        q: `(..., 7)`, rad.
        centers: `(K, 3)` sphere centres, world frame, m.
        radii: `(K,)` sphere radii, m.
        link_radius: the capsules' radius, m.

    Returns:
        `(..., K)`, m.
    """
    robot, q = _prepare(robot, q)
    if _checks.is_concrete(centers, radii):
        centers, radii = _obstacle_arrays(centers, radii, "clearance")
    return _clearance(robot, q, centers, radii, link_radius)


@jax.jit
def _sphere_obstacles(obs: SphereObstacles, robot: Robot, q: jax.Array) -> jax.Array:
    dtype = q.dtype
    c = _clearance(robot, q, obs.centers, obs.radii, obs.link_radius)
    safety = jnp.maximum(_param(obs.safety, dtype), _math.tolerances(dtype).smallest)
    x = jnp.maximum(safety - c, 0) / safety
    return jnp.sum(x * x, axis=-1)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True, eq=False)
class SphereObstacles:
    """Keep the links clear of spheres (a pytree; every field a leaf).

        cost = Σ_k (max(0, safety - clearance_k) / safety)²,

    `clearance_k` (m) from `clearance(robot, q, centers, radii, link_radius)`. Dimensionless:
    exactly 0 while every clearance is at least `safety`, 1 per sphere at contact
    (clearance 0), quadratic in the penetration below `safety` and beyond (C¹, finite value and
    gradient everywhere, also at clearance 0 and inside a sphere).

    Args:
        centers: `(K, 3)` sphere centres, world frame, m.
        radii: `(K,)` sphere radii, m, >= 0.
        link_radius: radius of the capsules around the links, m. Default 0.05.
        safety: the clearance (m, > 0) below which the cost starts. Default 0.05.

    Call as `obs(robot, q)`: `q (..., 7)` rad -> `(...)`, dimensionless.
    """

    centers: jax.Array | np.ndarray
    radii: jax.Array | np.ndarray
    link_radius: float | jax.Array = 0.05
    safety: float | jax.Array = 0.05

    def __post_init__(self) -> None:
        if _given(self.centers, self.radii):
            centers, radii = _obstacle_arrays(self.centers, self.radii, "SphereObstacles")
            if np.any(radii < 0):
                raise ValueError(f"SphereObstacles radii must be >= 0, got {radii}.")
            object.__setattr__(self, "centers", centers)
            object.__setattr__(self, "radii", radii)
        if _given(self.safety) and not np.all(np.asarray(self.safety) > 0):
            raise ValueError(f"SphereObstacles safety must be positive (m), got {self.safety}.")

    def __call__(self, robot: Robot, q) -> jax.Array:
        robot, q = _prepare(robot, q)
        return _sphere_obstacles(self, robot, q)


# --- composition ------------------------------------------------------------------------------


def _is_static(term) -> bool:
    """True for a term that is a pytree leaf itself (a plain function): kept out of the leaves."""
    leaves = jax.tree.leaves(term)
    return len(leaves) == 1 and leaves[0] is term


@dataclasses.dataclass(frozen=True, eq=False)
class WeightedSum:
    """`objective(robot, q) = Σ_j weights[j] * terms[j](robot, q)`, as a pytree.

    Its leaves are the weights and the leaves of the terms that are pytrees (the dataclass
    objectives here, or another `WeightedSum`); plain functions (`limit_cost`, a
    `functools.partial`, a lambda) are static (part of the tree structure, compared by
    identity). So a `WeightedSum` passes as an argument of a jitted function, and changing a
    weight or an obstacle does not recompile. Build it with `weighted_sum`.

    Args:
        weights: tuple of scalars (dimension: 1 / the term's unit).
        terms: tuple of objectives `f(robot, q) -> (...)`, as long as `weights`.
    """

    weights: tuple
    terms: tuple

    def __call__(self, robot: Robot, q) -> jax.Array:
        q = _checks.joints(q)
        total = jnp.zeros(q.shape[:-1], q.dtype)
        for weight, term in zip(self.weights, self.terms, strict=True):
            total = total + _param(weight, q.dtype) * term(robot, q)
        return total

    def of_joints(self, robot: Robot, joints: list) -> jax.Array:
        """The sum of seven joint arrays (see `objectives.of_joints`; each term as it can)."""
        dtype = joints[0].dtype
        total = 0.0
        for weight, term in zip(self.weights, self.terms, strict=True):
            total = total + _param(weight, dtype) * of_joints(term, robot, joints)
        return total

    def joint_terms(self, robot: Robot, joints: list) -> list | None:
        """The seven per-joint sums of the terms' (see `objectives.joint_terms`), or None
        where some term is not separable."""
        dtype = joints[0].dtype
        parts = [joint_terms(term, robot, joints) for term in self.terms]
        if any(p is None for p in parts):
            return None
        weights = [_param(w, dtype) for w in self.weights]
        return [
            functools.reduce(jnp.add, [w * p[j] for w, p in zip(weights, parts, strict=True)])
            for j in range(7)
        ]


def _weighted_sum_flatten(ws: WeightedSum):
    dynamic = tuple(None if _is_static(t) else t for t in ws.terms)
    static = tuple(t if _is_static(t) else None for t in ws.terms)
    return (ws.weights, dynamic), static


def _weighted_sum_unflatten(static, children) -> WeightedSum:
    weights, dynamic = children
    terms = tuple(s if s is not None else d for s, d in zip(static, dynamic, strict=True))
    return WeightedSum(tuple(weights), terms)


jax.tree_util.register_pytree_node(WeightedSum, _weighted_sum_flatten, _weighted_sum_unflatten)


def weighted_sum(*pairs: tuple[float, Callable]) -> WeightedSum:
    """Combine objectives: `weighted_sum((w1, f1), (w2, f2), ...)` is `Σ_j w_j f_j(robot, q)`.

    Args:
        pairs: `(weight, objective)` pairs; `objective(robot, q) -> (...)` is any objective of
            this module (plain function, dataclass, another `WeightedSum`) or a function of
            the same signature.

    Returns:
        A callable `WeightedSum` pytree (see there).
    """
    weights, terms = [], []
    for i, pair in enumerate(pairs):
        if not (isinstance(pair, tuple | list) and len(pair) == 2 and callable(pair[1])):
            raise ValueError(
                f"weighted_sum argument {i} must be a (weight, objective) pair, got {pair!r}."
            )
        weight, term = pair
        if _checks.is_numeric(weight) and np.ndim(weight) != 0:
            raise ValueError(f"weighted_sum weight {i} must be a scalar, got {weight!r}.")
        weights.append(weight)
        terms.append(term)
    return WeightedSum(tuple(weights), tuple(terms))
