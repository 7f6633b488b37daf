"""Struct-of-arrays 3-vectors: a vector is a tuple of three arrays of the batch shape.

The kinematics is written on these tuples so that XLA sees one large elementwise computation
(no per-pose 3x3 products, no gathers); the public functions stack and unstack at the boundary.
The NaN-safe helpers follow the "double where" rule: the unsafe operation only ever sees a safe
input, so values and gradients stay finite at the singular point.
"""

from __future__ import annotations

import contextvars
import functools

import jax
import jax.numpy as jnp
import numpy as np

from . import _math

Vec = tuple[jax.Array, jax.Array, jax.Array]


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(k, a: Vec) -> Vec:
    return (k * a[0], k * a[1], k * a[2])


def lincomb(ka, a: Vec, kb, b: Vec) -> Vec:
    """`ka * a + kb * b`."""
    return (ka * a[0] + kb * b[0], ka * a[1] + kb * b[1], ka * a[2] + kb * b[2])


def axpy(a, x: tuple, y: tuple) -> tuple:
    """`y + a x` for tuples of arrays of any length (an ODE state)."""
    return tuple(yi + a * xi for xi, yi in zip(x, y, strict=True))


def dot(a: tuple, b: tuple) -> jax.Array:
    """Dot product of two tuples of the same length (3-vectors, or 2-vectors)."""
    out = a[0] * b[0]
    for x, y in zip(a[1:], b[1:], strict=True):
        out = out + x * y
    return out


