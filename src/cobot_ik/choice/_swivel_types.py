"""What the calls of `swivel` return: `Solution` (`solve`), `SwivelOptimum`
(`optimize_swivel`) and `SwivelGrid` (`swivel_grid`), arrays of the poses' batch shape.
"""

from __future__ import annotations

from typing import NamedTuple

import jax

__all__ = ["Solution", "SwivelGrid", "SwivelOptimum"]


class SwivelGrid(NamedTuple):
    """`swivel_grid`'s result: the objective on a grid of swivel angles.

    Attributes:
        swivel: `(n,)` the grid, rad, `-π + 2π k / n`.
        value: `(..., n)` objective at each grid angle.
        q: `(..., n, 7)` the IK solutions, rad.
        ok: `(..., n)` bool, reached inside the limits.
    """

    swivel: jax.Array
    value: jax.Array
    q: jax.Array
    ok: jax.Array


class SwivelOptimum(NamedTuple):
    """`optimize_swivel`'s result.

    Attributes:
        swivel: `(...)` the optimal swivel angle, rad, in (-π, π].
        q: `(..., 7)` the IK solution at it, rad.
        value: `(...)` the objective at `q`.
        ok: `(...)` bool: the pose is reached inside the limits (False only where no swivel
            angle of the branch is feasible).
        status: `(...)` int32 `Status` flags of the IK at `swivel`.
    """

    swivel: jax.Array
    q: jax.Array
    value: jax.Array
    ok: jax.Array
    status: jax.Array


class Solution(NamedTuple):
    """`solve`'s result: the best configuration over the 8 branches.

    Attributes:
        q: `(..., 7)` joint angles, rad.
        ok: `(...)` bool: `q` reaches the pose inside the limits.
        status: `(...)` int32 `Status` flags; `NO_FEASIBLE_SOLUTION` where no branch and no
            swivel angle is feasible (then `q` is the candidate of least limit violation).
        swivel: `(...)` its swivel angle, rad, in (-π, π].
        branch: `(...)` int32 its branch, 0..7.
        value: `(...)` the objective at `q`; with `objective=None` the swivel margin, half the
            width of the feasible interval (rad; π for the whole circle).
    """

    q: jax.Array
    ok: jax.Array
    status: jax.Array
    swivel: jax.Array
    branch: jax.Array
    value: jax.Array
