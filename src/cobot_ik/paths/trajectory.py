"""Paths of the end effector: the motion law of eq. 20 and path pytrees with `pose(t)`.

The path protocol, what `track` needs of a path (the library's `LinePath`, `ArcPath` and
`SampledPath` follow it, and so can a user's class, with no private name):

- a pytree whose fields are its leaves: a batch of paths is a path with batched fields
  (a frozen dataclass registered with `jax.tree_util.register_dataclass`);
- `pose(t) -> (..., 4, 4)`: the desired tool pose in the world frame at time `t` (s),
  differentiable in `t` (and in the fields, for gradients through `track`);
- `duration`: a field `(...)`, s;
- `core_ndims`: a class attribute mapping each field's name to its number of trailing
  (non-batch) axes, e.g. `{"p_start": 1, "duration": 0}`. With it, a batch of paths is
  broadcast, flattened and padded field by field, tracked lane-aligned (each path's result bit
  for bit that of the path alone) and cut into parts on the CPU's cores: the speed of the
  library's own paths. A path without it is tracked as it is, in one program;
- optionally `core_shapes`: a class attribute mapping fields to their core sizes (a tuple, None
  for a free size), e.g. `{"p_start": (3,)}`; `track` then refuses a field of another size
  (`check_path`: also batch shapes that do not broadcast, NaN in a concrete field, and a
  duration that is not positive);
- optionally `frame_rate(t) -> ((R_cols, p), (R_cols_dot, p_dot))`: the pose as struct of arrays
  (rotation columns and position, each entry an array of the batch shape) and its time
  derivative, in closed form. Without it the tracker differentiates `pose` in `t` by
  forward-mode autodiff.

`Path` is a base class with `replace`, `frame` and the autodiff `frame_rate`; subclassing it is
optional.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp
import jaxlie
import numpy as np

from ..arm import _checks
from ..arm.rotations import euler_zyz_frame_rate
from ..core import _math
from ..core import _spline as spline
from ..core import _vec as v
from ._protocol import Path

__all__ = ["ArcPath", "LinePath", "Path", "SampledPath", "motion_law"]


def motion_law(t, duration, s_start=0.0, s_end=1.0) -> tuple[jax.Array, jax.Array]:
    """The motion law of eq. 20 and its time derivative.

        s(t) = s_i + (s_f - s_i) / π · (π t / t_f - ½ sin(2π t / t_f)),   0 <= t <= t_f,

    held at `s_i` before 0 and at `s_f` after `t_f`. Velocity and acceleration are zero at both
    ends.

    Args:
        t: time (s), any shape broadcastable with the others.
        duration: `t_f` (s), > 0.
        s_start, s_end: `s_i` and `s_f`.

    Returns:
        `(s, ds/dt)`, broadcast shapes.
    """
    tau = jnp.clip(t / duration, 0.0, 1.0)
    sin, cos = v.materialize(_math.sincos(2 * np.pi * tau))
    inside = (t > 0) & (t < duration)
    shape = tau - sin / (2 * np.pi)
    rate = jnp.where(inside, (1 - cos) / duration, 0.0)
    return s_start + (s_end - s_start) * shape, (s_end - s_start) * rate


def _lerp_rate(start: jax.Array, end: jax.Array, s, s_dot) -> tuple[v.Vec, v.Vec]:
    """`start + s (end - start)` for `(..., 3)` fields and `s (...)`, as three arrays, and its
    rate `s_dot (end - start)`."""
    delta = tuple(end[..., i] - start[..., i] for i in range(3))
    return tuple(start[..., i] + s * delta[i] for i in range(3)), tuple(s_dot * d for d in delta)


def _pose(rotation: jax.Array, position: jax.Array) -> jax.Array:
    top = jnp.concatenate([rotation, position[..., :, None]], axis=-1)
    bottom = jnp.broadcast_to(
        jnp.array([0.0, 0.0, 0.0, 1.0], dtype=top.dtype), (*top.shape[:-2], 1, 4)
    )
    return jnp.concatenate([top, bottom], axis=-2)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LinePath(Path):
    """A straight line with ZYZ Euler angles interpolated linearly, both timed by eq. 20.

    Fields (leaves; leading batch axes allowed):
        p_start, p_end: `(..., 3)` positions of the tool, m, world frame.
        euler_start, euler_end: `(..., 3)` ZYZ Euler angles of the tool, rad.
        duration: `(...)` t_f, s.
    """

    p_start: jax.Array
    p_end: jax.Array
    euler_start: jax.Array
    euler_end: jax.Array
    duration: jax.Array
    core_ndims: ClassVar[dict[str, int]] = {
        "p_start": 1,
        "p_end": 1,
        "euler_start": 1,
        "euler_end": 1,
        "duration": 0,
    }
    core_shapes: ClassVar[dict[str, tuple]] = {
        "p_start": (3,),
        "p_end": (3,),
        "euler_start": (3,),
        "euler_end": (3,),
    }

    def pose(self, t) -> jax.Array:
        """Desired tool pose at time `t` (s): `(..., 4, 4)`."""
        return v.pose_matrix(*self.frame(t))

    def frame(self, t) -> tuple[v.Frame, v.Vec]:
        return self.frame_rate(t)[0]  # the rates are dropped unused (dead code under jit)

    def frame_rate(self, t):
        s, s_dot = motion_law(t, self.duration)
        position, velocity = _lerp_rate(self.p_start, self.p_end, s, s_dot)
        rotation, rotation_rate = euler_zyz_frame_rate(
            *_lerp_rate(self.euler_start, self.euler_end, s, s_dot)
        )
        return (rotation, position), (rotation_rate, velocity)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ArcPath(Path):
    """The circular arc from `p_start` through `p_via` to `p_end`, timed by eq. 20 in its angle;
    ZYZ Euler angles interpolated linearly by the same law (the paper's curvilinear case).

    Fields (leaves; leading batch axes allowed):
        p_start, p_via, p_end: `(..., 3)` positions, m, world frame; not collinear.
        euler_start, euler_end: `(..., 3)` ZYZ Euler angles of the tool, rad.
        duration: `(...)` t_f, s.
    """

    p_start: jax.Array
    p_via: jax.Array
    p_end: jax.Array
    euler_start: jax.Array
    euler_end: jax.Array
    duration: jax.Array
    core_ndims: ClassVar[dict[str, int]] = {
        "p_start": 1,
        "p_via": 1,
        "p_end": 1,
        "euler_start": 1,
        "euler_end": 1,
        "duration": 0,
    }
    core_shapes: ClassVar[dict[str, tuple]] = {
        "p_start": (3,),
        "p_via": (3,),
        "p_end": (3,),
        "euler_start": (3,),
        "euler_end": (3,),
    }

    def circle(self) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
        """`(center (..., 3), radius (...), e1, e2 (..., 3), sweep (...))`: the arc is
        `center + radius (cos φ e1 + sin φ e2)` for φ from 0 to `sweep` (rad, in (0, 2π))."""
        a, b, c = (v.unstack(jnp.asarray(x)) for x in (self.p_start, self.p_via, self.p_end))
        ab, ac = v.sub(b, a), v.sub(c, a)
        normal = v.cross(ab, ac)
        n2 = v.dot(normal, normal)
        inv = 1 / jnp.where(n2 > 0, 2 * n2, 1)  # collinear points: a degenerate, finite arc
        offset = v.scale(
            inv,
            v.add(
                v.scale(v.dot(ab, ab), v.cross(ac, normal)),
                v.scale(v.dot(ac, ac), v.cross(normal, ab)),
            ),
        )
        center = v.add(a, offset)
        radius = v.safe_sqrt(v.dot(offset, offset))
        e1, _ = v.normalize_or(v.scale(-1, offset), (1.0, 0.0, 0.0), 0.0)
        n_hat, _ = v.normalize_or(normal, (0.0, 0.0, 1.0), 0.0)
        e2 = v.cross(n_hat, e1)
        rel = v.sub(c, center)
        sweep = _math.atan2(v.dot(rel, e2), v.dot(rel, e1))
        sweep = jnp.where(sweep <= 0, sweep + 2 * np.pi, sweep)
        return v.stack(center), radius, v.stack(e1), v.stack(e2), sweep

    def pose(self, t) -> jax.Array:
        """Desired tool pose at time `t` (s): `(..., 4, 4)`."""
        return v.pose_matrix(*self.frame(t))

    def frame(self, t) -> tuple[v.Frame, v.Vec]:
        return self.frame_rate(t)[0]  # the rates are dropped unused (dead code under jit)

    def frame_rate(self, t):
        center, radius, e1, e2, sweep = self.circle()
        s, s_dot = motion_law(t, self.duration)
        sin, cos = _math.sincos(s * sweep)
        position = tuple(
            center[..., i] + radius * (cos * e1[..., i] + sin * e2[..., i]) for i in range(3)
        )
        speed = radius * sweep * s_dot  # m/s along the arc
        velocity = tuple(speed * (cos * e2[..., i] - sin * e1[..., i]) for i in range(3))
        rotation, rotation_rate = euler_zyz_frame_rate(
            *_lerp_rate(self.euler_start, self.euler_end, s, s_dot)
        )
        return (rotation, position), (rotation_rate, velocity)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SampledPath(Path):
    """Poses sampled at increasing times, interpolated smoothly (C2) through every sample.

    Positions: a natural cubic spline per coordinate. Orientations: the unit quaternions of
    the samples, signs aligned with their predecessors, splined per component and normalised,
    so the rotation passes through every sample with continuous angular velocity. Build it with
    `SampledPath.from_poses(times, poses)`; the fields (leaves, leading batch axes allowed) are

        times: `(..., n)` s, increasing, starting at 0; `duration = times[..., -1]`;
        positions: `(..., n, 3)` m; quaternions: `(..., n, 4)` (w, x, y, z);
        position_curvature, quaternion_curvature: the splines' second derivatives.
    """

    times: jax.Array
    positions: jax.Array
    quaternions: jax.Array
    position_curvature: jax.Array
    quaternion_curvature: jax.Array
    duration: jax.Array
    core_ndims: ClassVar[dict[str, int]] = {
        "times": 1,
        "positions": 2,
        "quaternions": 2,
        "position_curvature": 2,
        "quaternion_curvature": 2,
        "duration": 0,
    }
    core_shapes: ClassVar[dict[str, tuple]] = {
        "times": (None,),
        "positions": (None, 3),
        "quaternions": (None, 4),
        "position_curvature": (None, 3),
        "quaternion_curvature": (None, 4),
    }

    @classmethod
    def from_poses(cls, times, poses) -> SampledPath:
        """From sample times `(..., n)` (s, increasing, first 0) and poses `(..., n, 4, 4)`."""
        times = jnp.asarray(times)
        poses = jnp.asarray(poses, dtype=jnp.result_type(times, poses, float))
        times = times.astype(poses.dtype)
        if times.shape[-1] < 2 or poses.shape[-3:] != (times.shape[-1], 4, 4):
            raise ValueError(
                f"times (..., n) with n >= 2 and poses (..., n, 4, 4) are needed, got"
                f" {times.shape} and {poses.shape}."
            )
        if _checks.is_concrete(times, poses):
            if not np.all(np.isfinite(np.asarray(times))):
                raise ValueError("times must be finite (found NaN or inf).")
            _checks.pose_values(poses, "poses")
        if _checks.is_concrete(times) and (
            np.any(np.diff(np.asarray(times), axis=-1) <= 0)
            or np.any(np.asarray(times)[..., 0] != 0)
        ):
            raise ValueError("times must increase strictly and start at 0 (s).")
        quats = jaxlie.SO3.from_matrix(poses[..., :3, :3]).wxyz
        flips = jnp.sign(jnp.sum(quats[..., 1:, :] * quats[..., :-1, :], axis=-1))
        flips = jnp.concatenate(
            [jnp.ones_like(flips[..., :1]), jnp.where(flips == 0, 1, flips)], -1
        )
        quats = quats * jnp.cumprod(flips, axis=-1)[..., None]
        positions = poses[..., :3, 3]
        curvature = jnp.vectorize(spline.second_derivatives, signature="(n),(n,k)->(n,k)")
        return cls(
            times,
            positions,
            quats,
            curvature(times, positions),
            curvature(times, quats),
            times[..., -1],
        )

    def pose(self, t) -> jax.Array:
        """Interpolated tool pose at time `t` (s): `(..., 4, 4)`; held outside the samples."""

        def one(times, p, q, cp, cq, t):
            position = spline.evaluate(times, p, cp, t)
            quat = spline.evaluate(times, q, cq, t)
            rotation = jaxlie.SO3(quat / jnp.linalg.norm(quat)).as_matrix()
            return _pose(rotation, position)

        fn = jnp.vectorize(one, signature="(n),(n,a),(n,b),(n,a),(n,b),()->(r,c)")
        return fn(
            self.times,
            self.positions,
            self.quaternions,
            self.position_curvature,
            self.quaternion_curvature,
            jnp.asarray(t, self.times.dtype),
        )
