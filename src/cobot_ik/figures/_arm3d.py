"""The arm in 3-D for matplotlib: its points from `link_frames`, the elbow circle, and the
drawing primitives the figures of `_plot3d` are made of (links, joints, frames, the path)."""

from __future__ import annotations

import dataclasses

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..arm.kinematics import link_frames
from ..arm.robot import Robot

_CHUNK = 256  # link_frames runs on blocks of this many configurations: one compilation for all n
LINK_COLOR = "#3b5b92"
_CIRCLE = dict(color="tab:orange", linestyle="--", linewidth=1.3)
AXIS_COLORS = ("tab:red", "tab:green", "tab:blue")


# --------------------------------------------------------------------------- geometry


def joint_array(q, name: str, shapes: str) -> np.ndarray:
    """`q` as a floating NumPy array whose last axis has length 7."""
    q = np.asarray(q)
    if not np.issubdtype(q.dtype, np.floating):
        q = q.astype(float)
    if q.ndim == 0 or q.shape[-1] != 7:
        raise ValueError(f"{name} must have shape {shapes} (joint angles, rad), got {q.shape}.")
    return q


def frames_of(robot: Robot, q: np.ndarray) -> np.ndarray:
    """`(n, 7, 4, 4)` float64: `link_frames` of `q (n, 7)`, computed on zero-padded blocks of
    `_CHUNK` configurations so that every `n` reuses one compiled function."""
    n = q.shape[0]
    padded = np.concatenate([q, np.zeros(((-n) % _CHUNK, 7), q.dtype)])
    robot = dataclasses.replace(robot, name="custom")  # `name` is static: one compile for all
    blocks = [
        np.asarray(link_frames(robot, padded[i : i + _CHUNK]), float)
        for i in range(0, padded.shape[0], _CHUNK)
    ]
    return np.concatenate(blocks)[:n]


