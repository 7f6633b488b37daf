"""A URDF of a `cobot_ik.Robot`, for the peer libraries that read one (TRAC-IK,
pytorch-kinematics); NumPy only.

The chain is the paper's DH table (`cobot_ik.robot`): joint k is revolute about `sign_k · z` of
its frame, and its fixed origin carries the constant part of the DH step before it, so that

    T(q) = base · Π_k [Rz(sign_k q_k + offset_k) · Tz(d_k) · Rx(alpha_k)] · tool

equals `ck.fk(robot, q)`. Links are `base_link`, `link_1` .. `link_7` and `tool` (the flange
with the robot's tool transform), joints `joint_1` .. `joint_7` (limits from `q_min`, `q_max`)
and the fixed `tool_joint`. No inertias or geometry: kinematics only.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ALPHA", "joint_origins", "robot_urdf", "rpy"]

ALPHA = np.array([np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, 0.0])
"""alpha_i of the paper's DH table (Table 1), rad; a_i = 0 and d = (d1, 0, d3, 0, d5, 0, d7)."""


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def _tz(d: float) -> np.ndarray:
    out = np.eye(4)
    out[2, 3] = d
    return out


def joint_origins(robot) -> tuple[np.ndarray, np.ndarray]:
    """The fixed parts of the chain: `(origins (8, 4, 4), axes (7, 3))`.

    `origins[k]` (k = 0..6) is the origin of joint k + 1 in its parent link's frame,
    `origins[7]` the tool frame in link 7's; joint k + 1 turns about `axes[k]` (`±z`) of its
    own frame. `T(q) = Π_k origins[k] · Rot(axes[k], q_k) · origins[7]`.
    """
    d = np.array([robot.d1, 0.0, robot.d3, 0.0, robot.d5, 0.0, robot.d7], dtype=np.float64)
    sign = np.asarray(robot.sign, dtype=np.float64)
    offset = np.asarray(robot.offset, dtype=np.float64)
    steps = [_tz(d[k]) @ _rx(ALPHA[k]) for k in range(7)]  # DH step k after its Rz
    origins = [np.asarray(robot.base, dtype=np.float64) @ _rz(offset[0])]
    origins += [steps[k - 1] @ _rz(offset[k]) for k in range(1, 7)]
    origins.append(steps[6] @ np.asarray(robot.tool, dtype=np.float64))
    axes = np.zeros((7, 3))
    axes[:, 2] = sign
    return np.stack(origins), axes


def rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw of a rotation matrix: `R = Rz(yaw) · Ry(pitch) · Rx(roll)`."""
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    if np.hypot(R[0, 0], R[1, 0]) > 1e-12:
        return (
            float(np.arctan2(R[2, 1], R[2, 2])),
            float(pitch),
            float(np.arctan2(R[1, 0], R[0, 0])),
        )
    return float(np.arctan2(-R[1, 2], R[1, 1])), float(pitch), 0.0  # gimbal lock: yaw := 0


def _origin(T: np.ndarray) -> str:
    xyz = " ".join(repr(float(x)) for x in T[:3, 3])
    return f'<origin xyz="{xyz}" rpy="{" ".join(repr(a) for a in rpy(T[:3, :3]))}"/>'


def robot_urdf(robot) -> str:
    """The URDF text of `robot` (a `cobot_ik.Robot` with concrete leaves, no batch axes)."""
    origins, axes = joint_origins(robot)
    q_min = np.asarray(robot.q_min, dtype=np.float64)
    q_max = np.asarray(robot.q_max, dtype=np.float64)
    links = ["base_link", *(f"link_{k}" for k in range(1, 8)), "tool"]
    lines = [f'<?xml version="1.0"?>\n<robot name="{robot.name}">']
    lines += [f'  <link name="{name}"/>' for name in links]
    for k in range(7):
        axis = " ".join(repr(float(a)) for a in axes[k])
        lines += [
            f'  <joint name="joint_{k + 1}" type="revolute">',
            f'    <parent link="{links[k]}"/>',
            f'    <child link="{links[k + 1]}"/>',
            f"    {_origin(origins[k])}",
            f'    <axis xyz="{axis}"/>',
            f'    <limit lower="{float(q_min[k])!r}" upper="{float(q_max[k])!r}"'
            ' effort="100.0" velocity="1.0"/>',
            "  </joint>",
        ]
    lines += [
        '  <joint name="tool_joint" type="fixed">',
        '    <parent link="link_7"/>',
        '    <child link="tool"/>',
        f"    {_origin(origins[7])}",
        "  </joint>",
        "</robot>",
    ]
    return "\n".join(lines) + "\n"
