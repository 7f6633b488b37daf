"""The batching layer: vector-lane alignment, cache-sized chunks, and parts on the CPU cores.

Every batched entry point (`ik`, `ik_all`, `solve`, `optimize_swivel`, `track`, and through them
`solve_in_chunks` and `sharded`) goes through the functions here.

## Chunks and lane alignment

Cache-sized chunks inside one jitted computation, and batches aligned to XLA's vector loops.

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

## Parts on the cores

A batch split over the CPU's cores: one program per part, called from one thread each.

XLA's CPU backend spreads a loop over its thread pool only when the loop is long. The tracker's
time step is some 190 loops over the batch, each too short at a thousand paths to be split, so
one `track` call kept about one core busy (1.24x from the second core, against 1.95x for a
single fused kernel). The same compiled program called on halves of the batch from two threads
runs them at once: the scan of 1,000 paths x 3,001 steps took 0.42 s instead of 0.80 s on the
2-core development machine.

The parts are lane-aligned (`_batch.LANES`), so every result is bit for bit the one of the whole
batch in one program (tested). Used only where that is what runs anyway: concrete inputs on
CPU devices, outside any trace (under `jit` the computation is one program, as before).
"""

from __future__ import annotations

import concurrent.futures
import math
import os
import threading
from collections.abc import Callable, Hashable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ._programs import program, tracing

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
    broadcast, flattened, and padded by repeating the last element (an empty batch: with
    zeros). With `keep_unbatched`, an `x` without batch axes is returned as it is (it
    broadcasts)."""
    x = jnp.asarray(x)
    if keep_unbatched and x.ndim == core_ndim:
        return x
    core = x.shape[x.ndim - core_ndim :]
    n = math.prod(batch)
    if n == 0:
        return jnp.zeros((m, *core), x.dtype)
    x = jnp.broadcast_to(x, (*batch, *core)).reshape((n, *core))
    if m == n:
        return x
    return jnp.concatenate([x, jnp.broadcast_to(x[-1:], (m - n, *core))])


def cut_rows(x, core_ndim: int, start: int, stop: int):
    """Rows `start:stop` of a flattened batch `x` with `core_ndim` core axes; an `x` without
    batch axes stays whole (it broadcasts)."""
    return x[start:stop] if jnp.ndim(x) > core_ndim else x


def unflatten(x, batch: tuple):
    """Inverse of `flatten_pad` on an output `(m, ...)`: `(*batch, ...)`."""
    return x[: math.prod(batch)].reshape((*batch, *x.shape[1:]))


BUCKETED = 4096
"""Batches of at most this many elements are padded to a bucket length (`bucket_length`)."""


def bucket_length(n: int, largest: int = BUCKETED) -> int:
    """The length a batch of `n` is padded to by `aligned_call(..., bucket=True)`: 16, 32 or
    64 up to 64 (an empty batch too); 80, 96, 112 or 128 up to 128; then eight lengths an
    octave (144, 160, ..., 256, 288, ...: at most 12.5% padding) up to `BUCKETED`; above,
    `aligned_length(n)`. Above `largest` (at most `BUCKETED`) too.

    The search behind `solve` and `optimize_swivel` compiles for 10-20 s per batch length,
    and runs for a few microseconds a pose: batches of 1 to 16 poses share one program, and
    any batch up to `BUCKETED` one of 46 more."""
    if n > min(largest, BUCKETED):
        return aligned_length(n)
    if n <= 4 * LANES:
        return max(LANES, 1 << (n - 1).bit_length())
    step = max(LANES, 1 << ((n - 1).bit_length() - 4))  # n in (2^k, 2^(k+1)]: 2^(k-3)
    return -(-n // step) * step


def aligned_call(fn: Callable, args: tuple, core_ndims: tuple[int, ...], bucket: bool = False):
    """`fn(*args)` on the broadcast batch of `args` flattened and padded to a multiple of
    `LANES` (see the module doc); arguments as for `map_in_chunks`. Without batch axes (one
    pose) it is the plain `fn(*args)`: padding would double the latency of a single `ik` (and
    add 45% to a single `solve`).

    With `bucket`, a batch (an empty one too) is padded to `bucket_length` instead: for a
    jitted `fn` that compiles slowly and runs fast, fewer lengths are compiled."""
    shapes = [a.shape[: a.ndim - k] for a, k in zip(args, core_ndims, strict=True)]
    if not any(shapes):  # (one pose: no broadcasting to do)
        return fn(*args)
    batch = jnp.broadcast_shapes(*shapes)
    n = math.prod(batch)
    m = bucket_length(n) if bucket else aligned_length(n)
    return _unflatten_all(fn(*_flatten_all(tuple(args), tuple(core_ndims), batch, m)), batch)


@program(static_argnums=(1, 2, 3))
def _flatten_all(args: tuple, core_ndims: tuple, batch: tuple, m: int) -> list:
    """`flatten_pad` of every argument, in one dispatch (a call outside `jit` would otherwise
    pay some 20 small ones, about 1 ms: more than a one-pose `solve`)."""
    return [flatten_pad(a, batch, k, m) for a, k in zip(args, core_ndims, strict=True)]


@program(static_argnums=1)
def _unflatten_all(out, batch: tuple):
    """`unflatten` of every leaf of `out`, in one dispatch."""
    return jax.tree.map(lambda o: unflatten(o, batch), out)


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


MIN_ROWS = 32
"""The smallest part (rows). Two parts of 16 paths already tracked 1.6x faster than one call
of 32 on the development machine's 2 cores; smaller parts are not worth a thread."""

