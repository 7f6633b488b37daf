"""The tracker's law, one step at a time: the paper's DLS method (eqs. 17-19) and the
full-Jacobian baseline, as pure functions of the state and the time.

    desired        the path's flange pose and its rate (paper frame), by autodiff or closed form
    damping        k of eq. 19 from the manipulability w
    dls_rate       q̇_p of eq. 18: J5ᵀ (J5 J5ᵀ + k I)⁻¹ (ṙ5_d + K e) + (I - J5⁺ J5) z0
    wrist_angles   q5..q7 solved analytically from R_4ᵀ R_d, the branch nearest the previous
    frame_rate     Ṙ = [ω]x R of frame 4 moved by q̇_p
    tool_errors    the reached tool's position and rotation error
    METHODS        "decoupled" and "full": each a `Law` (its state from q0, its step)

`JointLimitAvoidance` and `ManipulabilityIncrease` are null-space terms z0 of eq. 18.
A step is `step(carry, t) -> (carry, (q, qd, wrist_error, position_error, rotation_error, w,
k))`, with q and qd tuples of 7 arrays; `tracking` scans it over the time steps.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _srs as srs
from ..arm._srs import remove_base_tool, wrist_dots, wrist_sines
from ..arm.robot import Robot
from ..arm.rotations import frame_angle
from ..core import _math
from ..core import _vec as v
from . import _protocol
from .integrators import Integrator

__all__ = ["METHODS", "JointLimitAvoidance", "Law", "ManipulabilityIncrease"]


class Gains(NamedTuple):
    """The law's numbers (leaves: a change does not recompile): K (1/s), ε0 (m²), w0 (m³)."""

    gain: jax.Array
    eps0: jax.Array
    w0: jax.Array


def desired(robot: Robot, path, t):
    """The path's flange pose at t in the paper's frame and its time derivative:
    `((rot7, p7), (rot7_dot, p7_dot))`, rotation columns and positions, struct of arrays."""
    pose, rate = v.materialize(_protocol.frame_rate(path, t))
    # base⁻¹ · T · tool⁻¹ is linear in T: its derivative is the same map of Ṫ.
    return jax.jvp(lambda pose: remove_base_tool(robot, *pose), (pose,), (rate,))


def frame_rate(axes: tuple, qp_rate: tuple, frame: v.Frame) -> v.Frame:
    """Ṙ = [ω]x R for the frame moved by the joints with `axes` at the rates `qp_rate`."""
    omega = functools.reduce(v.add, (v.scale(r, z) for z, r in zip(axes, qp_rate, strict=True)))
    return tuple(v.cross(omega, c) for c in frame)


def dls_rate(cols, target: v.Vec, k, z0):
    """q̇_p of eq. 18: J5ᵀ (J5 J5ᵀ + k I)⁻¹ target + (I - J5⁺ J5) z0, J5⁺ the damped inverse."""
    gram = v.gram(cols)
    damped = (gram[0] + k, gram[1], gram[2], gram[3] + k, gram[4], gram[5] + k)
    x = v.materialize(v.solve3(damped, target))
    rate = [v.dot(c, x) for c in cols]
    if z0 is not None:
        jz = (
            sum(c[0] * z for c, z in zip(cols, z0, strict=True)),
            sum(c[1] * z for c, z in zip(cols, z0, strict=True)),
            sum(c[2] * z for c, z in zip(cols, z0, strict=True)),
        )
        y = v.solve3(damped, jz)
        rate = [r + z - v.dot(c, y) for r, z, c in zip(rate, z0, cols, strict=True)]
    return tuple(rate)


def damping(w, eps0, w0):
    """k of eq. 19: ε0 (1 + cos(π w / w0)) / 2 below w0, else 0."""
    _, cos = _math.sincos(np.pi * jnp.minimum(w / w0, 1.0))
    return jnp.where(w < w0, 0.5 * eps0 * (1 + cos), 0.0)


