"""URDF and MJCF robots: the iiwa from files in the styles of Drake, pybullet and MuJoCo
Menagerie, the ROS-Industrial iiwa (0.4 mm off SRS), arms that are not SRS, round trips of random
SRS arms through files the project writes, each against the parser's own forward kinematics."""

import os
import sys
import warnings

import mujoco
import numpy as np
import pybullet_data
import pytest
import rtbdata
import yourdfpy

import cobot_ik as ck
from cobot_ik import descriptions
from cobot_ik.files import _mjcf, _urdf

from helpers import make_random_robot, random_transform

PI = "3.141592653589793"
HALF = "1.570796326794897"
DRAKE_JOINTS = [  # (xyz, rpy, limit, velocity) of iiwa_joint_1..7 in Drake's iiwa14 URDF
    ("0 0 0.1575", "0 0 0", "2.96705972839", "1.4835298641951802"),
    ("0 0 0.2025", f"{HALF} 0 {PI}", "2.09439510239", "1.4835298641951802"),
    ("0 0.2045 0", f"{HALF} 0 {PI}", "2.96705972839", "1.7453292519943295"),
    ("0 0 0.2155", f"{HALF} 0 0", "2.09439510239", "1.3089969389957472"),
    ("0 0.1845 0", f"-{HALF} {PI} 0", "2.96705972839", "2.2689280275926285"),
    ("0 0 0.2155", f"{HALF} 0 0", "2.09439510239", "2.356194490192345"),
    ("0 0.081 0", f"-{HALF} {PI} 0", "3.05432619099", "2.356194490192345"),
]


def drake_style_urdf() -> str:
    """An iiwa 14 URDF as Drake writes it: a `base` link, meshes under package:// that are not
    there, drake: attributes, and two fixed frames on link 7 (the tree branches there)."""
    out = ['<?xml version="1.0"?>', '<robot xmlns:drake="http://drake.mit.edu" name="iiwa14">']
    out += ['<link name="base"/>', '<joint name="iiwa_base_joint" type="fixed">',
            '<origin rpy="0 0 0" xyz="0 0 0"/><parent link="base"/><child link="iiwa_link_0"/>',
            "</joint>"]  # fmt: skip
    for k in range(8):
        out.append(
            f'<link name="iiwa_link_{k}"><visual><geometry><mesh filename="package://drake/'
            f'manipulation/models/iiwa_description/meshes/visual/link_{k}.obj"/></geometry>'
            "</visual></link>"
        )
    for k, (xyz, rpy, limit, speed) in enumerate(DRAKE_JOINTS, start=1):
        out.append(
            f'<joint name="iiwa_joint_{k}" type="revolute"><parent link="iiwa_link_{k - 1}"/>'
            f'<child link="iiwa_link_{k}"/><origin rpy="{rpy}" xyz="{xyz}"/><axis xyz="0 0 1"/>'
            f'<limit drake:acceleration="8.57" effort="320" lower="-{limit}" upper="{limit}"'
            f' velocity="{speed}"/></joint>'
        )
    out += ['<joint name="iiwa_joint_ee" type="fixed"><parent link="iiwa_link_7"/>',
            f'<child link="iiwa_link_ee_kuka"/><origin rpy="{PI} {PI} {PI}" xyz="0 0 0.045"/>',
            '</joint><link name="iiwa_link_ee_kuka"/>',
            '<joint name="tool0_joint" type="fixed"><parent link="iiwa_link_7"/>',
            f'<child link="iiwa_link_ee"/><origin rpy="0 -{HALF} 0" xyz="0 0 0.045"/></joint>',
            '<link name="iiwa_link_ee"/>', "</robot>"]  # fmt: skip
    return "\n".join(out)


MENAGERIE_BODIES = [  # (pos, quat, class) of link1..link7 in Menagerie's kuka_iiwa_14
    ("0 0 0.1575", "1 0 0 0", "joint1"),
    ("0 0 0.2025", "0 0 1 1", "joint2"),
    ("0 0.2045 0", "0 0 1 1", "joint1"),
    ("0 0 0.2155", "1 1 0 0", "joint2"),
    ("0 0.1845 0", "0 0 1 1", "joint1"),
    ("0 0 0.2155", "1 1 0 0", "joint2"),
    ("0 0.081 0", "0 0 1 1", "joint3"),
]
MENAGERIE_RANGES = {"joint1": 2.96706, "joint2": 2.0944, "joint3": 3.05433}


