"""The geometry of the SRS chain that the solvers share, written once.

Struct-of-arrays throughout (see `_vec`): vectors are tuples of arrays of the batch shape.

    tolerances         the switching and flagging thresholds of a dtype
    wrap               an angle into (center - π, center + π]
    pose_entries       the columns and position of T, checked (INVALID_INPUT)
    remove_base_tool   base⁻¹ · T · tool⁻¹, the pose of the paper's frame 7
    elbow_circle       eqs. 5-8: the wrist centre, cos/sin q4 and the elbow circle's frame
    swivel_reference   n1 = n2 × z0 / |n2 × z0|, continued on the z0 axis
    shoulder_sines     eqs. 9-11 and 13 (from frame 2): (c1, s1), (c2, s2), (c3, s3)
    wrist_dots         the entries of R_7^4 = R_4ᵀ R_7 that the wrist solve reads
    wrist_sines        the wrist solve: (c5, s5), (c6, s6), (c7, s7) from those entries
    BRANCH_SIGN, BRANCH_SHIFT, BRANCH_VARIANT   how the 8 branches follow from branch 0

`analytic.ik` evaluates the chain at one swivel angle from the vectors; `closed_form` evaluates
the same angle formulas on entries that are affine in (cos θ, sin θ). Both call
`shoulder_sines` and `wrist_sines`, so the two agree to rounding.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _checks
from . import _vec as v
from .robot import Robot

PI = float(np.pi)


def tolerances(dtype) -> tuple[float, float, float, float]:
    """(tiny, singular, reach, limit) for `dtype`: where formulas switch to their continuation,
    where a singularity is flagged (a sine below `singular`; `16 singular` for sin q4, which is
    read from cos q4 and so carries sqrt(eps) noise), the slack of the reach test on `cos q4`,
    and of the limits."""
    eps = float(jnp.finfo(dtype).eps)
    return 16 * eps, eps**0.5, 256 * eps, 64 * eps


def wrap(x, center=0.0):
    """`x` wrapped into `(center - π, center + π]` (to rounding at the ends: the number of turns is
    read with a multiplication by 1 / 2π, which vectorises, not a division)."""
    return x - 2 * PI * jnp.ceil((x - center - PI) * (0.5 / PI))


def swivel_reference(u: v.Vec, n2: v.Vec, tiny_len) -> tuple[v.Vec, v.Vec, jax.Array]:
    """The swivel frame `n1 = n2 × z0 / |n2 × z0|`, `m = n2 × n1`, and `ρ = |u × z0|`.

    `u = r5 - r2`. On the z0 axis (shoulder singularity) `n1` is continued by `-y0` made
    orthogonal to `n2`: the limit of `n1` as the wrist centre approaches the axis from `+x0`.
    """
    ux, uy, _ = u
    rho2 = ux * ux + uy * uy
    regular = rho2 > tiny_len * tiny_len
    inv_rho = jax.lax.rsqrt(jnp.where(regular, rho2, 1))
    n2x, n2y, n2z = n2
    inv_fb = jax.lax.rsqrt(jnp.where(regular, 1, 1 - n2y * n2y))
    n1 = v.where(
        regular,
        (uy * inv_rho, -ux * inv_rho, 0.0 * ux),
        (n2y * n2x * inv_fb, (n2y * n2y - 1) * inv_fb, n2y * n2z * inv_fb),
    )
    return n1, v.cross(n2, n1), jnp.where(regular, rho2 * inv_rho, 0)


def pose_entries(T: jax.Array) -> tuple[v.Frame, v.Vec, jax.Array]:
    """Rotation columns and position of `T`, with INVALID_INPUT where `T` is not finite (the
    identity is used instead) or not a rigid transform within `orthonormal_tol`."""
    # One transpose to struct-of-arrays, stored, so that the loops below read contiguous
    # entries instead of each striding through the whole (..., 4, 4) batch (1.4x overall).
    soa = v.materialize(jnp.moveaxis(T, (-2, -1), (0, 1)))
    entries = [[soa[i, j] for j in range(4)] for i in range(4)]
    finite = functools.reduce(jnp.logical_and, [jnp.isfinite(e) for row in entries for e in row])
    entries = [
        [jnp.where(finite, e, float(i == j)) for j, e in enumerate(row)]
        for i, row in enumerate(entries)
    ]
    x, y, z = ((entries[0][j], entries[1][j], entries[2][j]) for j in range(3))
    errors = (
        v.dot(x, x) - 1,
        v.dot(y, y) - 1,
        v.dot(z, z) - 1,
        v.dot(x, y),
        v.dot(x, z),
        v.dot(y, z),
        entries[3][0],
        entries[3][1],
        entries[3][2],
        entries[3][3] - 1,
    )
    worst = functools.reduce(jnp.maximum, [jnp.abs(e) for e in errors])
    rigid = (worst <= _checks.orthonormal_tol(T.dtype)) & (v.dot(x, v.cross(y, z)) > 0)
    p = (entries[0][3], entries[1][3], entries[2][3])
    return (x, y, z), p, ~(finite & rigid)


def remove_base_tool(robot: Robot, rot: v.Frame, p: v.Vec) -> tuple[v.Frame, v.Vec]:
    """`base⁻¹ · T · tool⁻¹`: the pose of frame 7 of the paper's chain."""
    base, p_base = v.frame_of_matrix(robot.base), v.unstack(robot.base[..., :3, 3])
    tool, p_tool = v.frame_of_matrix(robot.tool), v.unstack(robot.tool[..., :3, 3])
    rot_t = v.frame_mul_t(rot, tool)  # R Rtᵀ
    p_flange = v.sub(v.sub(p, v.frame_vec(rot_t, p_tool)), p_base)
    return v.frame_t_mul(base, rot_t), v.frame_t_vec(base, p_flange)


