"""Chunked evaluation of huge batches: one compilation, bounded memory, a progress bar.

The solvers are vectorised over any leading batch axes, but the memory one call needs grows
with the batch (`solve` holds about 0.2 MB of intermediates per pose, `ik` a few hundred bytes),
and every new batch size is a new compilation. `solve_in_chunks` runs a batched function over
fixed-size chunks of a batch of any length instead:

    sol = solve_in_chunks(lambda T: ck.solve(robot, T), T, chunk=4096)         # T (N, 4, 4)
    sol = solve_in_chunks(functools.partial(ck.ik, robot), T, swivel, branch)  # (N, ...) each

Every chunk has the same shapes (the last one is padded), so the function is compiled once;
the results are gathered chunk by chunk into NumPy arrays on the host.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import numpy as np

__all__ = ["DEFAULT_CHUNK", "solve_in_chunks"]

DEFAULT_CHUNK = 65_536
"""Default chunk length (batch elements per call)."""


def _check_chunk(chunk) -> int:
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk!r}.")
    return int(chunk)


def _batched(batched_args) -> tuple[list[np.ndarray], int]:
    """The arguments as NumPy arrays, and their common leading length."""
    if not batched_args:
        raise ValueError("solve_in_chunks needs at least one batched argument.")
    args = [np.asarray(a) for a in batched_args]
    for i, a in enumerate(args):
        if a.ndim == 0:
            raise ValueError(
                f"argument {i} of solve_in_chunks has no leading batch axis (a scalar): every"
                " positional argument must be batched; pass the others through a closure."
            )
    lengths = [a.shape[0] for a in args]
    if len(set(lengths)) > 1:
        raise ValueError(
            f"the batched arguments of solve_in_chunks must share their leading length, got"
            f" {lengths}."
        )
    return args, lengths[0]


def _check_outputs(leaves, size: int) -> None:
    for leaf in leaves:
        shape = np.shape(leaf)
        if not shape or shape[0] != size:
            raise ValueError(
                f"every output of fn must keep the leading batch axis (length {size}), got an"
                f" output of shape {shape}."
            )


def _progress_bar(progress, total: int):
    if progress is False or progress is None:
        return None
    from tqdm import tqdm

    options = {"total": total, "unit": "it"}
    if isinstance(progress, dict):
        options.update(progress)
    return tqdm(**options)


def solve_in_chunks(
    fn: Callable,
    *batched_args,
    chunk: int = DEFAULT_CHUNK,
    progress: bool | dict[str, Any] = False,
):
    """`fn(*batched_args)` evaluated over fixed-size chunks of the leading axis.

    Args:
        fn: a batched function: called with arrays of shape `(chunk, ...)` (the leading axis
            cut out of each argument), it returns a pytree of arrays (a NamedTuple such as
            `IKSolution`, a tuple, a dict, one array) each with the same leading length
            `chunk`, element `i` depending on element `i` of the inputs only. For example
            `lambda T: ck.solve(robot, T)` or `functools.partial(ck.ik, robot)`. Jit it
            (`jax.jit(fn)`) unless its work is already jitted inside, as in `ck.ik` and
            `ck.solve`: the chunks then reuse one compiled program.
        *batched_args: arrays (anything `np.asarray` takes) of shapes `(N, ...)`, all with the
            same leading length `N`. Every positional argument must have that batch axis;
            arguments without it (a robot, a scalar swivel angle, an objective) go into `fn`
            by a closure or `functools.partial`. They are converted to NumPy on the host and
            sent to the device one chunk at a time.
        chunk: the chunk length (> 0). Batches of `N <= chunk` elements are one call of `fn`
            on the whole batch (no padding); longer ones are cut into `ceil(N / chunk)` chunks
            of exactly `chunk` elements, the last one padded by repeating its last element
            (the padding's results are dropped), so that `fn` sees one shape and compiles once.
        progress: False (default) for no progress bar; True for a `tqdm` bar on stderr,
            counting batch elements; or a dict of `tqdm` keyword arguments for the bar (e.g.
            `{"desc": "solve", "unit": "pose", "delay": 1.0}`).

    Returns:
        The pytree that `fn` returns, with NumPy arrays of shape `(N, ...)` as leaves (the
        per-element shapes and dtypes of `fn`'s outputs). For `N = 0`, empty arrays of those
        shapes, found by `jax.eval_shape` (nothing is run or compiled).

    Memory: the device holds at most two chunks' inputs and outputs (the next chunk is sent
    while the previous one is copied back); the host holds the inputs and the preallocated
    outputs.

    Raises:
        ValueError: no batched argument, an argument without the leading axis (a scalar),
            leading lengths that differ, a chunk that is not a positive integer, or an output
            of `fn` without the leading batch axis.
    """
    chunk = _check_chunk(chunk)
    args, n = _batched(batched_args)
    if n == 0:
        spec = jax.eval_shape(fn, *[np.zeros((1, *a.shape[1:]), a.dtype) for a in args])
        _check_outputs(jax.tree.leaves(spec), 1)
        return jax.tree.map(lambda s: np.empty((0, *s.shape[1:]), s.dtype), spec)

    size = min(chunk, n)
    out = None
    bar = _progress_bar(progress, n)

    def piece(start: int) -> list[np.ndarray]:
        parts = [a[start : start + size] for a in args]
        pad = size - parts[0].shape[0]
        if pad:
            parts = [np.concatenate([p, np.repeat(p[-1:], pad, axis=0)]) for p in parts]
        return parts

    def collect(start: int, result) -> None:
        nonlocal out
        leaves = jax.tree.leaves(result)
        if out is None:
            _check_outputs(leaves, size)
            out = jax.tree.map(lambda x: np.empty((n, *x.shape[1:]), x.dtype), result)
        count = min(size, n - start)
        for target, leaf in zip(jax.tree.leaves(out), leaves, strict=True):
            target[start : start + count] = np.asarray(leaf)[:count]
        if bar is not None:
            bar.update(count)

    try:
        pending = None
        for start in range(0, n, size):
            result = fn(*piece(start))  # dispatched asynchronously: overlaps the copy below
            if pending is not None:
                collect(*pending)
            pending = (start, result)
        collect(*pending)
    finally:
        if bar is not None:
            bar.close()
    return out
