"""3-D figures of the arm: skeletons, sequences of configurations and animations.

Re-exported by `cobot_ik.plot`; see there for the conventions (a new `Figure` or the given
axes, NumPy or JAX input in rad and m, `ValueError` naming the argument on bad shapes).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import secrets

import numpy as np
from matplotlib import colormaps
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from .kinematics import link_frames
from .robot import Robot

__all__ = ["MAX_FRAMES", "animate", "configurations", "robot_skeleton"]

MAX_FRAMES = 400
"""The most frames `animate` draws; a finer `every` is coarsened to stay within it."""

_CHUNK = 256  # link_frames runs on blocks of this many configurations: one compilation for all n
_LINK = "#3b5b92"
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


class _Arm:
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

    def take(self, steps: np.ndarray) -> _Arm:
        """The same arm at the configurations `steps` only."""
        out = object.__new__(_Arm)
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


def _new_3d_axes(ax: Axes | None, figsize=(6.4, 5.6)) -> tuple[Figure, Axes, bool]:
    """The figure and 3-D axes to draw into, and whether the axes held artists already."""
    if ax is None:
        fig = Figure(figsize=figsize, layout="constrained")
        return fig, fig.add_subplot(projection="3d"), False
    if getattr(ax, "name", None) != "3d":
        raise ValueError("ax must be 3-D axes (fig.add_subplot(projection='3d')).")
    return ax.figure, ax, bool(ax.lines or ax.collections)


def _line(ax, pts: np.ndarray, **style):
    """One `Line3D` through `pts (m, 3)`."""
    (line,) = ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], **style)
    return line


def _desired_path(ax, pts: np.ndarray):
    """The desired path `(m, 3)`, dashed black."""
    return _line(
        ax,
        pts,
        color="black",
        linestyle="--",
        linewidth=1.2,
        gid="desired path",
        label="desired path",
    )


def _set_data(line, pts: np.ndarray) -> None:
    line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])


def _triad(origin: np.ndarray, axes: np.ndarray, length: float) -> list[np.ndarray]:
    """Three `(2, 3)` segments from `origin` along the columns of `axes (3, 3)`."""
    return [np.stack([origin, origin + length * axes[:, k]]) for k in range(3)]


def _draw_base(ax, arm: _Arm, length: float) -> None:
    for k, seg in enumerate(_triad(arm.base[:3, 3], arm.base[:3, :3], length)):
        _line(ax, seg, color=AXIS_COLORS[k], linewidth=1.5, alpha=0.5, gid=f"base {'xyz'[k]}")


class _Skeleton:
    """The artists of one drawn configuration (links, joints, flange axes, elbow circle), so
    that an animation can move them with `update`."""

    def __init__(
        self, ax, arm: _Arm, i: int, *, color, alpha, linewidth, frame_length, circle, label=None
    ):
        p = arm.points[i]
        self.frame_length = frame_length
        self.links = _line(
            ax,
            p,
            color=color,
            alpha=alpha,
            linewidth=linewidth,
            solid_capstyle="round",
            gid="links",
            label=label,
        )
        self.joints = _line(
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
        self.base = _line(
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
            _line(
                ax, seg, color=AXIS_COLORS[k], linewidth=2.2, alpha=alpha, gid=f"flange {'xyz'[k]}"
            )
            for k, seg in enumerate(_triad(p[4], arm.flange[i], frame_length))
        ]
        self.tool = None
        if arm.has_tool:
            self.tool = _line(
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
            self.circle = _line(
                ax,
                ring[i],
                **_CIRCLE,
                alpha=alpha,
                gid="elbow circle",
                label="elbow circle" if label is not None else None,
            )
            self.axis = _line(
                ax,
                p[[1, 3]],
                color="tab:orange",
                linestyle=":",
                linewidth=1.0,
                alpha=alpha,
                gid="shoulder-wrist line",
            )

    def update(self, arm: _Arm, i: int, circle) -> list:
        p = arm.points[i]
        _set_data(self.links, p)
        _set_data(self.joints, p[1:])
        for line, seg in zip(
            self.axes, _triad(p[4], arm.flange[i], self.frame_length), strict=True
        ):
            _set_data(line, seg)
        if self.tool is not None:
            _set_data(self.tool, np.stack([p[4], arm.tcp[i]]))
        if self.circle is not None:
            _set_data(self.circle, circle[0][i])
            _set_data(self.axis, p[[1, 3]])
        return [self.links, self.joints, *self.axes]


def _finish_3d(ax, pts, *, keep_current: bool, title) -> None:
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


def _path_points(path_points) -> np.ndarray | None:
    if path_points is None:
        return None
    pts = np.asarray(path_points, float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"path_points must have shape (m, 3) (positions, m), got {pts.shape}.")
    return pts


def _frame_length(robot: Robot, frame_length) -> float:
    return 0.12 * float(robot.d3 + robot.d5) if frame_length is None else float(frame_length)


# --------------------------------------------------------------------------- public


def robot_skeleton(
    robot: Robot,
    q,
    *,
    ax: Axes | None = None,
    elbow_circle: bool = True,
    title: str | None = None,
    color=_LINK,
    frame_length: float | None = None,
    label: str | None = None,
) -> Figure:
    """The arm as a 3-D skeleton: links O0-O2-O3-O5-O7, joints, flange axes, elbow circle.

    O0 is the base origin, O2 the shoulder (origin of frames 1 and 2), O3 the elbow (frames 3
    and 4), O5 the wrist centre (frames 5 and 6) and O7 the flange, all from `link_frames`. The
    links are thick lines, O2, O3, O5 and O7 white dots, O0 a grey square; the flange frame
    (x7, y7, z7) and the base frame are short red, green, blue axes, and a non-identity
    `robot.tool` adds a thin line from O7 to the tool point. The elbow circle (dashed orange)
    is the set of all elbow positions for the configuration's wrist centre, i.e. the elbow over
    every swivel angle: centre `r2 + d3 cos(α) n2`, radius `d3 sin(α)`, in the plane normal to
    `n2` (the dotted shoulder-wrist line); the configuration's own elbow O3 lies on it.
    The three axes have equal scale.

    Args:
        robot: the arm (no batch axes).
        q: `(7,)` joint angles, rad, robot convention; or `(k, 7)`, k configurations
            overlaid, fading from faint (first) to opaque (last).
        ax: 3-D axes to draw into (`fig.add_subplot(projection="3d")`) instead of a new
            figure; the limits then also cover what they held.
        elbow_circle: draw the elbow circle (one per configuration).
        title: the axes' title.
        color: the colour of the links.
        frame_length: length of the flange and base axes, m (default 0.12 (d3 + d5)).
        label: legend label of the (last) skeleton; with it a legend is drawn.

    Returns:
        The figure (axes in metres).
    """
    q = joint_array(q, "q", "(7,) or (k, 7)")
    if q.ndim > 2:
        raise ValueError(f"q must have shape (7,) or (k, 7) (joint angles, rad), got {q.shape}.")
    arm = _Arm(robot, q.reshape(-1, 7))
    fig, ax, keep = _new_3d_axes(ax)
    length = _frame_length(robot, frame_length)
    circle = arm.circle() if elbow_circle else None
    k = len(arm)
    alphas = np.linspace(0.3, 1.0, k) if k > 1 else [1.0]
    _draw_base(ax, arm, length)
    for i in range(k):
        _Skeleton(
            ax,
            arm,
            i,
            color=color,
            alpha=float(alphas[i]),
            linewidth=5.0,
            frame_length=length,
            circle=circle,
            label=label if i == k - 1 else None,
        )
    extra = [arm.points, arm.tcp, arm.tips(length)]
    if circle is not None:
        extra.append(circle[0])
    _finish_3d(
        ax, np.concatenate([e.reshape(-1, 3) for e in extra]), keep_current=keep, title=title
    )
    if label is not None:
        ax.legend(loc="upper left", fontsize="small")
    return fig


def _indices(n: int, every: int | None, count: int) -> np.ndarray:
    """Steps to draw: every `every`-th from 0 (and the last), else `count` evenly spaced."""
    if every is not None:
        if int(every) < 1:
            raise ValueError(f"every must be a positive integer, got {every}.")
        return np.unique(np.append(np.arange(0, n, int(every)), n - 1))
    if int(count) < 1:
        raise ValueError(f"count must be a positive integer, got {count}.")
    return np.unique(np.round(np.linspace(0, n - 1, min(int(count), n))).astype(int))


def _times(t, n: int) -> np.ndarray | None:
    if t is None:
        return None
    t = np.asarray(t, float)
    if t.shape != (n,):
        raise ValueError(f"t must have shape ({n},) (one time per row of q, s), got {t.shape}.")
    return t


def configurations(
    robot: Robot,
    q,
    *,
    every: int | None = None,
    count: int = 8,
    path_points=None,
    ax: Axes | None = None,
    title: str | None = None,
    t=None,
    elbow_circle: bool = False,
) -> Figure:
    """Configurations along a path in one 3-D plot (the paper's Fig. 4b).

    Skeletons (links, joints, flange axes; see `robot_skeleton`) at some steps of `q`,
    coloured by time (viridis, with a colour bar), and the trace of the tool point (the
    flange O7 when `robot.tool` is the identity) over all steps, solid grey.

    Args:
        robot: the arm.
        q: `(n, 7)` joint angles along the path, rad (e.g. `TrackResult.q`).
        every: draw the steps 0, every, 2 every, ... and the last one; overrides `count`.
        count: the number of skeletons, evenly spaced from the first step to the last
            (at most n).
        path_points: optional `(m, 3)` desired positions, m (e.g.
            `path.pose(t)[:, :3, 3]`), drawn dashed black.
        ax: 3-D axes to draw into instead of a new figure.
        title: the axes' title.
        t: optional `(n,)` times, s: then the colour bar shows t (s) instead of the step.
        elbow_circle: also draw each skeleton's elbow circle.

    Returns:
        The figure (axes in metres).
    """
    q = joint_array(q, "q", "(n, 7)")
    if q.ndim != 2 or q.shape[0] < 1:
        raise ValueError(f"q must have shape (n, 7) (joint angles, rad), got {q.shape}.")
    n = q.shape[0]
    times = _times(t, n)
    path = _path_points(path_points)
    steps = _indices(n, every, count)
    arm = _Arm(robot, q)
    shown = arm.take(steps)
    fig, ax, keep = _new_3d_axes(ax, figsize=(7.2, 5.8))
    length = 0.7 * _frame_length(robot, None)
    circle = shown.circle() if elbow_circle else None
    clock = times if times is not None else np.arange(n, dtype=float)
    norm = Normalize(clock[0], clock[-1] if clock[-1] > clock[0] else clock[0] + 1)
    cmap = colormaps["viridis"]
    _draw_base(ax, arm, length)
    for j, step in enumerate(steps):
        _Skeleton(
            ax,
            shown,
            j,
            color=cmap(norm(clock[step])),
            alpha=0.9,
            linewidth=3.0,
            frame_length=length,
            circle=circle,
        )
    _line(ax, arm.tcp, color="0.35", linewidth=1.6, gid="trace", label="tool point")
    extra = [arm.points, arm.tcp, shown.tips(length)]
    if path is not None:
        _desired_path(ax, path)
        extra.append(path)
    if circle is not None:
        extra.append(circle[0])
    _finish_3d(
        ax, np.concatenate([e.reshape(-1, 3) for e in extra]), keep_current=keep, title=title
    )
    bar = fig.colorbar(ScalarMappable(norm, cmap), ax=ax, shrink=0.6, pad=0.08)
    bar.set_label("t (s)" if times is not None else "step")
    ax.legend(loc="upper left", fontsize="small")
    return fig


def animate(
    robot: Robot,
    q,
    filename: str | os.PathLike | None = None,
    *,
    t=None,
    fps: float = 20,
    every: int = 1,
    path_points=None,
    elbow_circle: bool = True,
    dpi: int = 80,
    title: str | None = None,
) -> FuncAnimation:
    """An animation of a tracked path: the skeleton moving, the tool point's trace growing.

    Frames show the steps 0, every, 2 every, ... and the last one. At most `MAX_FRAMES` (400)
    frames are drawn: a smaller `every` is raised to the smallest stride that keeps within
    it. The figure is 6.4 x 5.6 in, so `dpi` 80 gives 512 x 448 pixel frames; a GIF of 50
    such frames is about 0.5 MB and takes a few seconds to write. The artists are created once
    and moved (`set_data_3d`); the limits are fixed to cover every frame, with equal scale.

    Args:
        robot: the arm.
        q: `(n, 7)` joint angles, rad (e.g. `TrackResult.q`).
        filename: if given, the animation is saved there: a name ending in `.gif` with
            `PillowWriter(fps=fps)` (written to a temporary file in the same folder, then
            renamed, so a failure leaves no partial file); other names with
            `FuncAnimation.save` and matplotlib's default writer (e.g. ffmpeg for `.mp4`).
        t: optional `(n,)` times, s, shown as "t = ... s" in the corner (else the step).
        fps: frames per second of the saved file.
        every: the stride between drawn steps (≥ 1).
        path_points: optional `(m, 3)` desired positions, m, drawn dashed.
        elbow_circle: draw the moving elbow circle.
        dpi: resolution of the saved frames.
        title: the figure's title.

    Returns:
        The `matplotlib.animation.FuncAnimation` (its figure is `anim._fig`); in a notebook
        show it with `IPython.display.HTML(anim.to_jshtml())`.
    """
    q = joint_array(q, "q", "(n, 7)")
    if q.ndim != 2 or q.shape[0] < 1:
        raise ValueError(f"q must have shape (n, 7) (joint angles, rad), got {q.shape}.")
    if int(every) < 1:
        raise ValueError(f"every must be a positive integer, got {every}.")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}.")
    n = q.shape[0]
    times = _times(t, n)
    path = _path_points(path_points)
    stride = max(int(every), -(-(n - 1) // (MAX_FRAMES - 2)))  # ceil: <= MAX_FRAMES
    steps = _indices(n, stride, 0)
    arm = _Arm(robot, q)
    circle = arm.circle(91) if elbow_circle else None
    length = _frame_length(robot, None)

    fig = Figure(figsize=(6.4, 5.6), dpi=dpi)
    fig.subplots_adjust(left=0.0, right=0.95, bottom=0.02, top=0.95)
    ax = fig.add_subplot(projection="3d")
    _draw_base(ax, arm, length)
    extra = [arm.points, arm.tcp, arm.tips(length)]
    if path is not None:
        _desired_path(ax, path)
        extra.append(path)
    if circle is not None:
        extra.append(circle[0][steps])
    first = int(steps[0])
    trace = _line(
        ax, arm.tcp[: first + 1], color="tab:purple", linewidth=1.6, gid="trace", label="tool point"
    )
    skeleton = _Skeleton(
        ax, arm, first, color=_LINK, alpha=1.0, linewidth=5.0, frame_length=length, circle=circle
    )
    clock = ax.text2D(0.02, 0.95, "", transform=ax.transAxes, fontsize="small")
    _finish_3d(
        ax, np.concatenate([e.reshape(-1, 3) for e in extra]), keep_current=False, title=None
    )
    if title:
        fig.suptitle(title)
    ax.legend(loc="upper right", fontsize="small")

    def draw(step):
        step = int(step)
        _set_data(trace, arm.tcp[: step + 1])
        clock.set_text(f"t = {times[step]:.3f} s" if times is not None else f"step {step}")
        return [trace, clock, *skeleton.update(arm, step, circle)]

    anim = FuncAnimation(
        fig, draw, frames=steps, interval=1000 / fps, blit=False, cache_frame_data=False
    )
    if filename is not None:
        _save(anim, os.fspath(filename), fps=fps, dpi=dpi)
    return anim


def _save(anim: FuncAnimation, filename: str, *, fps: float, dpi: int) -> None:
    """Save `anim`; a `.gif` through a temporary file in the same folder and `os.replace`."""
    if not filename.lower().endswith(".gif"):
        anim.save(filename, fps=fps, dpi=dpi)
        return
    folder, name = os.path.split(os.path.abspath(filename))
    # A fresh name beside the target (not mkstemp: its file would keep mode 0600).
    tmp = os.path.join(folder, f".{name}.{os.getpid()}.{secrets.token_hex(4)}.tmp.gif")
    try:
        anim.save(tmp, writer=PillowWriter(fps=fps), dpi=dpi)
        os.replace(tmp, filename)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
