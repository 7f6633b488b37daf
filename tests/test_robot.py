"""The Robot pytree, its validation, and the presets' joint conventions."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import cobot_ik as ck
from cobot_ik.command import _robot_file
from cobot_ik.command._io import InputError
from cobot_ik.robot import ARRAY_FIELDS

from helpers import make_random_robot, random_q, random_transform


def standard_dh_fk(q, d, alpha) -> np.ndarray:
    """FK of a standard DH table with a = 0 (eq. 1), written independently of the package."""
    T = np.eye(4)
    for qi, di, ai in zip(q, d, alpha, strict=True):
        c, s, ca, sa = np.cos(qi), np.sin(qi), np.cos(ai), np.sin(ai)
        T = T @ np.array(
            [[c, -s * ca, s * sa, 0], [s, c * ca, -c * sa, 0], [0, sa, ca, di], [0, 0, 0, 1]]
        )
    return T


IIWA_ALPHA = np.array([-1, 1, 1, -1, -1, 1, 0]) * np.pi / 2
IIWA_LENGTHS = {"iiwa7": (0.340, 0.400, 0.400, 0.126), "iiwa14": (0.360, 0.420, 0.400, 0.126)}


@pytest.mark.parametrize("preset", [ck.IIWA7, ck.IIWA14], ids=["iiwa7", "iiwa14"])
def test_iiwa_matches_published_dh_table(preset):
    d_bs, d_se, d_ew, d_wf = IIWA_LENGTHS[preset.name]
    d = (d_bs, 0, d_se, 0, d_ew, 0, d_wf)
    q = random_q(preset, 200, seed=3)
    got = np.asarray(ck.fk(preset, q))
    want = np.stack([standard_dh_fk(qi, d, IIWA_ALPHA) for qi in q])
    np.testing.assert_allclose(got, want, atol=1e-14)


@pytest.mark.parametrize("preset", [ck.IIWA7, ck.IIWA14], ids=["iiwa7", "iiwa14"])
def test_iiwa_stands_straight_up_at_zero(preset):
    T = np.asarray(ck.fk(preset, np.zeros(7)))
    height = preset.d1 + preset.d3 + preset.d5 + preset.d7
    np.testing.assert_allclose(T[:3, 3], [0, 0, height], atol=1e-15)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-15)


def test_iiwa_manufacturer_limits():
    deg = np.array([170, 120, 170, 120, 170, 120, 175])
    for preset in (ck.IIWA7, ck.IIWA14):
        np.testing.assert_allclose(np.degrees(preset.q_max), deg)
        np.testing.assert_allclose(np.degrees(preset.q_min), -deg)


def test_iiwa_velocity_limits_from_the_data_sheet():
    deg_s = {
        "iiwa7": [98, 98, 100, 130, 140, 180, 180],
        "iiwa14": [85, 85, 100, 75, 130, 135, 135],
    }
    for preset in (ck.IIWA7, ck.IIWA14):
        assert np.asarray(preset.qd_max).dtype == np.float64
        np.testing.assert_allclose(np.degrees(preset.qd_max), deg_s[preset.name], rtol=1e-15)


def test_paper_arm_is_table_1():
    r = ck.PAPER_ARM
    assert (float(r.d1), float(r.d3), float(r.d5), float(r.d7)) == (0.28, 0.33, 0.32, 0.10)
    np.testing.assert_array_equal(r.q_max, np.full(7, np.pi))
    np.testing.assert_array_equal(r.q_min, np.full(7, -np.pi))
    np.testing.assert_array_equal(r.qd_max, np.full(7, np.inf))  # (no velocity limits)


def test_acceleration_limits_default_to_none_and_the_presets_have_none():
    # (KUKA publishes no joint acceleration limits for the LBR iiwa)
    for robot in (ck.Robot(d1=0.3, d3=0.4, d5=0.4, d7=0.1), ck.PAPER_ARM, ck.IIWA7, ck.IIWA14):
        assert np.asarray(robot.qdd_max).dtype == np.float64
        np.testing.assert_array_equal(robot.qdd_max, np.full(7, np.inf))


def test_acceleration_limits_may_be_inf_and_survive_conversions():
    limits = np.array([10.0, np.inf, 5.0, 7.5, np.inf, 20.0, 1e-3])
    r = ck.IIWA14.replace(qdd_max=limits)
    np.testing.assert_array_equal(r.qdd_max, limits)
    assert not r.qdd_max.flags.writeable
    for field in ARRAY_FIELDS:  # (the other fields are the preset's)
        if field != "qdd_max":
            np.testing.assert_array_equal(getattr(r, field), getattr(ck.IIWA14, field))
    for dtype in (jnp.float32, jnp.float64):
        np.testing.assert_array_equal(r.astype(dtype).qdd_max, limits.astype(dtype))
    robots = r.replace(qdd_max=np.full((3, 7), 2.0))  # (a batch of robots)
    assert robots.qdd_max.shape == (3, 7)
    np.testing.assert_array_equal(robots.replace(qdd_max=np.inf * np.ones(7)).qdd_max, np.inf)


def test_velocity_limits_may_be_inf_and_survive_conversions():
    r = ck.PAPER_ARM.replace(qd_max=np.array([1.0, 2.0, np.inf, 3.0, np.inf, 4.0, 5.0]))
    assert np.isinf(r.qd_max[2]) and float(r.qd_max[0]) == 1.0
    for dtype in (jnp.float32, jnp.float64):
        np.testing.assert_array_equal(r.astype(dtype).qd_max, r.qd_max)
    robots = r.replace(qd_max=np.full((3, 7), 2.0))  # (a batch of robots)
    assert robots.qd_max.shape == (3, 7)


def test_presets_keep_float64_precision():
    assert np.asarray(ck.IIWA14.q_max).dtype == np.float64
    assert np.asarray(ck.PAPER_ARM.d3).dtype == np.float64


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"d3": 0.0}, "d3"),
        ({"d5": -0.1}, "d5"),
        ({"d1": np.nan}, "d1"),
        ({"d3": 1e-300}, "d3"),  # too small for the closed form's squares (NaN joint angles)
        ({"d7": 1e-7}, "d7"),
        ({"d5": 1e30}, "d5"),
        ({"q_min": np.full(7, 1.0), "q_max": np.zeros(7)}, "q_min"),
        ({"q_min": np.zeros(6)}, "q_min"),
        ({"sign": np.full(7, 2.0)}, "sign"),
        ({"offset": np.full(7, np.inf)}, "offset"),
        ({"base": np.diag([1.0, 1.0, -1.0, 1.0])}, "base"),
        ({"tool": 2 * np.eye(4)}, "tool"),
        ({"tool": np.eye(3)}, "tool"),
        ({"qd_max": np.zeros(7)}, "qd_max"),
        ({"qd_max": np.full(7, -1.0)}, "qd_max"),
        ({"qd_max": np.full(7, np.nan)}, "qd_max"),
        ({"qd_max": np.ones(6)}, "qd_max"),
        ({"qdd_max": np.zeros(7)}, "qdd_max"),
        ({"qdd_max": np.array([1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0])}, "qdd_max"),
        ({"qdd_max": np.full(7, -np.inf)}, "qdd_max"),
        ({"qdd_max": np.array([1.0, 1.0, np.nan, 1.0, 1.0, 1.0, 1.0])}, "qdd_max"),
        ({"qdd_max": np.ones(6)}, "qdd_max"),
        ({"qdd_max": 1.0}, "qdd_max"),
        ({"qdd_max": np.ones((7, 1))}, "qdd_max"),
    ],
)
def test_bad_robot_raises_naming_the_field(changes, field):
    with pytest.raises(ValueError, match=field) as err:
        ck.PAPER_ARM.replace(**changes)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("length", [ck.robot.LENGTHS[0], 1e-3, ck.robot.LENGTHS[1]])
def test_ik_and_solve_are_finite_for_the_smallest_and_largest_arms(length, dtype):
    robot = ck.IIWA14.replace(d1=length, d3=length, d5=length, d7=length)
    q = np.array([0.3, 0.8, -0.4, -1.2, 0.5, 0.9, -0.2], dtype)
    T = np.asarray(ck.fk(robot, q))
    for pose in (T, np.eye(4, dtype=dtype)):  # reachable; out of reach (or singular)
        for sol in (ck.ik(robot, pose, 0.3), ck.solve(robot, pose)):
            assert np.all(np.isfinite(np.asarray(sol.q)))
    reached = ck.fk(robot, ck.solve(robot, T).q)
    scale = np.finfo(dtype).eps ** 0.5 if dtype == np.float32 else 1e-9
    np.testing.assert_allclose(reached[:3, 3] / length, T[:3, 3] / length, atol=scale)


def test_a_robots_numbers_are_its_own_and_read_only():
    """`fk` and the solvers keep a device copy of a robot's numbers: the robot copies them on
    construction, and they cannot be changed in place (only by `replace`)."""
    q_max = np.full(7, 2.0)
    robot = ck.PAPER_ARM.replace(q_max=q_max)
    q = np.full(7, 0.3)
    before = np.asarray(ck.fk(robot, q))
    q_max[0] = 1.0  # (the caller's array: not the robot's)
    assert robot.q_max[0] == 2.0
    with pytest.raises(ValueError, match="read-only"):
        robot.q_max[0] = 1.0
    longer = robot.replace(d3=0.5)
    assert not np.allclose(np.asarray(ck.fk(longer, q)), before)
    np.testing.assert_array_equal(np.asarray(ck.fk(robot, q)), before)


def test_robot_is_a_pytree_and_batches():
    leaves, treedef = jax.tree.flatten(ck.IIWA14)
    assert len(leaves) == 12
    keys = [path[0].name for path, _ in jax.tree_util.tree_flatten_with_path(ck.IIWA14)[0]]
    assert keys == list(ARRAY_FIELDS) and keys[-2:] == ["qd_max", "qdd_max"]
    rebuilt = jax.tree.unflatten(treedef, leaves)
    assert rebuilt.name == "iiwa14"
    # A batch of three robots of different lengths, vmapped through fk.
    lengths = np.array([0.3, 0.4, 0.5])
    robots = jax.tree.map(lambda x: np.stack([x] * 3), ck.PAPER_ARM).replace(d3=lengths)
    q = random_q(ck.PAPER_ARM, 3)
    batched = jax.vmap(ck.fk)(robots, jnp.asarray(q))
    for i, d3 in enumerate(lengths):
        np.testing.assert_allclose(batched[i], ck.fk(ck.PAPER_ARM.replace(d3=d3), q[i]), atol=1e-15)


def test_robot_works_under_jit_and_grad():
    def reach_height(d3):
        robot = ck.PAPER_ARM.replace(d3=d3)
        return ck.fk(robot, jnp.zeros(7))[2, 3]

    # Hanging straight down at q = 0 in the paper's convention: z = d1 - d3 - d5 - d7.
    assert jax.jit(jax.grad(reach_height))(0.33) == pytest.approx(-1.0)


def _central_difference(fn, robot, field, h=1e-6):
    """d fn(robot) / d robot.<field> (a scalar field) by central differences."""
    x = float(getattr(robot, field))
    up, down = robot.replace(**{field: x + h}), robot.replace(**{field: x - h})
    return (float(fn(up)) - float(fn(down))) / (2 * h)


def _track_loss(res):
    return jnp.sum(jnp.sin(res.q[-1])) + jnp.sum(res.speed_ratio)


def test_gradients_with_respect_to_the_robot_match_finite_differences():
    # jax.grad with respect to a Robot gives a Robot of derivatives (its cotangent is not
    # checked as a robot: d1 = 0 there is no link length): fk, ik, solve and track. The iiwa 14
    # with the velocity limits of joints 2, 4 and 6 removed (inf): their derivatives are 0.
    unlimited = np.arange(7) % 2 == 1
    robot = ck.IIWA14.replace(qd_max=np.where(unlimited, np.inf, ck.IIWA14.qd_max))
    q = random_q(robot, 2, seed=40)
    T = np.asarray(ck.fk(robot, q))
    path = ck.paper.curvilinear(robot).path
    calls = {
        "fk": lambda r: jnp.sum(jnp.sin(ck.fk(r, q))),
        "ik": lambda r: jnp.sum(jnp.sin(ck.ik(r, T, 0.3, 1).q)),
        "solve": lambda r: jnp.sum(jnp.sin(ck.solve(r, T).q)),
        "track": lambda r: _track_loss(ck.track(r, path, steps=51)),
    }
    # track's value and gradient as one jitted program, which gives the differences too:
    # `track` compiles a concrete robot in as constants, so each shifted robot would compile it
    # anew, and a jitted forward pass beside the gradient would be another compilation.
    track_value_and_grad = jax.jit(jax.value_and_grad(calls["track"]))
    track_value = lambda r: track_value_and_grad(r)[0]  # noqa: E731
    grads = {}
    for name, fn in calls.items():
        if name == "track":
            g = grads[name] = track_value_and_grad(robot)[1]
        else:
            g = grads[name] = jax.grad(fn)(robot)
        traced = track_value if name == "track" else fn
        assert isinstance(g, ck.Robot) and g.name == robot.name
        assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(g)), name
        if name != "track":  # (the joint angles do not depend on the velocity limits)
            np.testing.assert_array_equal(g.qd_max, 0.0)
        for field in ("d3", "d5") if name in ("solve", "track") else ("d1", "d3", "d5", "d7"):
            fd = _central_difference(traced, robot, field)
            assert float(getattr(g, field)) == pytest.approx(fd, rel=1e-5, abs=1e-7), (name, field)
    # and the tool: the flange offset along z moves every pose by the same amount
    g = jax.grad(calls["fk"])(robot)
    tool = np.asarray(robot.tool)
    h = 1e-6
    shifted = [
        robot.replace(tool=tool + s * h * np.eye(4)[2][:, None] * np.eye(4)[3]) for s in (1, -1)
    ]
    fd = (float(calls["fk"](shifted[0])) - float(calls["fk"](shifted[1]))) / (2 * h)
    assert float(np.asarray(g.tool)[2, 3]) == pytest.approx(fd, rel=1e-6)
    # and the velocity limits, through track's speed ratio: joint 7 turns fastest for its
    # limit at every step but the first (at rest); the unlimited joints' derivatives are 0.
    g = np.asarray(grads["track"].qd_max)
    np.testing.assert_array_equal(g[unlimited], 0.0)
    assert np.abs(g[:6]).max() < 1e-9
    h = 1e-6 * float(robot.qd_max[6])
    shifted = [robot.replace(qd_max=robot.qd_max + s * h * np.eye(7)[6]) for s in (1, -1)]
    fd = (float(track_value(shifted[0])) - float(track_value(shifted[1]))) / (2 * h)
    assert float(g[6]) < 0 and float(g[6]) == pytest.approx(fd, rel=1e-5)


# --- robot files --------------------------------------------------------------------------------


def _toml(value) -> str:
    if np.ndim(value) == 0:
        x = float(value)
        return ("inf" if x > 0 else "-inf") if math.isinf(x) else repr(x)
    return "[" + ", ".join(_toml(v) for v in value) + "]"


def _robot_file_text(robot: ck.Robot, kind: str) -> str:
    """Every field of `robot` as a TOML or JSON robot file (inf: TOML's inf, JSON's Infinity as
    Python's json writes it)."""
    fields = {f: np.asarray(getattr(robot, f)).tolist() for f in ARRAY_FIELDS}
    if kind == "json":
        return json.dumps({"name": robot.name, **fields})
    return f"name = {json.dumps(robot.name)}\n" + "".join(
        f"{k} = {_toml(np.asarray(v))}\n" for k, v in fields.items()
    )


def _random_limited_robots():
    rng = np.random.default_rng(8)
    for seed in range(3):
        limits = rng.uniform(0.5, 3.0, 7)
        yield make_random_robot(seed).replace(
            base=random_transform(rng, 1.0),
            q_min=-limits,
            q_max=limits,
            qd_max=np.where(rng.random(7) < 0.3, np.inf, rng.uniform(0.5, 3.0, 7)),
            qdd_max=np.where(rng.random(7) < 0.3, np.inf, rng.uniform(1.0, 30.0, 7)),
            name=f"arm{seed}",
        )
    yield ck.IIWA14.replace(qdd_max=np.full(7, np.inf))


@pytest.mark.parametrize("kind", ["toml", "json"])
def test_robot_files_round_trip_with_acceleration_limits(kind, tmp_path):
    """A robot written as a TOML or JSON file with every field reads back bit for bit, its
    velocity and acceleration limits (inf among them) included; without qdd_max: inf."""
    for i, robot in enumerate(_random_limited_robots()):
        path = tmp_path / f"robot{i}.{kind}"
        path.write_text(_robot_file_text(robot, kind))
        back = _robot_file.load_robot(str(path))
        assert back.name == robot.name
        for field in ARRAY_FIELDS:
            np.testing.assert_array_equal(getattr(back, field), getattr(robot, field), field)
        if kind == "toml":
            lines = path.read_text().splitlines()
            path.write_text("\n".join(x for x in lines if not x.startswith("qdd_max")))
            np.testing.assert_array_equal(_robot_file.load_robot(str(path)).qdd_max, np.inf)


@pytest.mark.parametrize(
    "value",
    ["[1, 1, 1, 1, 1, 1, 0]", "[1, 1, 1, -2, 1, 1, 1]", "[1, 1, nan, 1, 1, 1, 1]",
     "[1, 1, 1, 1, 1, 1]", "5.0", '[1, 1, 1, 1, 1, 1, "1"]', "[1, 1, 1, 1, 1, 1, true]"],
)  # fmt: skip
def test_a_robot_files_bad_acceleration_limits_are_refused_naming_them(value, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(f"d1 = 0.3\nd3 = 0.4\nd5 = 0.4\nd7 = 0.1\nqdd_max = {value}\n")
    with pytest.raises(InputError, match="qdd_max must be 7 positive numbers") as err:
        _robot_file.load_robot(str(path))
    assert "rad/s²" in str(err.value) and "\n" not in str(err.value)


def test_robots_of_urdf_and_mjcf_files_have_no_acceleration_limits():
    """URDF and MJCF carry no joint acceleration limits: a robot read from either has none,
    whatever the written robot had."""
    pytest.importorskip("yourdfpy")
    pytest.importorskip("mujoco")
    robot = ck.IIWA14.replace(qdd_max=np.full(7, 4.0))
    from_urdf = ck.Robot.from_urdf(ck.descriptions.to_urdf(robot))
    np.testing.assert_array_equal(from_urdf.qd_max, robot.qd_max)
    np.testing.assert_array_equal(from_urdf.qdd_max, np.inf)
    from_mjcf = ck.Robot.from_mjcf(ck.descriptions.to_mjcf(robot))
    np.testing.assert_array_equal(from_mjcf.qdd_max, np.inf)
