"""The paper's Jacobian method (section 2.3): DLS tracking of the wrist centre, analytic wrist.

For q_p = (q1..q4) the wrist centre follows the path by the damped-least-squares law

    q̇_p = J5ᵀ (J5 J5ᵀ + k I)⁻¹ (ṙ5_d + K e) + (I - J5⁺ J5) z0,    e = r5_d - r5     (17, 18)

with the damping k of eq. 19 (a function of the manipulability w = sqrt(det(J5 J5ᵀ))), and
q5..q7 are solved analytically at every step from R_4(q_p)ᵀ R_d. The feedback sign is the one
that converges (`e = r5_d - r5` with `+K e`; the paper prints the opposite, see
docs/conventions.md). The desired wrist velocity ṙ5_d comes from the path by forward-mode
autodiff in time.

One `lax.scan` runs over the time steps; leading batch axes of the path fields and of `q0` are
tracked together, written as elementwise expressions on the batch (struct of arrays). q and qd
are written in place into arrays of the result's layout at every step; outside `jit`, a large
batch is cut into parts tracked at once on the CPU's cores (`_batch`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from ..arm import _checks
from ..arm.analytic import ik
from ..arm.robot import Robot, batch_shape
from ..arm.status import Status
from ..core import _math
from ..core import _vec as v
from ..core._batch import (
    aligned_length,
    bucket_length,
    cut_rows,
    flatten_pad,
    map_parts,
    parts,
    signature,
    unflatten,
)
from ..core._programs import program
from ._dls import METHODS, Gains, JointLimitAvoidance, ManipulabilityIncrease
from ._protocol import batchable, check_path, cut_paths, pad_paths
from ._scan import scan_steps
from ._track_types import TrackOptions, TrackResult
from .integrators import INTEGRATORS

__all__ = [
    "DEFAULT_EPS0",
    "DEFAULT_GAIN",
    "DEFAULT_W0",
    "JointLimitAvoidance",
    "ManipulabilityIncrease",
    "TrackOptions",
    "TrackResult",
    "track",
]

DEFAULT_GAIN = 400.0
"""K of eq. 18 (1/s), the same on the three axes: errors decay as exp(-K t)."""
DEFAULT_EPS0 = 1e-3
"""ε0 of eq. 19: the largest damping k (m²), reached at w = 0."""
DEFAULT_W0 = 5e-3
"""w0 of eq. 19: damping starts below this manipulability (m³)."""


def _check_settings(dt, gain, eps0, w0, swivel, steps) -> None:
    """One-line `ValueError`s for the numbers of `track` (those that are concrete)."""
    if not (isinstance(dt, int | float | np.integer | np.floating) and 0 < dt < np.inf):
        raise ValueError(f"dt must be a positive finite number (s), got {dt!r}.")
    for name, x, low, unit in (
        ("gain", gain, "positive", "1/s"),
        ("eps0", eps0, "non-negative", "m²"),
        ("w0", w0, "positive", "m³"),
    ):
        if _checks.is_concrete(x):
            values = np.asarray(x, dtype=float)
            bad = ~np.isfinite(values) | (values < 0 if low == "non-negative" else values <= 0)
            if np.any(bad):
                raise ValueError(f"{name} must be {low} and finite ({unit}), got {x!r}.")
    _checks.finite(swivel, "swivel", _math.ANGLE_RANGE)
    if steps is not None:
        if isinstance(steps, bool) or not isinstance(steps, int | np.integer):
            raise ValueError(f"steps must be an integer >= 1, got {steps!r}.")
        if steps < 1:
            raise ValueError(f"steps must be an integer >= 1, got {steps}.")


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
            `gain * dt` below the integrator's bound (below), where the discrete error
            dynamics are stable; larger products raise `ValueError`.
        eps0, w0: ε0 (m²) and w0 (m³) of eq. 19; defaults `DEFAULT_EPS0`, `DEFAULT_W0`.
        null_space: optional `z0(robot, q) -> (..., 4)` (rad/s), added through
            `(I - J5⁺ J5) z0` (eq. 18).
        integrator: a name of `integrators.INTEGRATORS`, the step of the closed-loop ODE of
            eq. 18: {integrators}.
        method: {methods} (twist feedback on position and orientation; no null-space term).
        steps: number of steps; default `round(max duration / dt) + 1` (t = 0 to the duration
            inclusive), which needs a concrete duration.

    Returns:
        `TrackResult`, see there.

    On the CPU, a call outside `jit` with at least `2 * _batch.MIN_ROWS` paths (decoupled
    method) runs as parallel parts of the batch, one a core (`cobot_ik.core._batch`), with the
    same result bit for bit; under `jit` (and in `sharded`, `solve_in_chunks`) it is one program.
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {tuple(INTEGRATORS)}, got {integrator!r}.")
    if method not in METHODS:
        raise ValueError(f"method must be one of {tuple(METHODS)}, got {method!r}.")
    if method != "decoupled" and null_space is not None:
        raise ValueError("null_space is only supported with method='decoupled'.")
    _check_settings(dt, gain, eps0, w0, swivel, steps)
    check_path(path)
    bound = INTEGRATORS[integrator].stable_gain_step
    if _checks.is_concrete(gain) and np.any(np.asarray(gain) * dt >= bound):
        raise ValueError(
            f"gain * dt = {np.max(np.asarray(gain)) * dt:g} must be below {bound} for the"
            f" {integrator} step to be stable (the error obeys de/dt = -K e); reduce dt or the"
            " gain."
        )
    if steps is None:
        if not _checks.is_concrete(path.duration):
            raise ValueError("path.duration is traced: give the number of steps as `steps=`.")
        steps = round(float(np.max(np.asarray(path.duration))) / dt) + 1
    T_start = jax.eval_shape(_pose, path, _zero(path))
    dtype = T_start.dtype
    if q0 is not None:
        q0 = _checks.joints(q0, "q0", dtype=dtype)
    else:
        branch = _checks.branch(branch)
    # The numbers as arrays of the path's dtype: a Python float, a NumPy scalar and an array
    # then run one compiled program (a Python float is weakly typed, and compiled one of its
    # own: 6-7 s).
    swivel, gain, eps0, w0 = (
        _checks.float_array(x, name, dtype)
        for x, name in ((swivel, "swivel"), (gain, "gain"), (eps0, "eps0"), (w0, "w0"))
    )
    if q0 is not None:  # (they only choose the default q0: calls that differ in them alone
        swivel = branch = None  # run one program)
    # A concrete robot is compiled in as constants, whether `track` is called as it is or
    # under an outer `jit` that closes over the robot: the same program either way (and XLA
    # folds the identity base and tool, unit signs and zero offsets away).
    concrete = _checks.is_concrete(robot)
    options = TrackOptions(dt, steps, null_space, integrator, method)
    inputs = (path, q0, swivel, branch, gain, eps0, w0)
    if not concrete:
        return _track_call(robot, None, inputs, options)
    constant = _Constant(robot)
    batch = _batch_shape(T_start.shape[:-2], q0, swivel, branch)
    # (The full-Jacobian baseline's batched 6x6 solves round differently in parts: not split.)
    if method == "decoupled" and _aligned(robot, path, batch) and _checks.is_concrete(inputs):
        k = parts(math.prod(batch), jax.tree.leaves((robot, inputs)))
        if k > 1 or math.prod(batch) <= BUCKETED:
            return _track_parts(constant, inputs, options, batch, k)
    return _track_call(None, constant, _started(constant, inputs), options)


def _started(constant: _Constant, inputs: tuple) -> tuple:
    """`inputs` with the default q0, the analytic IK of the path's first pose, computed (where
    all is concrete) in a program of its own (`_start`), and swivel and branch then None:
    `_track_call`'s program holds only the tracker (a one-path `track` compiles in 6-6.7 s
    rather than 9.6-9.8), the same whether q0 is given or not. Under an outer `jit`,
    `_track_call` computes it: the same numbers (`tests/test_sharding`)."""
    path, q0, swivel, branch, *gains = inputs
    if q0 is not None or not _checks.is_concrete(inputs):
        return inputs
    q0, status = _start(constant, path, swivel, branch)
    if np.any(np.asarray(status) & int(Status.INVALID_INPUT)):  # (swivel, branch are checked)
        try:
            _checks.pose_values(_pose(path, _zero(path)), "T")
        except ValueError as err:
            raise ValueError(f"{type(path).__name__}.pose(0), the start: {err}") from None
    return (path, q0, None, None, *gains)


@program(static_argnums=0)
def _start(constant: _Constant, path, swivel, branch) -> tuple[jax.Array, jax.Array]:
    """`_first_ik`'s q and status, the robot compiled in."""
    sol = _first_ik(constant.robot, path, swivel, branch)
    return sol.q, sol.status


