"""The program of `retime` (`cobot_ik.paths.retiming`): the batch flattened, the grid first, the
spline's derivatives, the reachability analysis (`_reachability`) and the times, speeds and
accelerations at the samples; and a large batch in pieces on the CPU's cores."""

from __future__ import annotations

import math
import threading

import jax
import jax.numpy as jnp
import numpy as np

from ..core import _spline as spline
from ..core import _vec as v
from ..core._batch import host_array, map_in_chunks, map_parts, signature
from ..core._programs import program
from . import _reachability as reach
from ._retimed import Retimed, RetimeStatus

__all__ = ["PIECE", "in_pieces", "retime_paths"]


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


def in_pieces(args: tuple, batch: tuple, at_rest: bool = False) -> Retimed:
    """`retime_paths(*args, True, at_rest)` of concrete arguments, a batch of more than `PIECE`
    paths (`batch`, the broadcast batch shape), in pieces on the cores (`PIECE`), each piece's
    results written into
    NumPy-made arrays that JAX takes without a copy by the thread that computed it (the copies,
    some 260 MB for 1,000 paths of 1,001 samples, overlap the other pieces' computation)."""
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
    joined: list[np.ndarray] = []
    lock = threading.Lock()

    def piece(start: int, *piece_args) -> None:
        fields = [np.asarray(x) for x in retime_paths(*piece_args, True, at_rest)]
        with lock:
            if not joined:
                joined.extend(host_array((size, *x.shape[1:]), x.dtype) for x in fields)
        for out, x in zip(joined, fields, strict=True):
            out[start : start + PIECE] = x  # (an overlap rewritten with the same values)

    map_parts(
        piece,
        [(i, *p) for i, p in zip(starts, pieces, strict=True)],
        ("retime", signature(pieces[0])),
    )
    return Retimed(*(jax.device_put(x.reshape((*batch, *x.shape[1:]))) for x in joined))


@program(static_argnums=(6, 7))
def retime_paths(
    q, s, qd_max, qdd_max, start, end, valid: bool = False, at_rest: bool = False
) -> Retimed:
    """`Retimed` of the checked arguments of `retime` (`q (..., n, 7)`, `s (n,)` or `(..., n)`,
    `qd_max`, `qdd_max (..., 7)`, `start`, `end (...)`), a batch of more than `2 * PIECE` paths
    in chunks of `PIECE` paths; invalid paths flagged (`RetimeStatus.INVALID_INPUT`), unless
    `valid` says that every value is known to be usable (checked on the host: the program then
    leaves out the checks and the stand-ins, some 4% of its time for 64 paths). `at_rest`: every
    `end` is known to be 0 (the backward pass then computes the upper ends of its sets alone:
    `_reachability.controllable`)."""
    args = (q, s, qd_max, qdd_max, start, end)
    shapes = [a.shape[: a.ndim - k] for a, k in zip(args, _CORE_NDIMS, strict=True)]
    one = lambda *a: _retime_paths(*a, valid, at_rest)  # noqa: E731
    if math.prod(jnp.broadcast_shapes(*shapes)) <= 2 * PIECE:
        return one(*args)
    return map_in_chunks(one, args, _CORE_NDIMS, PIECE)


def _retime_paths(q, s, qd_max, qdd_max, start, end, known_valid: bool, at_rest: bool) -> Retimed:
    n = q.shape[-2]
    batch = jnp.broadcast_shapes(
        q.shape[:-2], s.shape[:-1], qd_max.shape[:-1], qdd_max.shape[:-1], start.shape, end.shape
    )
    size = math.prod(batch)
    if known_valid:  # (then every `where` below folds away)
        valid = jnp.ones(size, bool)
    else:
        valid = _valid(q, s, qd_max, qdd_max, start, end).reshape(size)
    # The grid axis first, the batch last (`_reachability`'s layout). Invalid paths are
    # computed on harmless stand-ins (at rest on a uniform grid) and flagged.
    q = jnp.where(valid, _grid_first(q, batch, (n, 7)), 0.0)
    shared = s.ndim == 1  # (one grid for every path: the spline's pivots computed once)
    if shared:  # (bad for every path or for none: the other paths' input does not count)
        if not known_valid:
            usable = jnp.all(jnp.isfinite(s)) & jnp.all(jnp.diff(s) > 0)
            s = jnp.where(usable, s, jnp.linspace(0.0, 1.0, n, dtype=q.dtype))
        s = s[:, None]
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
    lo, hi, feasible = reach.controllable(
        slopes, curvature, delta, qdd_max, top, end * end, bands, at_rest
    )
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
