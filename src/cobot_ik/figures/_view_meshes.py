"""A robot file's visual geometry in the view, posed by the file's own kinematics.

`file_meshes(server, path, tip)` reads a URDF (yourdfpy, its visual meshes through trimesh) or an
MJCF (MuJoCo, its visual geoms: meshes, boxes, spheres, cylinders, capsules) with its mesh
files, and returns a `Meshes` whose `update(q)` poses them at the robot's joint angles `q`:
the file's own joint angles (`descriptions`), set on the file's seven chain joints, the others
at their zero (URDF) or `qpos0` (MJCF). The world is the file's base link (URDF) or world body
(MJCF), as for `Robot.from_urdf` / `from_mjcf`.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import numpy as np

from ..files import _mjcf, _urdf
from ..files._chain import quaternion, rotation
from ..files._file_kind import description_kind

__all__ = ["Meshes", "file_meshes"]


class Meshes:
    """Drawn geometry of a robot file: `update(q (7,))` poses it; `pose(frame)` is the world
    pose `(4, 4)` of a URDF link or MJCF body at the last `update`; `count` the pieces drawn."""

    count: int

    def update(self, q: np.ndarray) -> None:  # pragma: no cover (an interface)
        raise NotImplementedError

    def pose(self, frame: str) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


def file_meshes(server, path, tip: str | None = None) -> Meshes:
    """The visual geometry of the URDF (`.urdf`, or `.xml` with a `<robot>` root) or MJCF
    (`.xml`) file `path` (`files._file_kind.description_kind`, as `--robot FILE` reads it), drawn
    by the viser `server` under the scene node `/file`; `tip` as for `Robot.from_urdf` /
    `from_mjcf` (it picks the seven joints). Raises `ValueError` (with the reason) where the
    file has no visual geometry or its mesh files cannot be read: the view then draws
    capsules."""
    path = Path(path)
    kind = description_kind(path)
    if kind == "urdf":
        return _UrdfMeshes(server, path, tip)
    if kind == "mjcf":
        return _MjcfMeshes(server.scene, path, tip)
    raise ValueError(f"{path}: meshes come from .urdf or .xml (URDF or MJCF) files.")


class _UrdfMeshes(Meshes):
    """Each visual mesh baked into its link's frame, drawn flat under `/file` at the link's world
    pose: the file's tree of joints walked from the root (origin · motion), in NumPy."""

    def __init__(self, server, path: Path, tip: str | None):
        import yourdfpy

        chain, _ = _urdf.read_urdf(path, tip)
        try:
            urdf = yourdfpy.URDF.load(
                str(path),
                build_scene_graph=True,
                load_meshes=True,
                build_collision_scene_graph=False,
                load_collision_meshes=False,
                filename_handler=partial(yourdfpy.filename_handler_magic, dir=path.parent),
            )
        except Exception as err:  # (yourdfpy, trimesh: files that do not read)
            raise ValueError(f"{path}: its meshes cannot be read ({err}).") from None
        geometry = urdf.scene.geometry if urdf.scene is not None else {}
        if not geometry:
            raise ValueError(f"{path}: no visual mesh could be loaded.")
        order, links = [], [urdf.base_link]  # the joints, parents before children
        while links:
            link = links.pop()
            for j in urdf.robot.joints:
                if j.parent == link:
                    order.append(j)
                    links.append(j.child)
        self._order, self._root, self._base = order, urdf.base_link, chain.base
        self._moving = dict(zip(chain.names, range(7), strict=True))
        self._meshes = []
        for i, (name, mesh) in enumerate(geometry.items()):
            link = urdf.scene.graph.transforms.parents[name]
            mesh = mesh.copy()
            mesh.apply_transform(urdf.get_transform(name, link))  # (scale and reflection too)
            self._meshes.append((link, server.scene.add_mesh_trimesh(f"/file/mesh{i}", mesh)))
        self.count = len(self._meshes)
        self._poses: dict[str, np.ndarray] = {}

    def update(self, q: np.ndarray) -> None:
        poses = {self._root: np.eye(4)}
        for j in self._order:
            T = poses[j.parent] @ (np.eye(4) if j.origin is None else np.asarray(j.origin))
            k = self._moving.get(j.name)
            if k is not None:
                axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), float)
                motion = np.eye(4)
                motion[:3, :3] = rotation(axis / np.linalg.norm(axis), np.asarray(q[k], float))
                T = T @ motion
            poses[j.child] = T
        world = np.linalg.inv(poses[self._base])
        self._poses = {link: world @ T for link, T in poses.items()}
        for link, handle in self._meshes:
            T = self._poses[link]
            handle.position, handle.wxyz = T[:3, 3], quaternion(T[:3, :3])

    def pose(self, frame: str) -> np.ndarray:
        return self._poses[frame]


