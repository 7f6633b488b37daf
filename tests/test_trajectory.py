"""Motion law (eq. 20), ZYZ Euler angles, rotation error, and the path pytrees."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cobot_ik.rotations import euler_zyz, rotation_error
from cobot_ik.trajectory import ArcPath, LinePath, motion_law

from helpers import random_rotation


def rot(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    if axis == "z":
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # y


def test_motion_law_ends_and_derivative():
    tf = 2.5
    s, ds = motion_law(np.array([0.0, tf, -1.0, tf + 1]), tf, 0.3, 1.7)
    np.testing.assert_allclose(s, [0.3, 1.7, 0.3, 1.7], atol=1e-15)
    np.testing.assert_allclose(ds, 0.0, atol=1e-15)
    t = np.linspace(0.01, tf - 0.01, 50)
    s, ds = motion_law(t, tf, 0.3, 1.7)
    want = 0.3 + 1.4 / np.pi * (np.pi * t / tf - 0.5 * np.sin(2 * np.pi * t / tf))  # eq. 20
    np.testing.assert_allclose(s, want, atol=1e-14)
    h = 1e-6
    fd = (motion_law(t + h, tf, 0.3, 1.7)[0] - motion_law(t - h, tf, 0.3, 1.7)[0]) / (2 * h)
    np.testing.assert_allclose(ds, fd, atol=1e-8)
    _, jvp = jax.jvp(lambda t: motion_law(t, tf, 0.3, 1.7)[0], (jnp.asarray(t),), (jnp.ones(50),))
    np.testing.assert_allclose(jvp, ds, atol=1e-13)


def test_euler_zyz_is_rz_ry_rz():
    rng = np.random.default_rng(0)
    phi = rng.uniform(-4, 4, (20, 3))
    got = np.asarray(euler_zyz(phi))
    for p, R in zip(phi, got, strict=True):
        np.testing.assert_allclose(R, rot("z", p[0]) @ rot("y", p[1]) @ rot("z", p[2]), atol=1e-15)


def test_rotation_error_is_the_geodesic_angle():
    rng = np.random.default_rng(1)
    R = random_rotation(rng, (100,))
    axis = rng.normal(size=(100, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.concatenate([rng.uniform(0, np.pi, 97), [1e-9, np.pi - 1e-9, 0.0]])
    K = np.cross(np.eye(3)[None], axis[:, None, :])  # K[i] @ x = axis[i] × x, up to sign
    K = (
        -np.swapaxes(K, -1, -2)
        if np.allclose(K[0] @ [1, 0, 0], np.cross(axis[0], [1, 0, 0]))
        else K
    )
    K = np.stack([[[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]] for a in axis])
    E = np.eye(3) + np.sin(angle)[:, None, None] * K + (1 - np.cos(angle))[:, None, None] * K @ K
    np.testing.assert_allclose(rotation_error(R, R @ E), angle, atol=1e-13)
    np.testing.assert_allclose(rotation_error(R @ E, R), angle, atol=1e-13)
    grad = jax.grad(lambda r: rotation_error(jnp.asarray(R[0]), r))(jnp.asarray(R[0]))
    assert np.all(np.isfinite(grad))


@pytest.fixture
def line():
    return LinePath(
        jnp.array([0.4, -0.2, 0.3]),
        jnp.array([0.3, 0.25, 0.45]),
        jnp.array([0.1, 0.2, 0.3]),
        jnp.array([0.5, -0.4, 1.3]),
        jnp.asarray(2.0),
    )


def test_line_path_ends_and_interpolation(line):
    np.testing.assert_allclose(line.pose(0.0)[:3, 3], line.p_start, atol=1e-15)
    np.testing.assert_allclose(line.pose(2.0)[:3, 3], line.p_end, atol=1e-15)
    np.testing.assert_allclose(line.pose(0.0)[:3, :3], euler_zyz(line.euler_start), atol=1e-15)
    np.testing.assert_allclose(line.pose(2.0)[:3, :3], euler_zyz(line.euler_end), atol=1e-15)
    mid = line.pose(1.0)  # s(t_f / 2) = 1/2
    np.testing.assert_allclose(mid[:3, 3], 0.5 * (line.p_start + line.p_end), atol=1e-15)
    np.testing.assert_allclose(mid[3], [0, 0, 0, 1])


def test_paths_batch_through_their_fields(line):
    batch = jax.tree.map(lambda x: jnp.stack([x, x + 0.1, x - 0.1]), line)
    poses = batch.pose(0.7)
    assert poses.shape == (3, 4, 4)
    for i in range(3):
        one = jax.tree.map(lambda x, i=i: x[i], batch)
        np.testing.assert_allclose(poses[i], one.pose(0.7), atol=1e-15)
    assert jax.vmap(line.pose)(jnp.linspace(0, 2, 5)).shape == (5, 4, 4)


def test_arc_path_runs_on_the_circle_through_the_three_points():
    a, b, c = np.array([0.3, -0.2, 0.3]), np.array([0.45, 0.0, 0.35]), np.array([0.3, 0.25, 0.4])
    path = ArcPath(a, b, c, np.zeros(3), np.array([0.2, 0.3, 0.4]), np.asarray(3.0))
    center, radius, _, _, sweep = path.circle()
    for p in (a, b, c):
        assert np.linalg.norm(p - center) == pytest.approx(float(radius), abs=1e-14)
    positions = np.asarray(jax.jit(jax.vmap(path.pose))(jnp.linspace(0, 3, 3001)))[:, :3, 3]
    np.testing.assert_allclose(positions[0], a, atol=1e-15)
    np.testing.assert_allclose(positions[-1], c, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(positions - center, axis=1), radius, atol=1e-14)
    assert np.min(np.linalg.norm(positions - b, axis=1)) < 2e-4  # passes through the via point
    assert 0 < float(sweep) < 2 * np.pi


def test_sampled_path_interpolates_smoothly(line):
    from cobot_ik.trajectory import SampledPath

    times = jnp.linspace(0.0, 2.0, 41)
    poses = jax.vmap(line.pose)(times)
    path = SampledPath.from_poses(times, poses)
    assert float(path.duration) == 2.0
    np.testing.assert_allclose(jax.vmap(path.pose)(times), poses, atol=1e-14)  # through samples
    fine = jnp.linspace(0.0, 2.0, 2001)
    got, want = jax.vmap(path.pose)(fine), jax.vmap(line.pose)(fine)
    assert float(jnp.abs(got[:, :3, 3] - want[:, :3, 3]).max()) < 1e-6
    assert float(rotation_error(got[:, :3, :3], want[:, :3, :3]).max()) < 1e-5
    # C1 at a knot: the velocity just before and just after agree.
    velocity = lambda t: jax.jvp(path.pose, (t,), (jnp.ones_like(t),))[1]  # noqa: E731
    knot = times[20]
    np.testing.assert_allclose(velocity(knot - 1e-9), velocity(knot + 1e-9), atol=1e-6)
    # A batch of sampled paths is a sampled path with batched fields.
    batch = SampledPath.from_poses(jnp.stack([times, times]), jnp.stack([poses, poses]))
    np.testing.assert_allclose(batch.pose(0.77)[1], path.pose(0.77), atol=1e-15)
    with pytest.raises(ValueError, match="times"):
        SampledPath.from_poses(times[::-1], poses)
    with pytest.raises(ValueError, match="poses"):
        SampledPath.from_poses(times, poses[:-1])


@pytest.mark.parametrize("kind", ["line", "arc", "sampled"])
def test_frame_rate_is_the_time_derivative_of_the_pose(line, kind):
    # The closed forms of `frame_rate` (line, arc) and the autodiff fallback (sampled) against
    # central differences of `pose`, along the path and at the ends (where the rate is 0),
    # for a batch of paths; `frame` equals `pose`.
    from cobot_ik.trajectory import SampledPath

    if kind == "arc":
        path = ArcPath(
            jnp.array([0.3, -0.2, 0.3]),
            jnp.array([0.45, 0.0, 0.35]),
            jnp.array([0.3, 0.25, 0.4]),
            jnp.array([0.1, -0.7, 0.2]),
            jnp.array([0.9, 0.3, -1.1]),
            jnp.asarray(2.0),
        )
    elif kind == "sampled":  # a batch of two, built from samples (knots every 0.05 s)
        times = jnp.linspace(0.0, 2.0, 41)
        poses = jax.vmap(line.pose)(times)
        moved = poses.at[:, :3, 3].add(0.05)
        path = SampledPath.from_poses(jnp.stack([times, times]), jnp.stack([poses, moved]))
    else:
        path = line
    if kind != "sampled":
        batch = jax.tree.map(lambda x: jnp.stack([x, x + 0.05]), path)
        batch = batch.replace(duration=jnp.stack([path.duration, path.duration]))
    else:
        batch = path
    t = jnp.array([0.0, 0.37, 1.01, 1.61, 2.0])[:, None]  # (5, 1) against a batch of 2

    (rot, p), (rot_dot, p_dot) = jax.jit(batch.frame_rate)(t)
    matrix = lambda frame: jnp.stack([jnp.stack(c, -1) for c in frame], -1)  # noqa: E731
    T = batch.pose(t)
    np.testing.assert_allclose(matrix(rot), T[..., :3, :3], atol=1e-15)
    np.testing.assert_allclose(jnp.stack(p, -1), T[..., :3, 3], atol=1e-15)
    h = 1e-6
    inside = jnp.clip(t, h, 2.0 - h)  # one-sided at the ends would see the hold
    dT = (batch.pose(inside + h) - batch.pose(inside - h)) / (2 * h)
    (_, _), (rot_in, p_in) = batch.frame_rate(inside)
    np.testing.assert_allclose(matrix(rot_in), dT[..., :3, :3], atol=1e-8)
    np.testing.assert_allclose(jnp.stack(p_in, -1), dT[..., :3, 3], atol=1e-8)
    if kind != "sampled":  # eq. 20 starts and ends at rest
        for k in (0, -1):
            assert float(jnp.abs(matrix(rot_dot)[k]).max()) == 0.0
            assert float(jnp.abs(jnp.stack(p_dot, -1)[k]).max()) == 0.0


Z = np.zeros(3)
SHAPE = r"LinePath.p_start must have shape \(\.\.\., 3\)"


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: LinePath(Z, Z + 0.1, Z, Z, 0.0), r"LinePath.duration must be positive"),
        (
            lambda: LinePath(np.zeros(2), Z, Z, Z, 1.0),
            r"LinePath.p_start must have shape \(\.\.\., 3\)",
        ),
        (
            lambda: LinePath(np.zeros(5), Z, Z, Z, 1.0),
            r"LinePath.p_start must have shape \(\.\.\., 3\)",
        ),
        (lambda: LinePath(Z, Z, Z * np.nan, Z, 1.0), r"LinePath.euler_start must be finite"),
        (lambda: ArcPath(Z, Z + 0.1, [0.2, 0.0, 0.1], Z, Z, -1.0), r"ArcPath.duration must be"),
        (lambda: ArcPath(Z, Z, Z, Z, np.zeros((2, 4)), 1.0), r"ArcPath.euler_end must have shape"),
    ],
)
def test_paths_refuse_bad_numbers_and_shapes_when_made(make, message):
    with pytest.raises(ValueError, match=message) as err:
        make()
    assert "\n" not in str(err.value)


def test_paths_take_lists_and_are_rebuilt_by_jax_unchecked():
    listed = LinePath([0.4, -0.2, 0.3], [0.3, 0.25, 0.45], [0, 0, 0], [0, 0, 1.0], 2)
    arrays = LinePath(*(np.asarray(x, float) for x in ([0.4, -0.2, 0.3], [0.3, 0.25, 0.45])),
                      Z, np.array([0, 0, 1.0]), 2)  # fmt: skip
    np.testing.assert_array_equal(listed.pose(0.7), arrays.pose(0.7))
    # under jit and vmap the fields are tracers: the values are not checked there
    poses = jax.vmap(lambda d: arrays.replace(duration=d).pose(0.5))(jnp.array([1.0, 2.0]))
    np.testing.assert_allclose(poses[1], arrays.replace(duration=2.0).pose(0.5), atol=1e-15)
    assert np.all(np.isfinite(jax.jit(lambda p: p.pose(0.3))(arrays)))
