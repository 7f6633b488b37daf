"""Rotations: ZYZ Euler angles (the paper's orientation parameters) and the geodesic error."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..core import _math
from ..core import _vec as v

__all__ = ["euler_zyz", "rotation_error"]


def euler_zyz(phi) -> jax.Array:
    """Rotation matrix `Rz(φ1) Ry(φ2) Rz(φ3)` of ZYZ Euler angles (section 3 of the paper).

    Args:
        phi: `(..., 3)` angles, rad.

    Returns:
        `(..., 3, 3)` rotation matrices.
    """
    phi = jnp.asarray(phi)
    columns = _euler_zyz_frame(tuple(phi[..., i] for i in range(3)))
    return jnp.stack([jnp.stack(column, axis=-1) for column in columns], axis=-1)


def euler_zyz_frame_rate(phi: tuple, phi_dot: tuple) -> tuple[v.Frame, v.Frame]:
    """`_euler_zyz_frame(phi)` and its time derivative for angle rates `phi_dot` (rad/s):
    `Ṙ = [ω]x R` with `ω = φ̇1 z0 + φ̇2 Rz(φ1) y0 + φ̇3 z` (z the third column of R)."""
    (s1, c1), (s2, c2), (s3, c3) = v.materialize([_math.sincos(a) for a in phi])
    frame = _zyz_columns(s1, c1, s2, c2, s3, c3)
    d1, d2, d3 = phi_dot
    z = frame[2]
    omega = (d3 * z[0] - d2 * s1, d3 * z[1] + d2 * c1, d1 + d3 * z[2])
    return frame, tuple(v.cross(omega, column) for column in frame)


def _zyz_columns(s1, c1, s2, c2, s3, c3) -> v.Frame:
    return (
        (c1 * c2 * c3 - s1 * s3, s1 * c2 * c3 + c1 * s3, -s2 * c3),
        (-c1 * c2 * s3 - s1 * c3, -s1 * c2 * s3 + c1 * c3, s2 * s3),
        (c1 * s2, s1 * s2, c2),
    )


def _euler_zyz_frame(phi: tuple) -> v.Frame:
    """The columns of `euler_zyz` for the angles `(φ1, φ2, φ3)`, three arrays (struct of
    arrays). The sines are stored once (`v.materialize`): every entry uses two or three."""
    sines = v.materialize([_math.sincos(a) for a in phi])
    return _zyz_columns(*(x for pair in sines for x in pair))


def rotation_error(R_a, R_b) -> jax.Array:
    """Geodesic angle between rotations, `|log(R_aᵀ R_b)|`, rad in [0, π], `(...)`.

    Computed as `atan2(|vee(E - Eᵀ)| / 2, (tr E - 1) / 2)` with `E = R_aᵀ R_b`, accurate for small
    and large angles alike, with finite gradients (zero at identical rotations).
    """
    return frame_angle(v.frame_of_matrix(jnp.asarray(R_a)), v.frame_of_matrix(jnp.asarray(R_b)))


def frame_angle(a: v.Frame, b: v.Frame) -> jax.Array:
    """`rotation_error` of two rotations given by their columns (struct of arrays)."""
    e = v.frame_t_mul(a, b)  # columns of E = R_aᵀ R_b
    sin_vec = (e[1][2] - e[2][1], e[2][0] - e[0][2], e[0][1] - e[1][0])
    half_sin = 0.5 * v.safe_sqrt(v.dot(sin_vec, sin_vec))
    half_cos = 0.5 * (e[0][0] + e[1][1] + e[2][2] - 1)
    return v.safe_atan2(half_sin, half_cos)
