"""The path protocol in code (`trajectory`'s module doc writes it out): which paths are
`batchable`, their checks (`check_path`), a batch padded and cut field by field (`pad_paths`,
`cut_paths`), the optional base class `Path`, and a path's pose with its rate (`frame_rate`),
in closed form where the path gives it, else by forward-mode autodiff of `pose`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..core import _vec as v
from ..core._batch import cut_rows, flatten_pad


def batchable(path) -> bool:
    """Whether `path` declares its fields' core axes (`core_ndims`, see `trajectory`), so
    that a batch of it can be padded and cut field by field."""
    core = getattr(path, "core_ndims", None)
    return dataclasses.is_dataclass(path) and isinstance(core, Mapping)


def _checked_core_ndims(path) -> dict[str, int]:
    fields = {f.name for f in dataclasses.fields(path) if f.init}
    core = path.core_ndims
    if set(core) != fields:
        raise ValueError(
            f"{type(path).__name__}.core_ndims must name every field once: missing"
            f" {sorted(fields - set(core))}, unknown {sorted(set(core) - fields)}."
        )
    return core


def check_path(path) -> None:
    """Raise a one-line `ValueError` for a path `track` cannot track as it means: a
    `batchable` path whose fields do not cover `core_ndims`, have fewer axes than their core
    axes, core sizes other than the class's `core_shapes` (optional: a tuple per field, None
    for a free size), or batch shapes that do not broadcast (the fields named); a concrete
    path with NaN or inf in a field, or a `duration` that is not positive."""
    cls = type(path).__name__
    if batchable(path):
        core = _checked_core_ndims(path)
        sizes = getattr(path, "core_shapes", {})
        batches = {}
        for f, k in core.items():
            shape = np.shape(getattr(path, f))
            if len(shape) < k:
                raise ValueError(f"{cls}.{f} must have {k} core axes, got shape {shape}.")
            want = sizes.get(f)
            got = shape[len(shape) - k :]
            if want is not None and any(w not in (None, g) for w, g in zip(want, got, strict=True)):
                free = tuple("n" if w is None else w for w in want)
                raise ValueError(
                    f"{cls}.{f} must have shape (..., {', '.join(map(str, free))}), got {shape}."
                )
            batches[f] = shape[: len(shape) - k]
        try:
            np.broadcast_shapes(*batches.values())
        except ValueError:
            raise ValueError(
                f"the batch shapes of {cls}'s fields do not broadcast: "
                + ", ".join(f"{f} {b}" for f, b in batches.items())
            ) from None
    leaves = jax.tree.leaves(path)
    if not _checks.is_concrete(leaves):
        return
    named = jax.tree_util.tree_flatten_with_path(path)[0]
    for key, x in named:
        if np.issubdtype(np.asarray(x).dtype, np.inexact) and not np.all(np.isfinite(x)):
            name = jax.tree_util.keystr(key)
            raise ValueError(f"{cls}{name} must be finite (found NaN or inf).")
    duration = np.asarray(path.duration)
    if not np.all(np.isfinite(duration) & (duration > 0)):
        raise ValueError(f"{cls}.duration must be positive and finite (s), got {duration}.")


def pad_paths(path, batch: tuple, m: int):
    """A `batchable` path broadcast to `batch`, flattened and padded to `m` paths by repeating
    the last (`_batch.flatten_pad`), so that every path is evaluated by the same vector code.
    Fields of two or more core axes (samples) without batch axes stay shared: broadcasting them
    could take gigabytes."""
    return dataclasses.replace(
        path,
        **{
            f: flatten_pad(getattr(path, f), batch, k, m, keep_unbatched=k >= 2)
            for f, k in _checked_core_ndims(path).items()
        },
    )


def cut_paths(path, start: int, stop: int):
    """Paths `start:stop` of a flattened, padded batch (`pad_paths`); fields without batch axes
    stay whole."""
    return dataclasses.replace(
        path,
        **{
            f: cut_rows(getattr(path, f), k, start, stop)
            for f, k in _checked_core_ndims(path).items()
        },
    )


class Path:
    """An optional base class of paths (`trajectory` writes the protocol out): `replace`, and
    `frame` and `frame_rate` by autodiff of `pose`. A subclass is a frozen dataclass with a
    `pose(t)` method, a `duration` field and a `core_ndims` class attribute; its fields are
    checked when it is made from numbers (`check_path`: shapes, finite values, a positive
    duration), so that a bad path is refused by its constructor, not by its first use."""

    def __post_init__(self) -> None:
        if not dataclasses.is_dataclass(self):
            return
        fields = [f.name for f in dataclasses.fields(self) if f.init]
        if not all(_checks.is_numeric(getattr(self, f)) for f in fields):
            return  # (JAX rebuilding it from tracers or placeholders)
        for f in fields:  # (lists of numbers as arrays, which the fields' users index)
            if isinstance(getattr(self, f), list | tuple):
                object.__setattr__(self, f, np.asarray(getattr(self, f), dtype=float))
        check_path(self)

    core_ndims: ClassVar[dict[str, int]]  # each field's number of trailing (non-batch) axes

    def replace(self, **changes):
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def frame(self, t) -> tuple[v.Frame, v.Vec]:
        """The pose of `pose(t)` as struct of arrays: (rotation columns, position), each
        entry an array of shape `(...)`."""
        return v.pose_of_matrix(self.pose(t))

    def frame_rate(self, t) -> tuple[tuple[v.Frame, v.Vec], tuple[v.Frame, v.Vec]]:
        """`frame(t)` and its time derivative (per second), what the tracker evaluates at
        every step; by forward-mode autodiff unless a path gives it in closed form."""
        return _differentiated(self.frame, t)


def frame_rate(path, t) -> tuple[tuple[v.Frame, v.Vec], tuple[v.Frame, v.Vec]]:
    """The pose of any path of the protocol at times `t` (struct of arrays: rotation columns,
    position) and its time derivative (per second): `path.frame_rate(t)` where the path has
    one (the library's paths: closed forms), else forward-mode autodiff of `path.pose`."""
    if hasattr(path, "frame_rate"):
        return path.frame_rate(t)
    return _differentiated(lambda t: v.pose_of_matrix(path.pose(t)), t)


def _differentiated(fn, t):
    """`(fn(t), dfn/dt)` by forward-mode autodiff."""
    t = jnp.asarray(t)
    return jax.jvp(fn, (t,), (jnp.ones_like(t),))
