"""Matplotlib figures of time histories: joint angles and speeds against their limits, and
tracking errors (the paper's Fig. 4e). Public through `cobot_ik.plot`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..arm.robot import Robot

LIMIT_STYLE = dict(color="tab:red", linestyle="--", linewidth=1.0)
"""How a limit line is drawn, in every figure."""


def new_axes(ax: Axes | None, figsize=(7.5, 3.6)) -> tuple[Figure, Axes]:
    """`(figure, axes)`: those of `ax`, or a new figure with one axes (not pyplot's state)."""
    if ax is not None:
        return ax.figure, ax
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()


def as_curves(values, times) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """One curve or a sequence of curves, with their times (one shared array or one each)."""
    single = not isinstance(values, list | tuple)
    values = [np.asarray(values)] if single else [np.asarray(v) for v in values]
    if isinstance(times, list | tuple):
        times = [np.asarray(t, float) for t in times]
    else:
        times = [np.asarray(times, float)] * len(values)
    if len(times) != len(values):
        raise ValueError(f"got {len(values)} curves but {len(times)} time arrays.")
    for t, v in zip(times, values, strict=True):
        if t.ndim != 1 or v.ndim == 0 or v.shape[0] != t.size:
            raise ValueError(f"times of shape {t.shape} do not match values of shape {v.shape}.")
    return values, times


def _joint_grid(times, values, bounds, *, labels, ax, unit, title, bound_label) -> Figure:
    """Seven subplots (4 x 2, the eighth holds the legend), one joint each, in degrees."""
    curves, curve_times = as_curves(values, times)
    for v in curves:
        if v.ndim != 2 or v.shape[-1] != 7:
            raise ValueError(f"expected joint values of shape (n, 7), got {v.shape}.")
    if labels is not None and len(labels) != len(curves):
        raise ValueError(f"got {len(labels)} labels for {len(curves)} trajectories.")
    if ax is None:
        fig = Figure(figsize=(10.0, 8.0), layout="constrained")
        grid = fig.subplots(4, 2, sharex=True)
        axes = list(grid.ravel()[:7])
        legend_ax = grid.ravel()[7]
        legend_ax.axis("off")
        if title:
            fig.suptitle(title)
    else:
        axes = list(ax)
        if len(axes) < 7:
            raise ValueError(f"ax must be a sequence of 7 or 8 Axes, got {len(axes)}.")
        fig = axes[0].figure
        legend_ax = axes[7] if len(axes) > 7 else None
        axes = axes[:7]
    for k, (t, v) in enumerate(zip(curve_times, curves, strict=True)):
        for j in range(7):
            label = None if labels is None else labels[k]
            axes[j].plot(t, np.degrees(v[:, j]), linewidth=1.4, label=label)
    if bounds is not None:
        lower, upper = (np.broadcast_to(np.degrees(np.asarray(b, float)), (7,)) for b in bounds)
        for j in range(7):
            axes[j].axhline(lower[j], **LIMIT_STYLE, label=bound_label)
            axes[j].axhline(upper[j], **LIMIT_STYLE)
    for j in range(7):
        axes[j].set_ylabel(f"q{j + 1} ({unit})")
        axes[j].grid(alpha=0.3)
    for a in axes[5:7]:
        a.set_xlabel("t (s)")
        a.xaxis.set_tick_params(labelbottom=True)
    handles, names = axes[0].get_legend_handles_labels()
    if handles:
        if legend_ax is not None:
            legend_ax.legend(handles, names, loc="center", frameon=False)
        else:
            axes[0].legend(fontsize="small")
    return fig


def joint_trajectories(
    times,
    q,
    robot: Robot | None = None,
    *,
    labels: Sequence[str] | None = None,
    ax: Sequence[Axes] | None = None,
    title: str | None = None,
) -> Figure:
    """Joint angles against time, one subplot per joint, with the limits dashed.

    Args:
        times: `(n,)` s; or a sequence of `(n_k,)` arrays, one per trajectory of `q`.
        q: `(n, 7)` joint angles, rad; or a sequence of `(n_k, 7)` arrays, overlaid.
        robot: if given, its `q_min`, `q_max` are drawn as dashed lines.
        labels: legend labels, one per trajectory.
        ax: axes to draw into instead of a new figure: 7, one per joint, or 8, the last for the
            legend (`fig.axes` of an earlier figure of this function, to overlay).
        title: the figure's title.

    Returns:
        The figure (4 x 2 subplots in degrees; the eighth panel holds the legend).
    """
    bounds = None if robot is None else (robot.q_min, robot.q_max)
    return _joint_grid(
        times, q, bounds, labels=labels, ax=ax, unit="deg", title=title, bound_label="limits"
    )


def joint_speeds(
    times,
    q_dot,
    max_speed=None,
    *,
    labels: Sequence[str] | None = None,
    ax: Sequence[Axes] | None = None,
    title: str | None = None,
) -> Figure:
    """Joint velocities against time, one subplot per joint.

    Args:
        times: `(n,)` s; or a sequence of `(n_k,)` arrays, one per trajectory of `q_dot`.
        q_dot: `(n, 7)` joint velocities, rad/s; or a sequence of `(n_k, 7)` arrays.
        max_speed: optional speed limit, rad/s, scalar or `(7,)`: `±max_speed` dashed.
        labels: legend labels, one per trajectory.
        ax: 7 or 8 axes to draw into instead of a new figure (as in `joint_trajectories`).
        title: the figure's title.

    Returns:
        The figure (4 x 2 subplots in deg/s; the eighth panel holds the legend).
    """
    bounds = None
    if max_speed is not None:
        bounds = (-np.asarray(max_speed, float), np.asarray(max_speed, float))
    return _joint_grid(
        times,
        q_dot,
        bounds,
        labels=labels,
        ax=ax,
        unit="deg/s",
        title=title,
        bound_label="speed limit",
    )


ERROR_FLOOR = 1e-16
"""`tracking_errors` draws errors below this (zeros included) at it, on the log scale."""


def _error_panel(ax: Axes, t, errors, *, name, unit, bound, labels, band) -> None:
    """One log-scale panel of errors `(b, n)` against `t (n,)`."""
    clipped = np.fmax(errors, ERROR_FLOOR)  # NaN stays NaN (not drawn)
    b = errors.shape[0]
    if b > 1 and band:
        prefix = f"{labels[0]}: " if labels else ""
        ax.fill_between(
            t,
            np.nanmin(clipped, axis=0),
            np.nanmax(clipped, axis=0),
            color="tab:blue",
            alpha=0.25,
            linewidth=0,
            label=f"{prefix}min – max of {b}",
            gid="band",
        )
        ax.plot(
            t,
            np.nanmedian(clipped, axis=0),
            color="tab:blue",
            linewidth=1.5,
            label=f"{prefix}median",
            gid="median",
        )
    else:
        width = 1.5 if b == 1 else 0.8
        for k in range(b):
            ax.plot(
                t,
                clipped[k],
                linewidth=width,
                label=None if labels is None else labels[k],
                gid="error",
            )
    if bound is not None:
        ax.axhline(
            float(bound), **LIMIT_STYLE, label=f"bound {float(bound):.3g} {unit}", gid="bound"
        )
    if np.any(errors < ERROR_FLOOR):
        note = f"values < {ERROR_FLOOR:.0e} (zeros too) drawn at {ERROR_FLOOR:.0e}"
        ax.set_title(note, loc="right", fontsize="x-small", color="0.4")
    ax.set_yscale("log")
    ax.set_ylabel(f"{name} error ({unit})")
    ax.grid(alpha=0.3, which="both")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize="small")