_pool: concurrent.futures.ThreadPoolExecutor | None = None
_lock = threading.Lock()
_compiled: set = set()


def cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # (not on every platform)
        return os.cpu_count() or 1


def on_the_cpu(leaves: Sequence) -> bool:
    """Whether every leaf is a concrete array on a single CPU device (NumPy, or a `jax.Array`
    placed there), outside any `jit` trace, with the CPU as JAX's default backend: where a
    batch may be cut into parts run from threads of this process."""
    for x in leaves:
        if isinstance(x, jax.core.Tracer):
            return False
        if isinstance(x, jax.Array) and (
            len(x.devices()) != 1 or next(iter(x.devices())).platform != "cpu"
        ):
            return False
    if jax.default_backend() != "cpu":
        return False
    # (an array made here is a tracer while `jit` traces: the parts would leak; looked for only
    # where a transformation is in progress, for the array is a dispatch of some 70 µs)
    return not tracing() or not isinstance(jnp.zeros(()), jax.core.Tracer)


def parts(rows: int, leaves: Sequence) -> int:
    """How many parts to run `rows` batch rows in: 1 unless `on_the_cpu(leaves)` and there are
    at least `MIN_ROWS` rows a part; at most one part a core."""
    if not on_the_cpu(leaves):
        return 1
    return max(1, min(cores(), rows // MIN_ROWS))


def host_array(shape: tuple, dtype) -> np.ndarray:
    """An uninitialised NumPy array whose data is aligned as XLA's CPU client wants it (64
    bytes), so that `jax.device_put` takes it as a `jax.Array` without a copy (it then owns it:
    write it before, never after)."""
    dtype = np.dtype(dtype)
    size = math.prod(shape) * dtype.itemsize
    raw = np.empty(size + _ALIGN, np.uint8)
    start = -raw.ctypes.data % _ALIGN
    return raw[start : start + size].view(dtype).reshape(shape)


_ALIGN = 64


def map_parts(fn: Callable, args: Sequence[tuple], key: Hashable) -> list:
    """`[fn(*a) for a in args]`, the calls running concurrently (a thread each), ready.

    `key` names what `fn` compiles for these arguments (all parts must have the same shapes):
    the first call with a new key runs alone first, so that the program is compiled once and
    not by every thread at the same time.
    """
    global _pool
    with _lock:
        if _pool is None:
            _pool = concurrent.futures.ThreadPoolExecutor(cores(), "cobot-ik")
        first = key not in _compiled
    results = {}
    if first:
        results[0] = jax.block_until_ready(fn(*args[0]))
        with _lock:
            _compiled.add(key)
    pending = {
        i: _pool.submit(lambda a: jax.block_until_ready(fn(*a)), a)
        for i, a in enumerate(args)
        if i not in results
    }
    results.update({i: f.result() for i, f in pending.items()})
    return [results[i] for i in range(len(args))]


def signature(tree) -> tuple:
    """A hashable description of a pytree of arrays: its structure, shapes and dtypes."""
    leaves, treedef = jax.tree.flatten(tree)
    types = tuple((np.shape(x), str(getattr(x, "dtype", type(x)))) for x in leaves)
    return treedef, types, bool(jax.config.read("jax_enable_x64"))
