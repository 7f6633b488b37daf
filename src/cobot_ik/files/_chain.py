"""A serial chain of revolute joints as a robot file gives it, in NumPy (float64).

The importers (`_urdf`, `_mjcf`) read a file into a `Chain`: each joint's axis and a point of it
at the file's zero configuration, the tip frame's pose there, the limits. `_srs_fit` finds the
paper's arm in it. Forward kinematics is the product of exponentials (Brockett):

    T(q) = exp([ξ_1] q_1) · … · exp([ξ_n] q_n) · T_tip(0),

`exp([ξ] q)` the rotation by `q` about the line through `anchor` along `axis` (right-handed),
which is what a URDF `revolute` joint or an MJCF `hinge` does to everything after it. The paper's
DH chain of a `Robot` is the same kind of chain (`robot_origins`, `chain_of`), so one function
evaluates both a file and the arm read from it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "ALPHA",
    "Chain",
    "chain_fk",
    "chain_of",
    "default_tip",
    "quaternion",
    "quaternion_matrix",
    "robot_origins",
    "rotation",
]

ALPHA = np.array([np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, 0.0])
"""alpha_i of the paper's DH table (Table 1), rad; a_i = 0 and d = (d1, 0, d3, 0, d5, 0, d7)."""


class Chain(NamedTuple):
    """A chain of `n` revolute joints at the file's zero configuration, in the base frame.

    Attributes:
        names: the joints' names, base to tip.
        axes: `(n, 3)` unit axes (positive `q` turns right-handed about them).
        anchors: `(n, 3)` a point of each axis, m.
        tip: `(4, 4)` pose of the tip frame at q = 0, m.
        q_min, q_max: `(n,)` joint limits, rad.
        qd_max: `(n,)` joint speed limits, rad/s (inf where the file has none).
        base, tip_name: the names of the base and tip frames in the file.
    """

    names: tuple[str, ...]
    axes: np.ndarray
    anchors: np.ndarray
    tip: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    base: str
    tip_name: str


def rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues' rotation by `angle (...)` rad about the unit `axis (3,)`: `(..., 3, 3)`."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def quaternion(R: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0:
        w = np.sqrt(1.0 + t) / 2
        return np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w),
                         (R[1, 0] - R[0, 1]) / (4 * w)])  # fmt: skip
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k]) * 2
    q = np.empty(4)
    q[0] = (R[k, j] - R[j, k]) / s
    q[1 + i] = s / 4
    q[1 + j] = (R[j, i] + R[i, j]) / s
    q[1 + k] = (R[k, i] + R[i, k]) / s
    return q


def quaternion_matrix(wxyz) -> np.ndarray:
    """The rotation matrices `(..., 3, 3)` of unit quaternions `(..., 4)` (w, x, y, z)."""
    w, x, y, z = np.moveaxis(np.asarray(wxyz, dtype=np.float64), -1, 0)
    rows = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def chain_fk(chain: Chain, q) -> np.ndarray:
    """The tip's pose `(..., 4, 4)` at joint angles `q (..., n)` rad (product of exponentials)."""
    q = np.asarray(q, dtype=np.float64)
    out = np.broadcast_to(np.eye(4), (*q.shape[:-1], 4, 4)).copy()
    for k in range(len(chain.names)):
        R = rotation(chain.axes[k], q[..., k])
        step = np.zeros((*q.shape[:-1], 4, 4))
        step[..., :3, :3] = R
        step[..., :3, 3] = chain.anchors[k] - R @ chain.anchors[k]
        step[..., 3, 3] = 1.0
        out = out @ step
    return out @ chain.tip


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


def robot_origins(robot) -> tuple[np.ndarray, np.ndarray]:
    """The paper's chain of `robot` (concrete leaves, no batch axes) as a robot file writes it:
    `(origins (8, 4, 4), axes (7, 3))`.

    `origins[k]` (k = 0..6) is the frame of joint k + 1 in its parent link's frame, `origins[7]`
    the tool frame in link 7's; joint k + 1 turns about `axes[k]` (`sign_k · z`) of its own
    frame, so that `T(q) = Π_k origins[k] · Rot(axes[k], q_k) · origins[7]` equals
    `base · Π_k [Rz(sign_k q_k + offset_k) · Tz(d_k) · Rx(alpha_k)] · tool` (eqs. 1-2).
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


def chain_of(origins: np.ndarray, axes: np.ndarray, names=None, **limits) -> Chain:
    """The `Chain` of joint origins `(n + 1, 4, 4)` and axes `(n, 3)` in the joints' own
    frames, as `robot_origins` gives them (limits default to ±π and no speed limit)."""
    n = len(axes)
    frames = [origins[0]]
    for k in range(1, n + 1):
        frames.append(frames[-1] @ origins[k])
    world_axes = np.stack([frames[k][:3, :3] @ axes[k] for k in range(n)])
    return Chain(
        names=tuple(names or (f"joint_{k + 1}" for k in range(n))),
        axes=world_axes / np.linalg.norm(world_axes, axis=-1, keepdims=True),
        anchors=np.stack([frames[k][:3, 3] for k in range(n)]),
        tip=frames[n],
        q_min=np.asarray(limits.get("q_min", np.full(n, -np.pi)), dtype=np.float64),
        q_max=np.asarray(limits.get("q_max", np.full(n, np.pi)), dtype=np.float64),
        qd_max=np.asarray(limits.get("qd_max", np.full(n, np.inf)), dtype=np.float64),
        base="base_link",
        tip_name="tool",
    )


def default_tip(root: str, children: dict) -> str:
    """The chain's last link below `root` where a file names no tip: down the one branch that
    moves (has a joint that is not fixed below it) until seven joints move, then down single
    fixed links (a flange), stopping where the tree branches.

    `children` maps a link to its `(child, moving)` pairs, `moving` the number of joints that
    are not fixed between the two (a URDF joint: 0 or 1; an MJCF body may carry several).
    """

    def moves(link: str) -> bool:
        return any(m or moves(c) for c, m in children.get(link, ()))

    link, moving = root, 0
    while True:
        kids = children.get(link, ())
        live = [(c, m) for c, m in kids if m or moves(c)]
        if moving >= 7:
            live = [(c, m) for c, m in kids if not m] if len(kids) == 1 else []
        elif not live and len(kids) == 1:
            live = list(kids)
        if len(live) != 1:
            return link
        link, m = live[0]
        moving += m
