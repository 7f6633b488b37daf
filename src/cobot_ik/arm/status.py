"""Status flags reported by the solvers, and the solution type of the analytic IK."""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import numpy as np

__all__ = ["FAILURE", "IKSolution", "Status", "describe"]


class Status(enum.IntFlag):
    """Bit flags of `IKSolution.status` (an int32 array; combine and test with `&`).

    Failures (`ok` is False):

    - UNREACHABLE_FAR: the wrist centre is farther than `d3 + d5` from the shoulder; `q`
      stretches the arm towards it.
    - UNREACHABLE_NEAR: the wrist centre is nearer than `|d3 - d5|` to the shoulder; `q`
      folds the arm, pointing the wrist centre towards it.
    - OUTSIDE_LIMITS: some joint of `q` is outside `[q_min, q_max]`.
    - INVALID_INPUT: the pose or the swivel angle held NaN or inf, or a swivel angle beyond
      ±1e5 rad (`_math.ANGLE_RANGE`; then `q` is the solution for the identity pose), or
      the rotation block was not orthonormal, or the branch was outside 0..7 (only
      detected under `jit`; outside it such input raises `ValueError`).
    - NO_FEASIBLE_SOLUTION: (`solve`) no branch and no swivel angle reaches the pose inside
      the limits.

    Singularities (informational; `q` is exact, but not unique, and ill-conditioned nearby). A
    flag is set when the relevant sine is below `sqrt(eps)` of the dtype (1.5e-8 in float64;
    `16 sqrt(eps)` for the elbow, whose sine is read from a cosine):

    - SHOULDER_SINGULAR: the wrist centre lies on the z0 axis; the reference `n1` of the
      swivel angle is undefined and continued by `-y0` (see `ik`).
    - ELBOW_SINGULAR: the arm is stretched or folded (`sin q4 = 0`).
    - WRIST_SINGULAR: `sin q6 = 0`; only `q5 + q7` (or `q5 - q7`) is defined.
    - ELBOW_ON_AXIS: the elbow lies on the z0 axis (`sin q2 = 0`, eq. 11); only `q1 ± q3`
      is defined.
    """

    OK = 0
    UNREACHABLE_FAR = 1 << 0
    UNREACHABLE_NEAR = 1 << 1
    SHOULDER_SINGULAR = 1 << 2
    ELBOW_SINGULAR = 1 << 3
    WRIST_SINGULAR = 1 << 4
    ELBOW_ON_AXIS = 1 << 5
    OUTSIDE_LIMITS = 1 << 6
    INVALID_INPUT = 1 << 7
    NO_FEASIBLE_SOLUTION = 1 << 8


FAILURE = (
    Status.UNREACHABLE_FAR
    | Status.UNREACHABLE_NEAR
    | Status.OUTSIDE_LIMITS
    | Status.INVALID_INPUT
    | Status.NO_FEASIBLE_SOLUTION
)
"""The flags that make `ok` False."""


def describe(status) -> list[str] | np.ndarray:
    """Readable names of a status value: `describe(5)` is `['UNREACHABLE_FAR',
    'SHOULDER_SINGULAR']`; an array gives an object array of such lists."""
    values = np.asarray(status)
    if values.ndim == 0:
        flags = Status(int(values))
        return [f.name for f in Status if f and f in flags]
    out = np.empty(values.shape, dtype=object)
    for index, value in np.ndenumerate(values):
        out[index] = describe(value)
    return out


class IKSolution(NamedTuple):
    """Result of `ik` (and, with an extra branch axis before the last, of `ik_all`).

    Attributes:
        q: joint angles, `(..., 7)`, rad, robot convention, each wrapped into
            `(mid - π, mid + π]` with `mid = (q_min + q_max) / 2`.
        ok: `(...)` bool: the pose is reached and every joint is within its limits.
        status: `(...)` int32 bit flags of `Status`.
    """

    q: jax.Array
    ok: jax.Array
    status: jax.Array