def cross(a: Vec, b: Vec) -> Vec:
    return (
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def where(cond, a: tuple, b: tuple) -> tuple:
    return tuple(jnp.where(cond, x, y) for x, y in zip(a, b, strict=True))


def unstack(x: jax.Array) -> Vec:
    """`(..., 3)` array to a vector."""
    return (x[..., 0], x[..., 1], x[..., 2])


def stack(a: Vec) -> jax.Array:
    return jnp.stack(jnp.broadcast_arrays(*a), axis=-1)


@jax.custom_jvp
def safe_sqrt(x: jax.Array) -> jax.Array:
    """`sqrt(max(x, 0))` with a zero (not infinite) derivative at and below 0.

    The value is a plain `sqrt(max(x, 0))`: the "double where" form of it,
    `where(x > 0, sqrt(where(x > 0, x, 1)), 0)`, returned 1 instead of 0 at exact zeros inside
    one fusion of the tracker (XLA CPU, jax 0.10.2); the guard lives in the derivative only.
    """
    return jnp.sqrt(jnp.maximum(x, 0))


@safe_sqrt.defjvp
def _safe_sqrt_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    y = safe_sqrt(x)
    positive = y > 0
    return y, jnp.where(positive, 0.5 * dx / jnp.where(positive, y, 1), 0)


def safe_atan2(y: jax.Array, x: jax.Array) -> jax.Array:
    """`atan2(y, x)`, 0 with a zero derivative at `(0, 0)`."""
    zero = (x == 0) & (y == 0)
    return jnp.where(zero, 0, _math.atan2(y, jnp.where(zero, 1, x)))


def normalize_or(a: tuple, fallback: tuple, tiny) -> tuple[tuple, jax.Array]:
    """`a / |a|` where `|a| > tiny`, else `fallback` (a unit vector); also returns `|a|`.

    Works for tuples of any length; value and gradient stay finite at `a = 0`.
    """
    n2 = dot(a, a)
    big = n2 > tiny * tiny
    inv = jax.lax.rsqrt(jnp.where(big, n2, 1))
    norm = jnp.where(big, n2 * inv, 0)
    return where(big, tuple(inv * x for x in a), fallback), norm


# --- symmetric 3x3 matrices as their six entries (a00, a01, a02, a11, a12, a22) ------------


def gram(cols) -> tuple:
    """The six entries of `J Jᵀ` for a `3 x n` matrix `J` given by its columns (3-vectors)."""
    entry = lambda i, j: sum(c[i] * c[j] for c in cols)  # noqa: E731
    return entry(0, 0), entry(0, 1), entry(0, 2), entry(1, 1), entry(1, 2), entry(2, 2)


def cofactors(a: tuple) -> tuple:
    """Cofactors `(c00, c01, c02, c11, c12, c22)` and determinant of the symmetric 3x3 `a`."""
    a00, a01, a02, a11, a12, a22 = a
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return (c00, c01, c02, c11, c12, c22), a00 * c00 + a01 * c01 + a02 * c02


def det3(a: tuple) -> jax.Array:
    """`det a` of the symmetric 3x3 `a` (by its first row's cofactors)."""
    return cofactors(a)[1]


def solve3(a: tuple, b: Vec) -> Vec:
    """`a⁻¹ b` for the symmetric 3x3 `a`, by the adjugate."""
    (c00, c01, c02, c11, c12, c22), det = cofactors(a)
    inv_det = 1 / det
    return (
        inv_det * (c00 * b[0] + c01 * b[1] + c02 * b[2]),
        inv_det * (c01 * b[0] + c11 * b[1] + c12 * b[2]),
        inv_det * (c02 * b[0] + c12 * b[1] + c22 * b[2]),
    )


# --- rotations as three columns ---------------------------------------------------------------

Frame = tuple[Vec, Vec, Vec]  # the columns x, y, z of a rotation matrix


def dh_step(frame: Frame, c, s, sin_alpha) -> Frame:
    """`R · Rz(theta) Rx(alpha)` for `alpha = ±π/2` (`sin_alpha = ±1`), `c, s = cos, sin theta`.

    This is the rotation block of eq. 1 with `cos alpha = 0`: the new columns are
    `x' = c x + s y`, `y' = sin_alpha z`, `z' = sin_alpha (s x - c y)`.
    """
    x, y, z = frame
    return lincomb(c, x, s, y), scale(sin_alpha, z), scale(sin_alpha, lincomb(s, x, -c, y))


def rz_step(frame: Frame, c, s) -> Frame:
    """`R · Rz(theta)` (eq. 1 with `alpha = 0`, the last joint)."""
    x, y, z = frame
    return lincomb(c, x, s, y), lincomb(-s, x, c, y), z


def frame_t_vec(frame: Frame, v: Vec) -> Vec:
    """`Rᵀ v`: `v` in the frame's coordinates."""
    return (dot(frame[0], v), dot(frame[1], v), dot(frame[2], v))


def frame_vec(frame: Frame, v: Vec) -> Vec:
    """`R v`."""
    x, y, z = frame
    return (
        x[0] * v[0] + y[0] * v[1] + z[0] * v[2],
        x[1] * v[0] + y[1] * v[1] + z[1] * v[2],
        x[2] * v[0] + y[2] * v[1] + z[2] * v[2],
    )


def frame_mul(a: Frame, b: Frame) -> Frame:
    """`A B`."""
    return (frame_vec(a, b[0]), frame_vec(a, b[1]), frame_vec(a, b[2]))


def frame_mul_t(a: Frame, b: Frame) -> Frame:
    """`A Bᵀ`."""
    return tuple(  # type: ignore[return-value]
        add(add(scale(b[0][j], a[0]), scale(b[1][j], a[1])), scale(b[2][j], a[2])) for j in range(3)
    )


def frame_t_mul(a: Frame, b: Frame) -> Frame:
    """`Aᵀ B`."""
    return (frame_t_vec(a, b[0]), frame_t_vec(a, b[1]), frame_t_vec(a, b[2]))


def frame_of_matrix(m: jax.Array) -> Frame:
    """Columns of the `(..., 3, 3)` (or the rotation block of `(..., 4, 4)`) matrix `m`."""
    return tuple((m[..., 0, j], m[..., 1, j], m[..., 2, j]) for j in range(3))  # type: ignore[return-value]


def pose_of_matrix(m: jax.Array) -> tuple[Frame, Vec]:
    """The rotation columns and the position of the `(..., 4, 4)` pose `m` (`pose_matrix`'s
    inverse)."""
    return frame_of_matrix(m), unstack(m[..., :3, 3])


def pose_matrix(frame: Frame, p: Vec) -> jax.Array:
    """Stack a rotation and a position into `(..., 4, 4)`."""
    (x, y, z) = frame
    rows = [
        [x[0], y[0], z[0], p[0]],
        [x[1], y[1], z[1], p[1]],
        [x[2], y[2], z[2], p[2]],
    ]
    flat = jnp.broadcast_arrays(*[e for row in rows for e in row])
    top = jnp.stack(flat, axis=-1).reshape((*flat[0].shape, 3, 4))
    bottom = jnp.broadcast_to(jnp.array([0, 0, 0, 1], dtype=top.dtype), (*flat[0].shape, 1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


# --- materialisation ----------------------------------------------------------------------------

_MATERIALIZE_MIN = 8
"""Below this many elements per array the conditional costs more than the recomputation (in a
program without derivatives; see `materialize`), except under `staged_at_every_size`."""
_EVERY_SIZE = contextvars.ContextVar("cobot_ik_staged_at_every_size", default=False)


def _keep(leaves) -> jax.Array:
    """A data-dependent True (False only for NaN) that XLA cannot fold (`x == x` folds to True
    for integers and booleans: a tree of those is read as float)."""
    floating = [x for x in leaves if jnp.issubdtype(x.dtype, jnp.floating)]
    first = (floating or [jnp.asarray(leaves[0], jnp.float32)])[0]
    first = first.ravel()[0] if first.size else jnp.zeros((), first.dtype)
    return first == first


def _stored(keep, tree):
    # Both branches return the values, so the result is the input either way.
    return jax.lax.cond(keep, lambda t: t, lambda t: jax.tree.map(jnp.copy, t), tree)


def _materialize_impl(tree, least: int):
    leaves = jax.tree.leaves(tree)
    if max(x.size for x in leaves) < least:  # (sizes here include any vmapped axis)
        return tree
    return _stored(_keep(leaves), tree)


def _vmappable(least: int):
    """`_materialize_impl(tree, least)`, applied to the whole batch under `vmap` (so that the
    predicate stays one scalar and the conditional a conditional)."""

    @jax.custom_batching.custom_vmap
    def store(tree):
        return _materialize_impl(tree, least)

    @store.def_vmap
    def _(axis_size, in_batched, tree):
        del axis_size
        return _materialize_impl(tree, least), in_batched[0]

    return store


_materialize_vmappable = _vmappable(_MATERIALIZE_MIN)
_materialize_any_size = _vmappable(0)


def materialize(tree):
    """The identity, as a point where XLA must write `tree`'s arrays to memory.

    XLA's CPU backend has no multi-output loop fusion: every array that is consumed by several
    loops is either recomputed inside each of them (cheap operations, including the polynomial
    `atan2` and `sincos` here) or written once (expensive ones). Through a long chain of
    shared subexpressions the recomputation multiplies the work several times over. A
    conditional is opaque to fusion, so its operands are computed once and stored; this cuts
    the chain into stages. Transparent to `jit`, `vmap` and autodiff.

    Without derivatives, tiny arrays (fewer than `_MATERIALIZE_MIN` elements) are passed through
    unchanged. Under differentiation the values and their tangents are both stored, at every
    size: a derivative's program (reverse mode through `lax.scan` above all) otherwise
    recomputes the chain in every consumer of every cotangent. `jax.value_and_grad` of `track`
    with respect to the robot, one path of 51 steps (2 cores): 56 s to compile and 105 ms a
    call before, 14 s and 7.5 ms with the tangents stored.
    """
    return _materialize_every_size(tree) if _EVERY_SIZE.get() else _materialize(tree)


def staged_at_every_size(fn):
    """`fn` traced with `materialize` storing arrays of every size, one pose's scalars too.

    For the search's programs (`solve`, `optimize_swivel`, `feasible_swivel`): of one pose,
    their stages are arrays of one value, which `materialize` would pass through, and each
    output of a stage then recomputed the chain before it. With the stages stored, the
    one-pose float64 `solve` (iiwa 14) has 33,000 instructions in its fused kernels instead
    of 56,800 and compiles in 40% less time, for the same time a call (measured side by side,
    both with `_programs.SMALL_OPTIONS`: compile 19.5 -> 11.8 s, a call 649 -> 631 µs).
    Batches are unchanged: their arrays are stored at any size. The tracker's steps are not
    staged so: a conditional in every step of its loop costs more than it saves.
    """

    @functools.wraps(fn)
    def staged(*args, **kwargs):
        token = _EVERY_SIZE.set(True)
        try:
            return fn(*args, **kwargs)
        finally:
            _EVERY_SIZE.reset(token)

    return staged


@jax.custom_jvp
def _materialize(tree):
    return _materialize_vmappable(tree)


@_materialize.defjvp
def _materialize_jvp(primals, tangents):
    (tree,), (tangent,) = primals, tangents
    # The tangents' conditional takes its predicate from the values (a predicate computed from
    # a tangent could not be transposed); float0 tangents (of integer values) pass by.
    leaves, treedef = jax.tree.flatten(tangent)
    live = [i for i, t in enumerate(leaves) if np.dtype(t.dtype) != jax.dtypes.float0]
    if live:
        stored = _stored(_keep(jax.tree.leaves(tree)), [leaves[i] for i in live])
        for i, t in zip(live, stored, strict=True):
            leaves[i] = t
    return _materialize_always(tree), jax.tree.unflatten(treedef, leaves)


@jax.custom_jvp
def _materialize_every_size(tree):
    return _materialize_any_size(tree)


_materialize_every_size.defjvp(_materialize_jvp)


@jax.custom_jvp
def _materialize_always(tree):
    return _materialize_any_size(tree)


@_materialize_always.defjvp
def _materialize_always_jvp(primals, tangents):
    return _materialize_always(primals[0]), tangents[0]
