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


# --- C² cubic splines with not-a-knot ends, batched: the retimed paths' -------------------------


def not_a_knot_slopes(s: jax.Array, y: jax.Array) -> jax.Array:
    """Slopes `dy/ds` `(n, ...)` at the knots of the C² cubic spline through `y (n, ...)` at
    `s` (`(n, ...)` broadcastable against `y`, strictly increasing along its first axis),
    with not-a-knot ends: the third derivative is continuous at the second and the
    last-but-one knot, as SciPy's `CubicSpline` does by default (and toppra's
    `SplineInterpolator` through it). Three knots give the parabola through them, two the
    straight line. The knots are the first axis (a `lax.scan` runs along it).

    The tridiagonal system of the slopes (the continuity of the second derivative at the inner
    knots) is solved by the Thomas algorithm, a `lax.scan` over the knots vectorised over the
    rest; its pivots depend on `s` only (shared by a batch that shares `s`). No LAPACK call:
    the program can be kept, and it is differentiable."""
    n = s.shape[0]
    h = jnp.diff(s, axis=0)
    delta = jnp.diff(y, axis=0) / h
    if n == 2:
        return jnp.concatenate([delta, delta])
    if n == 3:  # the parabola: slopes at the ends and the middle of its two chords
        bend = (delta[1] - delta[0]) / (h[0] + h[1])  # half its second derivative
        return jnp.stack([delta[0] - bend * h[0], delta[0] + bend * h[0], delta[1] + bend * h[1]])
    span0, span1 = h[0] + h[1], h[-1] + h[-2]
    # the bands (of s only); rows 0 and n - 1 are the not-a-knot conditions
    lower = jnp.concatenate([jnp.zeros_like(h[:1]), h[1:], span1[None]])
    diag = jnp.concatenate([h[1:2], 2 * (h[:-1] + h[1:]), h[-2:-1]])
    upper = jnp.concatenate([span0[None], h[:-1], jnp.zeros_like(h[:1])])
    first = ((h[0] + 2 * span0) * h[1] * delta[0] + h[0] ** 2 * delta[1]) / span0
    last = (h[-1] ** 2 * delta[-2] + (2 * span1 + h[-1]) * h[-2] * delta[-1]) / span1

    def inner(i):  # the right-hand side of row i, 0 < i < n - 1 (from three values of y)
        y0, y1, y2 = (jax.lax.dynamic_index_in_dim(y, i + k, keepdims=False) for k in (-1, 0, 1))
        h0, h1 = (jax.lax.dynamic_index_in_dim(h, i + k, keepdims=False) for k in (-1, 0))
        return 3 * (h1 * (y1 - y0) / h0 + h0 * (y2 - y1) / h1)

    return _thomas(lower, diag, upper, first, inner, last, delta.shape[1:], delta.dtype)


def _thomas(lower, diag, upper, first, inner, last, shape, dtype):
    """The solution `(n, *shape)` of the tridiagonal system with bands `lower`, `diag`, `upper`
    (`(n, ...)`, broadcastable; `lower[0]`, `upper[-1]` unused) and the right-hand side
    `first`, `inner(i)` (`0 < i < n - 1`, traced `i`), `last`, along axis 0.

    The sweep's multipliers depend on the bands only: a batch that shares `s` computes them
    once. The sweep and the substitution write one buffer in place (loops, not scans: no slice
    or concatenation of the size of the path)."""
    n = lower.shape[0]

    def pivots(c_prev, row):
        a, b, c = row
        c_new = c / (b - a * c_prev)
        return c_new, c_new

    c0 = upper[0] / diag[0]
    _, c = jax.lax.scan(pivots, c0, (lower[1:], diag[1:], upper[1:]))
    c = jnp.concatenate([c0[None], c])
    pivot = jnp.concatenate([diag[:1], diag[1:] - lower[1:] * c[:-1]])
    at = lambda x, i: jax.lax.dynamic_index_in_dim(x, i, keepdims=False)  # noqa: E731

    d0 = jnp.broadcast_to(first / pivot[0], shape).astype(dtype)

    def sweep(i, carry):
        out, d_prev = carry
        d = (inner(i) - at(lower, i) * d_prev) / at(pivot, i)
        return jax.lax.dynamic_update_index_in_dim(out, d, i, 0), d

    out = jnp.zeros((n, *shape), dtype).at[0].set(d0)
    out, d_prev = jax.lax.fori_loop(1, n - 1, sweep, (out, d0))
    d_last = (last - lower[-1] * d_prev) / pivot[-1]
    out = out.at[n - 1].set(d_last)

    def back(k, carry):
        out, x_next = carry
        i = n - 2 - k
        x = at(out, i) - at(c, i) * x_next
        return jax.lax.dynamic_update_index_in_dim(out, x, i, 0), x

    out, _ = jax.lax.fori_loop(0, n - 1, back, (out, d_last))
    return out


def knot_second_derivatives(s: jax.Array, y: jax.Array, m: jax.Array) -> jax.Array:
    """`d²y/ds²` `(n, ...)` at the knots of the cubic spline of knots `s`, values `y` and
    slopes `m` (knots first, as `not_a_knot_slopes`; on both sides of a knot the same for a C²
    spline)."""
    h = jnp.diff(s, axis=0)
    delta = jnp.diff(y, axis=0) / h
    starts = (6 * delta - 4 * m[:-1] - 2 * m[1:]) / h  # at each interval's start
    last = (2 * m[-2] + 4 * m[-1] - 6 * delta[-1]) / h[-1]
    return jnp.concatenate([starts, last[None]])


def hermite(s: jax.Array, y: jax.Array, m: jax.Array, i: jax.Array, at: jax.Array):
    """The cubic of knot interval `i` at `at` (both `(..., p)`, `i` integer): value, first and
    second derivative, `(..., p, k)` each, from the knots `s (..., n)`, values `y (..., n, k)`
    and slopes `m (..., n, k)` (for `not_a_knot_slopes`' slopes, the C² spline)."""
    rows = lambda x, j: jnp.take_along_axis(x, j[..., None], axis=-2)  # noqa: E731
    s0 = jnp.take_along_axis(s, i, axis=-1)
    h = (jnp.take_along_axis(s, i + 1, axis=-1) - s0)[..., None]
    tau = (at - s0)[..., None] / h
    y0, y1, m0, m1 = rows(y, i), rows(y, i + 1), rows(m, i) * h, rows(m, i + 1) * h
    # the Hermite basis in tau on [0, 1]; d/ds = (d/dtau) / h
    t2, t3 = tau * tau, tau * tau * tau
    value = (
        (2 * t3 - 3 * t2 + 1) * y0
        + (t3 - 2 * t2 + tau) * m0
        + (-2 * t3 + 3 * t2) * y1
        + (t3 - t2) * m1
    )
    first = (
        (6 * t2 - 6 * tau) * y0
        + (3 * t2 - 4 * tau + 1) * m0
        + (6 * tau - 6 * t2) * y1
        + (3 * t2 - 2 * tau) * m1
    ) / h
    second = (
        (12 * tau - 6) * y0 + (6 * tau - 4) * m0 + (6 - 12 * tau) * y1 + (6 * tau - 2) * m1
    ) / (h * h)
    return value, first, second
