"""A batch split over the CPU's cores: one program per part, called from one thread each.

XLA's CPU backend spreads a loop over its thread pool only when the loop is long. The tracker's
time step is some 190 loops over the batch, each too short at a thousand paths to be split, so
one `track` call kept about one core busy (1.24x from the second core, against 1.95x for a
single fused kernel). The same compiled program called on halves of the batch from two threads
runs them at once: the scan of 1,000 paths x 3,001 steps took 0.42 s instead of 0.80 s on the
2-core development machine.

The parts are lane-aligned (`_chunk.LANES`), so every result is bit for bit the one of the whole
batch in one program (tested). Used only where that is what runs anyway: concrete inputs on
CPU devices, outside any trace (under `jit` the computation is one program, as before).
"""

from __future__ import annotations

import concurrent.futures
import os
import threading
from collections.abc import Callable, Hashable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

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


def parts(rows: int, leaves: Sequence) -> int:
    """How many parts to run `rows` batch rows in: 1 inside a `jit` trace, or unless every leaf
    is a concrete array on a single CPU device (NumPy, or a `jax.Array` placed there) and there
    are at least `MIN_ROWS` rows a part; at most one part a core."""
    for x in leaves:
        if isinstance(x, jax.core.Tracer):
            return 1
        if isinstance(x, jax.Array) and (
            len(x.devices()) != 1 or next(iter(x.devices())).platform != "cpu"
        ):
            return 1
    if jax.default_backend() != "cpu" or isinstance(jnp.zeros(()), jax.core.Tracer):
        return 1  # (an array made here is a tracer while `jit` traces: the parts would leak)
    return max(1, min(cores(), rows // MIN_ROWS))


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