def wrist_angles(robot: Robot, frame4, rot7, previous, tiny):
    """q5..q7 (robot convention) reaching `rot7`, the wrist branch nearest to `previous`.

    Both wrist branches (t5, t6, t7) and (t5 + π, -t6, t7 + π) are candidates, each moved by
    multiples of 2π next to `previous`; at the wrist singularity q5 keeps its previous value and
    q7 takes q5 ± q7, so the branch stays continuous through it.
    """
    (c5, s5), (c6, s6), (c7, s7) = wrist_sines(wrist_dots(frame4, rot7), tiny)
    t5, t6, t7 = _math.atan2(s5, c5), _math.atan2(s6, c6), _math.atan2(s7, c7)
    t5, t6, t7, c6, s6 = v.materialize((t5, t6, t7, c6, s6))
    sign, offset = robot.sign[..., 4:], robot.offset[..., 4:]
    # Previous angles in the paper's convention, to measure distances there.
    d5, d6, d7 = (sign[..., i] * previous[i] + offset[..., i] for i in range(3))
    candidates = ((t5, t6, t7), (t5 + np.pi, -t6, t7 + np.pi))
    near = [
        tuple(srs.wrap_near(c, d) for c, d in zip(cand, (d5, d6, d7), strict=True))
        for cand in candidates
    ]
    cost = [sum((c - d) ** 2 for c, d in zip(cand, (d5, d6, d7), strict=True)) for cand in near]
    first = cost[0] <= cost[1]
    a5, a6, a7 = (jnp.where(first, x, y) for x, y in zip(near[0], near[1], strict=True))
    # At the singularity only q5 + q7 (c6 > 0) or q5 - q7 (c6 < 0) is defined: keep q5.
    at_singular = s6 < tiny**0.5
    sum57 = a5 + jnp.where(c6 >= 0, a7, -a7)
    a5 = jnp.where(at_singular, d5, a5)
    a7 = jnp.where(at_singular, srs.wrap_near(jnp.where(c6 >= 0, sum57 - a5, a5 - sum57), d7), a7)
    return tuple(sign[..., i] * (a - offset[..., i]) for i, a in enumerate((a5, a6, a7)))


def _check_gain(term) -> None:
    """A null-space term's `gain` must be a finite real number (a `ValueError` naming it)."""
    gain = term.gain
    real = isinstance(gain, int | float | np.integer | np.floating) and not isinstance(gain, bool)
    if not (real and np.isfinite(gain)):
        raise ValueError(f"{type(term).__name__}.gain must be a finite number, got {gain!r}.")


@dataclasses.dataclass(frozen=True)
class JointLimitAvoidance:
    """Null-space term `z0 = -gain ∇H(q)` for q1..q4, with the joint-limit cost (Liégeois)

        H(q) = Σ_i ((q_i - mid_i) / half_range_i)²,   mid, half_range from q_min, q_max,

    so that `z0_i = -2 gain (q_i - mid_i) / half_range_i²` (rad/s): the self-motion pushes the
    first four joints towards the middle of their ranges. Use as `track(..., null_space=...)`.
    """

    gain: float = 1.0

    def __post_init__(self) -> None:
        _check_gain(self)

    def __call__(self, robot: Robot, q: jax.Array) -> jax.Array:
        mid = 0.5 * (robot.q_min + robot.q_max)[..., :4]
        half = 0.5 * (robot.q_max - robot.q_min)[..., :4]
        return -2 * self.gain * (q[..., :4] - mid) / (half * half)


@dataclasses.dataclass(frozen=True)
class ManipulabilityIncrease:
    """Null-space term `z0 = gain ∇w(q1..q4)` (rad/s), the gradient of the manipulability
    `w = sqrt(det(J5 J5ᵀ))` (by autodiff): the self-motion moves away from singularities.
    """

    gain: float = 1.0

    def __post_init__(self) -> None:
        _check_gain(self)

    def __call__(self, robot: Robot, q: jax.Array) -> jax.Array:
        def total(qp):  # the batch elements are independent: the gradient of the sum is theirs
            return jnp.sum(v.safe_sqrt(v.det3(v.gram(srs.upper_arm(robot, qp).cols))))

        grad = jax.grad(total)(tuple(q[..., i] for i in range(4)))
        return self.gain * jnp.stack(grad, axis=-1)


