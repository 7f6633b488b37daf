"""The geometry of the SRS chain, written once: every solver reads the paper's equations here.

Struct-of-arrays throughout (see `_vec`): vectors are tuples of arrays of the batch shape,
rotations tuples of their three columns. The paper's equations and where they are written:

    eq. 1        DH transform of one joint      `_vec.dh_step`, `_vec.rz_step` (in `chain_from`)
    eq. 2        the chain T_1^0 .. T_7^0       `paper_chain`, `chain_from`
    eq. 3        theta_dh from the robot's q    `dh_angles` (`sign * q + offset`)
    eq. 4        wrist centre from frame 4      `wrist_center`
    eq. 5        wrist centre from the flange   `wrist_of_flange`
    eqs. 6-8     the elbow and its circle       `elbow_circle`, `Elbow.elbow_vectors`
    eqs. 9-11    the shoulder (q1, q2)          `shoulder_sines`
    eq. 12       frame 4 from frames 2 and 3    (`analytic`: two `lincomb`s of frame 2)
    eq. 13       q3 and the wrist q5..q7        `shoulder_sines`, `wrist_dots`, `wrist_sines`
    eqs. 14, 15  the Jacobian columns, J5       `joint_axes`, `jacobian_columns`, `upper_arm`
    eqs. 17-19   the DLS tracker                `_dls` (on `_vec.gram`, `_vec.solve3`)

and the maps and sets around them:

    apply_base, apply_tool, world_point, remove_base_tool    the paper's frame and the world's
    swivel_reference   n1 = n2 × z0 / |n2 × z0|, continued on the z0 axis
    pose_entries       the columns and position of T, checked (INVALID_INPUT)
    wrap, wrap_near    an angle into (center - π, center + π], or nearest to a reference
    BRANCH_SIGN, BRANCH_SHIFT, BRANCH_VARIANT   how the 8 branches follow from branch 0

The thresholds of each dtype are `_math.tolerances`. `analytic.ik` evaluates the chain at one
swivel angle from the vectors; `closed_form` evaluates the same angle formulas on entries that
are affine in (cos θ, sin θ). Both call `shoulder_sines` and `wrist_sines`, so the two agree to
rounding.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..core import _math
from ..core import _vec as v
from .robot import Robot

PI = float(np.pi)


IDENTITY: v.Frame = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))  # type: ignore[assignment]
ORIGIN: v.Vec = (0.0, 0.0, 0.0)  # type: ignore[assignment]
E_Z: v.Vec = (0.0, 0.0, 1.0)  # type: ignore[assignment]
SIN_ALPHA = (1.0, 1.0, -1.0, 1.0, -1.0, 1.0)
"""sin(alpha_i) of Table 1 for the joints with alpha = ±π/2 (joint 7 has alpha = 0)."""


# --- the chain (eqs. 1-5) ---------------------------------------------------------------------


def dh_angles(robot: Robot, q, first: int = 0):
    """The paper's DH angles `theta_dh = sign * q + offset` of joints `first + 1 ..`.

    `q`: an array `(..., n)` (returns `(..., n)`), or a sequence of `n` arrays (returns a list:
    struct of arrays, nothing stacked).
    """
    if isinstance(q, list | tuple):
        return [robot.sign[..., i] * a + robot.offset[..., i] for i, a in enumerate(q, start=first)]
    n = q.shape[-1]
    return robot.sign[..., first : first + n] * q + robot.offset[..., first : first + n]


def paper_chain(robot: Robot, theta, n: int) -> list[tuple[v.Frame, v.Vec]]:
    """Frames `T_1^0 .. T_n^0` of the paper's chain (no base, no tool) as (columns, origin).

    `theta`: DH angles, an array `(..., >= n)` or a sequence of `n` arrays.
    """
    angles = theta if isinstance(theta, list | tuple) else [theta[..., i] for i in range(n)]
    return chain_from(robot, IDENTITY, ORIGIN, angles[:n], 0)


def chain_from(robot: Robot, frame: v.Frame, origin: v.Vec, angles, first: int) -> list:
    """Frames `T_{first+1}^0 ..` of the paper's chain from `T_first^0 = (frame, origin)` and the
    DH angles of joints `first + 1 ..` (a sequence of arrays)."""
    d = {0: robot.d1, 2: robot.d3, 4: robot.d5, 6: robot.d7}  # the nonzero d_i of Table 1
    out = []
    # Stored once: every later entry of the chain uses every earlier sine and cosine, and XLA's
    # CPU loops would recompute them for each (see `v.materialize`).
    sines = v.materialize([_math.sincos(a) for a in angles])
    for i, (s, c) in enumerate(sines, start=first):
        if i in d:  # eq. 1: the translation d_i runs along the previous z axis
            origin = v.add(origin, v.scale(d[i], frame[2]))
        frame = v.dh_step(frame, c, s, SIN_ALPHA[i]) if i < 6 else v.rz_step(frame, c, s)
        out.append((frame, origin))
    return out


def wrist_center(robot: Robot, frame4: v.Frame, o4: v.Vec) -> v.Vec:
    """r5 = O4 + d5 z4 (eq. 4), from frame 4 `(columns, origin)` of the chain."""
    return v.add(o4, v.scale(robot.d5, frame4[2]))


def wrist_of_flange(robot: Robot, z7: v.Vec, p7: v.Vec) -> v.Vec:
    """r5 = p7 - d7 z7 (eq. 5), from the paper's flange axis and origin; linear, so it maps a
    flange velocity `(ż7, ṗ7)` onto ṙ5 too."""
    return v.sub(p7, v.scale(robot.d7, z7))


def shoulder_to(robot: Robot, p: v.Vec) -> v.Vec:
    """`p - r2`: from the shoulder r2 = (0, 0, d1) of the paper's frame to `p`."""
    return (p[0], p[1], p[2] - robot.d1)


