"""TOPP-RA's reachability analysis (Pham & Pham, IEEE T-RO 2018) for joint velocity and
acceleration box limits, in closed form: the time-optimal path speed on a grid of samples.

On the grid `s_0 < ... < s_N` the unknowns are `x_i = ṡ_i²` and the path acceleration
`u_i = s̈` on `[s_i, s_{i+1}]`, constant there, so that `x_{i+1} = x_i + 2 Δ_i u_i`
(`Δ_i = s_{i+1} - s_i`). With `q' = dq/ds` and `q'' = d²q/ds²` of the path,
`q̇ = q' ṡ` and `q̈ = q'' ṡ² + q' s̈`, and the limits read

    velocity (at each sample):        x_i ≤ qd_max_j² / q'_ij²
    acceleration (at each sample):    |q'_ij u_i + q''_ij x_i| ≤ qdd_max_j
    and at the interval's end:        |(q'_(i+1)j + 2 Δ_i q''_(i+1)j) u_i + q''_(i+1)j x_i|
                                          ≤ qdd_max_j

(the last is toppra's "interpolation" discretisation, its default: the limits hold at both
ends of each interval; at the last sample the stage's own constraints stand in for it).

Every constraint is a band `|a u + b x - c| ≤ m` in the plane `(u, x)`. At a given `x` each is
an interval of `u`, and by Helly's theorem in one dimension intervals have a common point
exactly when every two of them meet; two bands meet at `x` exactly when

    |(c_j a_k - c_k a_j) - (b_j a_k - b_k a_j) x| ≤ m_j |a_k| + m_k |a_j|,

an interval of `x`. So the set of `x` from which some `u` is allowed is an intersection of
intervals: no linear program. The acceleration bands (c = 0) give an upper bound on `x` per
stage (`limit_x`), independent of the rest. The controllable set `K_i` (the `x_i` from which
the end speed can be reached) follows from `K_{i+1}` by the same rule with one more band,
`K_{i+1}` itself (`lo ≤ x + 2 Δ u ≤ hi`): a backward loop (`controllable`). The fastest
profile is then the greedy forward loop that takes the largest allowed `u` at each stage
(`greedy`), and the time of an interval is `2 Δ_i / (ṡ_i + ṡ_(i+1))`.

Unbounded limits (inf), a vanishing `q'` and `Δ` of any size give unbounded or empty intervals
by `where`, never a division by zero or NaN (and finite derivatives); `x` is capped at
`x_max(dtype)` where nothing bounds it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

X_MAX = 1e30
"""The cap on `x = ṡ²` where no limit binds (a path that does not move, or no finite limit),
in float64; float32 takes `X_MAX_32`."""

X_MAX_32 = 1e12
"""`X_MAX` of float32: the derivative of `x = 1 / w` is `-dw / w²`, and with `w = 1 / X_MAX`
`w²` must stay a normal float32 (1e-60 is 0 there, and a path at rest got a NaN gradient)."""


def x_max(dtype) -> float:
    """The cap on `x` in `dtype` (`X_MAX`, `X_MAX_32`)."""
    return X_MAX if jnp.finfo(dtype).bits > 32 else X_MAX_32


SMALLEST_LIMIT = 1e-9
"""rad/s²: an acceleration limit of 0 is taken as this (the bands stay finite)."""

# Layout: the grid axis first, then the joints, then one flat batch axis: `dq`, `ddq`
# `(N + 1, 7, B)`, `delta` `(N, B)` (or `(N, 1)`, shared), limits `(7, B)`; a stage's joint j is
# then a contiguous `(B,)` vector, and a loop's step reads its slice without a transpose (the
# loops index the whole arrays: a `lax.scan` over slices of them copied each one first).
# A loop's step writes one array once (`controllable`'s lo, hi and ok together, `greedy`'s x and
# u): its kernels are then few (6-9 a step), and XLA's CPU runtime runs a step of at most 8 in
# the calling thread; two writes of one array in a step copied it whole at every step. 1,000
# paths and one path, 1,001 samples, against the steps before: 0.91x and 0.58x the time.


def _bands(dq0, ddq0, dq1, ddq1, d, qdd_max):
    """The 14 acceleration bands `|α u + β x| ≤ 1` (`α ≥ 0`) of the interval from a stage
    (`dq0`, `ddq0` `(..., 7, B)`) to the next (`dq1`, `ddq1`), `d` `(..., 1, B)` apart:
    `alpha`, `beta` `(..., 14, B)`. At the last stage the next is itself and `d = 0`."""
    m = 1 / jnp.maximum(qdd_max, SMALLEST_LIMIT)  # (7, B); 0 where no limit
    a = jnp.concatenate([dq0, dq1 + 2 * d * ddq1], axis=-2)
    b = jnp.concatenate([ddq0, ddq1], axis=-2)
    scale = jnp.concatenate([m, m], axis=-2)
    scale = jnp.where(a < 0, -scale, scale)
    return a * scale, b * scale


SMALL_BATCH = 32
"""Batches of at most this many paths compute the bands of every stage once, before the loops
(`stage_bands`: arrays `(N + 1, 14, B)`, small for such a batch), so that a loop's step reads
them instead of computing them, and `limit_x` is one vectorised pass instead of its loop; the
results are the same to the last bit or within one unit of it (a duration 2.2e-16 relative
apart, 1,000 paths: XLA may contract a product and a sum into one rounding where a band is
computed inside the step's one fused kernel, and not where it is read). The passes over 1,001
samples, old against new in one run on a loaded 2-core machine: one path 4.75 -> 2.68 ms, 4
paths 9.9 -> 6.7, 16 paths 21.8 -> 15.4, 32 paths 16.1 -> 12.3; but 48 paths 19.4 -> 33.0 and
64 paths 44.7 -> 67.9 ms (the bands, 11 MB at 48 paths, leave the cache), so larger batches
compute them in the steps."""


def stage_bands(dq, ddq, delta, qdd_max) -> tuple[jax.Array, jax.Array]:
    """`alpha`, `beta` `(N + 1, 14, B)`: `_bands` of every stage and its next (the last stage
    with itself, `d = 0`)."""
    d = jnp.broadcast_to(delta, (dq.shape[0] - 1, dq.shape[-1]))[:, None]
    inner = _bands(dq[:-1], ddq[:-1], dq[1:], ddq[1:], d, qdd_max)
    last = _bands(dq[-1:], ddq[-1:], dq[-1:], ddq[-1:], jnp.zeros_like(d[:1]), qdd_max)
    return tuple(jnp.concatenate([x, y]) for x, y in zip(inner, last, strict=True))


def limit_x(dq, ddq, delta, qd_max, qdd_max, bands=None) -> jax.Array:
    """`(N + 1, B)` the largest `x_i` from which some `u_i` meets every acceleration band of
    the interval `[s_i, s_(i+1)]` and the velocity bound `x_i ≤ (qd_max_j / q'_ij)²`, at most
    `x_max` (0 is always allowed: u = 0).

    Two bands meet at `x` when `|β_j α_k - β_k α_j| x ≤ α_j + α_k`, and a band with `α = 0`
    alone bounds `|β| x ≤ 1`: the bound is `1 / max(ratios)` over the 91 pairs, the velocity
    bound `max_j (q'_ij / qd_max_j)²` among them. Computed `CHUNK` stages at a time (a loop),
    so that the bands of a chunk stay in the cache instead of 28 arrays the size of the path;
    from `bands` (`stage_bands`) where given, in one pass."""
    if bands is not None:
        return _limit_of(*bands, dq, qd_max)
    n = dq.shape[0]
    d = jnp.broadcast_to(delta, (n - 1, dq.shape[-1]))
    last = _limit_rows(dq[-1:], ddq[-1:], dq[-1:], ddq[-1:], jnp.zeros_like(d[:1]), qd_max, qdd_max)
    if n - 1 <= CHUNK:
        return jnp.concatenate(
            [_limit_rows(dq[:-1], ddq[:-1], dq[1:], ddq[1:], d, qd_max, qdd_max), last]
        )

    def body(i, out):
        start = jnp.minimum(i * CHUNK, n - 1 - CHUNK)  # (the last chunk shifted back)
        rows = lambda x: jax.lax.dynamic_slice_in_dim(x, start, CHUNK + 1)  # noqa: E731
        dq_rows, ddq_rows = rows(dq), rows(ddq)
        d_rows = jax.lax.dynamic_slice_in_dim(d, start, CHUNK)
        top = _limit_rows(
            dq_rows[:-1], ddq_rows[:-1], dq_rows[1:], ddq_rows[1:], d_rows, qd_max, qdd_max
        )
        return jax.lax.dynamic_update_slice_in_dim(out, top, start, 0)

    out = jnp.zeros((n, dq.shape[-1]), dq.dtype)
    out = jax.lax.fori_loop(0, -(-(n - 1) // CHUNK), body, out)
    return jax.lax.dynamic_update_slice_in_dim(out, last, n - 1, 0)


CHUNK = 16
"""Stages a step of `limit_x`'s loop."""


def _limit_rows(dq0, ddq0, dq1, ddq1, d, qd_max, qdd_max):
    """`limit_x` of the stages `(r, 7, B)` whose next stages are `dq1`, `ddq1`, `d (r, B)`
    apart."""
    return _limit_of(*_bands(dq0, ddq0, dq1, ddq1, d[:, None], qdd_max), dq0, qd_max)


def _limit_of(alpha, beta, dq0, qd_max):
    """`limit_x` of the stages of bands `alpha`, `beta` `(r, 14, B)` and path derivative
    `dq0 (r, 7, B)`."""
    worst = _pair_bound(alpha, beta)
    limited = qd_max < jnp.inf
    ratio = dq0 / jnp.where(limited & (qd_max > 0), qd_max, 1.0)
    worst = jnp.maximum(worst, jnp.max(jnp.where(limited, ratio * ratio, 0.0), axis=1))
    stuck = jnp.any((qd_max == 0) & (dq0 != 0), axis=1)  # a zero speed limit, a joint that moves
    return jnp.where(stuck, 0.0, 1 / worst)


@jax.custom_jvp
def _pair_bound(alpha, beta):
    """`max(1 / x_max, max_k |β_k| where α_k = 0, max_(j<k) |β_j α_k - β_k α_j| / (α_j + α_k))`
    `(r, B)` over the 14 bands `(r, 14, B)`: one elementwise chain, a fused loop (a stacked
    `(r, 14, 14, B)` reduction ran 5x slower). Differentiated through the active pair alone:
    the derivative of the chain compiled for 85 s."""
    worst = jnp.full(alpha[:, 0].shape, 1 / x_max(alpha.dtype), alpha.dtype)
    for j in range(alpha.shape[1]):
        worst = jnp.maximum(worst, jnp.where(alpha[:, j] == 0, jnp.abs(beta[:, j]), 0.0))
        for k in range(j + 1, alpha.shape[1]):
            room = alpha[:, j] + alpha[:, k]
            cross = jnp.abs(beta[:, j] * alpha[:, k] - beta[:, k] * alpha[:, j])
            worst = jnp.maximum(worst, cross / jnp.where(room > 0, room, 1.0))
    return worst


_J, _K = np.triu_indices(14, 1)  # the 91 pairs, then each band alone (j = k)
_J, _K = np.concatenate([_J, np.arange(14)]), np.concatenate([_K, np.arange(14)])
# (Indices as lists made at each trace: JAX 0.10 keeps a module-level NumPy index array's
# conversion across a switch of jax_enable_x64, after which the program fails to lower.)


@_pair_bound.defjvp
def _pair_bound_jvp(primals, tangents):
    """The tangent of the active term: the pairs' and bands' values stacked, `(r, 105, B)`,
    their argmax, and the derivative of that one (0 where the floor `1 / x_max` holds)."""
    alpha, beta = primals
    d_alpha, d_beta = tangents
    worst = _pair_bound(alpha, beta)
    J, K = _J.tolist(), _K.tolist()
    aj, ak, bj, bk = alpha[:, J], alpha[:, K], beta[:, J], beta[:, K]
    pair = _J != _K
    room = jnp.where(pair[:, None], aj + ak, 1.0)
    cross = jnp.where(pair[:, None], bj * ak - bk * aj, bj)
    usable = pair[:, None] | (aj == 0)
    value = jnp.where(usable, jnp.abs(cross) / jnp.where(room > 0, room, 1.0), 0.0)
    best = jnp.argmax(value, axis=1)[:, None]
    take = lambda x: jnp.take_along_axis(x, best, axis=1)[:, 0]  # noqa: E731
    daj, dak = take(d_alpha[:, J]), take(d_alpha[:, K])
    dbj, dbk = take(d_beta[:, J]), take(d_beta[:, K])
    aj, ak, bj, bk = take(aj), take(ak), take(bj), take(bk)
    is_pair = take(jnp.broadcast_to(pair[:, None], value.shape))
    room, sign = take(room), jnp.sign(take(cross))
    safe = jnp.where(room > 0, room, 1.0)
    d_pair = (sign * (dbj * ak + bj * dak - dbk * aj - bk * daj) - worst * (daj + dak)) / safe
    tangent = jnp.where(is_pair, d_pair, sign * dbj)
    return worst, jnp.where(worst > 1 / x_max(worst.dtype), tangent, 0.0)


def row(x: jax.Array, i: jax.Array) -> jax.Array:
    """`x[i]` for a traced `i` in `[0, len(x))` (no wrap of negative indices: a loop's step
    is then one kernel fewer, the index computed inside the kernels that read the row)."""
    return jax.lax.dynamic_index_in_dim(x, i, keepdims=False, allow_negative_indices=False)


def slack(x):
    """The slack by which an interval of `x` may be empty from rounding alone."""
    return 1e3 * jnp.finfo(x.dtype).eps * x


def _reach(alpha, beta, lo1, hi1, d, upper_only=False):
    """`(lo, hi)` `(B,)`: the `x` from which some `u` meets every band (`(14, B)`) and lands
    `x + 2 d u` in `[lo1, hi1]`. That band, `|c - x - 2 d u| ≤ r` (`c, r` the interval's centre
    and half-width), meets band k at `x` when `|c α_k - (α_k - 2 d β_k) x| ≤ r α_k + 2 d`.
    `upper_only`: `hi` alone (where `lo1 = 0`, `lo` is 0)."""
    c, r = (lo1 + hi1) / 2, (hi1 - lo1) / 2
    slope = alpha - 2 * d * beta
    centre, room = c * alpha, r * alpha + 2 * d
    flat = slope == 0
    safe = jnp.where(flat, 1.0, slope)
    # Both ends of every band's interval in one (2, 14, B) expression, so that XLA fuses it
    # into the one reduction: the lower end `min(one, two)` and the negated upper end
    # `-max(one, two)` of `one, two = (centre ∓ room) / safe` (room ≥ 0: the lower end is
    # `(centre - room) / safe` where safe > 0, `(centre + room) / safe` where it is < 0).
    sides = [[1.0]] if upper_only else [[-1.0], [1.0]]
    side = jnp.asarray(sides, alpha.dtype)[:, :, None]  # (2 or 1, 1, 1)
    towards = side * jnp.where(safe > 0, 1.0, -1.0)
    end = (centre + towards * room) / safe
    met = centre <= room  # (centre ≥ 0) where the slope is 0: all x or none
    at_flat = jnp.where(side < 0, jnp.where(met, 0.0, jnp.inf), jnp.where(met, -jnp.inf, -0.0))
    worst = jnp.max(jnp.where(flat, at_flat, -side * end), axis=1)
    if upper_only:
        return -worst[0]
    return jnp.maximum(worst[0], 0.0), -worst[1]


def controllable(dq, ddq, delta, qdd_max, top, end_x, bands=None, at_rest=False):
    """The controllable sets `K_i = [lo_i, hi_i]` `(N + 1, B)` backwards from `K_N = {end_x}`
    (`end_x (B,)`), and `feasible (N + 1, B)`: whether `K_i` is non-empty (false from the first
    empty set back to the start; an empty set is replaced by its upper end, so that the pass
    goes on with finite numbers). `top (N + 1, B)` is `limit_x`; `bands` (`stage_bands`) the
    stages' bands where computed before. `at_rest`: `end_x` is known to be 0, and then every
    `lo_i` is 0 and every `K_i` holds 0 (`u = 0` stays at rest): the pass computes `hi` alone
    (`_controllable_hi`), the same bits in half the reduction."""
    if at_rest:
        hi = _controllable_hi(dq, ddq, delta, qdd_max, top, bands)
        return jnp.zeros_like(hi), hi, jnp.ones(hi.shape, bool)
    end = jnp.broadcast_to(end_x, top[-1].shape).astype(top.dtype)
    ok_end = end <= top[-1] + slack(top[-1])
    end = jnp.minimum(end, top[-1])

    d_all = jnp.broadcast_to(delta, (delta.shape[0], *end.shape))

    def step(k, sets):  # (sets (N + 1, 3, B): lo, hi and ok as 0 or 1, one array for one write)
        i = dq.shape[0] - 2 - k
        lo1, hi1, ok1 = row(sets, i + 1)
        alpha, beta, d = _stage(bands, dq, ddq, d_all, qdd_max, i)
        lo0, hi0 = _reach(alpha, beta, lo1, hi1, d)
        hi0 = jnp.minimum(hi0, row(top, i))
        ok0 = (ok1 > 0) & (lo0 <= hi0 + slack(jnp.maximum(lo0, hi0)))
        lo0 = jnp.minimum(lo0, hi0)
        here = jnp.stack([lo0, hi0, ok0.astype(top.dtype)])
        return jax.lax.dynamic_update_index_in_dim(sets, here, i, 0, allow_negative_indices=False)

    sets = jnp.zeros((top.shape[0], 3, *top.shape[1:]), top.dtype)
    sets = sets.at[-1].set(jnp.stack([end, end, ok_end.astype(top.dtype)]))
    sets = jax.lax.fori_loop(0, dq.shape[0] - 1, step, sets)
    lo, hi, ok = sets[:, 0], sets[:, 1], sets[:, 2] > 0
    return lo, hi, ok


def _controllable_hi(dq, ddq, delta, qdd_max, top, bands):
    """`hi (N + 1, B)` of `controllable` backwards from `K_N = {0}` (every `lo` 0)."""
    d_all = jnp.broadcast_to(delta, (delta.shape[0], *top.shape[1:]))

    def step(k, his):
        i = dq.shape[0] - 2 - k
        hi1 = row(his, i + 1)
        alpha, beta, d = _stage(bands, dq, ddq, d_all, qdd_max, i)
        hi0 = _reach(alpha, beta, jnp.zeros_like(hi1), hi1, d, upper_only=True)
        hi0 = jnp.minimum(hi0, row(top, i))
        return jax.lax.dynamic_update_index_in_dim(his, hi0, i, 0, allow_negative_indices=False)

    his = jnp.zeros_like(top)  # (K_N = {0})
    return jax.lax.fori_loop(0, dq.shape[0] - 1, step, his)


def _stage(bands, dq, ddq, d_all, qdd_max, i):
    """`alpha, beta` `(14, B)`, the bands of stage `i` (read from `bands` where given, else
    computed from the rows `i` and `i + 1` of `dq`, `ddq`), and its step `d = d_all[i]`."""
    d = row(d_all, i)
    if bands is None:
        alpha, beta = _bands(row(dq, i), row(ddq, i), row(dq, i + 1), row(ddq, i + 1), d, qdd_max)
    else:
        alpha, beta = (row(x, i) for x in bands)
    return alpha, beta, d


def _largest_u(alpha, beta, x):
    """The largest `u` that meets the bands at `x`: `min_k (1 - β_k x) / α_k` (α > 0)."""
    free = alpha == 0
    bound = (1 - beta * x) / jnp.where(free, 1.0, alpha)
    return jnp.min(jnp.where(free, jnp.inf, bound), axis=0)


def greedy(dq, ddq, delta, qdd_max, lo, hi, start_x, bands=None):
    """The fastest profile through the controllable sets: from `x_0 = start_x` (clamped into
    `K_0`), at each stage the largest `u_i` allowed, `x_(i+1) = x_i + 2 Δ_i u_i` (clamped into
    `K_(i+1)` against rounding). Returns `x (N + 1, B)` and `u (N, B)`."""
    x0 = jnp.clip(jnp.broadcast_to(start_x, lo[0].shape).astype(lo.dtype), lo[0], hi[0])

    d_all = jnp.broadcast_to(delta, (delta.shape[0], *x0.shape))

    def step(i, path):  # (path (N + 1, 2, B): x and u, one array, one write a step)
        x = row(path, i)[0]
        lo1, hi1 = row(lo, i + 1), row(hi, i + 1)
        alpha, beta, d = _stage(bands, dq, ddq, d_all, qdd_max, i)
        u = jnp.minimum(_largest_u(alpha, beta, x), (hi1 - x) / (2 * d))
        x1 = jnp.clip(x + 2 * d * u, lo1, hi1)
        # rows i and i + 1 in one write; row i + 1's u is a stand-in, which the next step
        # overwrites (the last row's is not read)
        rows = jnp.stack([jnp.stack([x, (x1 - x) / (2 * d)]), jnp.stack([x1, x1])])
        return jax.lax.dynamic_update_slice_in_dim(path, rows, i, 0, allow_negative_indices=False)

    path = jnp.zeros((lo.shape[0], 2, *x0.shape), lo.dtype).at[0, 0].set(x0)
    path = jax.lax.fori_loop(0, dq.shape[0] - 1, step, path)
    xs, us = path[:, 0], path[:-1, 1]
    return xs, us
