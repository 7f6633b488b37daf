"""The types of a `track` call: its options (`TrackOptions`, the static argument of the compiled
scan) and its result (`TrackResult`), arrays with the step axis after the batch axes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import jax

__all__ = ["TrackOptions", "TrackResult"]


@dataclasses.dataclass(frozen=True)
class TrackOptions:
    """The options of a `track` call that shape its program (frozen and hashable: a static
    argument of the compiled scan; a change compiles anew). The law's numbers (gain, ε0, w0)
    are not among them: they are arrays, and changing them does not recompile.

    Attributes:
        dt: the time step, s, > 0.
        steps: the number of steps (t = 0, dt, ..., (steps - 1) dt), >= 1.
        null_space: None, or a hashable `z0(robot, q) -> (..., 4)` (rad/s) of eq. 18.
        integrator: a name of `integrators.INTEGRATORS`.
        method: a name of `_dls.METHODS`: "decoupled" (the paper's) or "full" (the baseline).
    """

    dt: float
    steps: int
    null_space: Callable | None = None
    integrator: str = "euler"
    method: str = "decoupled"


class TrackResult(NamedTuple):
    """Per-step results of `track`; the step axis follows the batch axes.

    Attributes:
        t: `(n,)` times, s, from 0 to the duration inclusive.
        q: `(..., n, 7)` joint angles, rad, robot convention, continuous in time (not wrapped).
        qd: `(..., n, 7)` joint velocities, rad/s.
        wrist_error: `(..., n)` `|r5_d - r5|`, m.
        position_error: `(..., n)` `|p_d - p|` of the tool, m.
        rotation_error: `(..., n)` geodesic angle between the desired and the reached tool
            orientation, rad.
        manipulability: `(..., n)` w = sqrt(det(J5 J5ᵀ)), m³.
        damping: `(..., n)` k of eq. 19, m².
        speed_ratio: `(..., n)` the largest `|q̇_i| / qd_max_i` over the 7 joints
            (`Robot.qd_max`), dimensionless: above 1 a joint turns faster than its limit; 0
            where the robot has no velocity limits (inf). The last field, so that code that
            unpacks the others by position keeps working.
    """

    t: jax.Array
    q: jax.Array
    qd: jax.Array
    wrist_error: jax.Array
    position_error: jax.Array
    rotation_error: jax.Array
    manipulability: jax.Array
    damping: jax.Array
    speed_ratio: jax.Array
