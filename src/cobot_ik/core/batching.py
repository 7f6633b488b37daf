"""Huge batches: in chunks (one compilation, bounded memory, a progress bar), and over devices.

The solvers are vectorised over any leading batch axes, but the memory one call needs grows
with the batch (`solve` holds about 0.2 MB of intermediates per pose, `ik` a few hundred bytes),
and every new batch size is a new compilation. `solve_in_chunks` runs a batched function over
fixed-size chunks of a batch of any length instead:

    sol = solve_in_chunks(lambda T: ck.solve(robot, T), T, chunk=4096)         # T (N, 4, 4)
    sol = solve_in_chunks(functools.partial(ck.ik, robot), T, swivel, branch)  # (N, ...) each

Every chunk has the same shapes (the last one is padded), so the function is compiled once;
the results are gathered chunk by chunk into NumPy arrays on the host. Batches larger than
memory stream: the inputs may be anything sliced a chunk at a time (`NpyReader` for a `.npy`
file, an `h5py` or `zarr` dataset), and `out=` takes each chunk's results as they come:

    solve_in_chunks(fn, NpyReader("poses.npy"), out=lambda start, sol: ...)

`sharded(fn)` splits the batch over all devices instead (a 1-D mesh, `jax.shard_map`), with
results equal to the plain call bit for bit; `shard_batch` places arrays that way.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = [
    "BATCH_AXIS",
    "DEFAULT_CHUNK",
    "NpyReader",
    "batch_mesh",
    "shard_batch",
    "sharded",
    "solve_in_chunks",
]

DEFAULT_CHUNK = 65_536
"""Default chunk length (batch elements per call)."""


def _check_chunk(chunk) -> int:
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
        raise ValueError(f"chunk must be a positive integer, got {chunk!r}.")
    return int(chunk)


def _shape(a) -> tuple[int, ...]:
    return tuple(a.shape) if hasattr(a, "shape") else np.shape(a)


def _leading_length(leaves, what: str) -> int:
    """The common leading length of the argument leaves of `what` (checked)."""
    if not leaves:
        raise ValueError(f"{what} needs at least one batched argument.")
    for i, a in enumerate(leaves):
        if not _shape(a):
            raise ValueError(
                f"argument {i} of {what} (counting the leaves of pytree arguments) has"
                " no leading batch axis (a scalar): every positional argument must be batched;"
                " pass the others through a closure."
            )
    lengths = [_shape(a)[0] for a in leaves]
    if len(set(lengths)) > 1:
        raise ValueError(
            f"the batched arguments of {what} must share their leading length, got {lengths}."
        )
    return lengths[0]


def _sliceable(a) -> bool:
    """Read a slice at a time (an array-like with a shape, such as a memory map, `NpyReader`
    or an h5py dataset), rather than converted whole by `np.asarray`."""
    return (
        not isinstance(a, np.ndarray | jax.Array)
        and hasattr(a, "shape")
        and hasattr(a, "__getitem__")
    )


def _batched(batched_args) -> tuple[list, object, int]:
    """The leaves of the arguments (NumPy arrays, or array-likes read a slice at a time), their
    tree, and their common leading length."""
    leaves, tree = jax.tree.flatten(tuple(batched_args), is_leaf=_sliceable)
    args = [a if _sliceable(a) else np.asarray(a) for a in leaves]
    return args, tree, _leading_length(args, "solve_in_chunks")


def _check_outputs(leaves, size: int) -> None:
    for leaf in leaves:
        shape = np.shape(leaf)
        if not shape or shape[0] != size:
            raise ValueError(
                f"every output of fn must keep the leading batch axis (length {size}), got an"
                f" output of shape {shape}."
            )


def progress_bar(progress, total: int):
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
    out: Callable[[int, Any], None] | None = None,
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
        *batched_args: arrays (anything `np.asarray` takes) of shapes `(N, ...)`, or pytrees
            of them (a batch of paths, e.g. `LinePath` with fields `(N, 3)`), all with the
            same leading length `N`. Every positional argument must have that batch axis;
            arguments without it (a robot, a scalar swivel angle, an objective) go into `fn`
            by a closure or `functools.partial`. They are converted to NumPy on the host and
            sent to the device one chunk at a time. Array-likes that are not NumPy or JAX
            arrays but have a `shape` and take slices (`NpyReader`, `np.memmap`, an h5py
            dataset) are read one chunk at a time instead, for batches larger than memory.
        chunk: the chunk length (> 0). Batches of `N <= chunk` elements are one call of `fn`
            on the whole batch (no padding); longer ones are cut into `ceil(N / chunk)` chunks
            of exactly `chunk` elements, the last one padded by repeating its last element
            (the padding's results are dropped), so that `fn` sees one shape and compiles once.
        progress: False (default) for no progress bar; True for a `tqdm` bar on stderr,
            counting batch elements; or a dict of `tqdm` keyword arguments for the bar (e.g.
            `{"desc": "solve", "unit": "pose", "delay": 1.0}`).
        out: None (default) to gather the results into NumPy arrays of length `N`; or a
            function `out(start, result)`, called for each chunk in order with the index of
            its first element and its results (the pytree of `fn`, NumPy leaves of leading
            length `min(chunk, N - start)`, the padding dropped), which may write them to a
            file or reduce them; the arrays are reused by no one, so it may keep them.

    Returns:
        The pytree that `fn` returns, with NumPy arrays of shape `(N, ...)` as leaves (the
        per-element shapes and dtypes of `fn`'s outputs). For `N = 0`, empty arrays of those
        shapes, found by `jax.eval_shape` (nothing is run or compiled). None when `out` is
        given.

    Memory: the device holds at most two chunks' inputs and outputs (the next chunk is sent
    while the previous one is copied back). The host holds the inputs (unless they are read a
    chunk at a time) and the outputs (unless `out` takes them); with both, memory is bounded
    by the chunk length whatever `N` is (10^7 poses solved by `ik` from an `NpyReader` in
    chunks of 65,536 peak under 1 GiB; see `benchmarks/memory.py`).

    Raises:
        ValueError: no batched argument, an argument without the leading axis (a scalar),
            leading lengths that differ, a chunk that is not a positive integer, or an output
            of `fn` without the leading batch axis.
    """
    chunk = _check_chunk(chunk)
    args, tree, n = _batched(batched_args)
    call = lambda leaves: fn(*jax.tree.unflatten(tree, leaves))  # noqa: E731
    if out is not None and not callable(out):
        raise ValueError(f"out must be None or a function out(start, result), got {out!r}.")
    if n == 0:
        dtypes = [np.dtype(getattr(a, "dtype", np.float64)) for a in args]
        blank = [np.zeros((1, *a.shape[1:]), d) for a, d in zip(args, dtypes, strict=True)]
        spec = jax.eval_shape(call, blank)
        _check_outputs(jax.tree.leaves(spec), 1)
        empty = jax.tree.map(lambda s: np.empty((0, *s.shape[1:]), s.dtype), spec)
        return None if out is not None else empty

    size = min(chunk, n)
    gathered = None
    bar = progress_bar(progress, n)

    def piece(start: int) -> list[np.ndarray]:
        parts = [np.asarray(a[start : start + size]) for a in args]
        pad = size - parts[0].shape[0]
        if pad:
            parts = [np.concatenate([p, np.repeat(p[-1:], pad, axis=0)]) for p in parts]
        return parts

    def collect(start: int, result) -> None:
        nonlocal gathered
        leaves = jax.tree.leaves(result)
        if start == 0:
            _check_outputs(leaves, size)
        count = min(size, n - start)
        if out is not None:
            out(start, jax.tree.map(lambda x: np.asarray(x)[:count], result))
        else:
            if gathered is None:
                gathered = jax.tree.map(lambda x: np.empty((n, *x.shape[1:]), x.dtype), result)
            for target, leaf in zip(jax.tree.leaves(gathered), leaves, strict=True):
                target[start : start + count] = np.asarray(leaf)[:count]
        if bar is not None:
            bar.update(count)

    try:
        pending = None
        for start in range(0, n, size):
            result = call(piece(start))  # dispatched asynchronously: overlaps the copy below
            if pending is not None:
                collect(*pending)
            pending = (start, result)
        collect(*pending)
    finally:
        if bar is not None:
            bar.close()
    return gathered