class Elbow(NamedTuple):
    """The elbow circle of a wrist centre: the elbow at swivel θ is `r2 + d3 z2` with
    `z2 = c_al n2 + s_al e`, `e = cos θ n1 + sin θ m` (eqs. 6-8)."""

    n2: v.Vec  # unit vector from the shoulder O2 to the wrist centre O5
    n1: v.Vec  # the swivel reference, n2 × z0 / |n2 × z0|
    m: v.Vec  # n2 × n1
    c_al: jax.Array  # cos and sin of the angle O5-O2-O3
    s_al: jax.Array
    c4: jax.Array  # cos and sin of the paper's q4 (clamped to the reach)
    s4: jax.Array
    c4_raw: jax.Array  # cos q4 before clamping (> 1: too far, < -1: too near)
    rho: jax.Array  # distance of O5 from the z0 axis (m)
    length: jax.Array  # |O5 - O2| (m)

    def elbow_vectors(self, c_sw, s_sw) -> tuple[v.Vec, v.Vec]:
        """`(z2, d)` at the swivel angle with cosine `c_sw` and sine `s_sw`: z2 = (r3 - r2)/d3
        and `d`, the unit vector from the elbow axis z2 towards O5 in the elbow plane (x3).
        Both are affine in (cos θ, sin θ)."""
        e = v.lincomb(c_sw, self.n1, s_sw, self.m)
        return v.lincomb(self.c_al, self.n2, self.s_al, e), v.lincomb(
            self.s_al, self.n2, -self.c_al, e
        )


def elbow_circle(robot: Robot, z7: v.Vec, p7: v.Vec, tiny_len) -> Elbow:
    """The elbow circle for the paper's flange axis `z7` and origin `p7` (base and tool removed)."""
    d1, d3, d5, d7 = robot.d1, robot.d3, robot.d5, robot.d7
    # Wrist centre (eq. 5) and the shoulder-wrist line.
    r5 = v.sub(p7, v.scale(d7, z7))
    u = (r5[0], r5[1], r5[2] - d1)
    l2 = v.dot(u, u)
    n2, length = v.normalize_or(u, (0.0, 0.0, 1.0), tiny_len)

    # Elbow (eq. 6): q4 = π - β; cos q4 = (l² - d3² - d5²) / (2 d3 d5), clamped to the reach.
    c4_raw = (l2 - (d3 * d3 + d5 * d5)) * (0.5 / (d3 * d5))
    c4 = jnp.clip(c4_raw, -1, 1)
    s4 = v.safe_sqrt(1 - c4 * c4)
    # α of the triangle O2-O3-O5 from l cos α = d3 + d5 cos q4, l sin α = d5 sin q4 (this
    # continues the clamped case: the wrist then reaches r2 + |(a, b)| n2, nearest to r5).
    (c_al, s_al), _ = v.normalize_or((d3 + d5 * c4, d5 * s4), (1.0, 0.0), tiny_len)

    # Elbow circle (eqs. 7-8): z2 = (r3 - r2) / d3, and d the unit vector from z2 towards z4
    # in the plane of the triangle.
    n1, m, rho = swivel_reference(u, n2, tiny_len)
    return Elbow(n2, n1, m, c_al, s_al, c4, s4, c4_raw, rho, length)


