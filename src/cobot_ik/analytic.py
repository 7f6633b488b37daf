"""Analytic inverse kinematics parameterised by the swivel angle (eqs. 5-13 and the wrist solve).

For a pose `T` and a swivel angle `theta`, the wrist centre `r5` (eq. 5) and the elbow `r3` on its
circle (eqs. 6-8) fix the arm; eight branches remain, by the signs of `sin q2`, `sin q4` and
`sin q6` of the paper's DH angles:

    branch = 4 * [t2 < 0] + 2 * [t4 < 0] + [t6 < 0],   t = theta_dh wrapped to (-π, π],

branch 0 being the paper's choice (+ sign in eqs. 6 and 10, sin q6 > 0). All eight share the
elbow and the wrist centre, so `swivel_of` gives the same angle for each.

Swivel angle (in the paper's chain, after removing base and tool): with `r2 = (0, 0, d1)`,
`n2 = (r5 - r2) / |r5 - r2|`, `n1 = n2 × z0 / |n2 × z0|`, the elbow is

    r3 = r2 + d3 cos(α) n2 + d3 sin(α) (cos θ n1 + sin θ (n2 × n1)),

α the angle O5-O2-O3 of the triangle shoulder-elbow-wrist.

The solve is written as elementwise expressions on the pose entries ("struct of arrays") with
cosines and sines obtained algebraically; `atan2` is called only for the seven outputs.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _checks, _math
from . import _vec as v
from ._chunk import aligned_call, map_in_chunks
from .kinematics import _paper_chain, dh_angles
from .robot import Robot, batch_shape
from .status import FAILURE, IKSolution, Status

__all__ = ["branch_of", "ik", "ik_all", "swivel_of"]

_PI = float(jnp.pi)


def _tolerances(dtype) -> tuple[float, float, float, float]:
    """(tiny, singular, reach, limit) for `dtype`: where formulas switch to their continuation,
    where a singularity is flagged (a sine below `singular`; `16 singular` for sin q4, which is
    read from cos q4 and so carries sqrt(eps) noise), the slack of the reach test on `cos q4`,
    and of the limits."""
    eps = float(jnp.finfo(dtype).eps)
    return 16 * eps, eps**0.5, 256 * eps, 64 * eps


def _wrap(x, center=0.0):
    """`x` wrapped into `(center - π, center + π]`."""
    return x - 2 * _PI * jnp.ceil((x - center - _PI) / (2 * _PI))


def _swivel_reference(u: v.Vec, n2: v.Vec, tiny_len) -> tuple[v.Vec, v.Vec, jax.Array]:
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


def _pose_entries(T: jax.Array) -> tuple[v.Frame, v.Vec, jax.Array]:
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


def _remove_base_tool(robot: Robot, rot: v.Frame, p: v.Vec) -> tuple[v.Frame, v.Vec]:
    """`base⁻¹ · T · tool⁻¹`: the pose of frame 7 of the paper's chain."""
    base, p_base = v.frame_of_matrix(robot.base), v.unstack(robot.base[..., :3, 3])
    tool, p_tool = v.frame_of_matrix(robot.tool), v.unstack(robot.tool[..., :3, 3])
    rot_t = v.frame_mul_t(rot, tool)  # R Rtᵀ
    p_flange = v.sub(v.sub(p, v.frame_vec(rot_t, p_tool)), p_base)
    return v.frame_t_mul(base, rot_t), v.frame_t_vec(base, p_flange)


def _wrist_sines(frame4: v.Frame, rot7: v.Frame, tiny):
    """`(c5, s5), (c6, s6), (c7, s7)` of branch 0's wrist (sin q6 >= 0), from the columns of
    R_4 and R_7: R_7^4 = R_4ᵀ R_7 = Rz(q5) · (α=-π/2) · Rz(q6) · (α=π/2) · Rz(q7).

    (c7, s7) are unnormalised (positive scale). At `sin q6 = 0` (within `tiny`), `q5 := 0`.
    """
    x4, y4, z4 = frame4
    x7, y7, z7 = rot7
    r13, r23, r33 = v.dot(x4, z7), v.dot(y4, z7), v.dot(z4, z7)
    r11, r12 = v.dot(x4, x7), v.dot(x4, y7)
    r21, r22 = v.dot(y4, x7), v.dot(y4, y7)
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