def menagerie_style_mjcf() -> str:
    """An iiwa 14 MJCF as MuJoCo Menagerie writes it: default classes for the ranges, mesh
    assets under `assets/` that are not there, and the flange as `attachment_site`."""
    ranges = "".join(
        f'<default class="{c}"><joint range="-{r} {r}"/></default>'
        for c, r in MENAGERIE_RANGES.items()
    )
    out = ['<mujoco model="iiwa14">',
           '<compiler angle="radian" meshdir="assets" autolimits="true"/>',
           f'<default><default class="iiwa"><joint axis="0 0 1"/>{ranges}',
           '<default class="visual"><geom type="mesh" contype="0" conaffinity="0"/></default>',
           "</default></default>",
           "<asset>" + "".join(f'<mesh file="link_{k}.obj"/>' for k in range(8)) + "</asset>",
           '<worldbody><light name="top" pos="0 0 2"/>',
           '<body name="base" childclass="iiwa"><inertial mass="5" pos="-0.1 0 0.07"'
           ' diaginertia="0.05 0.06 0.03"/><geom class="visual" mesh="link_0"/>']  # fmt: skip
    for k, (pos, quat, cls) in enumerate(MENAGERIE_BODIES, start=1):
        out.append(
            f'<body name="link{k}" pos="{pos}" quat="{quat}"><inertial mass="3" pos="0 0 0.1"'
            f' diaginertia="0.03 0.03 0.01"/><joint name="joint{k}" class="{cls}"/>'
            f'<geom class="visual" mesh="link_{k}"/>'
        )
    out.append('<site pos="0 0 0.045" name="attachment_site"/>')
    out += ["</body>"] * 8 + ["</worldbody></mujoco>"]
    return "\n".join(out)


def pybullet_iiwa() -> str:
    return os.path.join(pybullet_data.getDataPath(), "kuka_iiwa", "model.urdf")


def ros_industrial_iiwa() -> str:
    root = os.path.dirname(rtbdata.__file__)
    return os.path.join(root, "xacro", "kuka_description", "kuka_lbr_iiwa", "urdf",
                        "lbr_iiwa_14_r820.urdf")  # fmt: skip


def urdf_fk(source, base: str, tip: str, names, q: np.ndarray) -> np.ndarray:
    """yourdfpy's own forward kinematics of `tip` in `base`, `(n, 4, 4)`."""
    if isinstance(source, str) and source.lstrip().startswith("<"):
        import io

        source = io.BytesIO(source.encode())
    model = yourdfpy.URDF.load(
        source, load_meshes=False, build_collision_scene_graph=False, load_collision_meshes=False
    )
    out = []
    for row in q:
        model.update_cfg(dict(zip(names, row, strict=True)))
        out.append(model.get_transform(tip, base))
    return np.stack(out)


def mjcf_fk(text: str, joints, site: str, q: np.ndarray) -> np.ndarray:
    """MuJoCo's own forward kinematics of `site`, `(n, 4, 4)` (mesh assets left out as the
    loader does)."""
    _, model, _ = _mjcf.compile_model(text)
    data = mujoco.MjData(model)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
    adr = [model.jnt_qposadr[j] for j in ids]
    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    out = np.tile(np.eye(4), (len(q), 1, 1))
    for i, row in enumerate(q):
        data.qpos[adr] = row
        mujoco.mj_kinematics(model, data)
        out[i, :3, :3], out[i, :3, 3] = data.site_xmat[s].reshape(3, 3), data.site_xpos[s]
    return out


def configurations(robot: ck.Robot, n: int = 1000, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (n, 7))


def assert_iiwa14(robot: ck.Robot, tip_offset: np.ndarray, q_limit, qd_max) -> None:
    """FK is the preset's times `tip_offset` to 1e-12, the conventions and hence the branch
    numbers and swivel angles the preset's, the limits the file's."""
    q = configurations(robot)
    expected = ck.fk(ck.IIWA14, q) @ tip_offset
    np.testing.assert_allclose(ck.fk(robot, q), expected, rtol=0, atol=1e-12)
    for field in ("sign", "offset", "base"):
        np.testing.assert_array_equal(getattr(robot, field), getattr(ck.IIWA14, field))
    np.testing.assert_array_equal(robot.q_max, np.asarray(q_limit, dtype=float))
    np.testing.assert_array_equal(robot.q_min, -np.asarray(q_limit, dtype=float))
    np.testing.assert_array_equal(robot.qd_max, np.asarray(qd_max, dtype=float))
    T = ck.fk(ck.IIWA14, q[:50])
    for branch in range(8):
        for theta in (-2.0, 0.3, 2.5):
            mine = ck.ik(robot, T @ tip_offset, theta, branch)
            preset = ck.ik(ck.IIWA14, T, theta, branch)
            np.testing.assert_array_equal(mine.status, preset.status)
            np.testing.assert_allclose(mine.q, preset.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ck.swivel_of(robot, q), ck.swivel_of(ck.IIWA14, q), atol=1e-12)
    np.testing.assert_array_equal(ck.branch_of(robot, q), ck.branch_of(ck.IIWA14, q))


