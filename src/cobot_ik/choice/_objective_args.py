"""Objectives as arguments of jitted functions, and their numbers per pose.

An objective is a pytree: its numbers (weights, obstacles, a reference configuration) are
traced leaves, so changing them does not recompile, and anything else (a plain function) is part
of a static key. Fields a class names in `per_pose_fields` carry the poses' batch axes and are
cut into chunks with the poses.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..core._programs import canonical


def is_dynamic(leaf) -> bool:
    return isinstance(leaf, jax.Array | np.ndarray | float | int) and not isinstance(leaf, bool)


def _as_traced(leaf, dtype):
    if dtype is None or isinstance(leaf, int):
        return leaf
    if type(leaf) is float:
        return np.asarray(leaf, canonical(np.dtype(dtype)))
    if isinstance(leaf, np.ndarray | np.generic):  # (host numbers stay on the host: a
        # compiled call takes them as JAX arrays of their dtype, without a `device_put`)
        return np.asarray(leaf).astype(canonical(leaf.dtype), copy=False)
    if leaf.weak_type and jnp.issubdtype(leaf.dtype, jnp.floating):
        return jnp.asarray(leaf, dtype)
    return leaf


def split_objective(objective, dtype=None):
    """`(dynamic leaves, static key)` of an objective pytree: numbers are traced, anything else
    (plain functions) is part of the static key.

    With `dtype` (the poses'), the numbers become JAX arrays, weakly typed floats (Python
    floats, `jnp.asarray(10.0)`) of that dtype: under `jit` a weakly typed number compiles a
    program of its own, so `10.0` and `np.float64(10)` would compile two (the objectives cast
    their numbers to the joints' dtype, so the values are the same). NumPy numbers keep their
    dtype, Python ints stay as they are."""
    leaves, treedef = jax.tree.flatten(objective)
    dynamic = [_as_traced(leaf, dtype) if is_dynamic(leaf) else None for leaf in leaves]
    static = tuple(None if is_dynamic(leaf) else leaf for leaf in leaves)
    return dynamic, (treedef, static)


def join_objective(dynamic, key):
    """The objective of `split_objective`'s parts."""
    treedef, static = key
    leaves = [s if d is None else d for d, s in zip(dynamic, static, strict=True)]
    return jax.tree.unflatten(treedef, leaves)


def per_pose_numbers(objective, batch: tuple):
    """`(leaves, rebuild)` for the fields of `objective` (or of the terms of a `WeightedSum`)
    named by their class's `per_pose_fields`, each broadcast to `batch + (7,)`; `()` if none.

    `rebuild(leaves)` is the objective with those fields replaced (for a chunk of poses)."""
    places = []

    def collect(obj, path):
        names = getattr(type(obj), "per_pose_fields", ())
        for name in names:
            if getattr(obj, name) is not None:
                places.append((path, name, getattr(obj, name)))
        for i, term in enumerate(getattr(obj, "terms", ()) if not names else ()):
            collect(term, (*path, i))

    collect(objective, ())
    if not places:
        return ()
    leaves = []
    for _, name, value in places:
        if not isinstance(value, np.ndarray):
            value = jnp.asarray(value)
        if _checks.is_concrete(value):
            _checks.finite(np.asarray(value), f"objective {name}")
        broadcast = np.broadcast_to if isinstance(value, np.ndarray) else jnp.broadcast_to
        try:
            leaves.append(broadcast(value, (*batch, 7)))
        except ValueError as err:
            raise ValueError(
                f"objective {name} of shape {value.shape} does not broadcast with the poses'"
                f" batch shape {batch} (it must be (..., 7))."
            ) from err

    def rebuild(new):
        def replace(obj, path):
            changes = {n: x for (p, n, _), x in zip(places, new, strict=True) if p == path}
            if getattr(type(obj), "per_pose_fields", ()):
                return dataclasses.replace(obj, **changes) if changes else obj
            terms = getattr(obj, "terms", None)
            if terms is None:
                return obj
            return dataclasses.replace(
                obj, terms=tuple(replace(t, (*path, i)) for i, t in enumerate(terms))
            )

        return replace(objective, ())

    return tuple(leaves), rebuild


def objective_of(key):
    """`phi(x, q)`: the objective of `key` with its numbers and the robot taken from x."""

    def phi(x, q):
        robot, T, dynamic = x
        return join_objective(dynamic, key)(robot.astype(T.dtype), q)

    return phi
