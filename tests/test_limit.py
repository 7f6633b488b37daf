"""`benchmarks/limit.py`: the operation counts behind the limit estimate, and its kernel."""

import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

from cobot_ik.core import _math

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
from limit import TRANSCENDENTAL, limit_kernel, op_counts


def test_counts_each_distinct_operation_once():
    def fn(x):
        a = _math.atan2(x, 2.0) + _math.atan2(x, 2.0)  # the same expression twice: one
        s, c = _math.sincos(x)
        s2, _ = _math.sincos(x + 0.0 * s)  # a different argument: a second pair
        return a * s * c / (1 + x * x) + jnp.sqrt(x * x + 1) + jax.lax.rsqrt(1 + s2)

    counts = op_counts(fn, jnp.asarray(0.3))
    assert {k: counts[k] for k in TRANSCENDENTAL} == {
        "atan2": 1,
        "sincos": 2,
        "sqrt": 1,
        "rsqrt": 1,
        "div": 1,
    }
    assert counts["other"] > 0


def test_counts_look_through_jit_and_count_one_scan_step():
    @jax.jit
    def inner(x):
        return _math.atan2(x, 1.0)

    def fn(x):
        def step(c, _):
            return jnp.sqrt(inner(c) ** 2 + 1.0), None

        return jax.lax.scan(step, x, None, length=10)[0] / 3.0

    whole = op_counts(fn, jnp.asarray(0.3))
    step = op_counts(fn, jnp.asarray(0.3), scan_body=True)
    assert (whole["div"], whole["atan2"]) == (1, 0)  # the scan's body is apart
    assert (step["atan2"], step["sqrt"], step["div"]) == (1, 1, 0)


def test_the_kernel_performs_exactly_the_counts_it_is_given():
    want = {"atan2": 3, "sincos": 5, "sqrt": 2, "rsqrt": 1, "div": 4}
    kernel = limit_kernel(want, n_inputs=16, n_outputs=7)
    x = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (50, 4, 4)))
    got = op_counts(lambda x: kernel(x[None])[0], x[0])
    assert {k: got[k] for k in TRANSCENDENTAL} == want
    out = jax.jit(kernel)(x)
    assert out.shape == (50, 7) and bool(jnp.all(jnp.isfinite(out)))
