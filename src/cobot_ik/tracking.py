"""The paper's Jacobian method (section 2.3): DLS tracking of the wrist centre, analytic wrist.

For q_p = (q1..q4) the wrist centre follows the path by the damped-least-squares law

    q̇_p = J5ᵀ (J5 J5ᵀ + k I)⁻¹ (ṙ5_d + K e) + (I - J5⁺ J5) z0,    e = r5_d - r5     (17, 18)

with the damping k of eq. 19 (a function of the manipulability w = sqrt(det(J5 J5ᵀ))), and
q5..q7 are solved analytically at every step from R_4(q_p)ᵀ R_d. The feedback sign is the one
that converges (`e = r5_d - r5` with `+K e`; the paper prints the opposite, see DESIGN.md). The
desired wrist velocity ṙ5_d comes from the path by forward-mode autodiff in time.

One `lax.scan` runs over the time steps; leading batch axes of the path fields and of `q0` are
tracked together, written as elementwise expressions on the batch (struct of arrays). q and qd
are written in place into arrays of the result's layout at every step; outside `jit`, a large
batch is cut into parts tracked at once on the CPU's cores (`_parallel`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _checks, _math, _parallel
from . import _vec as v
from ._chunk import aligned_length, flatten_pad, unflatten
from ._srs import remove_base_tool, wrist_dots, wrist_sines
from .analytic import ik
from .kinematics import _chain_from, _paper_chain
from .robot import Robot, batch_shape
from .rotations import _frame_angle
from .trajectory import _Path

__all__ = [
    "DEFAULT_EPS0",
    "DEFAULT_GAIN",
    "DEFAULT_W0",
    "JointLimitAvoidance",
    "ManipulabilityIncrease",
    "TrackResult",
    "track",
]

DEFAULT_GAIN = 400.0
"""K of eq. 18 (1/s), the same on the three axes: errors decay as exp(-K t)."""
DEFAULT_EPS0 = 1e-3
"""ε0 of eq. 19: the largest damping k (m²), reached at w = 0."""
DEFAULT_W0 = 5e-3
"""w0 of eq. 19: damping starts below this manipulability (m³)."""

_INTEGRATORS = ("euler", "rk4")
# The wrist error obeys ė = -K e under eq. 18; a step of K dt beyond the integrator's stability
# interval on the negative real axis makes it grow instead (Euler: 2, classical RK4: 2.785).
_STABLE_GAIN_STEP = {"euler": 2.0, "rk4": 2.785}


class TrackResult(NamedTuple):
    """Per-step results of `track`; the step axis follows the batch axes.

    Attributes:
        t: `(n,)` times, s, from 0 to the duration inclusive.
        q: `(..., n, 7)` joint angles, rad, robot convention, continuous in time (not wrapped).
        qd: `(..., n, 7)` joint velocities, rad/s.
        wrist_error: `(..., n)` |r5_d - r5|, m.
        position_error: `(..., n)` |p_d - p| of the tool, m.
        rotation_error: `(..., n)` geodesic angle between the desired and the reached tool
            orientation, rad.
        manipulability: `(..., n)` w = sqrt(det(J5 J5ᵀ)), m³.
        damping: `(..., n)` k of eq. 19, m².
    """

    t: jax.Array
    q: jax.Array
    qd: jax.Array
    wrist_error: jax.Array
    position_error: jax.Array
    rotation_error: jax.Array
    manipulability: jax.Array
    damping: jax.Array


def _desired(robot: Robot, path, t):
    """The path's flange pose at t in the paper's frame and its time derivative:
    `((rot7, p7), (rot7_dot, p7_dot))`, rotation columns and positions, struct of arrays."""
    t = jnp.asarray(t)
    if hasattr(path, "frame_rate"):  # the library's paths: closed forms, nothing stacked
        pose, rate = v.materialize(path.frame_rate(t))
    else:  # any pytree with pose(t)

        def frame(t):
            T = path.pose(t)
            return v.frame_of_matrix(T), v.unstack(T[..., :3, 3])

        pose, rate = jax.jvp(frame, (t,), (jnp.ones_like(t),))
    # base⁻¹ · T · tool⁻¹ is linear in T: its derivative is the same map of Ṫ.
    return jax.jvp(lambda pose: remove_base_tool(robot, *pose), (pose,), (rate,))


def _wrist_of_flange(robot: Robot, rot7: v.Frame, p7: v.Vec) -> v.Vec:
    """r5 = p7 - d7 z7 (eq. 5)."""
    return v.sub(p7, v.scale(robot.d7, rot7[2]))


def _dh_list(robot: Robot, q: tuple, first: int = 0) -> list:
    """The paper's DH angles `sign * q + offset` of joints `first + 1 .. first + len(q)`, one
    array each (struct of arrays: no stacking in the step)."""
    return [robot.sign[..., i] * a + robot.offset[..., i] for i, a in enumerate(q, start=first)]


def _wrist_jacobian_soa(robot: Robot, qp: tuple) -> tuple:
    """r5 (paper frame), the four columns of J5 (robot convention), and R_4's columns.

    Column k of J5 is `sign_k z_{k-1} × (r5 - O_{k-1})` (revolute joints), equal to
    `jax.jacfwd` of `wrist_center` (tested).
    """
    arm = _upper_arm(robot, qp)
    return arm.r5, arm.cols, arm.frame4


class _UpperArm(NamedTuple):
    """What one step needs of joints 1-4 (paper frame): the wrist centre, J5's columns, frame 4
    (columns and origin) and the signed joint axes `sign_k z_{k-1}`, whose combination
    `ω4 = Σ_k sign_k z_{k-1} q̇_k` is the angular velocity of frame 4."""

    r5: v.Vec
    cols: tuple
    frame4: v.Frame
    o4: v.Vec
    axes: tuple


def _upper_arm(robot: Robot, qp: tuple) -> _UpperArm:
    chain = _paper_chain(robot, _dh_list(robot, qp), 4)
    frame4, o4 = chain[3]
    r5 = v.add(o4, v.scale(robot.d5, frame4[2]))
    axes = [((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))] + [(f[2], o) for f, o in chain[:3]]
    signed = tuple(v.scale(robot.sign[..., k], z) for k, (z, _) in enumerate(axes))
    cols = tuple(v.cross(z, v.sub(r5, o)) for z, (_, o) in zip(signed, axes, strict=True))
    return _UpperArm(*v.materialize((r5, cols, frame4, o4, signed)))


def _frame_rate(axes: tuple, qp_rate: tuple, frame: v.Frame) -> v.Frame:
    """Ṙ = [ω]x R for the frame moved by the joints with `axes` at the rates `qp_rate`."""
    omega = functools.reduce(v.add, (v.scale(r, z) for z, r in zip(axes, qp_rate, strict=True)))
    return tuple(v.cross(omega, c) for c in frame)


def _cofactors(a: tuple) -> tuple:
    """Cofactors `(c00, c01, c02, c11, c12, c22)` and determinant of the symmetric 3x3
    `A = (a00, a01, a02, a11, a12, a22)`."""
    a00, a01, a02, a11, a12, a22 = a
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return (c00, c01, c02, c11, c12, c22), a00 * c00 + a01 * c01 + a02 * c02


def _solve3(a: tuple, b: v.Vec) -> v.Vec:
    """`A⁻¹ b` for symmetric 3x3 `A = (a00, a01, a02, a11, a12, a22)`, by the adjugate."""
    (c00, c01, c02, c11, c12, c22), det = _cofactors(a)
    inv_det = 1 / det
    return (
        inv_det * (c00 * b[0] + c01 * b[1] + c02 * b[2]),
        inv_det * (c01 * b[0] + c11 * b[1] + c12 * b[2]),
        inv_det * (c02 * b[0] + c12 * b[1] + c22 * b[2]),
    )


def _gram(cols) -> tuple:
    """The six entries of J Jᵀ for J given by its columns."""
    entry = lambda i, j: sum(c[i] * c[j] for c in cols)  # noqa: E731
    return entry(0, 0), entry(0, 1), entry(0, 2), entry(1, 1), entry(1, 2), entry(2, 2)


def _det3(a: tuple) -> jax.Array:
    return _cofactors(a)[1]


def _dls_rate(cols, target: v.Vec, k, z0):
    """q̇_p of eq. 18: J5ᵀ (J5 J5ᵀ + k I)⁻¹ target + (I - J5⁺ J5) z0, J5⁺ the damped inverse."""
    gram = _gram(cols)
    damped = (gram[0] + k, gram[1], gram[2], gram[3] + k, gram[4], gram[5] + k)
    x = v.materialize(_solve3(damped, target))
    rate = [v.dot(c, x) for c in cols]
    if z0 is not None:
        jz = (
            sum(c[0] * z for c, z in zip(cols, z0, strict=True)),
            sum(c[1] * z for c, z in zip(cols, z0, strict=True)),
            sum(c[2] * z for c, z in zip(cols, z0, strict=True)),
        )
        y = _solve3(damped, jz)
        rate = [r + z - v.dot(c, y) for r, z, c in zip(rate, z0, cols, strict=True)]
    return tuple(rate)


def _damping(w, eps0, w0):
    """k of eq. 19: ε0 (1 + cos(π w / w0)) / 2 below w0, else 0."""
    _, cos = _math.sincos(np.pi * jnp.minimum(w / w0, 1.0))
    return jnp.where(w < w0, 0.5 * eps0 * (1 + cos), 0.0)


def _wrap_near(x, ref):
    """`x + 2πn` nearest to `ref`."""
    return x - 2 * np.pi * jnp.round((x - ref) / (2 * np.pi))


def _wrist_angles(robot: Robot, frame4, rot7, previous, tiny):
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
        tuple(_wrap_near(c, d) for c, d in zip(cand, (d5, d6, d7), strict=True))
        for cand in candidates
    ]
    cost = [sum((c - d) ** 2 for c, d in zip(cand, (d5, d6, d7), strict=True)) for cand in near]
    first = cost[0] <= cost[1]
    a5, a6, a7 = (jnp.where(first, x, y) for x, y in zip(near[0], near[1], strict=True))
    # At the singularity only q5 + q7 (c6 > 0) or q5 - q7 (c6 < 0) is defined: keep q5.
    at_singular = s6 < tiny**0.5
    sum57 = a5 + jnp.where(c6 >= 0, a7, -a7)
    a5 = jnp.where(at_singular, d5, a5)
    a7 = jnp.where(at_singular, _wrap_near(jnp.where(c6 >= 0, sum57 - a5, a5 - sum57), d7), a7)
    return tuple(sign[..., i] * (a - offset[..., i]) for i, a in enumerate((a5, a6, a7)))


@dataclasses.dataclass(frozen=True)
class JointLimitAvoidance:
    """Null-space term `z0 = -gain ∇H(q)` for q1..q4, with the joint-limit cost (Liégeois)

        H(q) = Σ_i ((q_i - mid_i) / half_range_i)²,   mid, half_range from q_min, q_max,

    so that `z0_i = -2 gain (q_i - mid_i) / half_range_i²` (rad/s): the self-motion pushes the
    first four joints towards the middle of their ranges. Use as `track(..., null_space=...)`.
    """

    gain: float = 1.0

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

    def __call__(self, robot: Robot, q: jax.Array) -> jax.Array:
        def total(qp):  # the batch elements are independent: the gradient of the sum is theirs
            _, cols, _ = _wrist_jacobian_soa(robot, qp)
            return jnp.sum(v.safe_sqrt(_det3(_gram(cols))))

        grad = jax.grad(total)(tuple(q[..., i] for i in range(4)))
        return self.gain * jnp.stack(grad, axis=-1)


def _tool_errors(robot: Robot, frame: v.Frame, origin: v.Vec, rot7: v.Frame, p7: v.Vec):
    """Position (m) and geodesic rotation (rad) error of the tool on the reached flange frame
    `(frame, origin)` against the desired flange pose (paper frame; the base keeps lengths and
    angles)."""
    p_tool = v.unstack(robot.tool[..., :3, 3])
    gap = v.sub(v.add(v.sub(origin, p7), v.frame_vec(frame, p_tool)), v.frame_vec(rot7, p_tool))
    return jnp.sqrt(v.dot(gap, gap)), _frame_angle(frame, rot7)


def _axpy(a, x: tuple, y: tuple) -> tuple:
    return tuple(yi + a * xi for xi, yi in zip(x, y, strict=True))


def track(
    robot: Robot,
    path,
    q0=None,
    *,
    swivel=0.0,
    branch=0,
    dt: float = 1e-3,
    gain=DEFAULT_GAIN,
    eps0=DEFAULT_EPS0,
    w0=DEFAULT_W0,
    null_space: Callable | None = None,
    integrator: str = "euler",
    method: str = "decoupled",
    steps: int | None = None,
) -> TrackResult:
    """Track `path` with the decoupled Jacobian method of the paper (eqs. 15-19).

    Args:
        robot: the arm.
        path: a path pytree (`LinePath`, ...) with `pose(t)` and `duration`; leading batch axes
            on its fields track a batch of paths at once.
        q0: `(..., 7)` initial joint angles (rad, robot convention). Default: the analytic IK of
            the path's first pose at `swivel` and `branch`.
        swivel, branch: used only to choose the default `q0`.
        dt: time step, s (default 1 ms).
        gain: K of eq. 18, 1/s (scalar); default `DEFAULT_GAIN`. The step must keep
            `gain * dt` below 2 ("euler") or 2.785 ("rk4"), where the discrete error dynamics
            are stable; larger products raise `ValueError`.
        eps0, w0: ε0 (m²) and w0 (m³) of eq. 19; defaults `DEFAULT_EPS0`, `DEFAULT_W0`.
        null_space: optional `z0(robot, q) -> (..., 4)` (rad/s), added through
            `(I - J5⁺ J5) z0` (eq. 18).
        integrator: "euler" (the paper's explicit Euler step) or "rk4" (classical Runge-Kutta
            on the closed-loop ODE of eq. 18, four evaluations of the law per step).
        method: "decoupled" (the paper's: J5 for q1..q4, analytic wrist) or "full" (the
            reference baseline: the same DLS law on all seven joints with the 6x7 Jacobian of
            eq. 14, twist feedback on position and orientation; no null-space term).
        steps: number of steps; default `round(max duration / dt) + 1` (t = 0 to the duration
            inclusive), which needs a concrete duration.

    Returns:
        `TrackResult`, see there.

    On the CPU, a call outside `jit` with at least `2 * _parallel.MIN_ROWS` paths (decoupled
    method) runs as parallel parts of the batch, one a core (`cobot_ik._parallel`), with the
    same result bit for bit; under `jit` (and in `sharded`, `solve_in_chunks`) it is one program.
    """
    if integrator not in _INTEGRATORS:
        raise ValueError(f"integrator must be one of {_INTEGRATORS}, got {integrator!r}.")
    if method not in ("decoupled", "full"):
        raise ValueError(f"method must be 'decoupled' or 'full', got {method!r}.")
    if method == "full" and null_space is not None:
        raise ValueError("null_space is only supported with method='decoupled'.")
    if not dt > 0:
        raise ValueError(f"dt must be positive (s), got {dt}.")
    if _checks.is_concrete(gain) and np.any(np.asarray(gain) * dt >= _STABLE_GAIN_STEP[integrator]):
        raise ValueError(
            f"gain * dt = {np.max(np.asarray(gain)) * dt:g} must be below"
            f" {_STABLE_GAIN_STEP[integrator]} for the {integrator} step to be stable (the error"
            " obeys de/dt = -K e); reduce dt or the gain."
        )
    if steps is None:
        if not _checks.is_concrete(path.duration):
            raise ValueError("path.duration is traced: give the number of steps as `steps=`.")
        steps = round(float(np.max(np.asarray(path.duration))) / dt) + 1
    zero = jnp.asarray(0.0, jnp.result_type(*jax.tree.leaves(path)))
    T_start = jax.eval_shape(_pose, path, zero)
    dtype = T_start.dtype
    if q0 is not None:
        q0 = _checks.joints(q0, "q0", dtype=dtype)
    else:
        _checks.branch(branch)
    # A concrete robot is compiled in as constants, whether `track` is called as it is or
    # under an outer `jit` that closes over the robot: the same program either way (and XLA
    # folds the identity base and tool, unit signs and zero offsets away).
    concrete = _checks.is_concrete(robot)
    settings = (dt, steps, null_space, integrator, method)
    inputs = (path, q0, swivel, branch, gain, eps0, w0)
    if not concrete:
        return _track_call(robot, None, inputs, settings)
    constant = _Constant(robot)
    batch = _batch(T_start.shape[:-2], q0, swivel, branch)
    # (The full-Jacobian baseline's batched 6x6 solves round differently in parts: not split.)
    if method == "decoupled" and _aligned(robot, path, batch):
        k = _parallel.parts(math.prod(batch), jax.tree.leaves((robot, inputs)))
        if k > 1:
            return _track_parts(constant, inputs, settings, batch, k)
    return _track_call(None, constant, inputs, settings)


def _batch(path_batch: tuple, q0, swivel, branch) -> tuple:
    """The batch shape of a `track` call: the path's broadcast with q0's or swivel's and
    branch's."""
    starts = (q0.shape[:-1],) if q0 is not None else (jnp.shape(swivel), jnp.shape(branch))
    return jnp.broadcast_shapes(path_batch, *starts)


