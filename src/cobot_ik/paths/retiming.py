"""Time-optimal retiming of joint paths under joint velocity and acceleration limits
(TOPP-RA, Pham & Pham, IEEE T-RO 2018), for a batch of paths in one call.

`retime(robot, q)` takes samples of geometric joint paths (`track`'s output, or any `(..., n,
7)` array), and gives each the fastest timing that keeps every joint within `qd_max` (rad/s)
and `qdd_max` (rad/s²): the path itself is unchanged (the tool passes through the same poses),
only the speed along it. The mathematics are in `cobot_ik.paths._reachability`; this module
holds the public call, its checks and the result's sampling.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..arm.robot import Robot
from ..core import _spline as spline
from ..core import _vec as v
from ..core._batch import host_array, map_in_chunks, map_parts, on_the_cpu, signature
from ..core._programs import program
from . import _reachability as reach
from ._track_types import TrackResult

__all__ = ["RetimeStatus", "Retimed", "retime"]


class RetimeStatus(enum.IntFlag):
    """Bit flags of `Retimed.status` (an int32 array, one per path).

    Failures (`ok` is False; the path is then reported at rest at its start: `sd`, `qd`, `qdd`
    zero, `t[1:]` and `duration` inf):

    - INVALID_INPUT: samples or `s` not finite, `s` not strictly increasing, a limit negative
      or NaN, a start or end speed negative or not finite, or no finite limit on any joint
      (only detected under `jit`; outside it such input raises `ValueError`).
    - START_SPEED: the start speed is above what the limits allow at the first sample.
    - END_SPEED: the end speed is above what the limits allow at the last sample.
    - INFEASIBLE: no timing within the limits reaches the end: the path must stand still
      over an interval (a zero limit on a joint that moves), or the end speed cannot be
      reached from the start.
    """

    OK = 0
    INVALID_INPUT = 1 << 0
    START_SPEED = 1 << 1
    END_SPEED = 1 << 2
    INFEASIBLE = 1 << 3


class Retimed(NamedTuple):
    """Result of `retime`: the samples of each path with their times; the batch axes first.

    Attributes:
        t: `(..., n)` time of each sample, s; `t[..., 0] = 0`.
        duration: `(...)` time of the whole path, s (`t[..., -1]`).
        s: `(..., n)` the samples' path parameter (as given, or uniform on [0, 1]).
        sd: `(..., n)` path speed ds/dt at the samples, path units per second.
        sdd: `(..., n)` path acceleration d²s/dt², constant between two samples: entry `i` is
            that of `[s_i, s_(i+1)]`, the last entry that of the last interval.
        q: `(..., n, 7)` the samples, rad.
        qd: `(..., n, 7)` joint velocities at the samples, rad/s.
        qdd: `(..., n, 7)` joint accelerations at the samples, rad/s², with `sdd` (the joint
            accelerations jump at the samples; both sides are within the limits).
        dq_ds: `(..., n, 7)` the path's derivative dq/ds at the samples (of its spline).
        ok: `(...)` bool, False where `status` holds a failure.
        status: `(...)` int32, `RetimeStatus` flags.
    """

    t: jax.Array
    duration: jax.Array
    s: jax.Array
    sd: jax.Array
    sdd: jax.Array
    q: jax.Array
    qd: jax.Array
    qdd: jax.Array
    dq_ds: jax.Array
    ok: jax.Array
    status: jax.Array

    def at(self, times) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Joint angles, velocities and accelerations at `times` `(..., m)` (or `(m,)` for every
        path), s, each clamped into `[0, duration]`: `(q, qd, qdd)`, each `(..., m, 7)` (rad,
        rad/s, rad/s²). Between two samples the path is the spline through them and `sdd` is
        constant, so `s(t)` is a parabola there."""
        times = _checks.float_array(times, "times", self.t.dtype)
        if np.ndim(times) < 1:
            raise ValueError(f"times must have shape (..., m), got shape {np.shape(times)}.")
        if _checks.is_concrete(times):
            _checks.finite(times, "times")
        return _at(self, times)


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
        return _retime(*args)
    _check_values(*args)
    big = math.prod(batch) > PIECE  # (then, on the CPU, in pieces on the cores)
    out = _in_pieces(args, batch) if big and on_the_cpu(args) else _retime(*args)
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


def _valid(q, s, qd_max, qdd_max, start, end) -> jax.Array:
    """`(...)` whether a path's input is usable (what `_check_values` refuses otherwise)."""
    ok = jnp.all(jnp.isfinite(q), axis=(-2, -1))
    ok &= jnp.all(jnp.isfinite(s), axis=-1) & jnp.all(jnp.diff(s, axis=-1) > 0, axis=-1)
    for x in (qd_max, qdd_max):
        ok &= jnp.all(x >= 0, axis=-1)  # (False for NaN)
    ok &= jnp.any(jnp.isfinite(qd_max) | jnp.isfinite(qdd_max), axis=-1)
    for x in (start, end):
        ok &= jnp.isfinite(x) & (x >= 0)
    return ok


