"""The global search for the best swivel angle and branch, on the closed form (`closed_form`).

For poses `T` and an objective `f(robot, q)`, the search minimises `F_b(θ) = f(q_b(θ))` over the
branches b it is given and the feasible swivel angles, in four steps:

1. the arcs between the limit roots (`feasible.arcs`); the closed form at every arc's middle
   classifies it for every branch (`feasible.runs`: the feasible intervals), and is a candidate
   start, so that no feasible interval, however narrow, goes unseen;
2. `F` on a ring of `grid` swivel angles and on a stencil of `_starts.STENCIL` points around each of
   the two angles nearest to the elbow-on-axis and the wrist singularity (where q1, q3 or q5,
   q7 turn by about π over a width that the closed form gives, and `F` can have a minimum far
   narrower than the ring's spacing), for all branches from one closed-form evaluation, in
   float32 (the points only rank the starts); a separable objective (`objectives.joint_terms`)
   costs each joint's two values over the branches once, and the branches share partial sums;
3. the `restarts` best starts (local minima of the ring and of each stencil, and the arc
   middles, ranked by `F`) are polished in T's dtype by `steps` trust-region Newton steps on θ
   with closed-form derivatives (the joints' rates from `closed_form.dh_rates_at`, then `F'`
   and `F''` by forward-mode autodiff through the objective alone), the first radius
   the start's point spacing, every trial projected onto the start's feasible interval, so
   that an optimum on an interval end is reached exactly;
4. the best polished start is the answer.

Where no swivel angle of any branch is feasible, the answer is the point of step 2 with the
least limit violation (then `feasible` is False).

Steps 1-3 up to the starts run in chunks of `CHUNK` poses, whose `(points, branches, poses)`
arrays stay in the cache; the polish and step 4 in chunks of `POLISH_CHUNK`, whose
`(starts, poses)` arrays are small.

Everything here is a function of concrete poses without derivatives: `swivel.solve` adds the
implicit derivative of the optimum.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..arm.closed_form import branch_joints_at, branch_rates, dh_angles_at, dh_rates_at
from ..arm.robot import Robot
from ..core import _math
from ..core._batch import map_in_chunks
from ..core._stacks import first_min0
from ..objectives import of_joints
from ._starts import Starts, find_starts

FINE_STEPS = 3
"""Newton steps of the polish in T's dtype; where T is in float64 the others before them run in
float32 (three take a float32 optimum to float64's last digits: measured on 2,000 poses)."""

CHUNK = 512
"""Poses per chunk of the grid: its `(points, branches, poses)` intermediates then stay in the
cache (measured on the development machine)."""
POLISH_CHUNK = 8192
"""Poses per chunk of the polish: its `(starts, poses)` arrays are small, and in chunks of
`CHUNK` its loop spent more time starting its few dozen loops than in them."""


class Found(NamedTuple):
    """The search's answer per pose (arrays of the batch shape).

    swivel: the best θ, rad, inside `[lo, hi]` (not wrapped); branch: int32; value: `F` there;
    lo, hi: the feasible interval around it (±inf: the whole circle); feasible: some θ of some
    branch is feasible.
    """

    swivel: jax.Array
    branch: jax.Array
    value: jax.Array
    lo: jax.Array
    hi: jax.Array
    feasible: jax.Array


def _polish(robot: Robot, objective, starts: Starts, dtype, steps: int) -> Found:
    """Steps 3-4 from the starts (`Starts` of a chunk of poses) to the answer."""
    first = lambda x: jnp.moveaxis(x, -1, 0)  # noqa: E731
    theta0, radius0, lo, hi, start_value, branch_of_start = map(first, starts[:6])
    k = starts.k
    batch = theta0.shape[1:]
    kk = jax.tree.map(lambda x: x[None], k)
    low = jnp.float32 if dtype == jnp.float64 else dtype
    robot_g = robot.astype(low)
    k_g = jax.tree.map(lambda x: x.astype(low) if x.dtype == dtype else x, kk)
    take = lambda x, i: jnp.take_along_axis(x.reshape((-1, *batch)), i, axis=0)  # noqa: E731

    # 4. Trust-region Newton steps with closed-form F' and F'' (downhill by the radius where
    # F'' <= 0), projected onto each start's feasible interval, so that an optimum on an
    # interval end is reached exactly. A trial that lowers F is the new centre and doubles the
    # radius; one that does not quarters it (one evaluation of F, F', F'' a step). Where T is
    # in float64, all but the last `FINE_STEPS` in the grid's float32 (they bring the starts
    # close, for half the cost), then those from the best point reached, with the first radius
    # again, in T's dtype.
    def polish(k, robot, th, r, lo, hi, steps):
        """`(th, best_th, best_F, F)`: `steps` steps from `th` in th's dtype."""
        eps = _math.tolerances(th.dtype).eps

        def F(th, derivatives=False):
            s, c = _math.sincos(th)
            q = branch_joints_at(robot, dh_angles_at(k, c, s), branch_of_start)
            if not derivatives:
                return of_joints(objective, robot, q)
            # F, F', F'' as those of φ(τ) = f(q + τ q' + τ² q'' / 2) at τ = 0, with the
            # joints' rates in closed form: forward-mode autodiff through the objective alone.
            q1, q2 = (branch_rates(robot, x, branch_of_start) for x in dh_rates_at(k, c, s))

            def phi(tau):
                curve = [x + tau * (y + 0.5 * tau * z) for x, y, z in zip(q, q1, q2, strict=True)]
                return of_joints(objective, robot, curve)

            one = jnp.ones_like(th)
            (f, g), (_, h) = jax.jvp(lambda t: jax.jvp(phi, (t,), (one,)), (0 * th,), (one,))
            return f, g, h

        def newton(_, carry):
            th, r, best_th, best = carry
            f, g, h = F(th, derivatives=True)
            # Lower F, or, within F's rounding, a lower |F'|: near the optimum F decides
            # nothing below about 1e-8 rad (float64) and F' carries the step to the last digits.
            flat = (f <= best[0] + 16 * eps * (1 + jnp.abs(best[0]))) & (
                jnp.abs(g) < jnp.abs(best[1])
            )
            better = (f < best[0]) | flat
            moved = jnp.abs(th - best_th)
            r = jnp.where(better, jnp.maximum(r, 2 * moved), 0.25 * moved)
            best_th = jnp.where(better, th, best_th)
            best = tuple(jnp.where(better, x, y) for x, y in zip((f, g, h), best, strict=True))
            f, g, h = best
            step = jnp.where(h > 0, -g / jnp.where(h > 0, h, 1), -jnp.sign(g) * r)
            step = jnp.clip(jnp.where(jnp.isfinite(step), step, 0), -r, r)
            return jnp.clip(best_th + step, lo, hi), r, best_th, best

        inf = jnp.full_like(th, jnp.inf)
        th, _, best_th, (best_f, _, _) = jax.lax.fori_loop(
            0, steps, newton, (th, r, th, (inf,) * 3)
        )
        return th, best_th, best_f, F

    rough = max(steps - FINE_STEPS, 0) if low != dtype else 0
    fine = steps - rough
    to_low = lambda *xs: [x.astype(low) for x in xs]  # noqa: E731
    _, th, _, _ = polish(k_g, robot_g, *to_low(theta0, radius0, lo, hi), rough)
    th = jnp.clip(th.astype(dtype), lo, hi)
    th, best_th, best_f, F = polish(kk, robot, th, radius0, lo, hi, fine)
    f = F(th)
    best_th, best_f = jnp.where(f < best_f, th, best_th), jnp.minimum(f, best_f)
    best_f = jnp.where(jnp.isfinite(start_value), best_f, jnp.inf)

    # 5. The best start.
    found_value, pick = first_min0(best_f)
    pick = pick[None]
    found_theta = take(best_th, pick)[0]
    found_branch = take(branch_of_start.astype(jnp.int32), pick)[0]
    feasible = jnp.isfinite(found_value)

    return Found(
        jnp.where(feasible, found_theta, starts.fallback_theta),
        jnp.where(feasible, found_branch, starts.fallback_branch),
        found_value,
        jnp.where(feasible, take(lo, pick)[0], -jnp.inf),
        jnp.where(feasible, take(hi, pick)[0], jnp.inf),
        feasible,
    )


def search(robot: Robot, T, objective, branch, grid: int, restarts: int, steps: int, per_pose=()):
    """`Found` for poses `T (..., 4, 4)` (inside `jit`; robot in T's dtype): the grid in chunks
    of `CHUNK` poses, the polish in chunks of `POLISH_CHUNK`. `branch`: None for all eight, or
    an int array broadcast with the batch. `per_pose`: `(leaves, rebuild)` for an objective
    whose numbers carry the batch axes: `rebuild(leaves)` gives the objective for a chunk of
    them (each leaf `(..., 7)`)."""
    leaves, rebuild = per_pose if per_pose else ((), None)
    objective_of = lambda leaves: rebuild(leaves) if rebuild else objective  # noqa: E731
    given = () if branch is None else (branch,)

    def start(T, *rest):
        b = rest[0] if given else None
        return find_starts(robot, T, objective_of(rest[len(given) :]), b, grid, restarts)

    args = (T, *given, *leaves)
    starts = map_in_chunks(start, args, (2,) + (0,) * len(given) + (1,) * len(leaves), CHUNK)
    flat, tree = jax.tree.flatten(starts)
    ndim = T.ndim - 2

    def finish(*rest):
        starts = jax.tree.unflatten(tree, rest[: len(flat)])
        return _polish(robot, objective_of(rest[len(flat) :]), starts, T.dtype, steps)

    cores = tuple(x.ndim - ndim for x in flat) + (1,) * len(leaves)
    return map_in_chunks(finish, (*flat, *leaves), cores, POLISH_CHUNK)
