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

from . import _vec as v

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
    """Classical fourth-order Runge-Kutta: four evaluations of the law a step."""
    k2 = rate(v.axpy(dt / 2, first_rate, state), t + dt / 2)
    k3 = rate(v.axpy(dt / 2, k2, state), t + dt / 2)
    k4 = rate(v.axpy(dt, k3, state), t + dt)
    slope = tuple(
        (a + 2 * b + 2 * c + d) / 6 for a, b, c, d in zip(first_rate, k2, k3, k4, strict=True)
    )
    return v.axpy(dt, slope, state)


INTEGRATORS: dict[str, Integrator] = {
    "euler": Integrator(euler, 2.0, "the paper's explicit Euler step (K dt < 2)"),
    "rk4": Integrator(rk4, 2.785, "classical Runge-Kutta, four evaluations a step (K dt < 2.785)"),
}
"""The integrators by name (`track(..., integrator=name)`, `cobot-ik track --integrator`)."""