class _Elbow(NamedTuple):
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


def _elbow_circle(robot: Robot, z7: v.Vec, p7: v.Vec, tiny_len) -> _Elbow:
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
    n1, m, rho = _swivel_reference(u, n2, tiny_len)
    return _Elbow(n2, n1, m, c_al, s_al, c4, s4, c4_raw, rho, length)


def _solve_branch0(robot: Robot, T: jax.Array, swivel: jax.Array):
    """DH angles of branch 0 (`(t1, ..., t7)`, each in [-π, π]) and the status flags.

    Written on the pose entries as elementwise expressions, in three stages separated by
    `materialize` (each stage's results are stored once instead of recomputed by every loop
    that needs them).
    """
    dtype = T.dtype
    tiny, singular, reach_tol, _ = _tolerances(dtype)
    tiny_len = tiny * (robot.d3 + robot.d5)

    # Stage 1: the pose of the paper's flange, checked.
    rot, p, invalid = _pose_entries(T)
    finite_sw = jnp.isfinite(swivel)
    invalid = invalid | ~finite_sw
    s_sw, c_sw = _math.sincos(jnp.where(finite_sw, swivel, 0))
    rot, p7 = _remove_base_tool(robot, rot, p)
    rot, p7, c_sw, s_sw, invalid = v.materialize((rot, p7, c_sw, s_sw, invalid))
    z7 = rot[2]

    # Stage 2: the elbow.
    x = _elbow_circle(robot, z7, p7, tiny_len)
    c4, s4 = x.c4, x.s4
    e = v.lincomb(c_sw, x.n1, s_sw, x.m)
    z2 = v.lincomb(x.c_al, x.n2, x.s_al, e)
    d = v.lincomb(x.s_al, x.n2, -x.c_al, e)

    flags = (
        jnp.where(x.c4_raw > 1 + reach_tol, int(Status.UNREACHABLE_FAR), 0)
        | jnp.where(x.c4_raw < -1 - reach_tol, int(Status.UNREACHABLE_NEAR), 0)
        | jnp.where(x.rho <= singular * x.length, int(Status.SHOULDER_SINGULAR), 0)
        | jnp.where(s4 < 16 * singular, int(Status.ELBOW_SINGULAR), 0)
        | jnp.where(invalid, int(Status.INVALID_INPUT), 0)
    )
    z2, d, c4, s4, flags = v.materialize((z2, d, c4, s4, flags))

    # Stage 3: shoulder, q3 and the wrist.
    # Shoulder (eqs. 9-11): z2 = (c1 s2, s1 s2, -c2).
    c2 = -z2[2]
    (c1, s1), s2 = v.normalize_or((z2[0], z2[1]), (1.0, 0.0), tiny)
    x2 = (c1 * c2, s1 * c2, s2)
    y2 = (s1, -c1, 0.0)
    z2 = (c1 * s2, s1 * s2, -c2)

    # q3 (eq. 13, from frame 2): R_2ᵀ (r5 - r3) / d5 = (c3 s4, s3 s4, c4), and the part of
    # r5 - r3 orthogonal to z2 is |s4| d5 d, so (c3, s3) = (x2·d, y2·d) without dividing by s4.
    c3, s3 = v.dot(x2, d), v.dot(y2, d)
    x3, y3, z3 = v.lincomb(c3, x2, s3, y2), v.scale(-1, z2), v.lincomb(c3, y2, -s3, x2)
    x4, y4, z4 = v.lincomb(c4, x3, s4, y3), z3, v.lincomb(s4, x3, -c4, y3)

    (c5, s5), (c6, s6), (c7, s7) = _wrist_sines((x4, y4, z4), rot, tiny)

    angles = tuple(
        _math.atan2(s, c)
        for s, c in ((s1, c1), (s2, c2), (s3, c3), (s4, c4), (s5, c5), (s6, c6), (s7, c7))
    )
    flags = (
        flags
        | jnp.where(s6 < singular, int(Status.WRIST_SINGULAR), 0)
        | jnp.where(s2 < singular, int(Status.ELBOW_ON_AXIS), 0)
    )
    return v.materialize((angles, flags.astype(jnp.int32)))