def tool_errors(robot: Robot, frame: v.Frame, origin: v.Vec, rot7: v.Frame, p7: v.Vec):
    """Position (m) and geodesic rotation (rad) error of the tool on the reached flange frame
    `(frame, origin)` against the desired flange pose (paper frame; the base keeps lengths and
    angles)."""
    p_tool = v.unstack(robot.tool[..., :3, 3])
    gap = v.sub(v.add(v.sub(origin, p7), v.frame_vec(frame, p_tool)), v.frame_vec(rot7, p_tool))
    return jnp.sqrt(v.dot(gap, gap)), frame_angle(frame, rot7)


def decoupled_step(robot: Robot, path, gains: Gains, null_space, integrator: Integrator, dt):
    """The paper's step: DLS on J5 for q1..q4 (eqs. 17-19), the wrist solved analytically.
    Its carry is `(qp, wrist)`, the first four and the last three joint angles."""
    gain, eps0, w0 = gains
    tiny = _math.tolerances(robot.d1.dtype).tiny

    def rate(qp, previous, t, r5_d=None, r5_d_rate=None):
        """q̇_p of eq. 18 at (q_p, t), with what the step reports."""
        if r5_d is None:
            (rot7, p7), (rot7_dot, p7_dot) = desired(robot, path, t)
            r5_d = srs.wrist_of_flange(robot, rot7[2], p7)
            r5_d_rate = srs.wrist_of_flange(robot, rot7_dot[2], p7_dot)
        arm = v.materialize(srs.upper_arm(robot, qp))
        r5, cols = arm.r5, arm.cols
        w = v.safe_sqrt(v.det3(v.gram(cols)))
        k = damping(w, eps0, w0)
        e = v.sub(r5_d, r5)
        target = v.add(r5_d_rate, v.scale(gain, e))
        z0 = None
        if null_space is not None:
            q = jnp.stack(jnp.broadcast_arrays(*qp, *previous), axis=-1)
            z = jnp.asarray(null_space(robot, q))
            if z.shape != (*q.shape[:-1], 4):  # (static: checked while tracing)
                raise ValueError(
                    f"null_space(robot, q) must return (..., 4) (rad/s, joints 1-4) for q of"
                    f" shape {q.shape}, got {z.shape}."
                )
            z0 = tuple(z[..., i] for i in range(4))
        qp_rate = dls_rate(cols, target, k, z0)
        return v.materialize((qp_rate, (jnp.sqrt(v.dot(e, e)), w, k)))

    def step(carry, t):
        qp, previous = carry
        (rot7, p7), (rot7_dot, p7_dot) = desired(robot, path, t)
        rot7, p7, rot7_dot, p7_dot = v.materialize((rot7, p7, rot7_dot, p7_dot))
        r5_d = srs.wrist_of_flange(robot, rot7[2], p7)
        r5_d_rate = srs.wrist_of_flange(robot, rot7_dot[2], p7_dot)
        qp_rate, (wrist_error, w, k) = rate(qp, previous, t, r5_d, r5_d_rate)
        # The wrist solve and its rate along (Ṙ_4, Ṙ_d), Ṙ_4 = [ω4]x R_4 in closed form.
        arm = v.materialize(srs.upper_arm(robot, qp))
        wrist, wrist_rate = jax.jvp(
            lambda frame4, rot7: wrist_angles(robot, frame4, rot7, previous, tiny),
            (arm.frame4, rot7),
            (frame_rate(arm.axes, qp_rate, arm.frame4), rot7_dot),
        )
        wrist, wrist_rate = v.materialize((wrist, wrist_rate))
        # The reached flange: frames 5-7 continue this step's frame 4.
        flange = srs.chain_from(robot, arm.frame4, arm.o4, srs.dh_angles(robot, wrist, 4), 4)[-1]
        out = (
            qp + wrist,
            qp_rate + wrist_rate,
            wrist_error,
            *tool_errors(robot, *flange, rot7, p7),
            w,
            k,
        )
        # Euler, or classical RK4 on the closed-loop ODE q̇_p = f(q_p, t) of eq. 18 (with the
        # wrist held at this step's solution for the null-space term).
        qp_next = integrator.step(lambda qp, t: rate(qp, wrist, t)[0], qp, t, dt, qp_rate)
        return (qp_next, wrist), out

    return step


