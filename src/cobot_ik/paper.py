"""The paper's numerical experiments (section 3) as ready objects.

    exp = cobot_ik.paper.rectilinear()
    result = exp.run()            # TrackResult; exp.robot, exp.path, exp.dt, ... are documented

The paper gives the end points (r_A, r_B), the orientations (ZYZ Euler angles φ_i and
φ_f = φ_i + Δφ) and the motion law (eq. 20), but not the duration, the step, the gains, the
initial swivel angle or the curvilinear path's shape. The choices made here:

- duration t_f = 3 s (Fig. 6 crosses the shoulder singularity at t = 1.5 s, half-way);
- step dt = 1 ms; K = 400 1/s; ε0 = 1e-3 m², w0 = 5e-3 m³ (the tracker's defaults);
- initial configuration: the analytic IK of the first pose at swivel angle 0, branch 0;
- curvilinear: the circular arc from r_A to r_B through the midpoint of r_A r_B pushed out by
  0.2 (d3 + d5) along x0;
- through the shoulder: a straight line of the wrist centre through the z0 axis, from
  (-0.3, -0.2, d1 + 0.3) to (0.3, 0.2, d1 + 0.3) m, with the orientation held at φ_i, so that
  x5 = y5 = 0 at t = 1.5 s.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .arm.robot import PAPER_ARM, Robot
from .arm.rotations import euler_zyz
from .paths.tracking import DEFAULT_EPS0, DEFAULT_GAIN, DEFAULT_W0, TrackResult, track
from .paths.trajectory import ArcPath, LinePath

__all__ = ["DURATION", "Experiment", "curvilinear", "rectilinear", "through_shoulder"]

DURATION = 3.0
"""t_f of eq. 20 for the three experiments, s."""
PHI_START = np.full(3, np.pi / 3)
"""φ_i, ZYZ Euler angles at the start, rad."""
PHI_DELTA = np.array([5, 10, 20]) * np.pi / 18
"""Δφ, so that φ_f = φ_i + Δφ, rad."""
PAPER_POSITION_ERROR = 2.5e-6
"""The bound on the position errors reported in the paper (Figs. 4e, 5), m."""


@dataclasses.dataclass(frozen=True)
class Experiment:
    """A path to track with the paper's method and the settings used for it."""

    name: str
    robot: Robot
    path: LinePath | ArcPath
    dt: float = 1e-3
    gain: float = DEFAULT_GAIN
    eps0: float = DEFAULT_EPS0
    w0: float = DEFAULT_W0
    swivel: float = 0.0

    def perturbed(self, n: int, metres: float = 0.01, radians: float = 0.05, seed: int = 0):
        """This experiment on a batch of `n` paths: entry 0 is the nominal path, the others
        have every point moved by up to `metres` and every Euler angle by up to `radians`
        (uniformly, per coordinate)."""
        rng = np.random.default_rng(seed)

        def move(name, value):
            scale = radians if name.startswith("euler") else metres
            if name == "duration":
                return np.full(n, float(value))
            noise = rng.uniform(-scale, scale, (n, *np.shape(value)))
            noise[0] = 0.0
            return np.asarray(value) + noise

        fields = {
            f.name: move(f.name, getattr(self.path, f.name)) for f in dataclasses.fields(self.path)
        }
        return dataclasses.replace(self, path=self.path.replace(**fields))

    def run(self, **overrides) -> TrackResult:
        """`track` with this experiment's settings; keywords override them (e.g. `dt=`)."""
        settings = dict(dt=self.dt, gain=self.gain, eps0=self.eps0, w0=self.w0, swivel=self.swivel)
        settings.update(overrides)
        return track(self.robot, self.path, **settings)


def end_points(robot: Robot = PAPER_ARM) -> tuple[np.ndarray, np.ndarray]:
    """r_A and r_B of section 3, m."""
    d1, d3, d5, d7 = (float(getattr(robot, k)) for k in ("d1", "d3", "d5", "d7"))
    r_a = np.array([0.5 * (d3 + d5 + d7), -0.4 * (d3 + d5), d1 + 0.0 * d3])
    r_b = np.array([0.5 * (d3 + d5 + d7), 0.4 * (d3 + d5), d1 + 0.6 * d3])
    return r_a, r_b


def rectilinear(robot: Robot = PAPER_ARM) -> Experiment:
    """The straight line from r_A to r_B (Fig. 4)."""
    r_a, r_b = end_points(robot)
    path = LinePath(r_a, r_b, PHI_START, PHI_START + PHI_DELTA, np.asarray(DURATION))
    return Experiment("rectilinear", robot, path)


def curvilinear(robot: Robot = PAPER_ARM) -> Experiment:
    """A circular arc from r_A to r_B (Fig. 5); the via point is this module's choice."""
    r_a, r_b = end_points(robot)
    via = 0.5 * (r_a + r_b) + np.array([0.2 * float(robot.d3 + robot.d5), 0.0, 0.0])
    path = ArcPath(r_a, via, r_b, PHI_START, PHI_START + PHI_DELTA, np.asarray(DURATION))
    return Experiment("curvilinear", robot, path)


def through_shoulder(robot: Robot = PAPER_ARM) -> Experiment:
    """A path whose wrist centre crosses the z0 axis at t = 1.5 s (Fig. 6)."""
    d1, d7 = float(robot.d1), float(robot.d7)
    approach = np.asarray(euler_zyz(PHI_START))[:, 2] * d7  # flange = wrist centre + d7 z7
    start = np.array([-0.3, -0.2, d1 + 0.3]) + approach
    end = np.array([0.3, 0.2, d1 + 0.3]) + approach
    path = LinePath(start, end, PHI_START, PHI_START, np.asarray(DURATION))
    return Experiment("through_shoulder", robot, path)