PIECE = 64
"""Paths retimed by one program at a time in a larger batch: outside `jit` on the CPU, pieces
of `PIECE` paths (the last one shifted back to end at the last path) run on the cores from a
thread each (`_batch.map_parts`), all through the one program of `PIECE` paths; under `jit`,
a loop over chunks of `PIECE` paths inside the program (`_batch.map_in_chunks`), for a batch of
more than `2 * PIECE`. A piece's arrays stay small enough to be reused from one piece to the
next, where those of the whole batch (some 450 MB for 1,000 paths of 1,001 samples) were
allocated and first touched at every call. 1,000 paths of 1,001 samples, the old call against
the pieces, on 2 cores: see `benchmarks/results.md` (retiming)."""

_CORE_NDIMS = (2, 1, 1, 1, 0, 0)  # (q, s, qd_max, qdd_max, start, end)


def _in_pieces(args: tuple, batch: tuple) -> Retimed:
    """`_retime(*args)` of concrete arguments, a batch of more than `PIECE` paths (`batch`, the
    broadcast batch shape), in pieces on the cores (`PIECE`), joined into NumPy-made arrays
    that JAX takes without a copy."""
    shapes = [a.shape[: a.ndim - k] for a, k in zip(args, _CORE_NDIMS, strict=True)]
    size = math.prod(batch)
    flat = [
        np.broadcast_to(a, (*batch, *a.shape[a.ndim - k :])).reshape((size, *a.shape[a.ndim - k :]))
        if shape
        else a
        for a, k, shape in zip(args, _CORE_NDIMS, shapes, strict=True)
    ]
    starts = [*range(0, size - PIECE, PIECE), size - PIECE]
    pieces = [
        tuple(a[i : i + PIECE] if shape else a for a, shape in zip(flat, shapes, strict=True))
        for i in starts
    ]
    done = map_parts(_retime, pieces, ("retime", signature(pieces[0])))
    joined = []
    for field in zip(*done, strict=True):
        first = np.asarray(field[0])
        out = host_array((size, *first.shape[1:]), first.dtype)
        for i, x in zip(starts, field, strict=True):
            out[i : i + PIECE] = np.asarray(x)  # (an overlap rewritten with the same values)
        joined.append(jax.device_put(out.reshape((*batch, *first.shape[1:]))))
    return Retimed(*joined)


@program
def _retime(q, s, qd_max, qdd_max, start, end) -> Retimed:
    args = (q, s, qd_max, qdd_max, start, end)
    shapes = [a.shape[: a.ndim - k] for a, k in zip(args, _CORE_NDIMS, strict=True)]
    if math.prod(jnp.broadcast_shapes(*shapes)) <= 2 * PIECE:
        return _retime_paths(*args)
    return map_in_chunks(_retime_paths, args, _CORE_NDIMS, PIECE)


