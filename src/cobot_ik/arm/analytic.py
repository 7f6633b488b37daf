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

import jax
import jax.numpy as jnp
import numpy as np

from ..core import _math
from ..core import _vec as v
from ..core._batch import aligned_call, map_in_chunks
from ..core._programs import program
from . import _checks
from ._srs import (
    BRANCH_SHIFT,
    BRANCH_SIGN,
    dh_angles,
    elbow_circle,
    paper_chain,
    pose_entries,
    remove_base_tool,
    shoulder_sines,
    shoulder_to,
    swivel_reference,
    wrap,
    wrist_center,
    wrist_dots,
    wrist_sines,
)
from .robot import Robot, batch_shape
from .status import FAILURE, IKSolution, Status

__all__ = ["branch_of", "ik", "ik_all", "swivel_of"]


def _solve_branch0(robot: Robot, T: jax.Array, swivel: jax.Array):
    """DH angles of branch 0 (`(t1, ..., t7)`, each in [-π, π]) and the status flags.

    Written on the pose entries as elementwise expressions, in three stages separated by
    `materialize` (each stage's results are stored once instead of recomputed by every loop
    that needs them).
    """
    dtype = T.dtype
    tol = _math.tolerances(dtype)
    tiny, singular, reach_tol = tol.tiny, tol.singular, tol.reach
    tiny_len = tiny * (robot.d3 + robot.d5)

    # Stage 1: the pose of the paper's flange, checked.
    rot, p, invalid = pose_entries(T)
    finite_sw = jnp.abs(swivel) <= _math.ANGLE_RANGE  # (False for NaN and inf too)
    invalid = invalid | ~finite_sw
    s_sw, c_sw = _math.sincos(jnp.where(finite_sw, swivel, 0))
    rot, p7 = remove_base_tool(robot, rot, p)
    rot, p7, c_sw, s_sw, invalid = v.materialize((rot, p7, c_sw, s_sw, invalid))
    z7 = rot[2]

    # Stage 2: the elbow.
    x = elbow_circle(robot, z7, p7, tiny_len)
    c4, s4 = x.c4, x.s4
    z2, d = x.elbow_vectors(c_sw, s_sw)

    flags = (
        jnp.where(x.c4_raw > 1 + reach_tol, int(Status.UNREACHABLE_FAR), 0)
        | jnp.where(x.c4_raw < -1 - reach_tol, int(Status.UNREACHABLE_NEAR), 0)
        | jnp.where(x.rho <= singular * x.length, int(Status.SHOULDER_SINGULAR), 0)
        | jnp.where(s4 < 16 * singular, int(Status.ELBOW_SINGULAR), 0)
        | jnp.where(invalid, int(Status.INVALID_INPUT), 0)
    )
    z2, d, c4, s4, flags = v.materialize((z2, d, c4, s4, flags))

    # Stage 3: shoulder, q3 and the wrist.
    (c1, s1), (c2, s2), (c3, s3), (x2, y2, z2) = shoulder_sines(z2, d, tiny)
    x3, y3, z3 = v.lincomb(c3, x2, s3, y2), v.scale(-1, z2), v.lincomb(c3, y2, -s3, x2)
    x4, y4, z4 = v.lincomb(c4, x3, s4, y3), z3, v.lincomb(s4, x3, -c4, y3)

    (c5, s5), (c6, s6), (c7, s7) = wrist_sines(wrist_dots((x4, y4, z4), rot), tiny)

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


def _to_robot(robot: Robot, theta0, flags, sign, shift) -> IKSolution:
    """Branch 0's DH angles `theta0 (..., 7)` carried to the branches given by the rows `sign`,
    `shift` (broadcast against `theta0`), mapped to the robot's q (wrapped about the middle of
    the limits), with the limit test."""
    limit_tol = _math.tolerances(theta0.dtype).limit
    mid = 0.5 * (robot.q_min + robot.q_max)
    q = wrap(robot.sign * (sign * theta0 + shift - robot.offset), mid)
    inside = jnp.all((q >= robot.q_min - limit_tol) & (q <= robot.q_max + limit_tol), axis=-1)
    status = flags | jnp.where(inside, 0, int(Status.OUTSIDE_LIMITS)).astype(jnp.int32)
    return IKSolution(q=q, ok=(status & int(FAILURE)) == 0, status=status)