# --- the Jacobian (eqs. 14, 15) ---------------------------------------------------------------


def joint_axes(chain: list, n: int) -> list[tuple[v.Vec, v.Vec]]:
    """`(z_{k-1}, O_{k-1})` for joints k = 1..n: joint k turns about the z axis of DH frame
    k - 1 through its origin (frame 0 is the paper's base frame)."""
    return [(E_Z, ORIGIN)] + [(f[2], o) for f, o in chain[: n - 1]]


def jacobian_columns(axes: list, p: v.Vec, sign=None, angular: bool = True) -> list[tuple]:
    """The geometric Jacobian's columns at the point `p` for revolute joints with `axes`
    (`joint_axes`): `s_k [z × (p - O); z]`, `s_k = sign[..., k]` (`d theta_k / d q_k`, robot
    convention) or 1 where `sign` is None (paper convention, or axes already signed). Without
    `angular`, only the linear part (3-vectors: J5's columns for `p = r5` and four joints)."""
    cols = []
    for k, (z, o) in enumerate(axes):
        linear, axis = v.cross(z, v.sub(p, o)), z
        if sign is not None:
            linear, axis = v.scale(sign[..., k], linear), v.scale(sign[..., k], z)
        cols.append((*linear, *axis) if angular else linear)
    return cols


class UpperArm(NamedTuple):
    """What joints 1-4 give (paper frame): the wrist centre, J5's columns (robot convention),
    frame 4 (columns and origin) and the signed joint axes `sign_k z_{k-1}`, whose combination
    `ω4 = Σ_k sign_k z_{k-1} q̇_k` is the angular velocity of frame 4."""

    r5: v.Vec
    cols: tuple
    frame4: v.Frame
    o4: v.Vec
    axes: tuple


def upper_arm(robot: Robot, qp) -> UpperArm:
    """`UpperArm` of the joints `qp = (q1, .., q4)` (four arrays, robot convention)."""
    chain = paper_chain(robot, dh_angles(robot, qp), 4)
    frame4, o4 = chain[3]
    r5 = wrist_center(robot, frame4, o4)
    axes = joint_axes(chain, 4)
    signed = [(v.scale(robot.sign[..., k], z), o) for k, (z, o) in enumerate(axes)]
    cols = tuple(jacobian_columns(signed, r5, angular=False))
    return UpperArm(r5, cols, frame4, o4, tuple(z for z, _ in signed))


# --- the paper's frame and the world's ----------------------------------------------------------


def apply_base(robot: Robot, frame: v.Frame, origin: v.Vec) -> tuple[v.Frame, v.Vec]:
    """`base · (frame, origin)`: a frame of the paper's chain in the world."""
    base = v.frame_of_matrix(robot.base)
    return v.frame_mul(base, frame), world_point(robot, origin)


def world_point(robot: Robot, p: v.Vec) -> v.Vec:
    """A point of the paper's frame in the world frame (`base · p`)."""
    base = v.frame_of_matrix(robot.base)
    return v.add(v.frame_vec(base, p), v.unstack(robot.base[..., :3, 3]))


def apply_tool(robot: Robot, frame: v.Frame, origin: v.Vec) -> tuple[v.Frame, v.Vec]:
    """`(frame, origin) · tool`: the tool frame on a flange frame."""
    tool = v.frame_of_matrix(robot.tool)
    p_tool = v.unstack(robot.tool[..., :3, 3])
    return v.frame_mul(frame, tool), v.add(v.frame_vec(frame, p_tool), origin)


def wrap(x, center=0.0):
    """`x` wrapped into `(center - π, center + π]` (to rounding at the ends: the number of turns is
    read with a multiplication by 1 / 2π, which vectorises, not a division)."""
    return x - 2 * PI * jnp.ceil((x - center - PI) * (0.5 / PI))


def wrap_near(x, ref):
    """`x + 2πn` nearest to `ref`."""
    return x - 2 * np.pi * jnp.round((x - ref) / (2 * np.pi))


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
    identity is used instead) or not a rigid transform within `tolerances(dtype).orthonormal`."""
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
    rigid = (worst <= _math.tolerances(T.dtype).orthonormal) & (v.dot(x, v.cross(y, z)) > 0)
    p = (entries[0][3], entries[1][3], entries[2][3])
    return (x, y, z), p, ~(finite & rigid)


def remove_base_tool(robot: Robot, rot: v.Frame, p: v.Vec) -> tuple[v.Frame, v.Vec]:
    """`base⁻¹ · T · tool⁻¹`: the pose of frame 7 of the paper's chain."""
    (base, p_base), (tool, p_tool) = v.pose_of_matrix(robot.base), v.pose_of_matrix(robot.tool)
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
    d3, d5 = robot.d3, robot.d5
    # Wrist centre (eq. 5) and the shoulder-wrist line.
    u = shoulder_to(robot, wrist_of_flange(robot, z7, p7))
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
