"""Time-optimal retiming of joint paths under joint velocity and acceleration limits
(TOPP-RA, Pham & Pham, IEEE T-RO 2018), for a batch of paths in one call.

`retime(robot, q)` takes samples of geometric joint paths (`track`'s output, or any `(..., n,
7)` array), and gives each the fastest timing that keeps every joint within `qd_max` (rad/s)
and `qdd_max` (rad/s²): the path itself is unchanged (the tool passes through the same poses),
only the speed along it. The mathematics are in `cobot_ik.paths._reachability`, the program in
`_retime_program`, the result (`Retimed`, `RetimeStatus`) in `_retimed`; this module holds the
public call and its checks.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..arm.robot import Robot
from ..core._batch import on_the_cpu
from ._retime_program import PIECE, in_pieces, retime_paths
from ._retimed import Retimed, RetimeStatus
from ._track_types import TrackResult

__all__ = ["RetimeStatus", "Retimed", "retime"]


def retime(
    robot: Robot,
    q,
    *,
    s=None,
    qd_max=None,
    qdd_max=None,
    start_speed=0.0,
    end_speed=0.0,
) -> Retimed:
    """The fastest timing of each joint path within the joint velocity and acceleration limits
    (TOPP-RA's reachability analysis on the samples, `cobot_ik.paths._reachability`).

    Between its samples a path is the C² cubic spline through them in `s`, with not-a-knot ends
    (SciPy's `CubicSpline` default, as toppra's `SplineInterpolator`). The limits hold at every
    sample, the acceleration on both sides of it (toppra's "interpolation" discretisation);
    between samples the speed is within about a percent of the limit for a path sampled as
    finely as 1,001 samples over a few waypoints. The joints follow the same geometric path
    whatever its timing, so the retimed path of `track` passes through the same tool poses.

    Precision: the limits bind the path's second derivative, which a spline reads from second
    differences of the samples: float32 samples `Δs` apart carry a rounding noise of about
    `1e-7 |q| / Δs²` in it. For the paper's path (3,001 samples 1 ms apart) float32 gives a
    5% longer duration than float64 (2.73 s against 2.60 s); retime finely sampled paths in
    float64 (`jax.config.update("jax_enable_x64", True)`).

    Args:
        robot: the arm; its `qd_max` and `qdd_max` are the default limits.
        q: `(..., n, 7)` samples of joint paths, rad (n ≥ 2), or a `TrackResult`, whose `q`
            at its times `t` stand for the path (its parameter is then its time, s).
        s: the samples' path parameter, `(n,)` or `(..., n)`, strictly increasing. Default:
            uniform on [0, 1]. (The spline between the samples depends on it: another
            parameter of the same samples is another curve between them, and its timing differs
            by as much as the curves do.)
        qd_max: `(7,)` or `(..., 7)` joint velocity limits, rad/s, ≥ 0 (inf: none). Default
            the robot's.
        qdd_max: `(7,)` or `(..., 7)` joint acceleration limits, rad/s², ≥ 0 (inf: none).
            Default the robot's.
        start_speed, end_speed: path speed ds/dt at the first and last sample, ≥ 0, `()` or
            `(...)` (default 0: from rest to rest).

    Returns:
        `Retimed` (float64 or float32 as `q`); `Retimed.at(times)` samples it at any times.

    Raises:
        ValueError: outside `jit`, for input that `RetimeStatus.INVALID_INPUT` or
            `START_SPEED` would flag, naming the value; and for shapes that do not fit. Under
            `jit` only the shapes are checked and the rest is flagged in `status`.

    Under `jit` and `jax.grad`: `duration` is differentiable with respect to `q`, `s` and the
    limits (the derivative of the active constraints' timing; finite everywhere).

    Speed: a batch of more than `PIECE` (64) paths runs, outside `jit` on the CPU, in pieces
    of 64 paths on the cores, all through one compiled program (any larger batch compiles no
    other); under `jit`, in chunks of 64 paths inside the program. About 0.22-0.50 ms a path
    of 1,001 samples on 2 cores, 0.55-1.5 ms for one path (`benchmarks/retime.py`).
    """
    if isinstance(q, TrackResult):
        if s is not None:
            raise ValueError("give s or a TrackResult (whose times are its s), not both.")
        q, s = q.q, q.t
    q = _checks.float_array(q, "q")
    if q.ndim < 2 or q.shape[-1] != 7:
        raise ValueError(f"q must have shape (..., n, 7), got shape {q.shape}.")
    n = q.shape[-2]
    if n < 2:
        raise ValueError(f"a path needs at least 2 samples, got {n}.")
    dtype = q.dtype
    s = np.linspace(0.0, 1.0, n) if s is None else s
    s = _checks.float_array(s, "s", dtype)
    if s.ndim < 1 or s.shape[-1] != n:
        raise ValueError(f"s must have shape (n,) or (..., n) with n = {n}, got {s.shape}.")
    qd_max = _limit(robot.qd_max if qd_max is None else qd_max, "qd_max", dtype)
    qdd_max = _limit(robot.qdd_max if qdd_max is None else qdd_max, "qdd_max", dtype)
    start = _checks.float_array(start_speed, "start_speed", dtype)
    end = _checks.float_array(end_speed, "end_speed", dtype)
    args = (q, s, qd_max, qdd_max, start, end)
    try:
        batch = jnp.broadcast_shapes(
            q.shape[:-2],
            s.shape[:-1],
            qd_max.shape[:-1],
            qdd_max.shape[:-1],
            start.shape,
            end.shape,
        )
    except ValueError:
        raise ValueError(
            f"the batch axes of q {q.shape[:-2]}, s {s.shape[:-1]}, qd_max"
            f" {qd_max.shape[:-1]}, qdd_max {qdd_max.shape[:-1]}, start_speed {start.shape}"
            f" and end_speed {end.shape} do not broadcast."
        ) from None
    if not _checks.is_concrete(*args):
        return retime_paths(*args)
    _check_values(*args)
    big = math.prod(batch) > PIECE  # (then, on the CPU, in pieces on the cores)
    at_rest = not np.any(np.asarray(end))  # (the usual end: the backward pass halves)
    if big and on_the_cpu(args):
        out = in_pieces(args, batch, at_rest)
    else:
        out = retime_paths(*args, True, at_rest)
    _explain(out, start)
    return out


def _limit(x, name: str, dtype):
    x = _checks.float_array(x, name, dtype)
    if x.ndim < 1 or x.shape[-1] != 7:
        raise ValueError(f"{name} must have shape (7,) or (..., 7), got shape {x.shape}.")
    return x


def _first_bad(mask: np.ndarray) -> tuple:
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _check_values(q, s, qd_max, qdd_max, start, end) -> None:
    """One-line `ValueError`s for concrete input that `_valid` would flag (array methods, and
    the first bad entry looked for only where there is one: some 30 µs for one path)."""
    q, s = np.asarray(q), np.asarray(s)
    if not np.isfinite(q).all():
        raise ValueError(f"q must be finite; q{list(_first_bad(~np.isfinite(q)))} is not.")
    if not np.isfinite(s).all():
        raise ValueError(f"s must be finite; s{list(_first_bad(~np.isfinite(s)))} is not.")
    steps = np.diff(s, axis=-1)
    if not (steps > 0).all():
        at = _first_bad(~(steps > 0))
        raise ValueError(
            f"s must be strictly increasing; s{list(at)} = {float(s[at]):g} is followed by"
            f" {float(s[(*at[:-1], at[-1] + 1)]):g}."
        )
    qd_max, qdd_max = np.asarray(qd_max), np.asarray(qdd_max)
    for x, name in ((qd_max, "qd_max"), (qdd_max, "qdd_max")):
        if not (x >= 0).all():  # (False for NaN too)
            at = _first_bad(~(x >= 0))
            raise ValueError(
                f"{name} must be ≥ 0 (inf: no limit); {name}{list(at)} is {float(x[at])}."
            )
    if (np.isinf(qd_max) & np.isinf(qdd_max)).all(axis=-1).any():
        raise ValueError(
            "no joint has a finite qd_max or qdd_max: nothing limits the timing (give the limits,"
            " or a robot that has them)."
        )
    for x, name in ((start, "start_speed"), (end, "end_speed")):
        x = np.asarray(x)
        fine = np.isfinite(x) & (x >= 0)
        if not fine.all():
            at = _first_bad(~fine)
            raise ValueError(f"{name} must be finite and ≥ 0, got {float(x[at] if at else x)}.")


def _explain(out: Retimed, start) -> None:
    """Outside `jit`: a start speed beyond the limits is a `ValueError` (found by the
    computation: the controllable set of the first sample)."""
    status = np.asarray(out.status)
    bad = (status & RetimeStatus.START_SPEED) != 0
    if np.any(bad):
        at = _first_bad(bad) if bad.ndim else ()
        where = f" of path {list(at)}" if at else ""
        given = np.broadcast_to(np.asarray(start), bad.shape)[at]
        raise ValueError(
            f"the start speed{where}, {float(given):g}, is above what the limits allow at the"
            " first sample (give a lower start_speed, or higher limits)."
        )
