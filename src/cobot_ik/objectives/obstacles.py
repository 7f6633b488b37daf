"""Clearance between the links (capsules) and spheres, and a cost that keeps it."""

from __future__ import annotations

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..arm.robot import Robot
from ..core import _math
from ..core import _vec as v
from ._common import given, origins, param, prepare


def _segment_distance(a: v.Vec, b: v.Vec, c: v.Vec) -> jax.Array:
    """Distance from the points `c` to the segments `a b` (broadcast), finite gradient at 0."""
    ab, ac = v.sub(b, a), v.sub(c, a)
    ab2 = v.dot(ab, ab)
    ok = ab2 > _math.tolerances(ab2.dtype).smallest
    t = jnp.clip(jnp.where(ok, v.dot(ac, ab) / jnp.where(ok, ab2, 1), 0), 0, 1)
    d = v.sub(ac, v.scale(t, ab))
    return v.safe_sqrt(v.dot(d, d))


def _clearance_core(robot: Robot, q, centers, radii, link_radius) -> jax.Array:
    o = origins(robot, q, 7)
    points = [tuple(x[..., None] for x in o[k]) for k in (0, 2, 4, 6)]  # O2, O3, O5, O7
    c = v.unstack(centers)
    dist = [_segment_distance(a, b, c) for a, b in itertools.pairwise(points)]
    return jnp.minimum(jnp.minimum(dist[0], dist[1]), dist[2]) - radii - link_radius


@jax.jit
def _clearance(robot: Robot, q, centers, radii, link_radius) -> jax.Array:
    dtype = q.dtype
    return _clearance_core(
        robot, q, param(centers, dtype), param(radii, dtype), param(link_radius, dtype)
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
    robot, q = prepare(robot, q)
    if _checks.is_concrete(centers, radii):
        centers, radii = _obstacle_arrays(centers, radii, "clearance")
    return _clearance(robot, q, centers, radii, link_radius)


@jax.jit
def _sphere_obstacles(obs: SphereObstacles, robot: Robot, q: jax.Array) -> jax.Array:
    dtype = q.dtype
    c = _clearance(robot, q, obs.centers, obs.radii, obs.link_radius)
    safety = jnp.maximum(param(obs.safety, dtype), _math.tolerances(dtype).smallest)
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
        if given(self.centers, self.radii):
            centers, radii = _obstacle_arrays(self.centers, self.radii, "SphereObstacles")
            if np.any(radii < 0):
                raise ValueError(f"SphereObstacles radii must be >= 0, got {radii}.")
            object.__setattr__(self, "centers", centers)
            object.__setattr__(self, "radii", radii)
        if given(self.safety) and not np.all(np.asarray(self.safety) > 0):
            raise ValueError(f"SphereObstacles safety must be positive (m), got {self.safety}.")

    def __call__(self, robot: Robot, q) -> jax.Array:
        robot, q = prepare(robot, q)
        return _sphere_obstacles(self, robot, q)
