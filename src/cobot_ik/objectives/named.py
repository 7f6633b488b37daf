"""The objectives by name, one registry: what `cobot-ik solve --objective NAME` accepts and
lists in its help."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from .combine import weighted_sum
from .geometry import (
    ElbowPreference,
    elbow_singularity_cost,
    manipulability_cost,
    shoulder_singularity_cost,
    wrist_manipulability_cost,
    wrist_singularity_cost,
)
from .limits import LimitBarrier, limit_cost


class Named(NamedTuple):
    """A named objective: one line for `--help`, and a function that builds it (None for
    "any": `solve(..., objective=None)`)."""

    summary: str
    make: Callable[[], object]


def _singularity():
    terms = (shoulder_singularity_cost, elbow_singularity_cost, wrist_singularity_cost)
    return weighted_sum(*((1.0, f) for f in terms))


NAMED: dict[str, Named] = {
    "limit": Named(
        "joint-limit cost Σ ((q - mid) / half range)² (limit_cost), the default",
        lambda: limit_cost,
    ),
    "barrier": Named(
        "0 away from the joint limits, steep near them (LimitBarrier())", LimitBarrier
    ),
    "manipulability": Named(
        "-sqrt(det J Jᵀ) of the tool (manipulability_cost)", lambda: manipulability_cost
    ),
    "wrist-manipulability": Named(
        "-sqrt(det J5 J5ᵀ) of the wrist centre", lambda: wrist_manipulability_cost
    ),
    "singularity": Named("sum of the three costs below", _singularity),
    "shoulder-singularity": Named(
        "nearness of the wrist centre to the z0 axis", lambda: shoulder_singularity_cost
    ),
    "elbow-singularity": Named(
        "nearness to a stretched or folded elbow (sin t4 = 0)", lambda: elbow_singularity_cost
    ),
    "wrist-singularity": Named("nearness to sin t6 = 0", lambda: wrist_singularity_cost),
    "elbow-up": Named(
        "the elbow above the shoulder-wrist line (ElbowPreference())", ElbowPreference
    ),
    "any": Named(
        "none: the middle of the widest feasible swivel interval (objective=None), fastest",
        lambda: None,
    ),
}
"""The named objectives, in the order `--help` lists them."""
