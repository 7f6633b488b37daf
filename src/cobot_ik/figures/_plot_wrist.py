"""The matplotlib figure of the wrist centre's path and its closest approach to the z0 axis (the
paper's Fig. 6). Public through `cobot_ik.plot`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..arm.robot import Robot
from ._arm3d import AXIS_COLORS, frames_of, joint_array


def _closest_to_axis(t: np.ndarray, xy: np.ndarray) -> tuple[int, float, float]:
    """The segment `k` of the polyline `xy (n, 2)` nearest the origin, the fraction `s` along
    it of the nearest point, and that point's distance."""
    a, d = xy[:-1], np.diff(xy, axis=0)
    dd = np.einsum("ij,ij->i", d, d)
    s = np.clip(-np.einsum("ij,ij->i", a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    dist = np.linalg.norm(a + s[:, None] * d, axis=1)
    k = int(np.argmin(dist))
    return k, float(s[k]), float(dist[k])


def wrist_path(
    robot: Robot,
    t,
    q,
    *,
    ax: Sequence[Axes] | None = None,
    title: str | None = None,
) -> Figure:
    """The wrist centre O5 along a path, and its closest approach to the z0 axis (the paper's
    Fig. 6, a path through the shoulder singularity).

    Left: x5, y5, z5 and the distance sqrt(x5² + y5²) of O5 from the z0 axis against time,
    with the instant of closest approach marked (dotted line, dots on x5 and y5). Right: the
    top view (x5, y5) of the path, with the z0 axis (a black plus at the origin), the start
    and the closest point. The closest approach is that of the piecewise-linear path through
    the samples, so it falls between samples, its time interpolated linearly.

    O5 is given in frame 0 of the paper's chain, i.e. relative to `robot.base` (the world
    frame when the base is the identity; for `IIWA7`/`IIWA14`, base Rz(π), x and y are the
    negatives of KUKA's base frame): the shoulder singularity is x5 = y5 = 0.

    Example: `res = cobot_ik.paper.through_shoulder().run()`, then
    `wrist_path(cobot_ik.PAPER_ARM, res.t, res.q)` (closest at t = 1.5 s).

    Args:
        robot: the arm.
        t: `(n,)` times, s, n >= 2.
        q: `(n, 7)` joint angles, rad (only q1..q4 matter).
        ax: two axes to draw into (time plot, top view) instead of a new figure.
        title: the figure's title.

    Returns:
        The figure (positions in metres).
    """
    t = np.asarray(t, float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must have shape (n,) with n >= 2 (times, s), got {t.shape}.")
    q = joint_array(q, "q", f"({t.size}, 7)")
    if q.shape != (t.size, 7):
        raise ValueError(f"q must have shape ({t.size}, 7) to match t, got {q.shape}.")
    base = np.asarray(robot.base, float)
    r5 = (frames_of(robot, q)[:, 4, :3, 3] - base[:3, 3]) @ base[:3, :3]  # in frame 0
    rho = np.hypot(r5[:, 0], r5[:, 1])
    k, s, dist = _closest_to_axis(t, r5[:, :2])
    t_c = t[k] + s * (t[k + 1] - t[k])
    r_c = r5[k] + s * (r5[k + 1] - r5[k])

    if ax is None:
        fig = Figure(figsize=(11.0, 4.2), layout="constrained")
        left, right = fig.subplots(1, 2, width_ratios=[1.5, 1.0])
    else:
        if len(ax) != 2:
            raise ValueError(f"ax must be a sequence of 2 Axes, got {len(ax)}.")
        left, right = ax
        fig = left.figure
    for j, (name, color) in enumerate(zip("xyz", AXIS_COLORS, strict=True)):
        left.plot(t, r5[:, j], color=color, linewidth=1.6, label=f"{name}5", gid=f"{name}5")
    left.plot(
        t,
        rho,
        color="0.4",
        linestyle="--",
        linewidth=1.2,
        label="distance from z0 axis",
        gid="distance",
    )
    left.axvline(
        t_c,
        color="black",
        linestyle=":",
        linewidth=1.0,
        gid="crossing",
        label=f"closest: t = {t_c:.3f} s, {dist:.1e} m",
    )
    left.plot([t_c, t_c], r_c[:2], "o", color="black", markersize=5, gid="crossing points")
    left.set_xlabel("t (s)")
    left.set_ylabel("wrist centre O5 (m)")
    left.grid(alpha=0.3)
    left.legend(loc="best", fontsize="small")

    right.plot(r5[:, 0], r5[:, 1], color="tab:blue", linewidth=1.6, gid="top view")
    right.plot(*r5[0, :2], "o", color="tab:blue", markersize=6, label="start")
    right.plot(*r5[-1, :2], ">", color="tab:blue", markersize=6, label="end")
    right.plot(
        0.0,
        0.0,
        "+",
        color="black",
        markersize=14,
        markeredgewidth=2,
        label="z0 axis",
        gid="z0 axis",
    )
    right.plot(
        *r_c[:2],
        "o",
        markerfacecolor="none",
        markeredgecolor="tab:red",
        markersize=9,
        label=f"closest (t = {t_c:.3f} s)",
        gid="closest",
    )
    right.set_aspect("equal", adjustable="datalim")
    right.set_xlabel("x5 (m)")
    right.set_ylabel("y5 (m)")
    right.set_title("top view", fontsize="medium")
    right.grid(alpha=0.3)
    right.legend(loc="best", fontsize="small")
    if title:
        fig.suptitle(title)
    return fig
