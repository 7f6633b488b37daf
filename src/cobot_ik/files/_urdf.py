"""URDF files: a robot's chain read with `yourdfpy` (the `urdf` extra), and written.

Only the kinematics is read: joint origins, axes, types and limits, from the base link to the tip
link; meshes and inertias are never opened, so a file whose mesh files are absent loads.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from ._chain import Chain, default_tip

__all__ = ["open_source", "read_urdf", "urdf_text"]


def open_source(source, kind: str, extra: str, module: str):
    """`(text or None, path or None, module)`: `source` is a file's text when it is a `str`
    that starts with `<`, else a path; `module` (the parser) imported, or an `ImportError`
    that says which extra installs it."""
    try:
        parser = __import__(module)
    except ImportError as err:
        raise ImportError(
            f"reading {kind} files needs the {module} package: pip install 'cobot-ik[{extra}]'"
        ) from err
    if isinstance(source, str) and not source.strip():
        raise ValueError(f"the {kind} source is empty: give a file's path or its text.")
    if isinstance(source, str) and source.lstrip().startswith("<"):
        return source, None, parser
    if not isinstance(source, str | os.PathLike):
        raise TypeError(f"source must be a path or the {kind} text, got {type(source).__name__}.")
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(f"{kind} file {path}: no such file.")
    return None, path, parser


def read_urdf(source, tip_link: str | None = None, base_link: str | None = None):
    """`(Chain, robot name)` of a URDF, from `base_link` (default: the root) to `tip_link`
    (default: `_chain.default_tip`)."""
    text, path, yourdfpy = open_source(source, "URDF", "urdf", "yourdfpy")
    where = f"URDF {path}" if path else "URDF text"
    try:
        urdf = yourdfpy.URDF.load(
            io.BytesIO(text.encode()) if text is not None else str(path),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except Exception as err:  # lxml, yourdfpy: syntax and schema errors
        raise ValueError(f"{where}: cannot be read ({' '.join(str(err).split())}).") from None
    joints = urdf.robot.joints
    parent_joint = {j.child: j for j in joints}
    if len(parent_joint) < len(joints):  # (then it is no tree: a walk up might not end)
        twice = sorted({j.child for j in joints if parent_joint[j.child] is not j})
        raise ValueError(f"{where}: link(s) {', '.join(twice)} are the child of two joints.")
    children: dict = {}
    for j in joints:
        children.setdefault(j.parent, []).append((j.child, int(j.type != "fixed")))
    links = [link.name for link in urdf.robot.links]
    roots = [name for name in links if name not in parent_joint]
    base = base_link if base_link is not None else (roots[0] if len(roots) == 1 else None)
    if base is None:
        raise ValueError(
            f"{where}: has {len(roots)} root links ({', '.join(roots)}); give base_link."
        )
    for name, what in ((base, "base_link"), (tip_link, "tip_link")):
        if name is not None and name not in links:
            raise ValueError(f"{where}: no link {name!r} ({what}); links: {', '.join(links)}.")
    tip = tip_link if tip_link is not None else default_tip(base, children)
    path_joints, link = [], tip
    while link != base:
        if link not in parent_joint:
            raise ValueError(f"{where}: link {tip!r} is not below the base link {base!r}.")
        path_joints.append(parent_joint[link])
        link = parent_joint[link].parent
    T = np.eye(4)
    names, axes, anchors, q_min, q_max, qd_max = [], [], [], [], [], []
    for j in reversed(path_joints):
        T = T @ (np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=np.float64))
        if j.type == "fixed":
            continue
        if j.type not in ("revolute", "continuous"):
            raise ValueError(
                f"{where}: joint {j.name!r} is {j.type}; cobot-ik needs seven revolute joints"
                " (give base_link or tip_link to leave it out)."
            )
        if j.mimic is not None:
            raise ValueError(f"{where}: joint {j.name!r} mimics {j.mimic.joint!r}.")
        axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
        if not np.all(np.isfinite(axis)) or np.linalg.norm(axis) == 0:
            raise ValueError(f"{where}: joint {j.name!r} has no axis ({axis}).")
        lower, upper, speed = _limits(j, where)
        names.append(j.name)
        axes.append(T[:3, :3] @ (axis / np.linalg.norm(axis)))
        anchors.append(T[:3, 3].copy())
        q_min.append(lower)
        q_max.append(upper)
        qd_max.append(speed)
    chain = Chain(
        names=tuple(names),
        axes=np.reshape(axes, (-1, 3)),
        anchors=np.reshape(anchors, (-1, 3)),
        tip=T,
        q_min=np.array(q_min),
        q_max=np.array(q_max),
        qd_max=np.array(qd_max),
        base=base,
        tip_name=tip,
    )
    return chain, urdf.robot.name or (path.stem if path else "urdf")


def _limits(joint, where: str) -> tuple[float, float, float]:
    """`(lower, upper, velocity)` of a revolute or continuous joint, rad and rad/s: a
    continuous joint's and absent limits ±π, a velocity absent or 0 (the exporters'
    placeholder for none given) inf. Limits that are not numbers, infinite, or the wrong way
    round, and a negative velocity, are refused naming the joint."""
    limit = joint.limit
    bounds = []
    for key, none in (("lower", -np.pi), ("upper", np.pi)):
        value = getattr(limit, key, None) if joint.type == "revolute" else None
        value = none if value is None else float(value)
        if not np.isfinite(value):
            raise ValueError(
                f"{where}: joint {joint.name!r} has {key}={value}; a revolute joint's limits must"
                ' be finite (rad; a joint without limits is type="continuous").'
            )
        bounds.append(value)
    if bounds[0] > bounds[1]:
        raise ValueError(
            f"{where}: joint {joint.name!r} has lower={bounds[0]:g} above upper={bounds[1]:g}"
            " (rad)."
        )
    speed = getattr(limit, "velocity", None)
    speed = 0.0 if speed is None else float(speed)
    if not speed >= 0:  # (NaN too)
        raise ValueError(
            f"{where}: joint {joint.name!r} has velocity={speed:g}; it must be ≥ 0 (rad/s; 0 or"
            " none given: no limit)."
        )
    return bounds[0], bounds[1], np.inf if speed == 0 else speed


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


def urdf_text(origins, axes, q_min, q_max, qd_max, name: str = "robot") -> str:
    """A URDF of `n` revolute joints: `origins (n + 1, 4, 4)` (joint k's frame in its parent
    link's, the last the tip `tool` in link n's), `axes (n, 3)` in the joints' frames, limits
    `(n,)` rad and rad/s (an infinite speed limit is written as velocity 0, none given).
    Links `base_link`, `link_1` .. `link_n`, `tool`; joints `joint_1` .. `joint_n`,
    `tool_joint`. No inertias or geometry: kinematics only."""
    n = len(axes)
    links = ["base_link", *(f"link_{k}" for k in range(1, n + 1)), "tool"]
    lines = [f'<?xml version="1.0"?>\n<robot name="{name}">']
    lines += [f'  <link name="{link}"/>' for link in links]
    for k in range(n):
        axis = " ".join(repr(float(a)) for a in axes[k])
        speed = float(qd_max[k]) if np.isfinite(qd_max[k]) else 0.0
        lines += [
            f'  <joint name="joint_{k + 1}" type="revolute">',
            f'    <parent link="{links[k]}"/>',
            f'    <child link="{links[k + 1]}"/>',
            f"    {_origin(origins[k])}",
            f'    <axis xyz="{axis}"/>',
            f'    <limit lower="{float(q_min[k])!r}" upper="{float(q_max[k])!r}"'
            f' effort="100.0" velocity="{speed!r}"/>',
            "  </joint>",
        ]
    lines += [
        '  <joint name="tool_joint" type="fixed">',
        f'    <parent link="{links[n]}"/>',
        '    <child link="tool"/>',
        f"    {_origin(origins[n])}",
        "  </joint>",
        "</robot>",
    ]
    return "\n".join(lines) + "\n"
