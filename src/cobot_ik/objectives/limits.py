"""Costs of the joint values: the joint-limit cost, a smooth barrier at the limits and the
nearest configuration to a reference. All three are separable (`joint_terms`)."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..arm.robot import Robot
from ..core import _math
from ._common import given, normalised, of_joints, param, prepare, unstack_joints


def _limit_cost_terms(robot: Robot, joints: list) -> list:
    return [x * x for x in (normalised(robot, q, j) for j, q in enumerate(joints))]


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
    robot, q = prepare(robot, q)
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
    margin = jnp.maximum(param(barrier.margin, dtype), _math.tolerances(dtype).smallest)
    delta = jnp.maximum(param(barrier.delta, dtype), _math.tolerances(dtype).eps)
    depth = lambda j, q: jnp.maximum(jnp.abs(normalised(robot, q, j)) - (1 - margin), 0) / margin  # noqa: E731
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
        if given(self.margin) and not np.all(
            (np.asarray(self.margin) > 0) & (np.asarray(self.margin) <= 1)
        ):
            raise ValueError(f"LimitBarrier margin must lie in (0, 1], got {self.margin}.")
        if given(self.delta) and not np.all(np.asarray(self.delta) > 0):
            raise ValueError(f"LimitBarrier delta must be positive, got {self.delta}.")

    def __call__(self, robot: Robot, q) -> jax.Array:
        robot, q = prepare(robot, q)
        return _limit_barrier(self, robot, q)

    def joint_terms(self, robot: Robot, joints: list) -> list:
        """The seven per-joint terms (see `objectives.joint_terms`)."""
        return _limit_barrier_terms(self, robot, joints)


# --- the nearest configuration --------------------------------------------------------------


def _nearest_terms(obj: Nearest, joints: list) -> list:
    dtype = joints[0].dtype
    reference = param(obj.reference, dtype)
    weights = None if obj.weights is None else param(obj.weights, dtype)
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
    _checks.finite(x, f"Nearest {name}")
    if least is not None:
        values = _checks.small_values(x)
        if any(v < least for v in values) if values is not None else np.any(x < least):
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
        if given(self.reference):
            object.__setattr__(self, "reference", _joint_array(self.reference, "reference"))
        if self.weights is not None and given(self.weights):
            object.__setattr__(self, "weights", _joint_array(self.weights, "weights", 0.0))

    def __call__(self, robot: Robot, q) -> jax.Array:
        q = _checks.joints(q)
        return _nearest(self, q)

    def joint_terms(self, robot: Robot, joints: list) -> list:
        """The seven per-joint terms (see `objectives.joint_terms`)."""
        return _nearest_terms(self, joints)
