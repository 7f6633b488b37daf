"""Natural cubic splines in JAX: the sampled paths' interpolation and the swivel profiles'."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def second_derivatives(times: jax.Array, values: jax.Array) -> jax.Array:
    """Second derivatives `(n, k)` of the natural cubic spline through `values (n, k)`."""
    n = times.shape[0]
    if n < 3:
        return jnp.zeros_like(values)
    h = jnp.diff(times)
    slopes = jnp.diff(values, axis=0) / h[:, None]
    rhs = 6 * jnp.diff(slopes, axis=0)  # (n - 2, k)
    diag = 2 * (h[:-1] + h[1:])
    lower = jnp.concatenate([jnp.zeros(1, h.dtype), h[1:-1]])
    upper = jnp.concatenate([h[1:-1], jnp.zeros(1, h.dtype)])
    inner = jax.lax.linalg.tridiagonal_solve(lower, diag, upper, rhs)
    zero = jnp.zeros((1, values.shape[1]), values.dtype)
    return jnp.concatenate([zero, inner, zero])


def evaluate(times, values, second, t):
    """The natural cubic spline of `second_derivatives` at scalar `t` (clamped)."""
    t = jnp.clip(t, times[0], times[-1])
    i = jnp.clip(jnp.searchsorted(times, t, side="right") - 1, 0, times.shape[0] - 2)
    h = times[i + 1] - times[i]
    a = (times[i + 1] - t) / h
    b = (t - times[i]) / h
    return (
        a * values[i]
        + b * values[i + 1]
        + ((a**3 - a) * second[i] + (b**3 - b) * second[i + 1]) * (h * h / 6)
    )