def _branch_table() -> tuple[np.ndarray, np.ndarray]:
    """`(sign, shift)`, each `(8, 7)`: branch b's DH angles are `sign[b] * t + shift[b]`
    for branch 0's `t` (before wrapping).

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
    return sign, shift


_BRANCH_SIGN, _BRANCH_SHIFT = _branch_table()


def _to_robot(robot: Robot, theta0, flags, sign, shift) -> IKSolution:
    """Branch 0's DH angles `theta0 (..., 7)` carried to the branches given by the rows `sign`,
    `shift` (broadcast against `theta0`), mapped to the robot's q (wrapped about the middle of
    the limits), with the limit test."""
    _, _, _, limit_tol = _tolerances(theta0.dtype)
    mid = 0.5 * (robot.q_min + robot.q_max)
    q = _wrap(robot.sign * (sign * theta0 + shift - robot.offset), mid)
    inside = jnp.all((q >= robot.q_min - limit_tol) & (q <= robot.q_max + limit_tol), axis=-1)
    status = flags | jnp.where(inside, 0, int(Status.OUTSIDE_LIMITS)).astype(jnp.int32)
    return IKSolution(q=q, ok=(status & int(FAILURE)) == 0, status=status)


def _branch0(robot: Robot, T: jax.Array, swivel: jax.Array):
    robot = robot.astype(T.dtype)
    angles, flags = _solve_branch0(robot, T, swivel)
    return robot, jnp.stack(jnp.broadcast_arrays(*angles), axis=-1), flags


def _ik_one_branch(robot: Robot, T, swivel, branch) -> IKSolution:
    robot, theta0, flags = _branch0(robot, T, swivel)
    sign = jnp.asarray(_BRANCH_SIGN, T.dtype)[branch]
    shift = jnp.asarray(_BRANCH_SHIFT, T.dtype)[branch]
    return _to_robot(robot, theta0, flags, sign, shift)


def _ik_eight_branches(robot: Robot, T, swivel) -> IKSolution:
    robot, theta0, flags = _branch0(robot, T, swivel)
    sign, shift = jnp.asarray(_BRANCH_SIGN, T.dtype), jnp.asarray(_BRANCH_SHIFT, T.dtype)
    return _to_robot(robot, theta0[..., None, :], flags[..., None], sign, shift)


@jax.jit
def _ik(robot: Robot, T: jax.Array, swivel: jax.Array, branch: jax.Array) -> IKSolution:
    fn = functools.partial(_ik_one_branch, robot)
    if batch_shape(robot):  # a batch of robots (not through vmap): as it is
        return fn(T, swivel, branch)
    return map_in_chunks(fn, (T, swivel, branch), (2, 0, 0))


@jax.jit
def _ik_all(robot: Robot, T: jax.Array, swivel: jax.Array) -> IKSolution:
    # Not chunked: bound by writing the (..., 8, 7) output, chunks gained nothing here.
    fn = functools.partial(_ik_eight_branches, robot)
    if batch_shape(robot):
        return fn(T, swivel)
    return aligned_call(fn, (T, swivel), (2, 0))


def _pose_and_swivel(T, swivel):
    """Shape checks; the values are flagged in-graph and explained by `_raise_if_invalid`."""
    T = _checks.pose(T, "T")
    swivel = _checks.float_array(swivel, "swivel", T.dtype)
    try:
        jnp.broadcast_shapes(T.shape[:-2], swivel.shape)
    except ValueError as err:
        raise ValueError(
            f"swivel of shape {swivel.shape} does not broadcast with the poses' batch shape"
            f" {T.shape[:-2]}."
        ) from err
    return T, swivel


def _raise_if_invalid(sol: IKSolution, T: jax.Array, swivel: jax.Array) -> IKSolution:
    """Outside `jit`, turn an INVALID_INPUT flag into a `ValueError` that says what is wrong."""
    if _checks.is_concrete(sol.status, T, swivel):
        if np.any(np.asarray(sol.status) & int(Status.INVALID_INPUT)):
            _checks.finite(swivel, "swivel")
            _checks.pose_values(T, "T")
            raise ValueError("T must hold finite rigid transforms.")  # pragma: no cover
    return sol


def ik(robot: Robot, T, swivel, branch=0) -> IKSolution:
    """Analytic IK at a given swivel angle and branch (eqs. 5-13 and the wrist solve).

    Args:
        robot: the arm.
        T: end-effector poses, `(..., 4, 4)`, metres, in the world (base) frame.
        swivel: swivel angle θ, rad, shape broadcastable with `T.shape[:-2]`.
        branch: int in 0..7 (or an int array broadcastable with the batch), see the module doc.

    Returns:
        `IKSolution(q (..., 7), ok (...), status (...))`. Every value is finite, also for
        unreachable or singular poses, and so are the gradients with respect to `T` and
        `swivel` (exact where the solution is regular).

    Singular cases, each continued in a fixed way so that `q` reaches the pose:
        * wrist centre on the z0 axis: `n1 := -y0` (orthogonalised to `n2`);
        * elbow on the z0 axis (`sin q2 = 0`): `q1 := 0` (branch 0), `q3` takes `q1 ± q3`;
        * wrist singular (`sin q6 = 0`): `q5 := 0` (branch 0), `q7` takes `q5 ± q7`. Away
          from it `q7` is still computed from the well-conditioned `q5 ± q7`, so that `q6` and
          `q5 ± q7` are continuous in the pose and the orientation is matched exactly;
        * the elbow needs no special case: `q3` comes from the elbow plane, not from a
          division by `sin q4`, and is continuous through `q4 = 0`.

    The swivel angle itself is singular on the z0 axis: `n1` turns by π as the wrist centre
    crosses the axis, so at a fixed θ the elbow jumps to the other side (the solution on one
    side at θ continues as the one on the other at θ + π). Paths through the shoulder
    singularity are the business of the Jacobian tracker (eqs. 17-19).
    """
    T, swivel = _pose_and_swivel(T, swivel)
    return _raise_if_invalid(_ik(robot, T, swivel, _checks.branch(branch)), T, swivel)


def ik_all(robot: Robot, T, swivel) -> IKSolution:
    """All eight branches of `ik`: `q (..., 8, 7)`, `ok (..., 8)`, `status (..., 8)`.

    Entry `b` along the branch axis is `ik(robot, T, swivel, b)`.
    """
    T, swivel = _pose_and_swivel(T, swivel)
    return _raise_if_invalid(_ik_all(robot, T, swivel), T, swivel)


@jax.jit
def _swivel_of(robot: Robot, q: jax.Array) -> jax.Array:
    robot = robot.astype(q.dtype)
    tiny_len = _tolerances(q.dtype)[0] * (robot.d3 + robot.d5)
    chain = _paper_chain(robot, dh_angles(robot, q), 4)
    z2 = chain[1][0][2]  # (r3 - r2) / d3
    (_, _, z4), o4 = chain[3]
    u = v.sub(v.add(o4, v.scale(robot.d5, z4)), (0.0, 0.0, robot.d1))  # r5 - r2
    n2, _ = v.normalize_or(u, (0.0, 0.0, 1.0), tiny_len)
    n1, m, _ = _swivel_reference(u, n2, tiny_len)
    return v.safe_atan2(v.dot(z2, m), v.dot(z2, n1))


def swivel_of(robot: Robot, q) -> jax.Array:
    """Swivel angle θ of a configuration (the inverse of the parameterisation of `ik`).

    Args:
        robot: the arm.
        q: `(..., 7)` joint angles, rad (only q1..q4 matter).

    Returns:
        `(...)` θ in (-π, π], rad; 0 where the arm is stretched or folded (θ undefined).
    """
    return _swivel_of(robot, _checks.joints(q))


@jax.jit
def _branch_of(robot: Robot, q: jax.Array) -> jax.Array:
    t = _wrap(dh_angles(robot.astype(q.dtype), q))
    neg = (t < 0).astype(jnp.int32)
    return 4 * neg[..., 1] + 2 * neg[..., 3] + neg[..., 5]


def branch_of(robot: Robot, q) -> jax.Array:
    """Branch index `4 [t2 < 0] + 2 [t4 < 0] + [t6 < 0]` of a configuration, `(...)` int32.

    Args:
        robot: the arm.
        q: `(..., 7)` joint angles, rad, robot convention (`t = theta_dh` wrapped to (-π, π]).
    """
    return _branch_of(robot, _checks.joints(q))