def _first_ik(robot: Robot, path, swivel, branch):
    """`ik(robot, path.pose(0), swivel, branch)`: the default q0 of `track`."""
    return ik(robot, path.pose(_zero(path)), swivel, branch)


def _zero(path) -> jax.Array:
    """t = 0 in the path's dtype."""
    return jnp.asarray(0.0, jnp.result_type(*jax.tree.leaves(path)))


if track.__doc__:  # (None under python -OO)
    track.__doc__ = track.__doc__.format(
        integrators="; ".join(f'"{name}" ({i.summary})' for name, i in INTEGRATORS.items()),
        methods=" or ".join(f'"{name}" ({law.summary})' for name, law in METHODS.items()),
    )


def _batch_shape(path_batch: tuple, q0, swivel, branch) -> tuple:
    """The batch shape of a `track` call: the path's broadcast with q0's or swivel's and
    branch's."""
    starts = (q0.shape[:-1],) if q0 is not None else (jnp.shape(swivel), jnp.shape(branch))
    return jnp.broadcast_shapes(path_batch, *starts)


def _aligned(robot: Robot, path, batch: tuple) -> bool:
    """Whether a `track` call runs lane-aligned (`_batch`): a batch of `batchable` paths (the
    library's, or any following the path protocol) on one robot (a single path is tracked as
    it is, for latency)."""
    return batchable(path) and not batch_shape(robot) and batch != ()


