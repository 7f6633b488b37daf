"""`_vec.materialize`: the identity, for values and for every kind of derivative, at sizes on
either side of the threshold below which it stores nothing without derivatives."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cobot_ik.core import _vec


def _g(x):
    """`Σ (sin x cos x + x²) x`, through two materialisation points (one with an integer
    leaf, whose tangent is float0)."""
    s, c = _vec.materialize((jnp.sin(x), jnp.cos(x)))
    y, index = _vec.materialize((s * c + x * x, jnp.arange(x.shape[-1])))
    return jnp.sum(y * x, axis=-1) + 0 * jnp.sum(index)


def _grad(x):  # d/dx of 0.5 x sin 2x + x³
    return 0.5 * np.sin(2 * x) + x * np.cos(2 * x) + 3 * x * x


def _curvature(x):  # its second derivative
    return 2 * np.cos(2 * x) - 2 * x * np.sin(2 * x) + 6 * x


@pytest.mark.parametrize("n", [1, 20])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_materialize_is_the_identity_under_every_transformation(n, dtype):
    x = np.linspace(-1.3, 0.9, n).astype(dtype)
    rtol = 1e-5 if dtype == np.float32 else 1e-13
    value = 0.5 * x * np.sin(2 * x) + x**3
    np.testing.assert_allclose(jax.jit(_g)(x), value.sum(), rtol=rtol, atol=rtol)
    for grad in (jax.grad(_g), jax.jit(jax.grad(_g))):  # reverse mode (the tangents transposed)
        g = grad(x)
        assert g.dtype == dtype
        np.testing.assert_allclose(g, _grad(x), rtol=rtol, atol=rtol)
    np.testing.assert_allclose(jax.jacfwd(_g)(x), _grad(x), rtol=rtol, atol=rtol)
    for hessian in (jax.hessian(_g), jax.jacfwd(jax.grad(_g)), jax.jacrev(jax.grad(_g))):
        np.testing.assert_allclose(hessian(x), np.diag(_curvature(x)), rtol=rtol, atol=10 * rtol)
    # vmapped: a batch of 4 rows, each its own gradient
    rows = np.stack([x + 0.1 * k for k in range(4)]).astype(dtype)
    np.testing.assert_allclose(jax.vmap(jax.grad(_g))(rows), _grad(rows), rtol=rtol, atol=rtol)
    np.testing.assert_allclose(jax.vmap(_g)(rows), jax.vmap(jax.jit(_g))(rows), rtol=rtol)