def test_drake_style_urdf_is_the_preset():
    text = drake_style_urdf()
    robot = ck.Robot.from_urdf(text, tip_link="iiwa_link_ee_kuka")
    limits = [float(limit) for _, _, limit, _ in DRAKE_JOINTS]
    speeds = [float(speed) for *_, speed in DRAKE_JOINTS]
    assert_iiwa14(robot, np.eye(4), limits, speeds)
    names = [f"iiwa_joint_{k}" for k in range(1, 8)]
    q = configurations(robot)
    expected = urdf_fk(text, "base", "iiwa_link_ee_kuka", names, q)
    np.testing.assert_allclose(ck.fk(robot, q), expected, rtol=0, atol=1e-12)
    # without a tip, the chain ends where the tree branches: link 7, 0.045 m short of the flange
    described = descriptions.read_urdf(text)
    assert described.tip == "iiwa_link_7" and described.joints == tuple(names)
    np.testing.assert_allclose(described.robot.tool, np.eye(4), atol=1e-15)
    assert described.robot.d7 == pytest.approx(0.081, abs=1e-15)


def test_pybullet_iiwa_is_the_preset_short_of_the_flange():
    path = pybullet_iiwa()
    robot = ck.Robot.from_urdf(path)
    to_link7 = np.eye(4)
    to_link7[2, 3] = -0.045
    limits = [2.96705972839, 2.09439510239] * 3 + [3.05432619099]
    assert_iiwa14(robot, to_link7, limits, np.full(7, 10.0))
    q = configurations(robot)
    names = [f"lbr_iiwa_joint_{k}" for k in range(1, 8)]
    expected = urdf_fk(path, "lbr_iiwa_link_0", "lbr_iiwa_link_7", names, q)
    # the file writes π/2 as 1.57079632679: its own FK is 5e-12 rad off the exact arm
    np.testing.assert_allclose(ck.fk(robot, q), expected, rtol=0, atol=1e-10)


def test_menagerie_style_mjcf_is_the_preset():
    text = menagerie_style_mjcf()
    robot = ck.Robot.from_mjcf(text, tip="attachment_site")
    limits = [MENAGERIE_RANGES[c] for _, _, c in MENAGERIE_BODIES]
    assert_iiwa14(robot, np.eye(4), limits, np.full(7, np.inf))
    q = configurations(robot)
    joints = [f"joint{k}" for k in range(1, 8)]
    np.testing.assert_allclose(
        ck.fk(robot, q), mjcf_fk(text, joints, "attachment_site", q), rtol=0, atol=1e-12
    )
    assert descriptions.read_mjcf(text).tip == "link7"  # the default: the chain's last body
    degrees = text.replace('angle="radian"', 'angle="degree"')
    for r in MENAGERIE_RANGES.values():
        degrees = degrees.replace(
            f'range="-{r} {r}"', f'range="-{float(np.degrees(r))!r} {float(np.degrees(r))!r}"'
        )
    in_degrees = ck.Robot.from_mjcf(degrees, tip="attachment_site")
    np.testing.assert_allclose(in_degrees.q_max, limits, rtol=1e-15)
    np.testing.assert_allclose(ck.fk(in_degrees, q), ck.fk(robot, q), rtol=0, atol=1e-15)