def _padded(path, q0, swivel, branch, batch: tuple, m: int) -> tuple:
    """The path(s) and starts broadcast to `batch`, flattened and padded to `m` by repeating
    the last (`_batch.flatten_pad`); q0, swivel and branch without batch axes stay as they
    are (they broadcast), None as None."""
    pad = functools.partial(flatten_pad, batch=batch, m=m, keep_unbatched=True)
    q0, swivel, branch = (
        None if x is None else pad(x, core_ndim=c) for x, c in ((q0, 1), (swivel, 0), (branch, 0))
    )
    return pad_paths(path, batch, m), q0, swivel, branch


BUCKETED = 64
"""Parts of at most this many paths are padded to 16, 32 or 64 (`_batch.bucket_length`), so
that small batches share compiled programs (a `track` compiles for 4-25 s); larger parts only
to whole vector loops, where padding would cost time on every call."""


def _track_parts(constant, inputs, options, batch: tuple, k: int) -> TrackResult:
    """`_track_call` on the batch cut into `k` lane-aligned parts of the same length (the
    last padded by repeating the last path), run at once on the CPU cores (`_batch`) when
    `k > 1`; the same numbers as the whole batch in one call (padded inside it)."""
    path, q0, swivel, branch, gain, eps0, w0 = inputs
    rows = bucket_length(-(-math.prod(batch) // k), largest=BUCKETED)
    padded = (*_padded(path, q0, swivel, branch, batch, rows * k), gain, eps0, w0)
    path, q0, swivel, branch = _started(constant, padded)[:4]

    def part(i: int) -> tuple:
        start, stop = i * rows, (i + 1) * rows
        starts = [
            None if x is None else cut_rows(x, c, start, stop)
            for x, c in ((q0, 1), (swivel, 0), (branch, 0))
        ]
        return (None, constant, (cut_paths(path, start, stop), *starts, gain, eps0, w0), options)

    args = [part(i) for i in range(k)]
    if k == 1:
        return _join([_track_call(*args[0])], batch)
    key = (constant, options, signature(args[0][2]))
    return _join(map_parts(_track_call, args, key), batch)


@program(static_argnums=1)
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
        # Fresh arrays of the precision in force, compiled in as constants: JAX lowers a NumPy
        # constant it has seen before (a preset's) as it did then, in float32 after a switch of
        # `jax_enable_x64`, against the float64 the program now expects.
        dtype = jax.dtypes.canonicalize_dtype(np.float64)
        self.robot = robot = jax.tree.map(lambda x: np.array(x, dtype), robot)
        leaves = [np.asarray(x) for x in jax.tree.leaves(robot)]
        self._key = (robot.name, tuple((x.dtype.str, x.shape, x.tobytes()) for x in leaves))

    def __hash__(self) -> int:
        return hash(self._key)

    def program_key(self) -> tuple:
        """What the program of this robot depends on (for `_programs`): its numbers."""
        return self._key

    def __eq__(self, other) -> bool:
        return isinstance(other, _Constant) and self._key == other._key


@program(static_argnums=(1, 3))
def _track_call(robot, constant, inputs, options: TrackOptions):
    """The whole of `track` after its checks, one program: the plain call then compiles the
    same code as a call under an outer `jit` (`sharded`, `solve_in_chunks`). The barrier keeps
    XLA from folding the other numbers, which an outer `jit` may see as constants, into
    differently rounded code."""
    path, q0, swivel, branch, gain, eps0, w0 = jax.lax.optimization_barrier(inputs)
    if constant is not None:
        robot = constant.robot
    batch = _batch_shape(jax.eval_shape(_pose, path, _zero(path)).shape[:-2], q0, swivel, branch)
    # The library's paths run lane-aligned (`_batch`): each path's result is then bit for bit
    # the same in a batch of any length, which makes chunked and sharded runs exact. One path
    # is tracked as it is, for latency.
    aligned = _aligned(robot, path, batch)
    if aligned:  # (stored before the loop, not re-read through the padding at every step)
        m = aligned_length(math.prod(batch))
        path, q0, swivel, branch = _padded(path, q0, swivel, branch, batch, m)
        path, q0 = v.materialize(path), None if q0 is None else v.materialize(q0)
    if q0 is None:
        q0 = _first_ik(robot, path, swivel, branch).q
    q0 = jnp.broadcast_to(q0, ((m,) if aligned else batch) + (7,))
    keep = math.prod(batch) if aligned else None  # (the padding is not written out)
    result = _run(robot, path, q0, Gains(gain, eps0, w0), options, keep)
    if not aligned:
        return result
    return TrackResult(result.t, *(unflatten(x, batch) for x in result[1:]))


@functools.partial(jax.jit, static_argnames=("options", "keep"))
def _run(robot, path, q0, gains: Gains, options: TrackOptions, keep):
    """The scan of `options.method`'s step over the time steps, into a `TrackResult`."""
    dtype = q0.dtype
    robot = robot.astype(dtype)
    times = jnp.arange(options.steps, dtype=dtype) * options.dt
    law = METHODS[options.method]
    integrator = INTEGRATORS[options.integrator]
    step = law.make_step(robot, path, gains, options.null_space, integrator, options.dt)
    return TrackResult(*scan_steps(step, law.start(q0), times, q0, keep, robot.qd_max))
