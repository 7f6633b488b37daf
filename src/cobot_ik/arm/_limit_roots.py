"""Where the joints meet their limits, and the singular swings, as closed-form swivel angles.

A joint reaches a limit `L` where `N cos L' - D sin L' = 0` (tangent type) or `C = cos L'`
(cosine type), `L' = sign L + offset` its DH angle, with `N`, `D`, `C` the rows of
`closed_form` (each `a sin θ + b cos θ + c`): two closed-form roots per equation. The equation is
the same for all eight branches, so 24 roots per pose (6 joints, 2 limits, 2 roots) cut the
circle into the arcs of `feasible`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..core import _math
from ..core import _vec as v
from ._srs import PI, wrap
from .closed_form import ROOTS, Coefficients, tangent_rows
from .robot import Robot

__all__ = ["limit_roots", "singular_swivels"]


def _roots(a, b, c, tiny):
    """The two roots of `a sin θ + b cos θ + c = 0` (in any 2π window), whether they exist,
    and `(sin, cos)` of each before its last Newton step."""
    r2 = a * a + b * b
    exists = (r2 > tiny * tiny) & (c * c <= r2)
    phi = _math.atan2(a, b)
    half = _math.atan2(v.safe_sqrt(jnp.where(exists, r2 - c * c, 0)), -c)
    theta = jnp.stack([phi + half, phi - half])
    # One Newton step on the closed form (its acos loses digits near a double root).
    s, co = _math.sincos(theta)
    slope = a * co - b * s
    ok_slope = jnp.abs(slope) > tiny
    theta = theta - jnp.where(ok_slope, (a * s + b * co + c) / jnp.where(ok_slope, slope, 1), 0)
    return theta, exists, (s, co)


# The twelve limit equations: joint (DH index) and limit (0: q_min, 1: q_max) of each. (An
# index is a list made at each trace: JAX 0.10 keeps a module-level NumPy index array's
# conversion across a switch of jax_enable_x64, after which the program fails to lower.)
_EQUATION_JOINT = np.array([0, 0, 2, 2, 4, 4, 6, 6, 1, 1, 5, 5])
_EQUATION_LIMIT = np.array([0, 1] * 6)
_TANGENT_EQUATIONS = 8  # the first eight are of tangent type, the last four of cosine type


def limit_roots(robot: Robot, k: Coefficients) -> tuple[jax.Array, jax.Array]:
    """The `ROOTS` (24) swivel angles at which a joint, of some branch, meets a limit, each in
    [-π, π), and which joint variant crosses its limit there: `2 j + v` for variant v of DH
    joint j (see `joint_variants`), or -1 where the root does not exist. Two arrays
    `(ROOTS, ...)`.

    A tangent-type root has `(D, N) ∥ (cos L', sin L')` (L' the limit as a DH angle): variant 0
    meets the limit where they point the same way (t = L'), variant 1 (t + π) where they are
    opposite. A cosine-type root has `cos t = cos L'`: variant 0 (t in [0, π]) meets it where
    L' >= 0, variant 1 (-t) where L' < 0 (L' wrapped to (-π, π]).
    """
    tiny = _math.tolerances(k.t4.dtype).tiny
    rows = tangent_rows(k)
    zero = tuple(0.0 * x for x in rows[0][1])
    stack = lambda xs: jnp.stack(jnp.broadcast_arrays(*xs))  # noqa: E731 (12, ...)
    num = [stack([(rows[j][0] or zero)[i] for j in _EQUATION_JOINT]) for i in range(3)]
    den = [stack([rows[j][1][i] for j in _EQUATION_JOINT]) for i in range(3)]
    ndim = k.t4.ndim
    column = (-1,) + (1,) * ndim

    def field(x):  # (12, ...), the robot's batch axes (if any) aligned with the poses'
        x = jnp.moveaxis(x[..., _EQUATION_JOINT.tolist()], -1, 0)
        return x.reshape((12,) + (1,) * (ndim - x.ndim + 1) + x.shape[1:])

    lower = (_EQUATION_LIMIT == 0).reshape(column)
    limit = jnp.where(lower, field(robot.q_min), field(robot.q_max))
    dh_limit = field(robot.sign) * limit + field(robot.offset)
    st, ct = _math.sincos(dh_limit)
    tangent = (np.arange(12) < _TANGENT_EQUATIONS).reshape(column)
    # N cos L' - D sin L' = 0 (tangent type), C - cos L' = 0 (cosine type).
    abc = [jnp.where(tangent, n * ct - d * st, d) for n, d in zip(num, den, strict=True)]
    abc[2] = jnp.where(tangent, abc[2], den[2] - ct)
    theta, exists, (s, c) = _roots(*abc, tiny)  # (2, 12, ...)
    other = jnp.where(
        tangent,
        (den[0] * s + den[1] * c + den[2]) * ct + (num[0] * s + num[1] * c + num[2]) * st < 0,
        wrap(dh_limit) < 0,
    )
    # A joint whose range spans the circle never leaves it (q is wrapped about the middle).
    bounded = field(robot.q_max) - field(robot.q_min) < 2 * PI - 1e-9
    joint = (2 * _EQUATION_JOINT).reshape(column)
    flip = jnp.where(exists & bounded, joint + other.astype(jnp.int32), -1)
    roots = theta - 2 * PI * jnp.floor((theta + PI) * (0.5 / PI))  # in [-π, π)
    shape = (ROOTS, *roots.shape[2:])
    return roots.reshape(shape), jnp.broadcast_to(flip, roots.shape).reshape(shape)


def singular_swivels(k: Coefficients) -> tuple[jax.Array, jax.Array]:
    """The swivel angles nearest to the elbow-on-axis (`|cos t2|` largest) and to the wrist
    singularity (`|cos t6|` largest), where q1, q3 (or q5, q7) turn fastest with θ, and the
    width of that turn. Two arrays `(2, ...)`: θ (rad) and width (rad).

    `cos t = c + r cos(θ - φ)` (`r = hypot(a, b)`, `φ = atan2(a, b)`) is extreme at φ or φ + π;
    with `δ = 1 - |c| - r`, `sin² t ≈ 2δ + r Δθ²` near there, so q1 and q3 turn by about π
    over `|Δθ| ≲ sqrt(2δ / r)`: the width, clipped to [1e-5, 0.3] rad.
    """
    rows = tangent_rows(k)
    theta, width = [], []
    for j in (1, 5):  # t2, t6
        a, b, c = rows[j][1]
        phi = _math.atan2(a, b)
        theta.append(jnp.where(c >= 0, phi, phi - jnp.where(phi >= 0, PI, -PI)))
        r = v.safe_sqrt(a * a + b * b)
        gap = jnp.maximum(1 - jnp.abs(c) - r, 0)
        width.append(jnp.clip(v.safe_sqrt(2 * gap / jnp.maximum(r, 1e-12)), 1e-5, 0.3))
    theta, width = jnp.broadcast_arrays(jnp.stack(theta), jnp.stack(width))
    return theta, width