def test_ros_industrial_iiwa_is_refused_then_loads_as_the_nearest_srs_arm():
    path = ros_industrial_iiwa()
    with pytest.raises(ValueError) as err:
        ck.Robot.from_urdf(path)
    message = str(err.value)
    assert "joints 1 and 2 (joint_a1, joint_a2) are 0.00043624 m apart" in message
    assert "joints 3 and 4 (joint_a3, joint_a4) are 0.00043624 m apart" in message
    assert "SRS" in message
    with pytest.warns(descriptions.NearestSRSWarning, match=r"differs from the file's by up to"):
        described = descriptions.read_urdf(path, tolerance=1e-3)
    robot = described.robot
    assert described.tip == "tool0"
    np.testing.assert_array_equal(robot.sign, ck.IIWA14.sign)
    np.testing.assert_array_equal(robot.offset, ck.IIWA14.offset)
    np.testing.assert_array_equal(robot.base[:3, :3], ck.IIWA14.base[:3, :3])  # (S moves 0.3 mm)
    np.testing.assert_allclose(robot.qd_max, [1.4834, 1.4834, 1.7452, 1.3089, 2.2688, 2.356, 2.356])
    q = configurations(robot)
    names = [f"joint_a{k}" for k in range(1, 8)]
    file_tip = urdf_fk(path, "base_link", "tool0", names, q)[:, :3, 3]
    error = np.linalg.norm(np.asarray(ck.fk(robot, q))[:, :3, 3] - file_tip, axis=-1)
    # the reported worst case (4,097 configurations) bounds what 1,000 others see, and is of
    # the size of the offsets times the lever arms
    assert 0.3 * described.position_deviation < error.max() <= 1.05 * described.position_deviation
    assert 4.4e-4 < described.position_deviation < 3e-3


def _mdh_origins(a, alpha, d, flange):
    """Joint origins of a modified-DH (Craig) table: `Rx(alpha) Tx(a) Tz(d)` before each joint."""
    out = []
    for ai, al, di in zip(a, alpha, d, strict=True):
        T = np.eye(4)
        c, s = np.cos(al), np.sin(al)
        T[:3, :3] = [[1, 0, 0], [0, c, -s], [0, s, c]]
        T[:3, 3] = T[:3, :3] @ [0, 0, di] + [ai, 0, 0]
        out.append(T)
    out.append(flange)
    return np.stack(out)


def _chain_urdf(origins, n=7) -> str:
    axes = np.tile([0.0, 0.0, 1.0], (n, 1))
    return _urdf.urdf_text(origins, axes, -np.ones(n), np.ones(n), np.ones(n), "arm")


def test_an_arm_with_offsets_is_refused_naming_the_joints():
    """A Franka Panda (its modified-DH table): the elbow and the wrist are offset."""
    h = np.pi / 2
    flange = np.eye(4)
    flange[2, 3] = 0.107
    origins = _mdh_origins(
        a=[0, 0, 0, 0.0825, -0.0825, 0, 0.088],
        alpha=[0, -h, h, h, -h, h, h],
        d=[0.333, 0, 0.316, 0, 0.384, 0, 0],
        flange=flange,
    )
    with pytest.raises(ValueError) as err:
        ck.Robot.from_urdf(_chain_urdf(origins))
    message = str(err.value)
    assert "joints 3 and 4 (joint_3, joint_4) are 0.0825 m apart" in message
    assert "joints 4 and 5 (joint_4, joint_5) are 0.0825 m apart" in message
    assert "joints 6 and 7 (joint_6, joint_7) are 0.088 m apart" in message
    assert "joints 1 and 2" not in message


def test_wrong_joint_counts_types_and_angles_are_refused():
    h = np.pi / 2
    six = _mdh_origins([0] * 6, [0, h, -h, h, -h, h], [0.3, 0, 0.4, 0, 0.4, 0], np.eye(4))
    with pytest.raises(ValueError, match=r"found 6 revolute joints .*SRS"):
        ck.Robot.from_urdf(_chain_urdf(six, 6))
    tilted = _mdh_origins([0] * 7, [0, h, -h, h, -h, h + 0.01, -h],
                          [0.3, 0, 0.4, 0, 0.4, 0, 0], np.eye(4))  # fmt: skip
    with pytest.raises(ValueError, match=r"joints 5 and 6 .* are at 89.427°, not 90°"):
        ck.Robot.from_urdf(_chain_urdf(tilted))
    parallel = _mdh_origins([0] * 7, [0, h, 0, h, -h, h, -h],
                            [0.3, 0, 0.4, 0, 0.4, 0, 0], np.eye(4))  # fmt: skip
    with pytest.raises(ValueError, match=r"joints 2 and 3 .* are parallel, not perpendicular"):
        ck.Robot.from_urdf(_chain_urdf(parallel), tolerance=3.0)  # (however large)
    text = drake_style_urdf().replace('name="iiwa_joint_4" type="revolute"',
                                      'name="iiwa_joint_4" type="prismatic"')  # fmt: skip
    with pytest.raises(ValueError, match=r"joint 'iiwa_joint_4' is prismatic"):
        ck.Robot.from_urdf(text, tip_link="iiwa_link_ee")