def full_step(robot: Robot, path, gains: Gains, null_space, integrator: Integrator, dt):
    """The baseline's step: DLS on the full 6x7 Jacobian (eq. 14 with the damping of eqs. 17,
    19), twist feedback on position and orientation. Its carry is the 7 joint angles."""
    del null_space  # (refused by `track`)
    gain, eps0, w0 = gains
    dtype = robot.d1.dtype

    def want(t):
        (rot7, p7), (rot7_dot, p7_dot) = desired(robot, path, t)
        # ω from Ṙ = [ω]x R: ω = ½ Σ_i r_i × ṙ_i over the columns.
        omega = v.scale(0.5, functools.reduce(v.add, map(v.cross, rot7, rot7_dot)))
        return rot7, p7, p7_dot, omega

    def rate(q, t, wanted=None):
        rot7, p7, p7_dot, omega = want(t) if wanted is None else wanted
        chain = srs.paper_chain(robot, srs.dh_angles(robot, q), 7)
        frame7, o7 = chain[-1]
        cols = srs.jacobian_columns(srs.joint_axes(chain, 7), o7, robot.sign)
        J = jnp.stack([jnp.stack(jnp.broadcast_arrays(*c), -1) for c in cols], -1)  # (..., 6, 7)
        # Orientation error ½ Σ_i r_i × r_i,d (small-angle log of R_d Rᵀ), position error.
        e_rot = v.scale(0.5, functools.reduce(v.add, map(v.cross, frame7, rot7)))
        e_pos = v.sub(p7, o7)
        target = jnp.stack(
            jnp.broadcast_arrays(
                *v.add(p7_dot, v.scale(gain, e_pos)), *v.add(omega, v.scale(gain, e_rot))
            ),
            -1,
        )
        gram = J @ jnp.swapaxes(J, -1, -2)
        w = v.safe_sqrt(jnp.linalg.det(gram))
        k = damping(w, eps0, w0)
        x = jnp.linalg.solve(gram + k[..., None, None] * jnp.eye(6, dtype=dtype), target[..., None])
        qd = (jnp.swapaxes(J, -1, -2) @ x)[..., 0]
        return tuple(qd[..., i] for i in range(7)), (w, k)

    def step(q, t):
        wanted = want(t)
        qd, (w, k) = rate(q, t, wanted)
        rot7, p7 = wanted[0], wanted[1]
        r5 = v.materialize(srs.upper_arm(robot, q[:4])).r5
        gap5 = v.sub(srs.wrist_of_flange(robot, rot7[2], p7), r5)
        flange = srs.paper_chain(robot, srs.dh_angles(robot, q), 7)[-1]
        out = (q, qd, jnp.sqrt(v.dot(gap5, gap5)), *tool_errors(robot, *flange, rot7, p7), w, k)
        q_next = integrator.step(lambda q, t: rate(q, t)[0], q, t, dt, qd)
        return q_next, out

    return step


class Law(NamedTuple):
    """A tracking method: its carry from `q0 (..., 7)`, and the builder of its step
    `make_step(robot, path, gains, null_space, integrator, dt)`."""

    start: Callable
    make_step: Callable
    summary: str


METHODS: dict[str, Law] = {
    "decoupled": Law(
        lambda q0: (tuple(q0[..., i] for i in range(4)), tuple(q0[..., i] for i in range(4, 7))),
        decoupled_step,
        "the paper's: J5 for q1..q4, analytic wrist",
    ),
    "full": Law(
        lambda q0: tuple(q0[..., i] for i in range(7)),
        full_step,
        "the reference baseline: the DLS law on all seven joints with the 6x7 Jacobian",
    ),
}
"""The tracking methods by name (`track(..., method=name)`)."""
