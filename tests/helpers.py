"""Test helpers: random rotations, transforms, robots, configurations and joint paths; a user's
path class; a headless Chromium for the view."""

import dataclasses
import shutil
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

import cobot_ik as ck


def random_rotation(rng: np.random.Generator, shape=()) -> np.ndarray:
    """Uniformly random rotation matrices, `shape + (3, 3)`, from unit quaternions."""
    quat = rng.normal(size=(*shape, 4))
    w, x, y, z = np.moveaxis(quat / np.linalg.norm(quat, axis=-1, keepdims=True), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def random_transform(rng: np.random.Generator, scale: float = 0.2) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = random_rotation(rng)
    out[:3, 3] = rng.uniform(-scale, scale, 3)
    return out


def make_random_robot(seed: int = 7) -> ck.Robot:
    """Random positive link lengths, signs, offsets, base and tool (no limits)."""
    rng = np.random.default_rng(seed)
    d1, d3, d5, d7 = rng.uniform(0.05, 0.6, 4)
    return ck.Robot(
        d1=d1,
        d3=d3,
        d5=d5,
        d7=d7,
        sign=rng.choice([-1.0, 1.0], 7),
        offset=rng.uniform(-np.pi, np.pi, 7),
        base=random_transform(rng),
        tool=random_transform(rng),
        name="random",
    )


def random_q(robot: ck.Robot, n, seed: int = 0) -> np.ndarray:
    """Configurations drawn uniformly inside the joint limits, shape `(*n, 7)`."""
    rng = np.random.default_rng(seed)
    shape = (n,) if isinstance(n, int) else tuple(n)
    return rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (*shape, 7))


def spline_paths(
    robot: ck.Robot, count: int, samples: int, seed: int = 7
) -> tuple[np.ndarray, np.ndarray]:
    """`count` random C² paths through 8 waypoints inside `robot`'s limits (90% of each
    range), sampled `samples` times on s in [0, 1]: `(q (count, samples, 7), s (samples,))`.
    The paths of `retime`'s tests and of `benchmarks/retime.py`."""
    from scipy.interpolate import CubicSpline

    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(robot.q_min), np.asarray(robot.q_max)
    mid, half = (lo + hi) / 2, 0.45 * (hi - lo)
    s = np.linspace(0.0, 1.0, samples)
    knots = np.linspace(0.0, 1.0, 8)
    q = [CubicSpline(knots, mid + half * rng.uniform(-1, 1, (8, 7)))(s) for _ in range(count)]
    return np.array(q), s


def angle_error(a, b) -> np.ndarray:
    """|a - b| modulo 2π, elementwise."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    return np.abs((d + np.pi) % (2 * np.pi) - np.pi)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class UserLine:
    """A user's own path class, outside the package and from public names only: a straight
    line at a fixed orientation timed by eq. 20, following the path protocol (`pose`,
    `duration`, `core_ndims`; no `frame_rate`, so the tracker differentiates `pose`)."""

    p_start: jax.Array
    p_end: jax.Array
    euler: jax.Array
    duration: jax.Array
    core_ndims: ClassVar[dict[str, int]] = {"p_start": 1, "p_end": 1, "euler": 1, "duration": 0}

    def pose(self, t):
        s, _ = ck.motion_law(t, self.duration)
        p = self.p_start + s[..., None] * (self.p_end - self.p_start)
        rot = jnp.broadcast_to(ck.euler_zyz(self.euler), (*p.shape[:-1], 3, 3))
        top = jnp.concatenate([rot, p[..., :, None]], axis=-1)
        bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], p.dtype), (*p.shape[:-1], 1, 4))
        return jnp.concatenate([top, bottom], axis=-2)


def random_poses(robot: ck.Robot, n, seed: int = 0) -> jax.Array:
    """The poses `fk(robot, random_q(robot, n, seed))`, shape `(*n, 4, 4)`."""
    return ck.fk(robot, random_q(robot, n, seed=seed))


def reference_minimum(robot, T, objective, branch, n=3600, iterations=60):
    """Brute force: the best feasible point of an n-point grid, refined by golden section on
    the two neighbouring grid cells (infeasible points count as +inf)."""
    grid = ck.swivel_grid(robot, T, n, objective, branch=branch)
    values = np.where(np.asarray(grid.ok), np.asarray(grid.value), np.inf)
    k = np.argmin(values, axis=-1)
    best = np.take_along_axis(values, k[..., None], -1)[..., 0]
    ring = np.asarray(grid.swivel)

    def f(theta):
        sol = ck.ik(robot, T, jnp.asarray(theta), branch)
        return np.where(np.asarray(sol.ok), np.asarray(objective(robot, sol.q)), np.inf)

    step = 2 * np.pi / n
    a, b = ring[k] - step, ring[k] + step
    ratio = (np.sqrt(5) - 1) / 2
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        left = fc < fd
        a, b = np.where(left, a, c), np.where(left, d, b)
        c, d = b - ratio * (b - a), a + ratio * (b - a)
        fc, fd = f(c), f(d)
    return np.minimum(best, np.minimum(fc, fd)), np.asarray(grid.ok).any(-1)


def headless_chromium(width: int = 1000, height: int = 800):
    """A Selenium driver of Debian's `chromium` (and `chromedriver`), headless, with software
    WebGL (SwiftShader) for the view's scene; None where either is not installed."""
    binary, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if binary is None or driver is None:
        return None
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for flag in (
        "--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader", "--disable-dev-shm-usage", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        f"--window-size={width},{height}",
    ):  # fmt: skip
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(driver), options=options)
