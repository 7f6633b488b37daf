"""Checks of user input at the public boundary.

Shapes are checked always (they are static, also under `jit`). Values are checked only where
they are concrete; under `jit` the solvers report bad values through `status` instead.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from ..core import _math
from ..core._programs import canonical, tracing
from .status import Status

_ARRAYS = (np.ndarray, type(jnp.zeros(())))


def is_concrete(*xs) -> bool:
    """True when no argument is a tracer (so its values can be read)."""
    if not tracing() or all(type(x) in _ARRAYS for x in xs):  # (no tree to walk)
        return True
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(xs))


def is_numeric(value) -> bool:
    """True for a value a user gives as numbers (Python numbers, lists of them, NumPy and JAX
    arrays), not for a tracer."""
    if isinstance(value, jax.core.Tracer):
        return False
    if isinstance(value, jax.Array | np.ndarray | float | int | np.floating | np.integer):
        return True
    if isinstance(value, list | tuple):
        try:
            np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            return False
        return True
    return False


def _on_host(x, typed: bool) -> np.ndarray | None:
    """`x` as a NumPy array where it is host data of numbers (a NumPy array or scalar, a list;
    a Python number where `typed`, i.e. where a dtype will be imposed: a Python float alone is
    weakly typed in JAX), else None. The checks of small inputs then cost microseconds, and
    the compiled program takes the NumPy array as it is."""
    if type(x) is np.ndarray:
        return x if x.dtype.kind in "biuf" else None
    if isinstance(x, np.ndarray | np.generic | list | tuple) or (
        typed and isinstance(x, float | int) and not isinstance(x, bool)
    ):
        try:
            a = np.asarray(x)
        except (TypeError, ValueError):
            return None
        return a if a.dtype.kind in "biuf" else None
    return None


_HOST_FLOAT: dict = {}


def _host_float(given: np.dtype, dtype) -> np.dtype:
    """The dtype `float_array` gives host data of dtype `given`, found once per pair."""
    key = (given, dtype, jax.config.read("jax_enable_x64"))
    found = _HOST_FLOAT.get(key)
    if found is None:
        if dtype is None:
            dtype = given if given.kind == "f" else np.float64
            if np.finfo(dtype).bits < 32:  # (float16: solved in float32)
                dtype = np.float32
        found = _HOST_FLOAT[key] = canonical(np.dtype(dtype))
    return found


def float_array(x, name: str, dtype=None) -> jax.Array | np.ndarray:
    """`x` as a floating array (`dtype` if given, else its own, float32 for a half precision,
    or the default float), in JAX's canonical dtype; host data (NumPy, lists) stays a NumPy
    array."""
    host = _on_host(x, dtype is not None)
    if host is not None:
        return host.astype(_host_float(host.dtype, dtype), copy=False)
    try:
        x = jnp.asarray(x)
    except TypeError as err:
        raise ValueError(f"{name} must be an array of numbers, got {type(x).__name__}.") from err
    if dtype is None:
        dtype = x.dtype if jnp.issubdtype(x.dtype, jnp.floating) else jnp.asarray(1.0).dtype
        if jnp.finfo(dtype).bits < 32:  # (float16, bfloat16: solved in float32)
            dtype = jnp.float32
    return x.astype(dtype)


SMALL = 64
"""Arrays of at most this many elements are checked in Python on their values (`tolist`), not
by NumPy's reductions: a one-pose call then costs about 20 µs less. Measured on a one-pose
`fk` (2 cores): `np.all(np.abs(q) <= b)` costs 6 µs alone, but the compiled call after it
then takes 30-40 µs more than it does after a check in Python (0.6 µs)."""


def small_values(x: np.ndarray) -> list | None:
    """The values of a small array as a flat Python list, else None."""
    return x.ravel().tolist() if x.size <= SMALL else None


def finite(x: jax.Array, name: str, bound: float | None = None) -> None:
    """Raise `ValueError` unless the concrete `x` is finite (and within ±`bound`)."""
    if type(x) is not np.ndarray:
        if not is_concrete(x):
            return
        x = np.asarray(x)
    values = small_values(x)
    if bound is None:
        if not (all(map(math.isfinite, values)) if values is not None else np.isfinite(x).all()):
            raise ValueError(f"{name} must be finite (found NaN or inf).")
    elif values is not None:
        for value in values:
            if not -bound <= value <= bound:  # (NaN fails too)
                raise ValueError(f"{name} must be finite and within ±{bound:g} rad, got {value}.")
    elif not np.all(np.abs(x) <= bound):
        worst = x.ravel()[np.argmax(~(np.abs(x.ravel()) <= bound))]
        raise ValueError(f"{name} must be finite and within ±{bound:g} rad, got {worst}.")


def joints(q, name: str = "q", n: int = 7, dtype=None) -> jax.Array | np.ndarray:
    """Check a `(..., n)` joint array (rad) and return it as a float array."""
    q = float_array(q, name, dtype)
    if q.ndim < 1 or q.shape[-1] != n:
        raise ValueError(f"{name} must have shape (..., {n}), got {q.shape}.")
    finite(q, name, _math.ANGLE_RANGE)
    return q


_FULL = (np.dtype(np.float32), np.dtype(np.float64))


def _half(dtype) -> bool:
    """True for a floating dtype of fewer than 32 bits (float16, bfloat16, ...)."""
    return bool(jnp.issubdtype(dtype, jnp.floating) and jnp.finfo(dtype).bits < 32)


def pose(T, name: str = "T") -> jax.Array | np.ndarray:
    """Check the shape of a `(..., 4, 4)` transform and return it as a float array.

    Its values are checked by `pose_values`: the solvers flag bad values in-graph (cheaply)
    and call it only when something was flagged, to say what is wrong.
    """
    given = getattr(T, "dtype", None)
    if given is not None and given not in _FULL and _half(given):
        raise ValueError(
            f"{name} is {np.dtype(given).name}: its rotations are orthonormal only to about 1e-3;"
            " give the poses in float32 or float64."
        )
    T = float_array(T, name)
    if T.ndim < 2 or T.shape[-2:] != (4, 4):
        raise ValueError(f"{name} must have shape (..., 4, 4), got {T.shape}.")
    return T


def pose_values(T, name: str = "T") -> None:
    """Raise `ValueError` unless every `T[..., :, :]` is a finite rigid transform (within
    `tolerances(dtype).orthonormal`: `|RᵀR - I|`, the last row (0, 0, 0, 1), and det R > 0)."""
    t = np.asarray(T)
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} must be finite (found NaN or inf).")
    if not t.size:
        return
    tol = _math.tolerances(t.dtype).orthonormal
    rot = t[..., :3, :3]
    gram_error = np.abs(np.einsum("...ki,...kj->...ij", rot, rot) - np.eye(3)).max()
    if gram_error > tol:
        raise ValueError(
            f"{name}[..., :3, :3] must be a rotation matrix: |RᵀR - I| = {gram_error:.2e}"
            f" exceeds {tol:.0e}."
        )
    if np.any(np.linalg.det(rot) <= 0):
        raise ValueError(f"{name}[..., :3, :3] must be a rotation (det +1), not a reflection.")
    row_error = np.abs(t[..., 3, :] - np.array([0, 0, 0, 1])).max()
    if row_error > tol:
        raise ValueError(f"{name}[..., 3, :] must be (0, 0, 0, 1), off by {row_error:.2e}.")


_INVALID = int(Status.INVALID_INPUT)


def explain_flagged(status, T, finite_too: tuple = (), bound: float | None = None) -> None:
    """Outside `jit`, where `status` (int `Status` flags) marks a pose INVALID_INPUT (the
    solvers check the values in the graph), raise the `ValueError` that says what is wrong:
    an array of `finite_too` (`(array, name)` pairs) not finite (or beyond ±`bound`), else `T`
    (poses) not finite rigid transforms. Nothing under a trace."""
    if isinstance(status, jax.core.Tracer):
        return
    flags = np.asarray(status)
    values = small_values(flags)
    if values is not None:
        if not any(value & _INVALID for value in values):
            return  # (the usual case: one read of the flags)
    elif not (flags & _INVALID).any():
        return
    if is_concrete(T, *(x for x, _ in finite_too)):
        for x, name in finite_too:
            finite(x, name, bound)
        pose_values(T, "T")
        raise ValueError("T must hold finite rigid transforms.")  # pragma: no cover


def branch(b) -> jax.Array | np.ndarray:
    """Check a branch index (integer in 0..7, any shape) and return it as an int32 array."""
    if type(b) is int and 0 <= b <= 7:  # (the common case, in a microsecond)
        return np.int32(b)
    host = _on_host(b, typed=True)
    if host is not None and host.dtype.kind in "iu":
        if np.any((host < 0) | (host > 7)):
            raise ValueError(f"branch must be an integer in 0..7, got {host.ravel()[:8]}.")
        return host.astype(np.int32)
    try:
        arr = jnp.asarray(b)
    except TypeError:
        raise ValueError(f"branch must be an integer in 0..7, got {b!r}.") from None
    if not jnp.issubdtype(arr.dtype, jnp.integer):
        raise ValueError(f"branch must be an integer in 0..7, got {b!r}.")
    if is_concrete(arr):
        values = np.asarray(arr)
        if np.any((values < 0) | (values > 7)):
            raise ValueError(f"branch must be an integer in 0..7, got {values.ravel()[:8]}.")
    return arr.astype(jnp.int32)