def _retime_paths(q, s, qd_max, qdd_max, start, end) -> Retimed:
    n = q.shape[-2]
    batch = jnp.broadcast_shapes(
        q.shape[:-2], s.shape[:-1], qd_max.shape[:-1], qdd_max.shape[:-1], start.shape, end.shape
    )
    size = math.prod(batch)
    valid = _valid(q, s, qd_max, qdd_max, start, end).reshape(size)
    # The grid axis first, the batch last (`_reachability`'s layout). Invalid paths are
    # computed on harmless stand-ins (at rest on a uniform grid) and flagged.
    q = jnp.where(valid, _grid_first(q, batch, (n, 7)), 0.0)
    shared = s.ndim == 1  # (one grid for every path: the spline's pivots computed once)
    if shared:  # (bad for every path or for none: the other paths' input does not count)
        usable = jnp.all(jnp.isfinite(s)) & jnp.all(jnp.diff(s) > 0)
        s = jnp.where(usable, s, jnp.linspace(0.0, 1.0, n, dtype=q.dtype))[:, None]
    else:
        uniform = jnp.linspace(0.0, 1.0, n, dtype=q.dtype)[:, None]
        s = jnp.where(valid, _grid_first(s, batch, (n,)), uniform)
    qd_max = jnp.where(valid, _grid_first(qd_max, batch, (7,)), 1.0)
    qdd_max = jnp.where(valid, _grid_first(qdd_max, batch, (7,)), 1.0)
    start = jnp.where(valid, jnp.broadcast_to(start, batch).reshape(size), 0.0)
    end = jnp.where(valid, jnp.broadcast_to(end, batch).reshape(size), 0.0)

    slopes = spline.not_a_knot_slopes(s[:, None], q)  # (n, 7, B)
    curvature = spline.knot_second_derivatives(s[:, None], q, slopes)
    delta = jnp.diff(s, axis=0)
    small = size <= reach.SMALL_BATCH
    bands = reach.stage_bands(slopes, curvature, delta, qdd_max) if small else None
    top = reach.limit_x(slopes, curvature, delta, qd_max, qdd_max, bands)
    lo, hi, feasible = reach.controllable(slopes, curvature, delta, qdd_max, top, end * end, bands)
    start_x = start * start
    start_ok = start_x <= hi[0] + reach.slack(hi[0])
    x, u = reach.greedy(slopes, curvature, delta, qdd_max, lo, hi, start_x, bands)

    sd = v.safe_sqrt(x)  # (n, B); (a zero derivative at rest, not an infinite one)
    speeds = sd[:-1] + sd[1:]
    stall = jnp.any(speeds <= 0, axis=0)
    dt = 2 * delta / jnp.where(speeds > 0, speeds, 1.0)
    end_ok = feasible[-1]
    ok = valid & feasible[0] & start_ok & ~stall
    status = jnp.where(valid, 0, RetimeStatus.INVALID_INPUT)
    status |= jnp.where(valid & ~start_ok, RetimeStatus.START_SPEED, 0)
    status |= jnp.where(valid & ~end_ok, RetimeStatus.END_SPEED, 0)
    status |= jnp.where(valid & end_ok & (~feasible[0] | stall), RetimeStatus.INFEASIBLE, 0)

    t = jnp.concatenate([jnp.zeros_like(dt[:1]), jnp.cumsum(dt, axis=0)])
    sdd = jnp.concatenate([u, u[-1:]])
    qd = slopes * sd[:, None]
    qdd = curvature * x[:, None] + slopes * sdd[:, None]
    first = (jnp.arange(n) == 0)[:, None]
    t = jnp.where(ok, t, jnp.where(first, 0.0, jnp.inf))
    back = lambda x, core: _batch_first(x, batch, core)  # noqa: E731
    return Retimed(
        t=back(t, (n,)),
        duration=jnp.where(ok, t[-1], jnp.inf).reshape(batch),
        s=back(jnp.broadcast_to(s, (n, size)), (n,)),
        sd=back(jnp.where(ok, sd, 0.0), (n,)),
        sdd=back(jnp.where(ok, sdd, 0.0), (n,)),
        q=back(q, (n, 7)),
        qd=back(jnp.where(ok, qd, 0.0), (n, 7)),
        qdd=back(jnp.where(ok, qdd, 0.0), (n, 7)),
        dq_ds=back(slopes, (n, 7)),
        ok=ok.reshape(batch),
        status=status.astype(jnp.int32).reshape(batch),
    )


def _grid_first(x, batch: tuple, core: tuple):
    """`x` (batch axes broadcastable to `batch`, then `core`) as `(*core, B)`: the batch
    flattened and last."""
    x = jnp.broadcast_to(x, (*batch, *core)).reshape((-1, *core))
    return jnp.moveaxis(x, 0, -1)


def _batch_first(x, batch: tuple, core: tuple):
    """The inverse of `_grid_first`: `(*core, B)` as `(*batch, *core)`."""
    return jnp.moveaxis(x, -1, 0).reshape((*batch, *core))


@program
def _at(r: Retimed, times) -> tuple[jax.Array, jax.Array, jax.Array]:
    n = r.t.shape[-1]
    batch = jnp.broadcast_shapes(r.t.shape[:-1], times.shape[:-1])
    t_all = jnp.broadcast_to(r.t, (*batch, n))
    times = jnp.clip(times, 0.0, r.duration[..., None])
    times = jnp.broadcast_to(times, (*batch, times.shape[-1]))
    find = jnp.vectorize(
        lambda t, x: jnp.searchsorted(t, x, side="right"), signature="(n),(m)->(m)"
    )
    i = jnp.clip(find(t_all, times) - 1, 0, n - 2)
    pick = lambda x: jnp.take_along_axis(jnp.broadcast_to(x, (*batch, n)), i, axis=-1)  # noqa: E731
    tau = jnp.maximum(times - pick(r.t), 0.0)
    sd0, u = pick(r.sd), pick(r.sdd)
    s_lo = pick(r.s)
    s_hi = jnp.take_along_axis(jnp.broadcast_to(r.s, (*batch, n)), i + 1, axis=-1)
    s = jnp.clip(s_lo + sd0 * tau + u * tau * tau / 2, s_lo, s_hi)
    sd = jnp.maximum(sd0 + u * tau, 0.0)
    full = lambda x: jnp.broadcast_to(x, (*batch, *x.shape[-2:]))  # noqa: E731
    q, dq, ddq = spline.hermite(jnp.broadcast_to(r.s, (*batch, n)), full(r.q), full(r.dq_ds), i, s)
    return q, dq * sd[..., None], ddq * (sd * sd)[..., None] + dq * u[..., None]