class Arm:
    """The points of `n` configurations (all arrays float64, world frame, m).

    Attributes:
        points: `(n, 5, 3)` O0 (base origin), O2 (shoulder), O3 (elbow), O5 (wrist centre),
            O7 (flange).
        flange: `(n, 3, 3)` the flange frame's axes (columns x7, y7, z7).
        tcp: `(n, 3)` the tool point, `T_7 · tool` (O7 when `robot.tool` is the identity).
    """

    def __init__(self, robot: Robot, q: np.ndarray):
        frames = frames_of(robot, q.reshape(-1, 7))
        base = np.asarray(robot.base, float)
        tool = np.asarray(robot.tool, float)
        origins = frames[:, [0, 2, 4, 6]][..., :3, 3]  # frame k at index k - 1: O1 = O2, O3, O5, O7
        base_origin = np.broadcast_to(base[:3, 3], (frames.shape[0], 1, 3))
        self.points = np.concatenate([base_origin, origins], axis=1)
        self.flange = frames[:, 6, :3, :3]
        self.tcp = (frames[:, 6] @ tool)[:, :3, 3]
        self.has_tool = not np.allclose(tool, np.eye(4))
        self.base = base
        self.d3, self.d5 = float(robot.d3), float(robot.d5)
        self.scale = float(robot.d1 + robot.d3 + robot.d5 + robot.d7)

    def __len__(self) -> int:
        return self.points.shape[0]

    def take(self, steps: np.ndarray) -> Arm:
        """The same arm at the configurations `steps` only."""
        out = object.__new__(Arm)
        out.__dict__.update(self.__dict__)
        out.points, out.flange, out.tcp = self.points[steps], self.flange[steps], self.tcp[steps]
        return out

    def tips(self, length: float) -> np.ndarray:
        """`(n, 6, 3)`: the ends of the flange axes and of the base axes, `length` long."""
        flange = self.points[:, 4, None, :] + length * np.swapaxes(self.flange, -1, -2)
        base = self.base[:3, 3] + length * self.base[:3, :3].T
        return np.concatenate([flange, np.broadcast_to(base, flange.shape)], axis=1)

    def circle(self, n_points: int = 181) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The elbow circles, `(n, n_points, 3)`, with their centres `(n, 3)` and radii `(n,)`.

        All elbow positions for each configuration's wrist centre: centre
        `r2 + d3 cos(α) n2`, radius `d3 sin(α)` in the plane normal to `n2 = (r5 - r2) / l`,
        α from the law of cosines in the triangle O2 O3 O5 (sides d3, d5, l). The points run
        from swivel angle -π to π, with θ = 0 (the direction `n1 = n2 × z0`) in the middle.
        """
        r2, r5 = self.points[:, 1], self.points[:, 3]
        u = r5 - r2
        length = np.maximum(np.linalg.norm(u, axis=-1), 1e-12 * self.scale)
        n2 = u / length[:, None]
        cos_a = np.clip((self.d3**2 + length**2 - self.d5**2) / (2 * self.d3 * length), -1, 1)
        centre = r2 + (self.d3 * cos_a)[:, None] * n2
        radius = self.d3 * np.sqrt(1 - cos_a**2)
        n1 = _unit_normal(n2, self.base[:3, 2], self.base[:3, 0])
        m = np.cross(n2, n1)
        theta = np.linspace(-np.pi, np.pi, n_points)
        ring = np.cos(theta)[:, None, None] * n1 + np.sin(theta)[:, None, None] * m
        points = centre + radius[:, None] * ring  # (n_points, n, 3)
        return np.swapaxes(points, 0, 1), centre, radius


def _unit_normal(n2: np.ndarray, z0: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """`n2 × z0` normalised (the swivel reference n1); `n2 × x0` where `n2 ∥ z0`."""
    n1 = np.cross(n2, z0)
    norm = np.linalg.norm(n1, axis=-1, keepdims=True)
    fallback = np.cross(n2, x0)
    fallback /= np.linalg.norm(fallback, axis=-1, keepdims=True)
    return np.where(norm > 1e-9, n1 / np.maximum(norm, 1e-300), fallback)


# --------------------------------------------------------------------------- drawing


def new_3d_axes(ax: Axes | None, figsize=(6.4, 5.6)) -> tuple[Figure, Axes, bool]:
    """The figure and 3-D axes to draw into, and whether the axes held artists already."""
    if ax is None:
        fig = Figure(figsize=figsize, layout="constrained")
        return fig, fig.add_subplot(projection="3d"), False
    if getattr(ax, "name", None) != "3d":
        raise ValueError("ax must be 3-D axes (fig.add_subplot(projection='3d')).")
    return ax.figure, ax, bool(ax.lines or ax.collections)


def draw_line(ax, pts: np.ndarray, **style):
    """One `Line3D` through `pts (m, 3)`."""
    (line,) = ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], **style)
    return line


def desired_path(ax, pts: np.ndarray):
    """The desired path `(m, 3)`, dashed black."""
    return draw_line(
        ax,
        pts,
        color="black",
        linestyle="--",
        linewidth=1.2,
        gid="desired path",
        label="desired path",
    )


def set_data(line, pts: np.ndarray) -> None:
    line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])


def _triad(origin: np.ndarray, axes: np.ndarray, length: float) -> list[np.ndarray]:
    """Three `(2, 3)` segments from `origin` along the columns of `axes (3, 3)`."""
    return [np.stack([origin, origin + length * axes[:, k]]) for k in range(3)]


def draw_base(ax, arm: Arm, length: float) -> None:
    for k, seg in enumerate(_triad(arm.base[:3, 3], arm.base[:3, :3], length)):
        draw_line(ax, seg, color=AXIS_COLORS[k], linewidth=1.5, alpha=0.5, gid=f"base {'xyz'[k]}")


class Skeleton:
    """The artists of one drawn configuration (links, joints, flange axes, elbow circle), so
    that an animation can move them with `update`."""

    def __init__(
        self, ax, arm: Arm, i: int, *, color, alpha, linewidth, frame_length, circle, label=None
    ):
        p = arm.points[i]
        self.frame_length = frame_length
        self.links = draw_line(
            ax,
            p,
            color=color,
            alpha=alpha,
            linewidth=linewidth,
            solid_capstyle="round",
            gid="links",
            label=label,
        )
        self.joints = draw_line(
            ax,
            p[1:],
            linestyle="none",
            marker="o",
            markersize=0.9 * linewidth + 2,
            markerfacecolor="white",
            markeredgecolor=color,
            markeredgewidth=1.5,
            alpha=alpha,
            gid="joints",
        )
        self.base = draw_line(
            ax,
            p[:1],
            linestyle="none",
            marker="s",
            markersize=9,
            color="0.3",
            alpha=alpha,
            gid="base",
        )
        self.axes = [
            draw_line(
                ax, seg, color=AXIS_COLORS[k], linewidth=2.2, alpha=alpha, gid=f"flange {'xyz'[k]}"
            )
            for k, seg in enumerate(_triad(p[4], arm.flange[i], frame_length))
        ]
        self.tool = None
        if arm.has_tool:
            self.tool = draw_line(
                ax,
                np.stack([p[4], arm.tcp[i]]),
                color="0.35",
                linewidth=1.5,
                marker="o",
                markevery=[1],
                markersize=4,
                alpha=alpha,
                gid="tool",
            )
        self.circle = self.axis = None
        if circle is not None:
            ring, _, _ = circle
            self.circle = draw_line(
                ax,
                ring[i],
                **_CIRCLE,
                alpha=alpha,
                gid="elbow circle",
                label="elbow circle" if label is not None else None,
            )
            self.axis = draw_line(
                ax,
                p[[1, 3]],
                color="tab:orange",
                linestyle=":",
                linewidth=1.0,
                alpha=alpha,
                gid="shoulder-wrist line",
            )

    def update(self, arm: Arm, i: int, circle) -> list:
        p = arm.points[i]
        set_data(self.links, p)
        set_data(self.joints, p[1:])
        for line, seg in zip(
            self.axes, _triad(p[4], arm.flange[i], self.frame_length), strict=True
        ):
            set_data(line, seg)
        if self.tool is not None:
            set_data(self.tool, np.stack([p[4], arm.tcp[i]]))
        if self.circle is not None:
            set_data(self.circle, circle[0][i])
            set_data(self.axis, p[[1, 3]])
        return [self.links, self.joints, *self.axes]


def finish_3d(ax, pts, *, keep_current: bool, title) -> None:
    """Limits around `pts (..., 3)` (and the current limits if `keep_current`), equal scale on
    the three axes (`set_box_aspect` with the data ranges), labels in metres."""
    pts = np.asarray(pts, float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    if keep_current:
        current = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
        lo, hi = np.minimum(lo, current[:, 0]), np.maximum(hi, current[:, 1])
    span = hi - lo
    pad = 0.04 * span.max() + 1e-9
    half = np.maximum(span / 2, 0.08 * span.max()) + pad
    mid = (lo + hi) / 2
    ax.set_xlim3d(mid[0] - half[0], mid[0] + half[0])
    ax.set_ylim3d(mid[1] - half[1], mid[1] + half[1])
    ax.set_zlim3d(mid[2] - half[2], mid[2] + half[2])
    ax.set_box_aspect(tuple(2 * half))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=5))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    if title:
        ax.set_title(title)


def points_of_path(path_points) -> np.ndarray | None:
    if path_points is None:
        return None
    pts = np.asarray(path_points, float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"path_points must have shape (m, 3) (positions, m), got {pts.shape}.")
    return pts


def triad_length(robot: Robot, frame_length) -> float:
    return 0.12 * float(robot.d3 + robot.d5) if frame_length is None else float(frame_length)
