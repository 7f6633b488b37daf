"""Cache-sized chunks inside one jitted computation, and batches aligned to XLA's vector loops.

The elementwise solvers materialise a few dozen intermediate arrays (see `_vec.materialize`).
For a large batch those arrays leave the 2 MB L2 cache and every stage becomes a trip to
memory; running the same computation over chunks of `CHUNK` elements in a loop keeps them in
cache (1.6x faster at 10^6 poses on the development machine). The loop reads each chunk with
`dynamic_slice` and writes it with `dynamic_update_slice`; the last chunk is shifted back to end
at the last element, so it overlaps its predecessor instead of needing padding (the overlap is
computed twice and written with the same values).

Lane alignment: XLA's CPU loops handle several elements per iteration (float64: 4 per 256-bit
register, two registers per iteration) and the leftover elements at the end of a loop in other
code (scalar or narrower), which rounds some results differently in the last bit. So the same
pose solved in batches of different lengths could differ by 2e-16. The batched entry points
therefore flatten their batch (if it has axes: a single unbatched pose or path is computed as
it is, for latency) and pad it, repeating the last element, to a multiple of `LANES`
before computing: every element then goes through the same vector code, and a
result is bit for bit the same whatever the length of the batch it was solved in, which is what
makes chunked and sharded runs equal the plain call exactly (tested on the development machine;
another CPU or XLA version may vectorise differently).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import jax.numpy as jnp

CHUNK = 32_768


LANES = 16
"""Batches are padded to a multiple of this. Measured on the development machine (256-bit code):
float64 ik and track need 8, optimize_swivel (whose `(batch, restarts)` arrays XLA loops over
differently) 16; float32 ik and track 16."""


def aligned_length(n: int) -> int:
    """`n` rounded up to a multiple of `LANES` (0 stays 0)."""
    return -(-n // LANES) * LANES


def flatten_pad(x, batch: tuple, core_ndim: int, m: int, keep_unbatched: bool = False):
    """`x` (batch axes broadcastable to `batch`, then `core_ndim` core axes) as `(m, *core)`:
    broadcast, flattened, and padded by repeating the last element. With `keep_unbatched`, an
    `x` without batch axes is returned as it is (it broadcasts)."""
    x = jnp.asarray(x)
    if keep_unbatched and x.ndim == core_ndim:
        return x
    core = x.shape[x.ndim - core_ndim :]
    n = math.prod(batch)
    x = jnp.broadcast_to(x, (*batch, *core)).reshape((n, *core))
    if m == n:
        return x
    return jnp.concatenate([x, jnp.broadcast_to(x[-1:], (m - n, *core))])


def unflatten(x, batch: tuple):
    """Inverse of `flatten_pad` on an output `(m, ...)`: `(*batch, ...)`."""
    return x[: math.prod(batch)].reshape((*batch, *x.shape[1:]))


def aligned_call(fn: Callable, args: tuple, core_ndims: tuple[int, ...]):
    """`fn(*args)` on the broadcast batch of `args` flattened and padded to a multiple of
    `LANES` (see the module doc); arguments as for `map_in_chunks`. Without batch axes (one
    pose) it is the plain `fn(*args)`: padding would double the latency of a single call."""
    batch = jnp.broadcast_shapes(
        *(a.shape[: a.ndim - k] for a, k in zip(args, core_ndims, strict=True))
    )
    if batch == ():
        return fn(*args)
    m = aligned_length(math.prod(batch))
    flat = [flatten_pad(a, batch, k, m) for a, k in zip(args, core_ndims, strict=True)]
    return jax.tree.map(lambda o: unflatten(o, batch), fn(*flat))


def map_in_chunks(fn: Callable, args: tuple, core_ndims: tuple[int, ...], chunk: int | None = None):
    """`fn(*args)` evaluated over the broadcast batch axes of `args`, in chunks.

    Args:
        fn: elementwise in the batch: `fn(*args)` for args with batch shape `B` returns a
            pytree of arrays with leading shape `B`.
        args: arrays; `args[i]` has `core_ndims[i]` trailing core axes. An argument with no
            batch axes is passed whole to every chunk.
        core_ndims: number of core (non-batch) axes of each argument.
        chunk: chunk length (default `CHUNK`); batches of at most `2 * chunk` elements are
            not split.
    """
    chunk = CHUNK if chunk is None else chunk
    batch_shapes = [a.shape[: a.ndim - k] for a, k in zip(args, core_ndims, strict=True)]
    batch = jnp.broadcast_shapes(*batch_shapes)
    n = math.prod(batch)
    if n <= 2 * chunk:
        return aligned_call(fn, args, core_ndims)

    flat = []
    for a, k, shape in zip(args, core_ndims, batch_shapes, strict=True):
        if shape == ():
            flat.append((False, a))
        else:
            core = a.shape[a.ndim - k :]
            flat.append((True, jnp.broadcast_to(a, batch + core).reshape((n, *core))))

    def run(start):
        chunk_args = [
            jax.lax.dynamic_slice_in_dim(a, start, chunk) if batched else a for batched, a in flat
        ]
        return fn(*chunk_args)

    out_shapes = jax.eval_shape(run, 0)
    init = jax.tree.map(lambda s: jnp.zeros((n, *s.shape[1:]), s.dtype), out_shapes)
    n_chunks = -(-n // chunk)

    def body(i, out):
        start = jnp.minimum(i * chunk, n - chunk)
        return jax.tree.map(
            lambda o, y: jax.lax.dynamic_update_slice_in_dim(o, y, start, 0), out, run(start)
        )

    out = jax.lax.fori_loop(0, n_chunks, body, init)
    return jax.tree.map(lambda o: o.reshape(batch + o.shape[1:]), out)