def tracking_errors(
    t,
    position_error,
    rotation_error=None,
    *,
    bound: float | None = None,
    rotation_bound: float | None = None,
    ax: Axes | Sequence[Axes] | None = None,
    labels: Sequence[str] | None = None,
    title: str | None = None,
    band: bool = True,
) -> Figure:
    """Tracking errors against time on log scales (the paper's Fig. 4e).

    Usage with a `TrackResult`: `tracking_errors(res.t, res.position_error,
    res.rotation_error, bound=cobot_ik.paper.PAPER_POSITION_ERROR)`.

    The y axes are logarithmic: values below `ERROR_FLOOR` (1e-16), zeros included, are drawn
    at 1e-16, and the panel says so when that happens. A batch of curves is drawn as its median
    and the band from its minimum to its maximum (or, with `band=False`, every curve thin).

    Args:
        t: `(n,)` times, s.
        position_error: `(n,)` position error, m; or `(b, n)`, a batch (e.g. of perturbed
            paths).
        rotation_error: optional, the same shape, rad: drawn in a second panel below (in rad,
            not degrees: errors span many decades).
        bound: optional position bound, m (e.g. the paper's 2.5e-6), drawn dashed red.
        rotation_bound: optional rotation bound, rad, drawn dashed red.
        ax: axes to draw into instead of a new figure: one `Axes` (without
            `rotation_error`), or a sequence of two (position, rotation).
        labels: legend labels, one per curve; for a band, `labels[0]` names the batch.
        title: the figure's title.
        band: draw a batch as median and min-max band (else all curves).

    Returns:
        The figure.
    """
    t = np.asarray(t, float)
    if t.ndim != 1:
        raise ValueError(f"t must have shape (n,) (times, s), got {t.shape}.")
    errors = [("position", "m", position_error, bound)]
    if rotation_error is not None:
        errors.append(("rotation", "rad", rotation_error, rotation_bound))
    arrays = []
    for name, _, e, _ in errors:
        e = np.asarray(e, float)
        if e.ndim not in (1, 2) or e.shape[-1] != t.size:
            raise ValueError(
                f"{name}_error must have shape ({t.size},) or (b, {t.size}) to match t,"
                f" got {e.shape}."
            )
        arrays.append(e.reshape(-1, t.size))
    if len(arrays) == 2 and arrays[0].shape != arrays[1].shape:
        raise ValueError(
            f"rotation_error must have the shape of position_error {np.shape(position_error)},"
            f" got {np.shape(rotation_error)}."
        )
    b = arrays[0].shape[0]
    if labels is not None and len(labels) != (1 if b > 1 and band else b):
        raise ValueError(f"labels must hold one label per curve ({b}), got {len(labels)}.")
    if ax is None:
        fig = Figure(figsize=(7.5, 2.2 + 2.0 * len(arrays)), layout="constrained")
        axes = list(np.atleast_1d(fig.subplots(len(arrays), 1, sharex=True)))
    else:
        axes = [ax] if isinstance(ax, Axes) else list(ax)
        if len(axes) != len(arrays):
            raise ValueError(f"ax must hold {len(arrays)} Axes (one per error), got {len(axes)}.")
        fig = axes[0].figure
    for a, (name, unit, _, limit), e in zip(axes, errors, arrays, strict=True):
        _error_panel(a, t, e, name=name, unit=unit, bound=limit, labels=labels, band=band)
    axes[-1].set_xlabel("t (s)")
    if title:
        fig.suptitle(title)
    return fig