def shoulder_sines(z2: v.Vec, d: v.Vec, tiny):
    """`(c1, s1), (c2, s2), (c3, s3)` of branch 0 (sin q2 >= 0) and frame 2 `(x2, y2, z2)`.

    Shoulder (eqs. 9-11): z2 = (c1 s2, s1 s2, -c2). q3 (eq. 13, from frame 2):
    R_2ᵀ (r5 - r3) / d5 = (c3 s4, s3 s4, c4), and the part of r5 - r3 orthogonal to z2 is
    |s4| d5 d, so (c3, s3) = (x2·d, y2·d) without dividing by s4. On the z0 axis (`sin q2`
    within `tiny`) q1 := 0 and q3 takes q1 ± q3.
    """
    c2 = -z2[2]
    (c1, s1), s2 = v.normalize_or((z2[0], z2[1]), (1.0, 0.0), tiny)
    x2 = (c1 * c2, s1 * c2, s2)
    y2 = (s1, -c1, 0.0)
    z2 = (c1 * s2, s1 * s2, -c2)
    return (c1, s1), (c2, s2), (v.dot(x2, d), v.dot(y2, d)), (x2, y2, z2)


def wrist_dots(frame4: v.Frame, rot7: v.Frame):
    """`(r11, r12, r13, r21, r22, r23, r33)` of R_7^4 = R_4ᵀ R_7 (the entries the wrist reads)."""
    x4, y4, z4 = frame4
    x7, y7, z7 = rot7
    return (
        v.dot(x4, x7),
        v.dot(x4, y7),
        v.dot(x4, z7),
        v.dot(y4, x7),
        v.dot(y4, y7),
        v.dot(y4, z7),
        v.dot(z4, z7),
    )


def wrist_sines(dots, tiny):
    """`(c5, s5), (c6, s6), (c7, s7)` of branch 0's wrist (sin q6 >= 0) from `wrist_dots`:
    R_7^4 = Rz(q5) · (α=-π/2) · Rz(q6) · (α=π/2) · Rz(q7).

    (c7, s7) are unnormalised (positive scale). At `sin q6 = 0` (within `tiny`), `q5 := 0`.
    """
    r11, r12, r13, r21, r22, r23, r33 = dots
    c6 = r33
    (c5, s5), s6 = v.normalize_or((r13, r23), (1.0, 0.0), tiny)
    # q7 from the well-conditioned q5 + q7 (c6 >= 0) or q5 - q7 (c6 < 0): r11 + r22 =
    # (1 + c6) cos(q5 + q7), r21 - r12 = (1 + c6) sin(q5 + q7), r11 - r22 = (c6 - 1) cos(q5 - q7),
    # r21 + r12 = (c6 - 1) sin(q5 - q7). Unnormalised: atan2 needs only the direction.
    sum_c, sum_s = r11 + r22, r21 - r12
    dif_c, dif_s = r11 - r22, r21 + r12
    upper = c6 >= 0
    c7 = jnp.where(upper, sum_c * c5 + sum_s * s5, -(dif_c * c5 + dif_s * s5))
    s7 = jnp.where(upper, sum_s * c5 - sum_c * s5, dif_s * c5 - dif_c * s5)
    return (c5, s5), (c6, s6), (c7, s7)


def _branch_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`(sign, shift, variant)`, each `(8, 7)`: branch b's DH angles are `sign[b] * t + shift[b]`
    for branch 0's `t` (before wrapping); `variant[b, j]` is 1 where joint j of branch b is not
    branch 0's angle (`t + π` for joints 1, 3, 5, 7, `-t` for 2, 4, 6).

    shoulder (bit 2): (t1 + π, -t2, t3 + π); elbow (bit 1): (t3 + π, -t4, t5 + π);
    wrist (bit 0): (t5 + π, -t6, t7 + π). Each keeps the pose, the elbow and the wrist centre.
    """
    sign, shift = np.ones((8, 7)), np.zeros((8, 7))
    for b in range(8):
        shoulder, elbow, wrist = (b >> 2) & 1, (b >> 1) & 1, b & 1
        sign[b, 1], sign[b, 3], sign[b, 5] = 1 - 2 * shoulder, 1 - 2 * elbow, 1 - 2 * wrist
        shift[b, 0] = np.pi * shoulder
        shift[b, 2] = np.pi * (shoulder ^ elbow)
        shift[b, 4] = np.pi * (elbow ^ wrist)
        shift[b, 6] = np.pi * wrist
    variant = ((sign < 0) | (shift > 0)).astype(np.int32)
    return sign, shift, variant


BRANCH_SIGN, BRANCH_SHIFT, BRANCH_VARIANT = _branch_table()