class _MjcfMeshes(Meshes):
    def __init__(self, scene, path: Path, tip: str | None):
        import mujoco

        chain, _ = _mjcf.read_mjcf(path, tip)
        try:
            model = mujoco.MjModel.from_xml_path(str(path))
        except Exception as err:  # (mujoco: a mesh file absent or unreadable)
            reason = " ".join(str(err).split())
            raise ValueError(f"{path}: its meshes cannot be read ({reason}).") from None
        self._mujoco, self._model, self._data = mujoco, model, mujoco.MjData(model)
        joint = mujoco.mjtObj.mjOBJ_JOINT
        self._qpos = [model.jnt_qposadr[mujoco.mj_name2id(model, joint, n)] for n in chain.names]
        self._geoms, self._handles = [], []
        for g in range(model.ngeom):
            handles = _add_geom(scene, f"/file/geom{g}", model, g)
            if handles:
                self._geoms.append(g)
                self._handles.append(handles)
        self.count = len(self._geoms)
        if self.count == 0:
            raise ValueError(f"{path}: no visual geom (groups 0-2) to draw.")

    def update(self, q: np.ndarray) -> None:
        data = self._data
        data.qpos[:] = self._model.qpos0
        data.qpos[self._qpos] = q
        self._mujoco.mj_kinematics(self._model, data)
        for g, handles in zip(self._geoms, self._handles, strict=True):
            R = data.geom_xmat[g].reshape(3, 3)
            handles[0].position, handles[0].wxyz = data.geom_xpos[g], quaternion(R)

    def pose(self, frame: str) -> np.ndarray:
        b = self._mujoco.mj_name2id(self._model, self._mujoco.mjtObj.mjOBJ_BODY, frame)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self._data.xmat[b].reshape(3, 3), self._data.xpos[b]
        return T


def _add_geom(scene, name: str, model, g: int) -> list:
    """Viser nodes for MJCF geom `g` (the first the geom's frame, the others its children), or
    none where it is not visual: groups 0-2 (what MuJoCo's viewer shows), not transparent."""
    import mujoco

    kind = mujoco.mjtGeom
    material = model.geom_matid[g]
    rgba = model.mat_rgba[material] if material >= 0 else model.geom_rgba[g]
    if model.geom_group[g] > 2 or rgba[3] == 0:
        return []
    colour = tuple(int(c) for c in np.clip(np.round(255 * rgba[:3]), 0, 255))
    style = dict(color=colour, opacity=float(rgba[3]) if rgba[3] < 1 else None)
    size, t = model.geom_size[g], kind(int(model.geom_type[g]))
    if t == kind.mjGEOM_MESH:
        m = model.geom_dataid[g]
        start, n = model.mesh_vertadr[m], model.mesh_vertnum[m]
        f0, nf = model.mesh_faceadr[m], model.mesh_facenum[m]
        vertices, faces = model.mesh_vert[start : start + n], model.mesh_face[f0 : f0 + nf]
        return [scene.add_mesh_simple(name, vertices, faces, **style)]
    if t == kind.mjGEOM_BOX:
        return [scene.add_box(name, dimensions=2 * size, **style)]
    if t == kind.mjGEOM_SPHERE:
        return [scene.add_icosphere(name, float(size[0]), **style)]
    if t in (kind.mjGEOM_CYLINDER, kind.mjGEOM_CAPSULE):
        handles = [scene.add_cylinder(name, float(size[0]), 2 * float(size[1]), **style)]
        if t == kind.mjGEOM_CAPSULE:  # the two caps
            for side, z in (("a", 1.0), ("b", -1.0)):
                cap = scene.add_icosphere(f"{name}/{side}", float(size[0]), **style)
                cap.position = (0.0, 0.0, z * float(size[1]))
                handles.append(cap)
        return handles
    return []  # (planes, ellipsoids, height fields: not drawn)