def _aligned(robot: Robot, path, batch: tuple) -> bool:
    """Whether a `track` call runs lane-aligned (`_chunk`): a batch of the library's paths on
    one robot (a single path is tracked as it is, for latency)."""
    return isinstance(path, _Path) and not batch_shape(robot) and batch != ()


def _padded(path: _Path, q0, swivel, branch, batch: tuple, m: int) -> tuple:
    """The path(s) and starts broadcast to `batch`, flattened and padded to `m` by repeating
    the last (`_chunk.flatten_pad`); q0 (if given), swivel and branch without batch axes stay
    as they are (they broadcast)."""
    pad = functools.partial(flatten_pad, batch=batch, m=m, keep_unbatched=True)
    q0 = None if q0 is None else pad(q0, core_ndim=1)
    return path._flatten_pad(batch, m), q0, pad(swivel, core_ndim=0), pad(branch, core_ndim=0)


def _track_parts(constant, inputs, settings, batch: tuple, k: int) -> TrackResult:
    """`_track_call` on the batch cut into `k` lane-aligned parts of the same length (the
    last padded by repeating the last path), run at once on the CPU cores (`_parallel`); the
    same numbers as the whole batch in one call."""
    path, q0, swivel, branch, gain, eps0, w0 = inputs
    rows = aligned_length(-(-math.prod(batch) // k))
    path, q0, swivel, branch = _padded(path, q0, swivel, branch, batch, rows * k)

    def part(i: int) -> tuple:
        cut = lambda x, core: x[i * rows : (i + 1) * rows] if jnp.ndim(x) > core else x  # noqa: E731
        fields = {f: cut(getattr(path, f), c) for f, c in path._CORE_NDIMS.items()}
        starts = (None if q0 is None else cut(q0, 1), cut(swivel, 0), cut(branch, 0))
        return (None, constant, (path.replace(**fields), *starts, gain, eps0, w0), settings)

    args = [part(i) for i in range(k)]
    key = (constant, settings, _parallel.signature(args[0][2]))
    return _join(_parallel.map_parts(_track_call, args, key), batch)


@functools.partial(jax.jit, static_argnums=1)
def _join(results: list, batch: tuple) -> TrackResult:
    """The parts' results as one: concatenated, the padding dropped, the batch shape restored."""
    fields = list(zip(*results, strict=True))[1:]
    return TrackResult(results[0].t, *(unflatten(jnp.concatenate(x), batch) for x in fields))


@jax.jit
def _pose(path, t):
    """`path.pose(t)`, jitted so that `jax.eval_shape` of it hits jit's trace cache: tracing a
    path's pose anew took 20 ms, at every call of `track`."""
    return path.pose(t)


class _Constant:
    """A robot with concrete numbers as a static (hashable) argument of a jitted function."""

    def __init__(self, robot: Robot):
        self.robot = robot
        leaves = [np.asarray(x) for x in jax.tree.leaves(robot)]
        self._key = (robot.name, tuple((x.dtype.str, x.shape, x.tobytes()) for x in leaves))

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other) -> bool:
        return isinstance(other, _Constant) and self._key == other._key


@functools.partial(jax.jit, static_argnums=(1, 3))
def _track_call(robot, constant, inputs, settings):
    """The whole of `track` after its checks, one program: the plain call then compiles the
    same code as a call under an outer `jit` (`sharded`, `solve_in_chunks`). The barrier keeps
    XLA from folding the other numbers, which an outer `jit` may see as constants, into
    differently rounded code."""
    dt, steps, null_space, integrator, method = settings
    path, q0, swivel, branch, gain, eps0, w0 = jax.lax.optimization_barrier(inputs)
    if constant is not None:
        robot = constant.robot
    zero = jnp.asarray(0.0, jnp.result_type(*jax.tree.leaves(path)))
    batch = _batch(jax.eval_shape(_pose, path, zero).shape[:-2], q0, swivel, branch)
    # The library's paths run lane-aligned (`_chunk`): each path's result is then bit for bit
    # the same in a batch of any length, which makes chunked and sharded runs exact. One path
    # is tracked as it is, for latency.
    aligned = _aligned(robot, path, batch)
    if aligned:  # (stored before the loop, not re-read through the padding at every step)
        m = aligned_length(math.prod(batch))
        path, q0, swivel, branch = _padded(path, q0, swivel, branch, batch, m)
        path, q0 = v.materialize(path), None if q0 is None else v.materialize(q0)
    if q0 is None:
        q0 = ik(robot, path.pose(zero), swivel, branch).q
    q0 = jnp.broadcast_to(q0, ((m,) if aligned else batch) + (7,))
    keep = math.prod(batch) if aligned else None  # (the padding is not written out)
    if method == "full":
        result = _track_full(robot, path, q0, dt, steps, gain, eps0, w0, integrator, keep)
    else:
        result = _track(robot, path, q0, dt, steps, gain, eps0, w0, null_space, integrator, keep)
    if not aligned:
        return result
    return TrackResult(result.t, *(unflatten(x, batch) for x in result[1:]))


def _rk4_or_euler(rate, state, t, dt, integrator, first_rate):
    """One step of the integrator for `state' = rate(state, t)`, given `rate(state, t)`."""
    if integrator == "euler":
        return _axpy(dt, first_rate, state)
    k2 = rate(_axpy(dt / 2, first_rate, state), t + dt / 2)
    k3 = rate(_axpy(dt / 2, k2, state), t + dt / 2)
    k4 = rate(_axpy(dt, k3, state), t + dt)
    slope = tuple(
        (a + 2 * b + 2 * c + d) / 6 for a, b, c, d in zip(first_rate, k2, k3, k4, strict=True)
    )
    return _axpy(dt, slope, state)


def _scan_steps(step, carry, times, q0, keep) -> TrackResult:
    """`lax.scan` of `step(carry, t) -> (carry, (q, qd, *scalars))` over `times`, into a
    `TrackResult` whose batch is the first `keep` rows of `q0`'s (all of them if None).

    With a batch, q and qd are written at every step into buffers of the result's layout
    `(..., n, 7)`, the carry of the loop, updated in place: stacking the scan's `(n, ...)`
    outputs and moving the step axis after the batch afterwards is a strided pass over all of
    them, which cost a third of a 1,000-path run (3,001 steps). One path's joints are the scan's
    outputs, stacked at the end (XLA updated a one-path buffer, or the scan's output of stacked
    rows, in a loop over all of it: 1.7 ms a step). The scalars are the scan's outputs,
    transposed at the end (a 2-D transpose).
    """
    steps, batch, rows = times.shape[0], q0.shape[:-1], slice(keep)
    shape = batch if keep is None else (keep,)

    def stack(joints):  # `(*batch, 7)`, or `(steps, 7)` from one path's scan outputs
        joints = jnp.broadcast_arrays(*joints)
        return jnp.broadcast_to(jnp.stack(joints, -1), (*(batch or joints[0].shape), 7))

    def write(buffer, joints, i):
        row = stack(joints)[rows][..., None, :]
        return jax.lax.dynamic_update_slice(buffer, row, (0,) * len(shape) + (i, 0))

    def body(state, x):
        inner, buffers = state
        i, t = x
        inner, (q, qd, *scalars) = step(inner, t)
        if not batch:
            return (inner, buffers), (q, qd, *scalars)
        return (inner, (write(buffers[0], q, i), write(buffers[1], qd, i))), scalars

    # (like q0, so that under `shard_map` the buffers vary along the mesh as q0 does)
    buffers = tuple(jnp.zeros_like(q0, shape=(*shape, steps, 7)) for _ in range(2)) if batch else ()
    (_, buffers), outs = jax.lax.scan(body, (carry, buffers), (jnp.arange(steps), times))
    q, qd, *scalars = (*buffers, *outs) if batch else (stack(outs[0]), stack(outs[1]), *outs[2:])
    scalars = (jnp.moveaxis(jnp.broadcast_to(x, (steps, *batch)), 0, -1)[rows] for x in scalars)
    return TrackResult(times, q, qd, *scalars)


@functools.partial(jax.jit, static_argnames=("dt", "steps", "integrator", "keep"))
def _track_full(robot, path, q0, dt, steps, gain, eps0, w0, integrator, keep):
    """The baseline: DLS on the full 6x7 Jacobian (eq. 14 with the damping of eqs. 17, 19)."""
    dtype = q0.dtype
    robot = robot.astype(dtype)
    times = jnp.arange(steps, dtype=dtype) * dt
    sign = [robot.sign[..., i] for i in range(7)]

    def desired(t):
        (rot7, p7), (rot7_dot, p7_dot) = _desired(robot, path, t)
        # ω from Ṙ = [ω]x R: ω = ½ Σ_i r_i × ṙ_i over the columns.
        omega = v.scale(0.5, functools.reduce(v.add, map(v.cross, rot7, rot7_dot)))
        return rot7, p7, p7_dot, omega

    def rate(q, t, want=None):
        rot7, p7, p7_dot, omega = desired(t) if want is None else want
        chain = _paper_chain(robot, _dh_list(robot, q), 7)
        frame7, o7 = chain[-1]
        axes = [((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))] + [(f[2], o) for f, o in chain[:6]]
        cols = [
            (*v.scale(s, v.cross(z, v.sub(o7, o))), *v.scale(s, z))
            for s, (z, o) in zip(sign, axes, strict=True)
        ]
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
        k = _damping(w, eps0, w0)
        x = jnp.linalg.solve(gram + k[..., None, None] * jnp.eye(6, dtype=dtype), target[..., None])
        qd = (jnp.swapaxes(J, -1, -2) @ x)[..., 0]
        return tuple(qd[..., i] for i in range(7)), (w, k)

    def step(q, t):
        want = desired(t)
        qd, (w, k) = rate(q, t, want)
        rot7, p7 = want[0], want[1]
        r5, _, _ = _wrist_jacobian_soa(robot, q[:4])
        gap5 = v.sub(_wrist_of_flange(robot, rot7, p7), r5)
        flange = _paper_chain(robot, _dh_list(robot, q), 7)[-1]
        out = (q, qd, jnp.sqrt(v.dot(gap5, gap5)), *_tool_errors(robot, *flange, rot7, p7), w, k)
        q_next = _rk4_or_euler(lambda q, t: rate(q, t)[0], q, t, dt, integrator, qd)
        return q_next, out

    return _scan_steps(step, tuple(q0[..., i] for i in range(7)), times, q0, keep)


@functools.partial(jax.jit, static_argnames=("dt", "steps", "null_space", "integrator", "keep"))
def _track(robot, path, q0, dt, steps, gain, eps0, w0, null_space, integrator, keep):
    dtype = q0.dtype
    robot = robot.astype(dtype)
    tiny = 16 * float(jnp.finfo(dtype).eps)
    times = jnp.arange(steps, dtype=dtype) * dt

    def rate(qp, previous, t, r5_d=None, r5_d_rate=None):
        """q̇_p of eq. 18 at (q_p, t), with what the step reports."""
        if r5_d is None:
            (rot7, p7), (rot7_dot, p7_dot) = _desired(robot, path, t)
            r5_d = _wrist_of_flange(robot, rot7, p7)
            r5_d_rate = _wrist_of_flange(robot, rot7_dot, p7_dot)
        arm = _upper_arm(robot, qp)
        r5, cols = arm.r5, arm.cols
        w = v.safe_sqrt(_det3(_gram(cols)))
        k = _damping(w, eps0, w0)
        e = v.sub(r5_d, r5)
        target = v.add(r5_d_rate, v.scale(gain, e))
        z0 = None
        if null_space is not None:
            z = null_space(robot, jnp.stack(jnp.broadcast_arrays(*qp, *previous), axis=-1))
            z0 = tuple(z[..., i] for i in range(4))
        qp_rate = _dls_rate(cols, target, k, z0)
        return v.materialize((qp_rate, (jnp.sqrt(v.dot(e, e)), w, k)))

    def step(carry, t):
        qp, previous = carry
        (rot7, p7), (rot7_dot, p7_dot) = _desired(robot, path, t)
        rot7, p7, rot7_dot, p7_dot = v.materialize((rot7, p7, rot7_dot, p7_dot))
        r5_d = _wrist_of_flange(robot, rot7, p7)
        r5_d_rate = _wrist_of_flange(robot, rot7_dot, p7_dot)
        qp_rate, (wrist_error, w, k) = rate(qp, previous, t, r5_d, r5_d_rate)
        # The wrist solve and its rate along (Ṙ_4, Ṙ_d), Ṙ_4 = [ω4]x R_4 in closed form.
        arm = _upper_arm(robot, qp)
        wrist, wrist_rate = jax.jvp(
            lambda frame4, rot7: _wrist_angles(robot, frame4, rot7, previous, tiny),
            (arm.frame4, rot7),
            (_frame_rate(arm.axes, qp_rate, arm.frame4), rot7_dot),
        )
        wrist, wrist_rate = v.materialize((wrist, wrist_rate))
        # The reached flange: frames 5-7 continue this step's frame 4.
        flange = _chain_from(robot, arm.frame4, arm.o4, _dh_list(robot, wrist, 4), 4)[-1]
        out = (
            qp + wrist,
            qp_rate + wrist_rate,
            wrist_error,
            *_tool_errors(robot, *flange, rot7, p7),
            w,
            k,
        )
        # Euler, or classical RK4 on the closed-loop ODE q̇_p = f(q_p, t) of eq. 18 (with the
        # wrist held at this step's solution for the null-space term).
        qp_next = _rk4_or_euler(lambda qp, t: rate(qp, wrist, t)[0], qp, t, dt, integrator, qp_rate)
        return (qp_next, wrist), out

    qp0 = tuple(q0[..., i] for i in range(4))
    wrist0 = tuple(q0[..., i] for i in range(4, 7))
    return _scan_steps(step, (qp0, wrist0), times, q0, keep)
