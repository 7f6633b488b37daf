"""Stacks of arrays along a leading axis: shifts, scans, the first minimum and a sorting network.

Short axes (24 limit roots, 8 branches) are stacked first, so that every operation on them is
one elementwise loop over the stack and the batch: XLA's CPU backend runs each loop as a
kernel of its own with a fixed cost, and gathers, sorts, scans (`reduce_window`) and
variadic reductions (`argmin`) over such an axis were each slower than the whole IK.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ._vec import materialize


def shift(x: jax.Array, d: int, fill) -> jax.Array:
    """`x` moved `d` places along axis 0 (towards higher indices; `d < 0` the other way),
    `fill` in the places left empty."""
    if d == 0:
        return x
    pad = jnp.full((abs(d), *x.shape[1:]), fill, x.dtype)
    return jnp.concatenate([pad, x[:-d]]) if d > 0 else jnp.concatenate([x[-d:], pad])


def scan0(op, x: jax.Array, fill, reverse: bool = False) -> jax.Array:
    """The inclusive scan of an associative elementwise `op` along axis 0 (from the end with
    `reverse`), `fill` its identity: log2(len) rounds of shifted `op`, each stored."""
    step = 1
    while step < x.shape[0]:
        x = materialize(op(x, shift(x, -step if reverse else step, fill)))
        step *= 2
    return x


def first_min0(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """`(min, index of its first occurrence)` along axis 0."""
    lowest = jnp.min(x, axis=0)
    rows = jnp.arange(x.shape[0], dtype=jnp.int32).reshape((-1,) + (1,) * (x.ndim - 1))
    index = jnp.min(jnp.where(x == lowest, rows, x.shape[0]), axis=0)
    return lowest, jnp.minimum(index, x.shape[0] - 1)  # (all NaN: the last)


def _odd_even_merge_layers(n: int) -> list[list[tuple[int, int]]]:
    """Batcher's odd-even merge sort network for `n` a power of two: layers of comparator
    pairs (i < j), the pairs of a layer disjoint."""
    layers = []
    p = 1
    while p < n:
        k = p
        while k >= 1:
            layer = []
            for j in range(k % p, n - k, 2 * k):
                for i in range(min(k, n - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p):
                        layer.append((i + j, i + j + k))
            layers.append(layer)
            k //= 2
        p *= 2
    return layers


def _partner(x: jax.Array, partner: list[int]) -> jax.Array:
    """`x[partner]` along axis 0 for a static permutation (a gather of constant indices, which
    fuses into the loop that reads it; slices and a concatenation ran as a kernel each)."""
    return jnp.take(x, np.asarray(partner), axis=0)


def sort0(keys: jax.Array, payload: jax.Array) -> tuple[jax.Array, jax.Array]:
    """`keys` sorted along axis 0, ascending, and `payload` (same shape) moved with them.

    A sorting network (Batcher's odd-even merge sort, padded to a power of two with +inf and
    pruned), one elementwise compare-and-swap loop per layer: XLA's CPU `sort` of a short axis
    runs a comparator per element and was 30x slower here. Give finite keys (NaN sorts
    unpredictably).
    """
    n = keys.shape[0]
    size = 1 << max(n - 1, 0).bit_length()
    for layer in _odd_even_merge_layers(size):
        # A comparator that touches a padding slot (+inf, always the larger) changes nothing.
        pairs = [(i, j) for i, j in layer if j < n]
        if not pairs:
            continue
        partner, low = list(range(n)), [False] * n
        for i, j in pairs:
            partner[i], partner[j], low[i] = j, i, True
        moved = [partner[i] != i for i in range(n)]
        other_key, other_payload = _partner(keys, partner), _partner(payload, partner)
        low = jnp.asarray(low).reshape((-1,) + (1,) * (keys.ndim - 1))
        moved = jnp.asarray(moved).reshape(low.shape)
        take = moved & jnp.where(low, other_key < keys, other_key > keys)
        keys, payload = materialize(
            (jnp.where(take, other_key, keys), jnp.where(take, other_payload, payload))
        )
    return keys, payload
