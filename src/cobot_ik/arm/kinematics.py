"""Forward kinematics of the paper's DH chain (eqs. 1-4), the wrist centre and its Jacobian J5,
and the geometric Jacobian of the tool.

All functions take any leading batch axes and the dtype of their input (float32 or float64).
Poses are `(..., 4, 4)` homogeneous transforms in metres, joint angles `(..., 7)` in radians in
the robot's own convention (see `Robot`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..core import _vec as v
from ..core._programs import program
from . import _checks
from . import _srs as srs
from .robot import Robot

__all__ = [
    "dh_angles",
    "fk",
    "jacobian",
    "link_frames",
    "manipulability",
    "wrist_center",
    "wrist_jacobian",
]


def dh_angles(robot: Robot, q: jax.Array) -> jax.Array:
    """The paper's DH angles `theta_dh = sign * q + offset`, shape `(..., n)` for `q (..., n)`.

    `n` may be 7, or 4 (the first four joints, as for `wrist_center`).
    """
    return srs.dh_angles(robot, q)


@program
def _fk(robot: Robot, q: jax.Array) -> jax.Array:
    # Not split by _batch.map_in_chunks: one fusion already, and chunking it was 3x slower.
    robot = robot.astype(q.dtype)
    frame, origin = srs.paper_chain(robot, srs.dh_angles(robot, q), 7)[-1]
    frame, origin = srs.apply_tool(robot, frame, origin)
    return v.pose_matrix(*srs.apply_base(robot, frame, origin))


def fk(robot: Robot, q) -> jax.Array:
    """End-effector pose `T = base · T_7^0(theta_dh) · tool` (eqs. 1-2).

    Args:
        robot: the arm.
        q: joint angles, shape `(..., 7)`, rad, robot convention.

    Returns:
        `(..., 4, 4)` homogeneous transform of the tool frame in the world (base) frame, metres.
    """
    return _fk(robot, _checks.joints(q))


@program
def _link_frames(robot: Robot, q: jax.Array) -> jax.Array:
    robot = robot.astype(q.dtype)
    chain = srs.paper_chain(robot, srs.dh_angles(robot, q), 7)
    frames = [v.pose_matrix(*srs.apply_base(robot, f, o)) for f, o in chain]
    return jnp.stack(frames, axis=-3)


def link_frames(robot: Robot, q) -> jax.Array:
    """All seven DH link frames `base · T_k^0`, k = 1..7 (eq. 2), without the tool.

    Args:
        robot: the arm.
        q: joint angles, shape `(..., 7)`, rad.

    Returns:
        `(..., 7, 4, 4)`; entry `k - 1` is frame k. Origins: O1 = O2 the shoulder, O3 = O4 the
        elbow, O5 = O6 the wrist centre, O7 the flange. `link_frames(...)[..., 6, :, :]` equals
        `fk` when `robot.tool` is the identity.
    """
    return _link_frames(robot, _checks.joints(q))


@program
def _jacobian(robot: Robot, q: jax.Array) -> jax.Array:
    robot = robot.astype(q.dtype)
    chain = srs.paper_chain(robot, srs.dh_angles(robot, q), 7)
    _, p = srs.apply_tool(robot, *chain[-1])  # the tool origin, paper frame
    base = v.frame_of_matrix(robot.base)
    cols = [  # the paper frame's columns, rotated into the world's
        (*v.frame_vec(base, c[:3]), *v.frame_vec(base, c[3:]))
        for c in srs.jacobian_columns(srs.joint_axes(chain, 7), p, robot.sign)
    ]
    flat = jnp.broadcast_arrays(*[col[r] for r in range(6) for col in cols])
    return jnp.stack(flat, axis=-1).reshape((*flat[0].shape, 6, 7))


def jacobian(robot: Robot, q) -> jax.Array:
    """Geometric Jacobian of the tool frame in the world (base) frame.

    Column k (joint k = 1..7) is `sign_k [z_{k-1} × (p - O_{k-1}); z_{k-1}]`, with `z_{k-1}`,
    `O_{k-1}` the axis and origin of DH frame k - 1 (`base · T_{k-1}^0`, frame 0 the base) and
    `p` the tool origin (`fk(robot, q)[..., :3, 3]`); `sign_k` because
    `theta_dh = sign * q + offset`.

    Args:
        robot: the arm.
        q: joint angles, shape `(..., 7)`, rad, robot convention.

    Returns:
        `(..., 6, 7)`: rows 0-2 the linear velocity of the tool origin (m/rad), rows 3-5 the
        angular velocity (rad/rad), both in the world frame, per unit joint rate.
    """
    return _jacobian(robot, _checks.joints(q))


@program
def _wrist_center(robot: Robot, qp: jax.Array) -> jax.Array:
    robot = robot.astype(qp.dtype)
    r5 = srs.wrist_center(robot, *srs.paper_chain(robot, srs.dh_angles(robot, qp), 4)[-1])
    return v.stack(srs.world_point(robot, r5))


def wrist_center(robot: Robot, qp) -> jax.Array:
    """Wrist centre O5 = O6 (eq. 4) in the world (base) frame.

    Args:
        robot: the arm.
        qp: the first four joint angles `q1..q4`, shape `(..., 4)`, rad (O5 depends on no other).

    Returns:
        `(..., 3)` position, metres.
    """
    return _wrist_center(robot, _checks.joints(qp, "qp", 4))


@program
def _wrist_jacobian(robot: Robot, qp: jax.Array) -> jax.Array:
    single = jax.jacfwd(lambda x: _wrist_center(robot, x))
    return jnp.vectorize(single, signature="(n)->(m,n)")(qp)


def wrist_jacobian(robot: Robot, qp) -> jax.Array:
    """J5 = ∂r5/∂q_p (eq. 15), by `jax.jacfwd` of `wrist_center`.

    Args:
        robot: the arm.
        qp: `q1..q4`, shape `(..., 4)`, rad.

    Returns:
        `(..., 3, 4)`, metres per radian, in the world (base) frame.
    """
    return _wrist_jacobian(robot, _checks.joints(qp, "qp", 4))


@program
def _manipulability(robot: Robot, qp: jax.Array) -> jax.Array:
    j5 = _wrist_jacobian(robot, qp)
    gram = j5 @ jnp.swapaxes(j5, -1, -2)
    return v.safe_sqrt(jnp.linalg.det(gram))


def manipulability(robot: Robot, qp) -> jax.Array:
    """Manipulability of the wrist centre `w = sqrt(det(J5 J5ᵀ))` (the measure of eq. 19).

    Args:
        robot: the arm.
        qp: `q1..q4`, shape `(..., 4)`, rad.

    Returns:
        `(...)`, m³ per rad^(3/2); 0 at the shoulder and elbow singularities.
    """
    return _manipulability(robot, _checks.joints(qp, "qp", 4))
