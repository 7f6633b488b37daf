"""MJCF (MuJoCo) files: a robot's chain read with the `mujoco` bindings (the `mjcf` extra), and
written.

The model is parsed into an `MjSpec`, its mesh, texture, height-field and skin files are left out
(mesh geoms become small spheres: kinematics only, so a file whose asset files are absent loads),
and it is compiled; MuJoCo's own forward kinematics at qpos = 0 gives the joints' world axes and
anchors and the tip's pose. Ranges come in radians whatever `<compiler angle>` says.
"""

from __future__ import annotations

import numpy as np

from ._chain import Chain, default_tip, quaternion
from ._urdf import open_source

__all__ = ["compile_model", "mjcf_text", "read_mjcf"]


def compile_model(source):
    """`(mujoco, MjModel, where)` of an MJCF path or text, compiled without its asset files."""
    text, path, mujoco = open_source(source, "MJCF", "mjcf", "mujoco")
    where = f"MJCF {path}" if path else "MJCF text"
    try:
        if path is None:
            spec = mujoco.MjSpec.from_string(text)
        else:
            spec = mujoco.MjSpec.from_file(str(path))
        for kind in ("meshes", "textures", "hfields", "skins"):
            for item in list(getattr(spec, kind, ())):
                spec.delete(item)
        for geom in spec.geoms:
            if geom.type in (mujoco.mjtGeom.mjGEOM_MESH, mujoco.mjtGeom.mjGEOM_HFIELD) or (
                geom.meshname
            ):
                geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
                geom.size = [0.01, 0.0, 0.0]
                geom.meshname = ""
                geom.hfieldname = ""
        for material in spec.materials:
            material.textures = [""] * len(material.textures)
        model = spec.compile()
    except Exception as err:  # mujoco: parse and compile errors
        raise ValueError(f"{where}: cannot be read ({' '.join(str(err).split())}).") from None
    return mujoco, model, where


def read_mjcf(source, tip: str | None = None):
    """`(Chain, model name)` of an MJCF, from the world to `tip`: a site or a body (default:
    `_chain.default_tip` over the bodies)."""
    mujoco, model, where = compile_model(source)
    obj = mujoco.mjtObj

    def name(kind, i: int) -> str:
        return mujoco.mj_id2name(model, kind, i) or f"#{i}"

    bodies = [name(obj.mjOBJ_BODY, b) for b in range(model.nbody)]
    children: dict = {}
    for b in range(1, model.nbody):
        children.setdefault(bodies[model.body_parentid[b]], []).append(
            (bodies[b], int(model.body_jntnum[b]))
        )
    site = -1
    if tip is None:
        tip = default_tip(bodies[0], children)
    else:
        site = mujoco.mj_name2id(model, obj.mjOBJ_SITE, tip)
        if site < 0 and tip not in bodies:
            sites = [name(obj.mjOBJ_SITE, s) for s in range(model.nsite)]
            raise ValueError(
                f"{where}: no site or body {tip!r}; sites: {', '.join(sites) or 'none'};"
                f" bodies: {', '.join(bodies[1:])}."
            )
    body = int(model.site_bodyid[site]) if site >= 0 else bodies.index(tip)
    path = []
    while body > 0:
        path.append(body)
        body = int(model.body_parentid[body])
    joints = [
        j
        for b in reversed(path)
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b])
    ]
    kinds = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}
    for j in joints:
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ValueError(
                f"{where}: joint {name(obj.mjOBJ_JOINT, j)!r} is a"
                f" {kinds.get(int(model.jnt_type[j]), 'other')} joint; cobot-ik needs seven"
                " hinge joints on a fixed base."
            )
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    data.qpos[[model.jnt_qposadr[j] for j in joints]] = 0.0
    mujoco.mj_kinematics(model, data)
    T = np.eye(4)
    if site >= 0:
        T[:3, :3], T[:3, 3] = data.site_xmat[site].reshape(3, 3), data.site_xpos[site]
    else:
        b = bodies.index(tip)
        T[:3, :3], T[:3, 3] = data.xmat[b].reshape(3, 3), data.xpos[b]
    ranges = [_range(model, j, name(obj.mjOBJ_JOINT, j), where) for j in joints]
    chain = Chain(
        names=tuple(name(obj.mjOBJ_JOINT, j) for j in joints),
        axes=np.array([data.xaxis[j] for j in joints], dtype=np.float64).reshape(-1, 3),
        anchors=np.array([data.xanchor[j] for j in joints], dtype=np.float64).reshape(-1, 3),
        tip=T,
        q_min=np.array([low for low, _ in ranges], dtype=np.float64),
        q_max=np.array([high for _, high in ranges], dtype=np.float64),
        qd_max=np.full(len(joints), np.inf),  # MJCF has no joint speed limits
        base="world",
        tip_name=tip,
    )
    # (the names buffer starts with the model's name: MuJoCo's "MuJoCo Model" where none given)
    return chain, bytes(model.names).split(b"\0", 1)[0].decode() or "mjcf"


def _range(model, j: int, name: str, where: str) -> tuple[float, float]:
    """Joint `j`'s limits (rad): its range where limited, else ±π. A range given but unusable
    (lower ≥ upper, or not a number) is refused: MuJoCo's compiler refuses it where the joint is
    `limited="true"`, but under `autolimits` it leaves the joint unlimited without a word, which
    is seldom what the file meant."""
    low, high = (float(x) for x in model.jnt_range[j])
    if model.jnt_limited[j]:
        return low, high
    if (low, high) != (0.0, 0.0) and not low < high:
        raise ValueError(
            f'{where}: joint {name!r} has range="{low:g} {high:g}"; lower must be below upper'
            " (MuJoCo leaves such a joint unlimited under autolimits; give no range for an"
            " unlimited joint)."
        )
    return -np.pi, np.pi


def _frame(T: np.ndarray) -> str:
    pos = " ".join(repr(float(x)) for x in T[:3, 3])
    return f'pos="{pos}" quat="{" ".join(repr(float(x)) for x in quaternion(T[:3, :3]))}"'


def mjcf_text(origins, axes, q_min, q_max, name: str = "robot") -> str:
    """An MJCF of `n` hinge joints, as `_urdf.urdf_text` takes them: bodies `link_1` ..
    `link_n` (joint `joint_k` at the origin of body `link_k`), the tip the site `tool` of
    `link_n`. A small inertia per body, no geometry: kinematics only."""
    n = len(axes)
    lines = [f'<mujoco model="{name}">', '  <compiler angle="radian"/>', "  <worldbody>"]
    for k in range(n):
        pad = "  " * (k + 2)
        axis = " ".join(repr(float(a)) for a in axes[k])
        lines += [
            f'{pad}<body name="link_{k + 1}" {_frame(origins[k])}>',
            f'{pad}  <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>',
            f'{pad}  <joint name="joint_{k + 1}" type="hinge" axis="{axis}" limited="true"'
            f' range="{float(q_min[k])!r} {float(q_max[k])!r}"/>',
        ]
    lines.append(f'{"  " * (n + 2)}<site name="tool" {_frame(origins[n])}/>')
    lines += [f"{'  ' * (k + 2)}</body>" for k in reversed(range(n))]
    lines += ["  </worldbody>", "</mujoco>"]
    return "\n".join(lines) + "\n"