def test_hostile_sources_get_one_line_errors(tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="no such file"):
        ck.Robot.from_urdf(tmp_path / "missing.urdf")
    with pytest.raises(ValueError, match="cannot be read"):
        ck.Robot.from_urdf("<robot name='x'><link name='a'/><joint")
    with pytest.raises(ValueError, match="cannot be read"):
        ck.Robot.from_mjcf("<mujoco><worldbody><body><joint type='hinge' range='1'/>")
    with pytest.raises(ValueError, match=r"no link 'nope' \(tip_link\)"):
        ck.Robot.from_urdf(drake_style_urdf(), tip_link="nope")
    with pytest.raises(ValueError, match=r"no site or body 'nope'"):
        ck.Robot.from_mjcf(menagerie_style_mjcf(), tip="nope")
    with pytest.raises(ValueError, match="not below the base link"):
        ck.Robot.from_urdf(drake_style_urdf(), base_link="iiwa_link_3", tip_link="iiwa_link_1")
    for bad in (0.0, -1e-3, float("nan"), "1e-3"):
        with pytest.raises(ValueError, match="tolerance must be"):
            ck.Robot.from_urdf(drake_style_urdf(), tolerance=bad)
    nan = drake_style_urdf().replace('xyz="0 0.1845 0"', 'xyz="0 nan 0"')
    with pytest.raises(ValueError, match=r"joint 5 \(iiwa_joint_5\) has a non-finite origin"):
        ck.Robot.from_urdf(nan)
    twice = drake_style_urdf().replace('child link="iiwa_link_ee"/', 'child link="iiwa_link_7"/')
    with pytest.raises(ValueError, match=r"link\(s\) iiwa_link_7 are the child of two joints"):
        ck.Robot.from_urdf(twice)
    with pytest.raises(ValueError, match="tolerance must be"):
        ck.Robot.from_urdf(drake_style_urdf(), tolerance=True)
    with pytest.raises(TypeError, match="must be a path"):
        ck.Robot.from_urdf(3)
    monkeypatch.setitem(sys.modules, "yourdfpy", None)
    with pytest.raises(ImportError, match=r"pip install 'cobot-ik\[urdf\]'"):
        ck.Robot.from_urdf(drake_style_urdf())
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ImportError, match=r"pip install 'cobot-ik\[mjcf\]'"):
        ck.Robot.from_mjcf(menagerie_style_mjcf())


JOINT2 = 'lower="-2.09439510239" upper="2.09439510239"'


@pytest.mark.parametrize(
    "limits, message",
    [
        ('lower="nan" upper="2.09439510239"', "joint 'iiwa_joint_2' has lower=nan"),
        ('lower="-2.09439510239" upper="inf"', "joint 'iiwa_joint_2' has upper=inf"),
        ('lower="2.1" upper="-2.1"', "joint 'iiwa_joint_2' has lower=2.1 above upper=-2.1"),
    ],
)
def test_a_urdfs_bad_joint_limits_are_refused_naming_the_joint(limits, message):
    assert drake_style_urdf().count(JOINT2) == 3  # (joints 2, 4, 6: the first is changed)
    with pytest.raises(ValueError, match=rf"^URDF text: {message}") as err:
        ck.Robot.from_urdf(drake_style_urdf().replace(JOINT2, limits, 1))
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("speed", ["-1.48", "nan"])
def test_a_urdfs_negative_velocity_is_refused_not_read_as_none(speed):
    text = drake_style_urdf().replace('velocity="1.7453292519943295"', f'velocity="{speed}"')
    with pytest.raises(ValueError, match=rf"joint 'iiwa_joint_3' has velocity={speed}; it must"):
        ck.Robot.from_urdf(text)
    zero = drake_style_urdf().replace('velocity="1.7453292519943295"', 'velocity="0"')
    assert ck.Robot.from_urdf(zero).qd_max[2] == np.inf  # (the exporters' "none given")


