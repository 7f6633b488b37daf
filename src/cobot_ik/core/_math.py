"""Numerics by dtype: the tolerance table, and a vectorisable `atan2` and `sincos`.

`tolerances(dtype)` is the one place where thresholds are derived from a dtype's precision;
every solver reads its fields by name.

A vectorisable `atan2`:

XLA's CPU backend lowers `atan2` to a scalar library call, which costs about 10 ns per element
and keeps the whole fusion around it from vectorising. This one is built from multiplications,
additions, one or two divisions and selects, so it vectorises (about 13x faster in float32, 5x in
float64, measured on the 2-core development machine).

Accuracy (maximum absolute error against `numpy.arctan2` over a million normal samples):
float64 4.4e-16 (the Cephes rational approximation of `atan`), float32 2.7e-7 (Cephes `atanf`,
about one ulp of π). The derivative is the exact one, `(x dy - y dx) / (x² + y²)`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Tolerances(NamedTuple):
    """The thresholds of one dtype (`eps` its machine epsilon), all dimensionless."""

    eps: float
    """Machine epsilon."""
    smallest: float
    """The smallest normal number: a floor for divisors and for parameters that must be > 0."""
    tiny: float
    """16 eps: where formulas switch to their continuation (normalising a vector of length
    below it, dividing by a sine below it); times a length for lengths."""
    singular: float
    """sqrt(eps): a sine below it is flagged singular (16x for sin q4, which is read from
    cos q4 and so carries sqrt(eps) noise)."""
    reach: float
    """256 eps: the slack of the reach test on cos q4."""
    limit: float
    """64 eps: the slack of the joint limits (rad), and the smallest slope an implicit
    tangent divides by."""
    orthonormal: float
    """On `|RᵀR - I|` and the last row of a pose: 1e-6 (float64), 1e-4 (float32)."""
    end_slack: float
    """0.01 sqrt(eps) (rad): how far past a limit an optimum may be and still be taken as
    lying on it (then differentiated as a limit-bound optimum)."""


@functools.cache
def tolerances(dtype) -> Tolerances:
    """The `Tolerances` of a floating dtype (float32 or float64)."""
    info = jnp.finfo(dtype)
    eps = float(info.eps)
    return Tolerances(
        eps=eps,
        smallest=float(info.tiny),
        tiny=16 * eps,
        singular=eps**0.5,
        reach=256 * eps,
        limit=64 * eps,
        orthonormal=1e-6 if info.bits >= 64 else 1e-4,
        end_slack=0.01 * float(np.sqrt(info.eps)),  # (the square root in the dtype)
    )


_TAN_PI_8 = 0.41421356237309504880
# Cephes atan.c: atan(t) = t + t z P(z) / Q(z), z = t², |t| <= tan(π/8), relative error 1e-16.
_P = (
    -8.750608600031904122785e-1,
    -1.615753718733365076637e1,
    -7.500855792314704667340e1,
    -1.228866684490136173410e2,
    -6.485021904942025371773e1,
)
_Q = (
    2.485846490142306297962e1,
    1.650270098316988542046e2,
    4.328810604912902668951e2,
    4.853903996359136964868e2,
    1.945506571482613964425e2,
)
# Cephes atanf.c: atan(t) = t + t z (((c0 z + c1) z + c2) z + c3), relative error 1e-7.
_C32 = (8.05374449538e-2, -1.38776856032e-1, 1.99777106478e-1, -3.33329491539e-1)


@jax.custom_jvp
def atan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """`atan2(y, x)` in `[-π, π]`, elementwise; `atan2(0, 0) = 0`, `atan2(±0, x < 0) = π`.

    Same dtype as the (broadcast) inputs; see the module doc for the error bound.
    """
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    # t = atan argument reduced to |t| <= tan(π/8): lo / hi, or (lo - hi) / (lo + hi) above
    # tan(π/8) (then atan = π/4 + atan(t)); one division, so that XLA keeps it in one loop.
    big = lo > _TAN_PI_8 * hi
    t = jnp.where(big, lo - hi, lo) / jnp.where(big, lo + hi, jnp.where(hi > 0, hi, 1))
    z = t * t
    if jnp.finfo(z.dtype).bits >= 64:
        p = (((_P[0] * z + _P[1]) * z + _P[2]) * z + _P[3]) * z + _P[4]
        q = ((((z + _Q[0]) * z + _Q[1]) * z + _Q[2]) * z + _Q[3]) * z + _Q[4]
        r = t + t * z * (p / q)
    else:
        r = t + t * z * (((_C32[0] * z + _C32[1]) * z + _C32[2]) * z + _C32[3])
    r = jnp.where(big, r + np.pi / 4, r)
    r = jnp.where(ay > ax, np.pi / 2 - r, r)
    r = jnp.where(x < 0, np.pi - r, r)
    return jnp.where(y < 0, -r, r)


@atan2.defjvp
def _atan2_jvp(primals, tangents):
    y, x = primals
    dy, dx = tangents
    r2 = x * x + y * y
    safe = r2 > 0
    tangent = jnp.where(safe, (x * dy - y * dx) / jnp.where(safe, r2, 1), 0)
    return atan2(y, x), tangent


# Cephes sin.c / sinf.c: reduction by k π/2 in three parts (Cody-Waite), then polynomials on
# |r| <= π/4. Relative error about 1e-16 (float64) and 1e-7 (float32) for |x| up to 1e5.
_PIO2_64 = (1.57079625129699707031, 7.54978941586159635336e-8, 5.39030285815811905290e-15)
_SIN64 = (
    1.58962301576546568060e-10,
    -2.50507477628578072866e-8,
    2.75573136213857245213e-6,
    -1.98412698295895385996e-4,
    8.33333333332211858878e-3,
    -1.66666666666666307295e-1,
)
_COS64 = (
    -1.13585365213876817300e-11,
    2.08757008419747316778e-9,
    -2.75573141792967388112e-7,
    2.48015872888517045348e-5,
    -1.38888888888730564116e-3,
    4.16666666666665929218e-2,
)
_PIO2_32 = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)
_SIN32 = (-1.9515295891e-4, 8.3321608736e-3, -1.6666654611e-1)
_COS32 = (2.443315711809948e-5, -1.388731625493765e-3, 4.166664568298827e-2)


def _horner(z, coefs):
    out = coefs[0]
    for c in coefs[1:]:
        out = out * z + c
    return out


ANGLE_RANGE = 1e5
"""rad: `sincos` is accurate for |x| below this; the solvers refuse angles beyond it (joint
angles and swivel angles: a `ValueError` outside `jit`, `Status.INVALID_INPUT` under it)."""


@jax.custom_jvp
def sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """`(sin x, cos x)`, elementwise, vectorisable (XLA's CPU `sin`/`cos` are about 5x slower).

    Error: 1e-16 (float64) or 1e-7 (float32) relative to the result's scale, for |x| below
    `ANGLE_RANGE` (1e5); beyond, the reduction loses every digit (and can give NaN).
    """
    wide = jnp.finfo(x.dtype).bits >= 64
    pio2 = _PIO2_64 if wide else _PIO2_32
    k = jnp.round(x * (2 / np.pi))
    r = ((x - k * pio2[0]) - k * pio2[1]) - k * pio2[2]
    z = r * r
    s = r + r * z * _horner(z, _SIN64 if wide else _SIN32)
    c = 1 - 0.5 * z + z * z * _horner(z, _COS64 if wide else _COS32)
    quadrant = k - 4 * jnp.floor(k * 0.25)  # k mod 4, in {0, 1, 2, 3}
    swap = (quadrant == 1) | (quadrant == 3)
    sin = jnp.where(swap, c, s)
    cos = jnp.where(swap, s, c)
    sin = jnp.where(quadrant >= 2, -sin, sin)
    cos = jnp.where((quadrant == 1) | (quadrant == 2), -cos, cos)
    return sin, cos


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    sin, cos = sincos(x)
    return (sin, cos), (cos * dx, -sin * dx)
