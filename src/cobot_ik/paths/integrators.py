"""Integrators of the tracker's closed-loop ODE `q̇ = f(q, t)` (eq. 18), in one registry.

An integrator is a one-step map `step(rate, state, t, dt, first_rate) -> next state`, with
`state` a tuple of arrays, `rate(state, t)` the law and `first_rate = rate(state, t)` (the
tracker has it already: it reports it). Under eq. 18 the wrist error obeys `ė = -K e`; a step
whose `K dt` lies beyond the integrator's stability interval on the negative real axis makes the
error grow instead, so each carries that bound (`stable_gain_step`), which `track` checks.

`INTEGRATORS` is what `track` validates against, what its docstring and the CLI's
`--integrator` choices list. A new integrator is one function and one entry here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..core import _vec as v

__all__ = ["INTEGRATORS", "Integrator", "euler", "rk4"]


class Integrator(NamedTuple):
    """A named one-step method and the bound of `gain * dt` that keeps it stable."""

    step: Callable
    """`step(rate, state, t, dt, first_rate) -> next state` (see the module doc)."""
    stable_gain_step: float
    """The stability interval of `ė = -K e` on the negative real axis: `K dt` must be below."""
    summary: str
    """One line for docstrings and `--help`."""


def euler(rate: Callable, state: tuple, t, dt, first_rate: tuple) -> tuple:
    """The paper's explicit Euler step: `state + dt * rate(state, t)`."""
    del rate, t
    return v.axpy(dt, first_rate, state)


def rk4(rate: Callable, state: tuple, t, dt, first_rate: tuple) -> tuple:
    """Classical fourth-order Runge-Kutta: four evaluations of the law a step.

    The three after the first (`first_rate`, the caller's) run in a loop of three stages, so
    that the program holds the law twice rather than four times: `track`'s first call with
    rk4 compiles in about half the time (paper arm, one path: 13 -> 6.5 s), and runs no slower.
    The sums are those of `state + dt (k1 + 2 k2 + 2 k3 + k4) / 6`, in that order.
    """
    dtype = jnp.result_type(*state)
    offsets = jnp.asarray([dt / 2, dt / 2, dt], dtype)  # where k2, k3, k4 are evaluated
    weights = jnp.asarray([2, 2, 1], dtype)

    def stage(i, carry):
        k, total = carry
        k = rate(v.axpy(offsets[i], k, state), t + offsets[i])
        return k, tuple(s + weights[i] * x for s, x in zip(total, k, strict=True))

    _, total = jax.lax.fori_loop(0, 3, stage, (first_rate, first_rate))
    return v.axpy(dt, tuple(s / 6 for s in total), state)


INTEGRATORS: dict[str, Integrator] = {
    "euler": Integrator(euler, 2.0, "the paper's explicit Euler step (K dt < 2)"),
    "rk4": Integrator(rk4, 2.785, "classical Runge-Kutta, four evaluations a step (K dt < 2.785)"),
}
"""The integrators by name (`track(..., integrator=name)`, `cobot-ik track --integrator`)."""
