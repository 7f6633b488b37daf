"""Weighted sums of objectives, as pytrees."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..arm.robot import Robot
from ._common import joint_terms, of_joints, param


def _is_static(term) -> bool:
    """True for a term that is a pytree leaf itself (a plain function): kept out of the leaves."""
    leaves = jax.tree.leaves(term)
    return len(leaves) == 1 and leaves[0] is term


@dataclasses.dataclass(frozen=True, eq=False)
class WeightedSum:
    """`objective(robot, q) = Σ_j weights[j] * terms[j](robot, q)`, as a pytree.

    Its leaves are the weights and the leaves of the terms that are pytrees (the dataclass
    objectives here, or another `WeightedSum`); plain functions (`limit_cost`, a
    `functools.partial`, a lambda) are static (part of the tree structure, compared by
    identity). So a `WeightedSum` passes as an argument of a jitted function, and changing a
    weight or an obstacle does not recompile. Build it with `weighted_sum`.

    Args:
        weights: tuple of scalars (dimension: 1 / the term's unit).
        terms: tuple of objectives `f(robot, q) -> (...)`, as long as `weights`.
    """

    weights: tuple
    terms: tuple

    def __call__(self, robot: Robot, q) -> jax.Array:
        q = _checks.joints(q)
        total = jnp.zeros(q.shape[:-1], q.dtype)
        for weight, term in zip(self.weights, self.terms, strict=True):
            total = total + param(weight, q.dtype) * term(robot, q)
        return total

    def of_joints(self, robot: Robot, joints: list) -> jax.Array:
        """The sum of seven joint arrays (see `objectives.of_joints`; each term as it can)."""
        dtype = joints[0].dtype
        total = 0.0
        for weight, term in zip(self.weights, self.terms, strict=True):
            total = total + param(weight, dtype) * of_joints(term, robot, joints)
        return total

    def joint_terms(self, robot: Robot, joints: list) -> list | None:
        """The seven per-joint sums of the terms' (see `objectives.joint_terms`), or None
        where some term is not separable."""
        dtype = joints[0].dtype
        parts = [joint_terms(term, robot, joints) for term in self.terms]
        if any(p is None for p in parts):
            return None
        weights = [param(w, dtype) for w in self.weights]
        return [
            functools.reduce(jnp.add, [w * p[j] for w, p in zip(weights, parts, strict=True)])
            for j in range(7)
        ]


def _weighted_sum_flatten(ws: WeightedSum):
    dynamic = tuple(None if _is_static(t) else t for t in ws.terms)
    static = tuple(t if _is_static(t) else None for t in ws.terms)
    return (ws.weights, dynamic), static


def _weighted_sum_unflatten(static, children) -> WeightedSum:
    weights, dynamic = children
    terms = tuple(s if s is not None else d for s, d in zip(static, dynamic, strict=True))
    return WeightedSum(tuple(weights), terms)


jax.tree_util.register_pytree_node(WeightedSum, _weighted_sum_flatten, _weighted_sum_unflatten)


def weighted_sum(*pairs: tuple[float, Callable]) -> WeightedSum:
    """Combine objectives: `weighted_sum((w1, f1), (w2, f2), ...)` is `Σ_j w_j f_j(robot, q)`.

    Args:
        pairs: `(weight, objective)` pairs (an integer weight is taken as a float);
            `objective(robot, q) -> (...)` is any objective of
            this module (plain function, dataclass, another `WeightedSum`) or a function of
            the same signature.

    Returns:
        A callable `WeightedSum` pytree (see there).
    """
    weights, terms = [], []
    for i, pair in enumerate(pairs):
        if not (isinstance(pair, tuple | list) and len(pair) == 2 and callable(pair[1])):
            raise ValueError(
                f"weighted_sum argument {i} must be a (weight, objective) pair, got {pair!r}."
            )
        weight, term = pair
        if _checks.is_numeric(weight) and np.ndim(weight) != 0:
            raise ValueError(f"weighted_sum weight {i} must be a scalar, got {weight!r}.")
        if isinstance(weight, int | np.integer) and not isinstance(weight, bool):
            weight = float(weight)  # (a weight of 10 and of 10.0 run the same program)
        weights.append(weight)
        terms.append(term)
    return WeightedSum(tuple(weights), tuple(terms))