@pytest.mark.parametrize("joint_range", ["2.0944 -2.0944", "nan 2.0944", "1 1"])
def test_an_mjcfs_unusable_range_is_refused_not_read_as_unlimited(
    joint_range, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)  # (MuJoCo writes MUJOCO_LOG.TXT where it runs, for a NaN)
    text = menagerie_style_mjcf().replace('range="-2.0944 2.0944"', f'range="{joint_range}"')
    low, high = (float(x) for x in joint_range.split())
    with pytest.raises(ValueError, match=rf"joint 'joint2' has range=\"{low:g} {high:g}\"; lower"):
        ck.Robot.from_mjcf(text)
    _, model, _ = _mjcf.compile_model(text)  # (MuJoCo's compiler: the joint left unlimited)
    assert not model.jnt_limited[1] and model.jnt_limited[0]


@pytest.mark.parametrize("source", ["", "  \n\t"])
def test_empty_text_is_said_to_be_empty(source):
    with pytest.raises(ValueError, match="the URDF source is empty"):
        ck.Robot.from_urdf(source)
    with pytest.raises(ValueError, match="the MJCF source is empty"):
        ck.Robot.from_mjcf(source)


def random_arms():
    rng = np.random.default_rng(3)
    for seed in range(4):
        base = make_random_robot(seed)
        limits = rng.uniform(1.0, 3.0, 7)
        yield base.replace(
            base=random_transform(rng, 1.0),
            tool=random_transform(rng, 0.3),
            q_min=-limits,
            q_max=limits,
            qd_max=rng.uniform(0.5, 3.0, 7),
        )
    # the base frame at the shoulder and the tip behind the wrist centre: d1 and d7 are free
    base = np.diag([-1.0, -1.0, 1.0, 1.0])
    base[2, 3] = -float(ck.IIWA14.d1)
    tool = np.eye(4)
    tool[2, 3] = -float(ck.IIWA14.d7) - 0.05
    yield ck.IIWA14.replace(base=base, tool=tool)


@pytest.mark.parametrize("kind", ["urdf", "mjcf"])
def test_random_srs_arms_round_trip_through_files(kind, tmp_path):
    """Any SRS arm written as a file reads back with the same FK (against the parser's own),
    limits and IK: the loaded `sign`/`offset` are the canonical ones, not the written."""
    for i, arm in enumerate(random_arms()):
        if kind == "urdf":
            path = tmp_path / f"arm{i}.urdf"
            path.write_text(descriptions.to_urdf(arm))
            described = descriptions.read_urdf(path)
            names = [f"joint_{k}" for k in range(1, 8)]
            expected = urdf_fk(str(path), "base_link", "tool", names, configurations(arm))
            np.testing.assert_array_equal(described.robot.qd_max, arm.qd_max)
        else:
            text = descriptions.to_mjcf(arm)
            described = descriptions.read_mjcf(text, tip="tool")
            names = [f"joint_{k}" for k in range(1, 8)]
            expected = mjcf_fk(text, names, "tool", configurations(arm))
            assert np.all(np.isinf(described.robot.qd_max))
        robot = described.robot
        assert robot.name == arm.name  # (the file's robot or model name)
        assert described.position_deviation < 1e-13 and described.rotation_deviation < 1e-13
        q = configurations(arm)
        np.testing.assert_allclose(ck.fk(robot, q), ck.fk(arm, q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(ck.fk(robot, q), expected, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(robot.q_min, arm.q_min)
        np.testing.assert_array_equal(robot.q_max, arm.q_max)
        for d in ("d3", "d5"):
            assert getattr(robot, d) == pytest.approx(getattr(arm, d), abs=1e-14)
        solution = ck.ik(robot, ck.fk(robot, q), ck.swivel_of(robot, q), ck.branch_of(robot, q))
        assert np.all(np.asarray(solution.status) == 0)
        np.testing.assert_allclose(ck.fk(robot, solution.q), ck.fk(arm, q), atol=1e-9)


def test_the_presets_round_trip_to_themselves():
    """A preset written and read back is the preset (its conventions are the canonical ones)."""
    for preset in (ck.IIWA14, ck.IIWA7, ck.PAPER_ARM):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            robot = ck.Robot.from_urdf(descriptions.to_urdf(preset))
        for field in ("sign", "offset", "base", "q_min", "q_max", "qd_max"):
            np.testing.assert_array_equal(getattr(robot, field), getattr(preset, field))
        for field in ("d1", "d3", "d5", "d7"):
            assert float(getattr(robot, field)) == float(getattr(preset, field))
        np.testing.assert_allclose(robot.tool, preset.tool, atol=1e-15)
        assert robot.name == preset.name
