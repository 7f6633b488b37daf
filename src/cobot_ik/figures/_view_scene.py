"""What the view draws, computed in one compiled call (`scene`): the arm's joint centres and
hinge axes, the elbow circle with its feasible points, the hinges of the other branches; and the
NumPy shapes that viser takes (`segment_poses`, `circle_segments`, `ghost_segments`).

At one swivel angle the eight branches share every joint centre (they are sign flips and π
shifts of one another: flipping sin q2 turns (q1, q2, q3) into (q1 + π, -q2, q3 + π), and
likewise at the elbow and the wrist), so a stick figure of another branch would hide inside the
arm. What tells them apart is which way the three hinges point (the axes of joints 2, 4 and 6,
at the shoulder, the elbow and the wrist centre): each flip reverses one. The view draws every
hinge axis as a tick from its joint centre, the arm's in colour, those of the other branches
that reach the target in grey.

Nothing here talks to the browser: `view` sends these numbers to viser.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import kinematics
from ..arm.analytic import ik, ik_all
from ..arm.feasible import feasible_swivel
from ..arm.robot import Robot
from ..core._programs import program

__all__ = [
    "CIRCLE",
    "Scene",
    "arm_points",
    "circle_segments",
    "ghost_segments",
    "hinges",
    "scene",
    "segment_poses",
    "wxyz",
]

CIRCLE = 120
"""Points of the elbow circle drawn."""
FEASIBLE = (40, 170, 90)
"""The colour of the elbow circle where the branch has a feasible swivel angle (RGB)."""
INFEASIBLE = (220, 60, 50)
"""... and where it has none."""


HINGE = 0.25
"""The length of a hinge tick, in units of the arm's reach d3 + d5."""


def arm_points(robot: Robot, q) -> jax.Array:
    """The joint centres of configurations `q (..., 7)` rad: `(..., 6, 3)` m, world frame: the
    base origin O0, the shoulder O2, the elbow O3, the wrist centre O5, the flange O7 and the
    tool origin."""
    frames = kinematics.link_frames(robot, q)
    tip = kinematics.fk(robot, q)[..., :3, 3]
    base = jnp.broadcast_to(jnp.asarray(robot.base)[:3, 3], tip.shape)
    return jnp.stack([base, *(frames[..., k, :3, 3] for k in (1, 2, 4, 6)), tip], axis=-2)


def hinges(robot: Robot, q) -> jax.Array:
    """The hinge axes of configurations `q (..., 7)` rad as ticks `(..., 3, 2, 3)` m, world
    frame: for joints 2, 4 and 6, from the joint's centre (shoulder, elbow, wrist centre) along
    the joint's z axis (DH frames 1, 3 and 5, eq. 2), `HINGE · (d3 + d5)` long."""
    frames = kinematics.link_frames(robot, q)[..., (0, 2, 4), :3, :]
    start = frames[..., 3]
    length = HINGE * (jnp.asarray(robot.d3) + jnp.asarray(robot.d5))
    return jnp.stack([start, start + length * frames[..., 2]], axis=-2)


class Scene(NamedTuple):
    """What one redraw shows, for a configuration `q`, a target `T`, a swivel angle and a
    branch.

    Attributes:
        arm: `(6, 3)` m, the `arm_points` of `q`.
        hinges: `(3, 2, 3)` m, the `hinges` of `q`.
        elbow: `(CIRCLE, 3)` m, the elbow on the circle of `T`, swivel angles evenly from -π.
        feasible: `(CIRCLE,)` bool, whether the branch is inside the limits there
            (`feasible_swivel`).
        ghosts: `(8, 3, 2, 3)` m, the `hinges` of every branch at the swivel angle (`ik_all`).
        ghosts_ok: `(8,)` bool, which of them reach `T` inside the limits.
    """

    arm: jax.Array
    hinges: jax.Array
    elbow: jax.Array
    feasible: jax.Array
    ghosts: jax.Array
    ghosts_ok: jax.Array


@program
def scene(robot: Robot, q, T, swivel, branch) -> Scene:
    """The `Scene` of `q (7,)` rad, `T (4, 4)`, `swivel` rad and `branch` (0..7), in one
    compiled call (a redraw's numbers in about 1 ms)."""
    theta = jnp.linspace(-jnp.pi, jnp.pi, CIRCLE, endpoint=False, dtype=T.dtype)
    circle = ik(robot, jnp.broadcast_to(T, (CIRCLE, 4, 4)), theta, branch)
    feasible = feasible_swivel(robot, T, branch).contains(theta)
    ghosts = ik_all(robot, T, swivel)
    elbow = arm_points(robot, circle.q)[:, 2]
    ticks = hinges(robot, ghosts.q)
    return Scene(arm_points(robot, q), hinges(robot, q), elbow, feasible, ticks, ghosts.ok)


def wxyz(z: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) that turns the z axis onto the unit vector `z (3,)`."""
    w = 1.0 + z[2]
    if w < 1e-9:  # z ≈ -e_z: half a turn about x
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -z[1], z[0], 0.0])
    return q / np.linalg.norm(q)


def segment_poses(points: np.ndarray):
    """For each segment between consecutive `points (n, 3)`: `(midpoint (3,), wxyz (4,),
    length)`, the pose of a z-axis cylinder from one point to the next."""
    out = []
    for a, b in itertools.pairwise(points):
        d = b - a
        length = float(np.linalg.norm(d))
        out.append(((a + b) / 2, wxyz(d / length) if length > 0 else wxyz(np.eye(3)[2]), length))
    return out


def circle_segments(elbow: np.ndarray, feasible: np.ndarray):
    """The closed elbow circle through `elbow (n, 3)` as line segments `(n, 2, 3)` and their
    colours `(n, 2, 3)` uint8: segment k, from point k to k + 1, feasible where both ends are.
    Points that are not finite (a pose out of reach) collapse onto the first finite one, or the
    origin."""
    finite = np.all(np.isfinite(elbow), axis=-1)
    fill = elbow[np.argmax(finite)] if finite.any() else np.zeros(3)
    elbow = np.where(finite[:, None], elbow, fill)
    ends = np.stack([elbow, np.roll(elbow, -1, axis=0)], axis=1)
    ok = feasible & np.roll(feasible, -1)
    colours = np.where(ok[:, None], np.array(FEASIBLE), np.array(INFEASIBLE)).astype(np.uint8)
    return ends, np.repeat(colours[:, None, :], 2, axis=1)


def ghost_segments(ticks: np.ndarray, shown: np.ndarray, drawn: np.ndarray, base: np.ndarray):
    """The hinge ticks `(m, k, 2, 3)` of m branches as line segments `(m * k, 2, 3)`: those of
    the branches not `shown (m,)`, those not finite and those on a tick already `drawn (k, 2,
    3)` (the arm's own) collapse onto the point `base (3,)`: one shape whatever is drawn."""
    same = np.all(np.abs(ticks - drawn) <= 1e-9, axis=(-2, -1))
    shown = shown[:, None] & ~same & np.all(np.isfinite(ticks), axis=(-2, -1))
    return np.where(shown[..., None, None], ticks, base).reshape(-1, 2, 3)
