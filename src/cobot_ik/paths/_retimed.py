"""The result of `retime` (`cobot_ik.paths.retiming`): `Retimed`, its sampling at any times
(`Retimed.at`), and `RetimeStatus`."""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..core import _spline as spline
from ..core._programs import program

__all__ = ["RetimeStatus", "Retimed"]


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
