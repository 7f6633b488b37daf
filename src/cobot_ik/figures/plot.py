"""Matplotlib figures: swivel objectives and feasible sets, joint histories, tracking errors,
the wrist-centre path, and the arm itself in 3-D (skeletons, configurations, animations).

Every function draws into a new `matplotlib.figure.Figure` (not pyplot's global state; it never
calls `plt.show`) or into the axes given as `ax`, and returns the figure (`animate` returns a
`FuncAnimation` on such a figure): in a notebook a figure that is a cell's value displays
itself, elsewhere call `fig.savefig(...)`. Inputs are NumPy or JAX arrays in the library's
units (rad, rad/s, m, s); angles are shown in degrees, lengths in metres.

- 2-D: `swivel_objective`, `swivel_profile` (swivel angles and feasible sets),
  `joint_trajectories`, `joint_speeds`, `tracking_errors` (the paper's Fig. 4e),
  `wrist_path` (Fig. 6, the wrist centre through the shoulder singularity), `retimed` (a
  `retime` result: the path speed under its limit curves, the joints against their limits).
- 3-D (from `cobot_ik.figures._plot3d`): `robot_skeleton` (links, joints, flange frame, elbow
  circle), `configurations` (Fig. 4b), `animate` (a GIF of a tracked path).

Example (a `TrackResult` of `cobot_ik.track`):

    exp = cobot_ik.paper.rectilinear()
    res = exp.run()
    plot.configurations(exp.robot, res.q, t=res.t, path_points=exp.path.pose(res.t)[:, :3, 3])
    plot.tracking_errors(res.t, res.position_error, res.rotation_error, bound=2.5e-6)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..arm.feasible import SwivelIntervals
from ._plot3d import MAX_FRAMES, animate, configurations, robot_skeleton
from ._plot_retime import retimed
from ._plot_time import (
    ERROR_FLOOR,
    as_curves,
    joint_speeds,
    joint_trajectories,
    new_axes,
    tracking_errors,
)
from ._plot_wrist import wrist_path

__all__ = [
    "ERROR_FLOOR",
    "MAX_FRAMES",
    "animate",
    "configurations",
    "joint_speeds",
    "joint_trajectories",
    "retimed",
    "robot_skeleton",
    "swivel_objective",
    "swivel_profile",
    "tracking_errors",
    "wrist_path",
]

_FEASIBLE = dict(color="tab:green", alpha=0.22, linewidth=0)


def _wrap_deg(theta) -> np.ndarray:
    """Angles (rad) in degrees, wrapped into [-180, 180)."""
    return np.mod(np.degrees(np.asarray(theta, float)) + 180.0, 360.0) - 180.0


def _break_jumps(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`(x, y)` with a NaN inserted where the wrapped angle `y` (deg) jumps by more than 180°,
    so that no line is drawn across the ±180° seam."""
    jump = np.flatnonzero(np.abs(np.diff(y)) > 180.0) + 1
    return np.insert(x.astype(float), jump, np.nan), np.insert(y, jump, np.nan)


def _interval_pieces(lo: float, hi: float) -> list[tuple[float, float]]:
    """One interval `[lo, hi]` (rad, `lo` in [-π, π), `hi <= lo + 2π`) as pieces in degrees
    inside [-180, 180]: split in two at 180° where `hi > π`."""
    a, b = np.degrees(lo), np.degrees(hi)
    if b <= 180.0:
        return [(a, b)]
    return [(a, 180.0), (-180.0, b - 360.0)]


def _inside(intervals: SwivelIntervals, theta: np.ndarray) -> np.ndarray:
    """`(..., S)` bool: `theta (..., S)` (rad) lies in the intervals of batch shape `(S,)`."""
    lo, hi = np.asarray(intervals.lo, float), np.asarray(intervals.hi, float)
    valid, whole = np.asarray(intervals.valid, bool), np.asarray(intervals.whole, bool)
    offset = np.mod(theta[..., None] - lo, 2 * np.pi)
    return np.any(valid & (offset <= hi - lo), axis=-1) | whole


