"""The integrators of the tracker's ODE, one step at a time: each against its textbook formula
(written out here), its order of accuracy on a law with a known solution, and reverse-mode
gradients through a step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cobot_ik.integrators import INTEGRATORS


def law(state, t):
    """A nonlinear, time-varying law of two components: ẏ = (y1 - t y0, -sin y0)."""
    y0, y1 = state
    return (y1 - t * y0, -jnp.sin(y0))


def euler(rate, y, t, h):
    return tuple(a + h * b for a, b in zip(y, rate(y, t), strict=True))


def rk4(rate, y, t, h):
    k1 = rate(y, t)
    k2 = rate(tuple(a + h / 2 * b for a, b in zip(y, k1, strict=True)), t + h / 2)
    k3 = rate(tuple(a + h / 2 * b for a, b in zip(y, k2, strict=True)), t + h / 2)
    k4 = rate(tuple(a + h * b for a, b in zip(y, k3, strict=True)), t + h)
    return tuple(
        a + h * (b + 2 * c + 2 * d + e) / 6 for a, b, c, d, e in zip(y, k1, k2, k3, k4, strict=True)
    )


TEXTBOOK = {"euler": euler, "rk4": rk4}
"""Each integrator as in the books."""


def textbook(name, rate, y, t, h):
    return TEXTBOOK[name](rate, y, t, h)


def test_every_registered_integrator_has_its_textbook_formula_here():
    assert set(INTEGRATORS) == set(TEXTBOOK)


def step(name, rate, y, t, h):
    return INTEGRATORS[name].step(rate, y, t, h, rate(y, t))


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.parametrize("shape", [(), (5,)])
@pytest.mark.parametrize("name", list(INTEGRATORS))
def test_a_step_is_the_textbook_formula(name, shape, dtype):
    rng = np.random.default_rng(1)
    y = tuple(jnp.asarray(rng.uniform(-1, 1, shape), dtype) for _ in range(2))
    t, h = jnp.asarray(0.3, dtype), 0.05
    got = jax.jit(lambda y, t: step(name, law, y, t, h))(y, t)
    want = textbook(name, law, y, t, h)
    eps = float(jnp.finfo(dtype).eps)
    for g, w in zip(got, want, strict=True):
        assert g.dtype == dtype and g.shape == shape
        np.testing.assert_allclose(g, w, rtol=8 * eps, atol=8 * eps)


@pytest.mark.parametrize(("name", "order"), [("euler", 1), ("rk4", 4)])
def test_order_of_accuracy(name, order):
    """ẏ = -y + t from y(0) = 1 is y(t) = t - 1 + 2 exp(-t): halving the step divides the error
    at t = 1 by about 2^order."""

    def rate(state, t):
        return (t - state[0],)

    def error(n):
        h = 1.0 / n

        def body(y, i):
            return step(name, rate, y, i * h, h), None

        (y,), _ = jax.lax.scan(body, (jnp.float64(1.0),), jnp.arange(n, dtype=jnp.float64))
        return abs(float(y) - 2 * np.exp(-1.0))

    ratio = error(20) / error(40)
    assert 0.8 * 2**order < ratio < 1.25 * 2**order, ratio


@pytest.mark.parametrize("name", list(INTEGRATORS))
def test_gradients_through_a_step_are_the_textbook_ones(name):
    y, t, h = (jnp.float64(0.4), jnp.float64(-0.7)), jnp.float64(0.3), 0.05

    def final(fn):
        return lambda y: sum(x * x for x in fn(law, y, t, h))

    got = jax.grad(final(lambda *a: step(name, *a)))(y)
    want = jax.grad(final(lambda *a: textbook(name, *a)))(y)
    np.testing.assert_allclose(got, want, rtol=1e-14)