class NpyReader:
    """A `.npy` file read a slice at a time, for `solve_in_chunks` on batches larger than memory.

    Unlike `np.load(path, mmap_mode="r")`, whose pages stay resident (and count in the
    process's memory) once read, each slice is read from the file into a new array and nothing
    else is kept. Only slices of the leading axis with step 1 are supported
    (`reader[start:stop]`), on C-ordered arrays.

    Attributes:
        path, shape, dtype: of the array in the file.
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        with open(self.path, "rb") as f:
            version = np.lib.format.read_magic(f)
            read_header = {
                (1, 0): np.lib.format.read_array_header_1_0,
                (2, 0): np.lib.format.read_array_header_2_0,
            }.get(version)
            if read_header is None:
                raise ValueError(f"{self.path}: unsupported .npy format version {version}.")
            shape, fortran_order, dtype = read_header(f)
            self._offset = f.tell()
        if fortran_order and len(shape) > 1:
            raise ValueError(f"{self.path}: a Fortran-ordered array cannot be read by rows.")
        if dtype.hasobject:
            raise ValueError(f"{self.path}: an array of Python objects cannot be read.")
        self.shape, self.dtype = tuple(shape), np.dtype(dtype)
        self._row = int(np.prod(shape[1:], dtype=np.int64)) if shape else 1

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, index) -> np.ndarray:
        if not self.shape:
            raise IndexError(f"{self.path} holds a scalar, which has no rows.")
        if not isinstance(index, slice) or index.step not in (None, 1):
            raise IndexError("NpyReader takes slices of the leading axis with step 1 only.")
        start, stop, _ = index.indices(self.shape[0])
        count = max(stop - start, 0)
        with open(self.path, "rb") as f:
            f.seek(self._offset + start * self._row * self.dtype.itemsize)
            data = np.fromfile(f, self.dtype, count * self._row)
        if data.size != count * self._row:
            raise ValueError(f"{self.path} is shorter than its header says.")
        return data.reshape(count, *self.shape[1:])

    def __repr__(self) -> str:
        return f"NpyReader({self.path!r}, shape={self.shape}, dtype={self.dtype})"


# --- sharding over devices -----------------------------------------------------------------------

BATCH_AXIS = "batch"
"""The name of the mesh axis that the batch is split over."""


def batch_mesh(devices=None) -> Mesh:
    """A 1-D mesh, axis `BATCH_AXIS`, over `devices` (default: all of `jax.devices()`, which
    after `jax.distributed.initialize()` are the devices of every host)."""
    devices = jax.devices() if devices is None else list(devices)
    return Mesh(np.asarray(devices), (BATCH_AXIS,))


def shard_batch(tree, mesh: Mesh | None = None):
    """`tree` (an array or a pytree of arrays, e.g. a batch of paths) on the devices of `mesh`
    (default `batch_mesh()`), every leaf split along its leading axis, whose length must be a
    multiple of the number of devices (`sharded` pads for you)."""
    mesh = batch_mesh() if mesh is None else mesh
    sharding = NamedSharding(mesh, PartitionSpec(BATCH_AXIS))
    for leaf in jax.tree.leaves(tree):
        shape = np.shape(leaf)
        if not shape or shape[0] % mesh.size:
            raise ValueError(
                f"shard_batch needs leading axes that are multiples of the {mesh.size} devices,"
                f" got a leaf of shape {shape}; pad the batch, or use `sharded`, which does."
            )
    return jax.device_put(tree, sharding)


def sharded(fn: Callable, mesh: Mesh | None = None) -> Callable:
    """`fn` split over the devices of `mesh` along the leading (batch) axis of its arguments.

    Every device runs `fn` on its own slice of the batch (`jax.shard_map`); nothing is
    communicated between devices. For `ik`, `ik_all`, `track` and `optimize_swivel` the results
    equal one plain call on the whole batch bit for bit (float64, tested on two CPU devices):
    these pad their batches to whole vector-loop iterations (`cobot_ik.core._batch`), so that a
    result does not depend on the length of the batch it is computed in. (`jit` of a plain call
    over inputs placed by `shard_batch` works as well and lets XLA partition it.)

        solve = sharded(lambda T: ck.solve(robot, T))        # T (N, 4, 4), any N
        tracked = sharded(lambda path: ck.track(robot, path, steps=3001))  # a batch of paths

    Args:
        fn: a batched function as for `solve_in_chunks`: every positional argument (an array
            or a pytree of arrays) and every output leaf has the batch as its leading axis
            (checked: e.g. drop `TrackResult.t`, which has none),
            and element `i` of the outputs depends on element `i` of the inputs only. Settings
            go in by a closure; they must be static for `jit` (e.g. `track` needs `steps=`).
        mesh: a 1-D mesh (default `batch_mesh()`, all devices).

    Returns:
        A function of the batched arguments whose outputs are arrays sharded along their
        leading axis over the mesh (`NamedSharding(mesh, PartitionSpec("batch"))`). A batch
        whose length is not a multiple of the number of devices is padded by repeating its
        last element, and the padding is dropped from the outputs. One compilation per batch
        shape.

    Several GPUs: the same code; `jax.devices()` lists them. Several hosts: call
    `jax.distributed.initialize()` first on every host, then build each input as a global
    array (`jax.make_array_from_process_local_data(NamedSharding(batch_mesh(),
    PartitionSpec("batch")), local_part)`) and call the function on every host; each host
    holds the outputs of its own slice (`out.addressable_shards`). Tested with two processes
    of one CPU device each on one machine (`tests/test_sharding.py`): `solve` there equals each
    process's plain call on its slice to 4 ulp, not bit for bit.
    """
    mesh = batch_mesh() if mesh is None else mesh
    spec = PartitionSpec(BATCH_AXIS)

    def checked(*args):  # traced once per shape: the check costs nothing on later calls
        out = fn(*args)
        _check_outputs(jax.tree.leaves(out), jax.tree.leaves(args)[0].shape[0])
        return out

    mapped = jax.jit(jax.shard_map(checked, mesh=mesh, in_specs=spec, out_specs=spec))

    def call(*batched_args):
        n = _leading_length(jax.tree.leaves(batched_args), "a sharded function")
        pad = -n % mesh.size
        if pad:
            batched_args = jax.tree.map(
                lambda x: jnp.concatenate([x, jnp.repeat(jnp.asarray(x)[-1:], pad, 0)]),
                batched_args,
            )
        out = mapped(*shard_batch(batched_args, mesh))
        return jax.tree.map(lambda x: x[:n], out) if pad else out

    return call
