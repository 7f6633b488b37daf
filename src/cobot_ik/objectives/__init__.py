"""Differentiable costs of a configuration, to choose the swivel angle by minimisation.

Every objective is called as `objective(robot, q) -> cost` with `q` of shape `(..., 7)` (rad,
robot convention, any leading batch axes) and returns `(...)` in the dtype of `q` (float32 or
float64). Values and gradients with respect to `q` are finite everywhere: at the shoulder,
elbow and wrist singularities, outside the joint limits and at (or inside) an obstacle. All of
them work under `jax.jit`, `jax.vmap` and `jax.grad`, also with `robot` a traced pytree.

Plain functions: `limit_cost`, `wrist_manipulability_cost`, `manipulability_cost`,
`shoulder_singularity_cost`, `elbow_singularity_cost`, `wrist_singularity_cost`.
Objectives with parameters are frozen dataclasses registered as pytrees (their numbers are
leaves): `LimitBarrier`, `Nearest`, `ElbowPreference`, `ElbowHeight`, `SphereObstacles`;
`weighted_sum` combines any of them into a `WeightedSum`. Plain measures: `singularity_distances`,
`clearance`.

Parameters given as Python numbers or NumPy arrays are checked on construction (`ValueError`
naming the field); JAX arrays are taken as they are (they may be tracers, or the tangents and
cotangents that JAX transformations rebuild an objective with).

Points named below are the origins of the paper's DH frames in the world frame
(`link_frames`): O2 the shoulder, O3 the elbow, O5 the wrist centre, O7 the flange.
"""

from __future__ import annotations

from ._common import joint_terms as joint_terms
from ._common import of_joints as of_joints
from .combine import WeightedSum as WeightedSum
from .combine import weighted_sum as weighted_sum
from .geometry import ElbowHeight as ElbowHeight
from .geometry import ElbowPreference as ElbowPreference
from .geometry import elbow_singularity_cost as elbow_singularity_cost
from .geometry import manipulability_cost as manipulability_cost
from .geometry import shoulder_singularity_cost as shoulder_singularity_cost
from .geometry import singularity_distances as singularity_distances
from .geometry import wrist_manipulability_cost as wrist_manipulability_cost
from .geometry import wrist_singularity_cost as wrist_singularity_cost
from .limits import LimitBarrier as LimitBarrier
from .limits import Nearest as Nearest
from .limits import limit_cost as limit_cost
from .named import NAMED as NAMED
from .obstacles import SphereObstacles as SphereObstacles
from .obstacles import clearance as clearance

__all__ = [
    "NAMED",
    "ElbowHeight",
    "ElbowPreference",
    "LimitBarrier",
    "Nearest",
    "SphereObstacles",
    "WeightedSum",
    "clearance",
    "elbow_singularity_cost",
    "joint_terms",
    "limit_cost",
    "manipulability_cost",
    "of_joints",
    "shoulder_singularity_cost",
    "singularity_distances",
    "weighted_sum",
    "wrist_manipulability_cost",
    "wrist_singularity_cost",
]
