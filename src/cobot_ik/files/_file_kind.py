"""Which kind of robot description a file is, by one rule: URDF or MJCF (or neither), from its
extension and, for `.xml`, its root element. The command's robot files (`--robot FILE`) and the
view's meshes read files by it."""

from __future__ import annotations

from pathlib import Path


def description_kind(p: Path) -> str | None:
    """`"urdf"` or `"mjcf"` for a robot description file, None for any other: a .urdf file is
    a URDF; an .xml file is a URDF where its root element is `<robot>`, else an MJCF
    (`<mujoco>`; also one that cannot be read, whose reader then says why). The robot files
    (`load_robot`) and the view's meshes (`_view_meshes`) are read by this one rule."""
    suffix = p.suffix.lower()
    if suffix == ".urdf":
        return "urdf"
    if suffix != ".xml":
        return None
    try:
        with open(p, "rb") as f:
            head = f.read(1 << 16).decode("utf-8", "replace")
    except OSError:
        return "mjcf"
    return "urdf" if "<robot" in head and "<mujoco" not in head else "mjcf"
