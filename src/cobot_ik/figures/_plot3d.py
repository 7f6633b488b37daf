"""3-D figures of the arm: skeletons, sequences of configurations and animations.

Re-exported by `cobot_ik.plot`; see there for the conventions (a new `Figure` or the given
axes, NumPy or JAX input in rad and m, `ValueError` naming the argument on bad shapes).
"""

from __future__ import annotations

import contextlib
import os
import secrets

import numpy as np
from matplotlib import colormaps
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from ..arm.robot import Robot
from ._arm3d import (
    LINK_COLOR,
    Arm,
    Skeleton,
    desired_path,
    draw_base,
    draw_line,
    finish_3d,
    joint_array,
    new_3d_axes,
    points_of_path,
    set_data,
    triad_length,
)

__all__ = ["MAX_FRAMES", "animate", "configurations", "robot_skeleton"]

MAX_FRAMES = 400
"""The most frames `animate` draws; a finer `every` is coarsened to stay within it."""


# --------------------------------------------------------------------------- public


def robot_skeleton(
    robot: Robot,
    q,
    *,
    ax: Axes | None = None,
    elbow_circle: bool = True,
    title: str | None = None,
    color=LINK_COLOR,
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
    arm = Arm(robot, q.reshape(-1, 7))
    fig, ax, keep = new_3d_axes(ax)
    length = triad_length(robot, frame_length)
    circle = arm.circle() if elbow_circle else None
    k = len(arm)
    alphas = np.linspace(0.3, 1.0, k) if k > 1 else [1.0]
    draw_base(ax, arm, length)
    for i in range(k):
        Skeleton(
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
    finish_3d(ax, np.concatenate([e.reshape(-1, 3) for e in extra]), keep_current=keep, title=title)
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
    path = points_of_path(path_points)
    steps = _indices(n, every, count)
    arm = Arm(robot, q)
    shown = arm.take(steps)
    fig, ax, keep = new_3d_axes(ax, figsize=(7.2, 5.8))
    length = 0.7 * triad_length(robot, None)
    circle = shown.circle() if elbow_circle else None
    clock = times if times is not None else np.arange(n, dtype=float)
    norm = Normalize(clock[0], clock[-1] if clock[-1] > clock[0] else clock[0] + 1)
    cmap = colormaps["viridis"]
    draw_base(ax, arm, length)
    for j, step in enumerate(steps):
        Skeleton(
            ax,
            shown,
            j,
            color=cmap(norm(clock[step])),
            alpha=0.9,
            linewidth=3.0,
            frame_length=length,
            circle=circle,
        )
    draw_line(ax, arm.tcp, color="0.35", linewidth=1.6, gid="trace", label="tool point")
    extra = [arm.points, arm.tcp, shown.tips(length)]
    if path is not None:
        desired_path(ax, path)
        extra.append(path)
    if circle is not None:
        extra.append(circle[0])
    finish_3d(ax, np.concatenate([e.reshape(-1, 3) for e in extra]), keep_current=keep, title=title)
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
    path = points_of_path(path_points)
    stride = max(int(every), -(-(n - 1) // (MAX_FRAMES - 2)))  # ceil: <= MAX_FRAMES
    steps = _indices(n, stride, 0)
    arm = Arm(robot, q)
    circle = arm.circle(91) if elbow_circle else None
    length = triad_length(robot, None)

    fig = Figure(figsize=(6.4, 5.6), dpi=dpi)
    fig.subplots_adjust(left=0.0, right=0.95, bottom=0.02, top=0.95)
    ax = fig.add_subplot(projection="3d")
    draw_base(ax, arm, length)
    extra = [arm.points, arm.tcp, arm.tips(length)]
    if path is not None:
        desired_path(ax, path)
        extra.append(path)
    if circle is not None:
        extra.append(circle[0][steps])
    first = int(steps[0])
    trace = draw_line(
        ax, arm.tcp[: first + 1], color="tab:purple", linewidth=1.6, gid="trace", label="tool point"
    )
    skeleton = Skeleton(
        ax,
        arm,
        first,
        color=LINK_COLOR,
        alpha=1.0,
        linewidth=5.0,
        frame_length=length,
        circle=circle,
    )
    clock = ax.text2D(0.02, 0.95, "", transform=ax.transAxes, fontsize="small")
    finish_3d(ax, np.concatenate([e.reshape(-1, 3) for e in extra]), keep_current=False, title=None)
    if title:
        fig.suptitle(title)
    ax.legend(loc="upper right", fontsize="small")

    def draw(step):
        step = int(step)
        set_data(trace, arm.tcp[: step + 1])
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