def _branch0(robot: Robot, T: jax.Array, swivel: jax.Array):
    robot = robot.astype(T.dtype)
    angles, flags = _solve_branch0(robot, T, swivel)
    return robot, jnp.stack(jnp.broadcast_arrays(*angles), axis=-1), flags


def ik_one_branch(robot: Robot, T, swivel, branch) -> IKSolution:
    robot, theta0, flags = _branch0(robot, T, swivel)
    # (A traced branch outside 0..7 would index the tables clamped: flagged instead.)
    flags = flags | jnp.where((branch < 0) | (branch > 7), int(Status.INVALID_INPUT), 0)
    sign = jnp.asarray(BRANCH_SIGN, T.dtype)[branch]
    shift = jnp.asarray(BRANCH_SHIFT, T.dtype)[branch]
    return _to_robot(robot, theta0, flags, sign, shift)


def _ik_eight_branches(robot: Robot, T, swivel) -> IKSolution:
    robot, theta0, flags = _branch0(robot, T, swivel)
    sign, shift = jnp.asarray(BRANCH_SIGN, T.dtype), jnp.asarray(BRANCH_SHIFT, T.dtype)
    return _to_robot(robot, theta0[..., None, :], flags[..., None], sign, shift)


@program
def _ik(robot: Robot, T: jax.Array, swivel: jax.Array, branch: jax.Array) -> IKSolution:
    fn = functools.partial(ik_one_branch, robot)
    if batch_shape(robot):  # a batch of robots (not through vmap): as it is
        return fn(T, swivel, branch)
    return map_in_chunks(fn, (T, swivel, branch), (2, 0, 0))


@program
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
        if swivel.ndim:  # (a scalar broadcasts with any batch)
            np.broadcast_shapes(T.shape[:-2], swivel.shape)
    except ValueError as err:
        raise ValueError(
            f"swivel of shape {swivel.shape} does not broadcast with the poses' batch shape"
            f" {T.shape[:-2]}."
        ) from err
    return T, swivel


def _raise_if_invalid(sol: IKSolution, T: jax.Array, swivel: jax.Array) -> IKSolution:
    """Outside `jit`, turn an INVALID_INPUT flag into a `ValueError` that says what is wrong."""
    _checks.explain_flagged(sol.status, T, ((swivel, "swivel"),), bound=_math.ANGLE_RANGE)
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


@program
def _swivel_of(robot: Robot, q: jax.Array) -> jax.Array:
    robot = robot.astype(q.dtype)
    tiny_len = _math.tolerances(q.dtype).tiny * (robot.d3 + robot.d5)
    chain = paper_chain(robot, dh_angles(robot, q), 4)
    z2 = chain[1][0][2]  # (r3 - r2) / d3
    u = shoulder_to(robot, wrist_center(robot, *chain[3]))  # r5 - r2
    n2, _ = v.normalize_or(u, (0.0, 0.0, 1.0), tiny_len)
    n1, m, _ = swivel_reference(u, n2, tiny_len)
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


@program
def _branch_of(robot: Robot, q: jax.Array) -> jax.Array:
    t = wrap(dh_angles(robot.astype(q.dtype), q))
    neg = (t < 0).astype(jnp.int32)
    return 4 * neg[..., 1] + 2 * neg[..., 3] + neg[..., 5]


def branch_of(robot: Robot, q) -> jax.Array:
    """Branch index `4 [t2 < 0] + 2 [t4 < 0] + [t6 < 0]` of a configuration, `(...)` int32.

    Args:
        robot: the arm.
        q: `(..., 7)` joint angles, rad, robot convention (`t = theta_dh` wrapped to (-π, π]).
    """
    return _branch_of(robot, _checks.joints(q))