def swivel_objective(
    swivel,
    value,
    intervals: SwivelIntervals | None = None,
    *,
    ax: Axes | None = None,
    label: str | None = None,
    optimum=None,
    ylabel: str = "objective",
) -> Figure:
    """A function of the swivel angle for one pose, with its feasible set shaded.

    Args:
        swivel: `(n,)` swivel angles, rad (any range: wrapped into [-180°, 180°) and sorted).
        value: `(n,)` the objective (or any quantity) at each angle.
        intervals: the `SwivelIntervals` of ONE pose (`lo`, `hi`, `valid` of shape `(12,)`,
            `whole` of shape `()`), e.g. `feasible_swivel(robot, T, branch)` for a `(4, 4)`
            `T`; each interval is shaded, an interval with `hi > π` wrapped around ±180°.
        ax: draw into these axes instead of a new figure.
        label: legend label of the curve.
        optimum: optional `(swivel, value)` (rad, value) to mark with a star.
        ylabel: the y axis label.

    Returns:
        The figure.
    """
    x = _wrap_deg(swivel).ravel()
    y = np.asarray(value, float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"swivel and value must have the same size, got {x.size} and {y.size}.")
    order = np.argsort(x)
    fig, ax = new_axes(ax)
    if intervals is not None:
        lo, hi = np.asarray(intervals.lo, float), np.asarray(intervals.hi, float)
        valid = np.asarray(intervals.valid, bool)
        if lo.ndim != 1 or np.ndim(intervals.whole) != 0:
            raise ValueError(
                f"intervals must be those of one pose (lo of shape (12,)), got {lo.shape}."
            )
        pieces = [
            p for a, b in zip(lo[valid], hi[valid], strict=True) for p in _interval_pieces(a, b)
        ]
        for k, (a, b) in enumerate(pieces):
            ax.axvspan(a, b, **_FEASIBLE, label="feasible" if k == 0 else None)
    ax.plot(x[order], y[order], color="tab:blue", linewidth=1.5, label=label)
    if optimum is not None:
        theta, best = optimum
        ax.plot(
            float(_wrap_deg(theta)),
            float(best),
            marker="*",
            markersize=14,
            color="tab:orange",
            markeredgecolor="black",
            linestyle="none",
            label="optimum",
        )
    ax.set_xlim(-180, 180)
    ax.set_xticks(np.arange(-180, 181, 45))
    ax.set_xlabel("swivel angle θ (deg)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")
    return fig


def swivel_profile(
    times,
    swivel,
    intervals: SwivelIntervals | None = None,
    *,
    ax: Axes | None = None,
    labels: Sequence[str] | None = None,
    n_grid: int = 720,
) -> Figure:
    """Swivel angles along a path against time, over the feasible set of every sample.

    Samples of a curve that lie outside the feasible set at their time are marked with a cross
    (for the curves sampled at the times of `intervals`).

    Args:
        times: `(S,)` s, the times of `intervals` (and of `swivel`, unless given per curve).
        swivel: `(S,)` rad (continuous or wrapped; drawn wrapped into [-180°, 180°)), or a
            sequence of `(S_k,)` arrays, several curves; then `times` may be a matching
            sequence of `(S_k,)` arrays (and `intervals` belongs to the first).
        intervals: `SwivelIntervals` with batch shape `(S,)` (`lo`, `hi`, `valid` of shape
            `(S, 12)`), e.g. `feasible_swivel(robot, path.pose(times), branch)`: the feasible
            (t, θ) region is shaded, sampled on `n_grid` swivel angles.
        ax: draw into these axes instead of a new figure.
        labels: legend labels, one per curve.

    Returns:
        The figure.
    """
    curves, curve_times = as_curves(swivel, times)
    fig, ax = new_axes(ax, figsize=(7.5, 3.8))
    t_band = np.asarray(curve_times[0], float)
    if intervals is not None:
        shape = np.shape(intervals.lo)
        if shape != (t_band.size, shape[-1]):
            raise ValueError(f"intervals must have batch shape ({t_band.size},), got {shape[:-1]}.")
        theta = np.linspace(-np.pi, np.pi, n_grid + 1)
        feasible = _inside(intervals, np.broadcast_to(theta[:, None], (theta.size, t_band.size)))
        ax.contourf(
            t_band,
            np.degrees(theta),
            feasible.astype(float),
            levels=[0.5, 1.5],
            colors=[_FEASIBLE["color"]],
            alpha=_FEASIBLE["alpha"],
        )
        ax.fill_between([], [], **_FEASIBLE, label="feasible")  # legend entry
    marked = False
    for k, (t, s) in enumerate(zip(curve_times, curves, strict=True)):
        x, y = _break_jumps(t, _wrap_deg(s))
        ax.plot(x, y, linewidth=1.8, label=None if labels is None else labels[k])
        if intervals is not None and t.shape == t_band.shape and np.allclose(t, t_band):
            out = ~_inside(intervals, np.asarray(s, float))
            ax.plot(
                t[out],
                _wrap_deg(s)[out],
                "x",
                color="black",
                markersize=4,
                markeredgewidth=0.8,
                label=None if marked or not out.any() else "outside the feasible set",
            )
            marked = marked or bool(out.any())
    ax.set_ylim(-180, 180)
    ax.set_yticks(np.arange(-180, 181, 45))
    ax.set_xlabel("t (s)")
    ax.set_ylabel("swivel angle θ (deg)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")
    return fig
