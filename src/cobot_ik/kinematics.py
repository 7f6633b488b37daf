"""Forward kinematics of the paper's DH chain (eqs. 1-4), the wrist centre and its Jacobian J5,
and the geometric Jacobian of the tool.

All functions take any leading batch axes and the dtype of their input (float32 or float64).
Poses are `(..., 4, 4)` homogeneous transforms in metres, joint angles `(..., 7)` in radians in
the robot's own convention (see `Robot`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from . import _checks, _math
from . import _vec as v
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

# sin(alpha_i) of Table 1 for the joints with alpha = ±π/2 (joint 7 has alpha = 0).
_SIN_ALPHA = (1.0, 1.0, -1.0, 1.0, -1.0, 1.0)
_IDENTITY: v.Frame = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))  # type: ignore[assignment]


def dh_angles(robot: Robot, q: jax.Array) -> jax.Array:
    """The paper's DH angles `theta_dh = sign * q + offset`, shape `(..., n)` for `q (..., n)`.

    `n` may be 7, or 4 (the first four joints, as for `wrist_center`).
    """
    n = q.shape[-1]
    return robot.sign[..., :n] * q + robot.offset[..., :n]


def _paper_chain(robot: Robot, theta, n: int) -> list[tuple[v.Frame, v.Vec]]:
    """Frames `T_1^0 .. T_n^0` of the paper's chain (no base, no tool) as (columns, origin).

    `theta`: DH angles, an array `(..., >= n)` or a sequence of `n` arrays.
    """
    angles = theta if isinstance(theta, list | tuple) else [theta[..., i] for i in range(n)]
    return _chain_from(robot, _IDENTITY, (0.0, 0.0, 0.0), angles[:n], 0)


def _chain_from(robot: Robot, frame: v.Frame, origin: v.Vec, angles, first: int) -> list:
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
        frame = v.dh_step(frame, c, s, _SIN_ALPHA[i]) if i < 6 else v.rz_step(frame, c, s)
        out.append((frame, origin))
    return out


def _apply_base(robot: Robot, frame: v.Frame, origin: v.Vec) -> tuple[v.Frame, v.Vec]:
    base = v.frame_of_matrix(robot.base)
    p_base = v.unstack(robot.base[..., :3, 3])
    return v.frame_mul(base, frame), v.add(v.frame_vec(base, origin), p_base)


def _apply_tool(robot: Robot, frame: v.Frame, origin: v.Vec) -> tuple[v.Frame, v.Vec]:
    tool = v.frame_of_matrix(robot.tool)
    p_tool = v.unstack(robot.tool[..., :3, 3])
    return v.frame_mul(frame, tool), v.add(v.frame_vec(frame, p_tool), origin)


@jax.jit
def _fk(robot: Robot, q: jax.Array) -> jax.Array:
    # Not split by _chunk.map_in_chunks: one fusion already, and chunking it was 3x slower.
    robot = robot.astype(q.dtype)
    frame, origin = _paper_chain(robot, dh_angles(robot, q), 7)[-1]
    frame, origin = _apply_tool(robot, frame, origin)
    return v.pose_matrix(*_apply_base(robot, frame, origin))


def fk(robot: Robot, q) -> jax.Array:
    """End-effector pose `T = base · T_7^0(theta_dh) · tool` (eqs. 1-2).

    Args:
        robot: the arm.
        q: joint angles, shape `(..., 7)`, rad, robot convention.

    Returns:
        `(..., 4, 4)` homogeneous transform of the tool frame in the world (base) frame, metres.
    """
    return _fk(robot, _checks.joints(q))


@jax.jit
def _link_frames(robot: Robot, q: jax.Array) -> jax.Array:
    robot = robot.astype(q.dtype)
    chain = _paper_chain(robot, dh_angles(robot, q), 7)
    frames = [v.pose_matrix(*_apply_base(robot, f, o)) for f, o in chain]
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


@jax.jit
def _jacobian(robot: Robot, q: jax.Array) -> jax.Array:
    robot = robot.astype(q.dtype)
    chain = _paper_chain(robot, dh_angles(robot, q), 7)
    _, p = _apply_tool(robot, *chain[-1])  # the tool origin, paper frame
    base = v.frame_of_matrix(robot.base)
    # Joint k turns about z_{k-1} through O_{k-1} (O_0 = 0, z_0 = e_z of the paper's frame 0).
    axes = [((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))] + [(f[2], o) for f, o in chain[:6]]
    cols = []
    for k, (z, o) in enumerate(axes):
        s = robot.sign[..., k]  # d theta_k / d q_k
        linear = v.frame_vec(base, v.scale(s, v.cross(z, v.sub(p, o))))
        angular = v.frame_vec(base, v.scale(s, z))
        cols.append((*linear, *angular))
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


def _wrist_center_paper(robot: Robot, theta: jax.Array) -> v.Vec:
    """O5 in the paper's base frame from `theta_dh[..., :4]` (eq. 4)."""
    frame, origin = _paper_chain(robot, theta, 4)[-1]
    return v.add(origin, v.scale(robot.d5, frame[2]))


@jax.jit
def _wrist_center(robot: Robot, qp: jax.Array) -> jax.Array:
    robot = robot.astype(qp.dtype)
    r5 = _wrist_center_paper(robot, dh_angles(robot, qp))
    base = v.frame_of_matrix(robot.base)
    return v.stack(v.add(v.frame_vec(base, r5), v.unstack(robot.base[..., :3, 3])))


def wrist_center(robot: Robot, qp) -> jax.Array:
    """Wrist centre O5 = O6 (eq. 4) in the world (base) frame.

    Args:
        robot: the arm.
        qp: the first four joint angles `q1..q4`, shape `(..., 4)`, rad (O5 depends on no other).

    Returns:
        `(..., 3)` position, metres.
    """
    return _wrist_center(robot, _checks.joints(qp, "qp", 4))


@jax.jit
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


@jax.jit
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
