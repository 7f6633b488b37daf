"""The tracker's loop over the time steps: any one-step law (`_dls.METHODS`) in one `lax.scan`,
the joints written in place into arrays of the result's layout."""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["scan_steps", "speed_ratio"]


def speed_ratio(qd: jax.Array, qd_max: jax.Array) -> jax.Array:
    """`(..., n)` the largest `|qd_i| / qd_max_i` over the joints of `qd (..., n, 7)`, with
    `qd_max (..., 7)` (rad/s, inf: no limit, a ratio of 0)."""
    return jnp.max(jnp.abs(qd) / qd_max[..., None, :], axis=-1)


def scan_steps(step, carry, times, q0, keep, qd_max) -> tuple:
    """`lax.scan` of `step(carry, t) -> (carry, (q, qd, *scalars))` over `times`, into
    `(times, q, qd, *scalars, speed_ratio)` (the fields of `tracking.TrackResult`) whose batch
    is the first `keep` rows of `q0`'s (all of them if None), with the speed ratio of `qd` to
    `qd_max (..., 7)`.

    With a batch, q and qd are written at every step into buffers of the result's layout
    `(..., n, 7)`, the carry of the loop, updated in place: stacking the scan's `(n, ...)`
    outputs and moving the step axis after the batch afterwards is a strided pass over all of
    them, which cost a third of a 1,000-path run (3,001 steps). One path's joints are the scan's
    outputs, stacked at the end (XLA updated a one-path buffer, or the scan's output of stacked
    rows, in a loop over all of it: 1.7 ms a step). The scalars are the scan's outputs,
    transposed at the end (a 2-D transpose).
    """
    steps, batch, rows = times.shape[0], q0.shape[:-1], slice(keep)
    shape = batch if keep is None else (keep,)

    def stack(joints):  # `(*batch, 7)`, or `(steps, 7)` from one path's scan outputs
        joints = jnp.broadcast_arrays(*joints)
        return jnp.broadcast_to(jnp.stack(joints, -1), (*(batch or joints[0].shape), 7))

    def write(buffer, joints, i):
        row = stack(joints)[rows][..., None, :]
        return jax.lax.dynamic_update_slice(buffer, row, (0,) * len(shape) + (i, 0))

    def body(state, x):
        inner, buffers = state
        i, t = x
        inner, (q, qd, *scalars) = step(inner, t)
        if not batch:
            return (inner, buffers), (q, qd, *scalars)
        return (inner, (write(buffers[0], q, i), write(buffers[1], qd, i))), scalars

    # (like q0, so that under `shard_map` the buffers vary along the mesh as q0 does)
    buffers = tuple(jnp.zeros_like(q0, shape=(*shape, steps, 7)) for _ in range(2)) if batch else ()
    (_, buffers), outs = jax.lax.scan(body, (carry, buffers), (jnp.arange(steps), times))
    q, qd, *scalars = (*buffers, *outs) if batch else (stack(outs[0]), stack(outs[1]), *outs[2:])
    scalars = (jnp.moveaxis(jnp.broadcast_to(x, (steps, *batch)), 0, -1)[rows] for x in scalars)
    return (times, q, qd, *scalars, speed_ratio(qd, qd_max))
