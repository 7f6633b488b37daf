"""Robot description files: a URDF or MJCF file's arm as a `Robot`, and a `Robot` as a file.

    robot = ck.Robot.from_urdf("iiwa14.urdf", tip_link="iiwa_link_ee_kuka")
    robot = ck.Robot.from_mjcf("scene.xml", tip="attachment_site")
    ck.descriptions.to_urdf(robot)          # the text, for a simulator or another solver

Reading needs the parsers, optional extras: `pip install 'cobot-ik[urdf]'` (yourdfpy) and
`pip install 'cobot-ik[mjcf]'` (the official `mujoco` bindings). Only kinematics is read, so mesh
files need not be there.

The arm must be SRS: seven revolute joints whose axes meet in the shoulder (1-2-3), the elbow
(3-4-5) and the wrist (5-6-7), consecutive axes perpendicular (see `_srs_fit` for the exact
conditions and the conventions). The file's own joint angles stay the robot's: `q_min`, `q_max`
and `qd_max` are the file's limits, and `sign`, `offset`, `base` and `tool` map them onto the
paper's chain; a KUKA iiwa file gives the numbers of the `IIWA14` / `IIWA7` presets (`sign`,
`offset`, `base`, hence the same branch numbers and swivel angles), its tool being where the
file's tip is. A file that misses by more than `tolerance` is refused (`ValueError` naming the
joints and the distances); with a larger tolerance it loads as the nearest SRS arm, with a
`NearestSRSWarning` that says how far its FK is from the file's.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np

from ..arm.robot import FILE_READERS, Robot, batch_shape
from . import _chain, _mjcf, _srs_fit, _urdf

__all__ = ["Description", "NearestSRSWarning", "read_mjcf", "read_urdf", "to_mjcf", "to_urdf"]


class NearestSRSWarning(UserWarning):
    """A robot file loaded as the nearest SRS arm: its FK differs from the file's."""


class Description(NamedTuple):
    """A robot file's arm.

    Attributes:
        robot: the `Robot` (limits and speed limits from the file, in its joint convention).
        joints: the seven joints' names in the file, base to tip.
        base, tip: the names of the base and tip frames (URDF links; MJCF `world` and the
            tip site or body).
        position_deviation: the largest distance (m) between the file's tip and `robot`'s
            (`fk`) over 4,097 configurations within the limits (q = 0 and random ones);
            rounding (about 1e-15) for an SRS file.
        rotation_deviation: the largest angle (rad) between their orientations there.
    """

    robot: Robot
    joints: tuple[str, ...]
    base: str
    tip: str
    position_deviation: float
    rotation_deviation: float


def _describe(chain: _chain.Chain, name: str, tolerance, where: str) -> Description:
    number = isinstance(tolerance, int | float | np.floating) and not isinstance(tolerance, bool)
    tol = float(tolerance) if number else np.nan
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tolerance must be a positive finite number (m, rad), got {tolerance!r}.")
    fit = _srs_fit.fit(chain, tol, where)
    try:
        robot = Robot(**fit.fields, name=name)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    if max(fit.position_deviation, fit.rotation_deviation) > _srs_fit.EXACT:
        warnings.warn(
            f"{where}: not exactly SRS (it misses by up to {fit.miss:.3g} m or rad); loaded as the"
            f" nearest SRS arm, whose FK differs from the file's by up to"
            f" {fit.position_deviation * 1e3:.3g} mm and {np.degrees(fit.rotation_deviation):.3g}°"
            f" over {_srs_fit.SAMPLES} configurations within the limits.",
            NearestSRSWarning,
            stacklevel=3,
        )
    return Description(
        robot, chain.names, chain.base, chain.tip_name, fit.position_deviation,
        fit.rotation_deviation,
    )  # fmt: skip


def read_urdf(
    source, *, tip_link: str | None = None, base_link: str | None = None, tolerance: float = 1e-9
) -> Description:
    """The SRS arm of a URDF, from `base_link` to `tip_link`.

    Args:
        source: a path, or the URDF's text (a `str` starting with `<`).
        tip_link: the link whose frame `fk` gives (default: the chain's last link: down the one
            moving branch to the seventh joint, then down single fixed links).
        base_link: the link whose frame is the world (default: the root link).
        tolerance: the largest miss (m for distances between axes, rad for angles) taken as
            SRS; the default takes only rounding in the file.

    Returns:
        a `Description`. Joint limits are the file's (`continuous` joints: ±π), `qd_max` its
        velocity limits (inf where absent or 0, the exporters' placeholder).

    Raises:
        ImportError: yourdfpy is not installed (`pip install 'cobot-ik[urdf]'`).
        ValueError: the file cannot be read, the links are not found, or the arm is not SRS
            within `tolerance` (the message names the joints and the distances).
    """
    chain, name = _urdf.read_urdf(source, tip_link, base_link)
    return _describe(chain, name, tolerance, _where(source, "URDF"))


def read_mjcf(source, *, tip: str | None = None, tolerance: float = 1e-9) -> Description:
    """The SRS arm of an MJCF (MuJoCo) model, from the world to `tip`.

    Args:
        source: a path, or the MJCF's text (a `str` starting with `<`; includes and asset
            paths resolve only from a path).
        tip: a site or body name whose frame `fk` gives (default: the chain's last body).
        tolerance: as for `read_urdf`.

    Returns:
        a `Description`; limits from the joints' ranges (±π where a joint is not limited),
        `qd_max` inf (MJCF has no joint speed limits).

    Raises:
        ImportError: mujoco is not installed (`pip install 'cobot-ik[mjcf]'`).
        ValueError: as for `read_urdf`; also for ball, slide or free joints on the chain.
    """
    chain, name = _mjcf.read_mjcf(source, tip)
    return _describe(chain, name, tolerance, _where(source, "MJCF"))


def _where(source, kind: str) -> str:
    text = isinstance(source, str) and source.lstrip().startswith("<")
    return f"{kind} text" if text else f"{kind} {source}"


def _robot_chain(robot: Robot):
    if batch_shape(robot) != ():
        raise ValueError(f"to_urdf / to_mjcf write one robot, not a batch {batch_shape(robot)}.")
    origins, axes = _chain.robot_origins(robot)
    limits = [np.asarray(getattr(robot, f), dtype=np.float64) for f in ("q_min", "q_max")]
    return origins, axes, limits


def to_urdf(robot: Robot) -> str:
    """The URDF text of `robot` (concrete, one robot): links `base_link`, `link_1` ..
    `link_7`, `tool`, joints `joint_1` .. `joint_7` with the robot's limits and speed limits.
    `read_urdf` gives the robot back (in the canonical `sign`/`offset`, with the same FK)."""
    origins, axes, (q_min, q_max) = _robot_chain(robot)
    qd_max = np.broadcast_to(np.asarray(robot.qd_max, dtype=np.float64), (7,))
    return _urdf.urdf_text(origins, axes, q_min, q_max, qd_max, robot.name)


def to_mjcf(robot: Robot) -> str:
    """The MJCF text of `robot`: bodies `link_1` .. `link_7` with hinges `joint_1` ..
    `joint_7` and the robot's ranges, the tool the site `tool` (no speed limits: MJCF has
    none). `read_mjcf(..., tip="tool")` gives the robot back."""
    origins, axes, (q_min, q_max) = _robot_chain(robot)
    return _mjcf.mjcf_text(origins, axes, q_min, q_max, robot.name)


FILE_READERS.update(urdf=read_urdf, mjcf=read_mjcf)  # (Robot.from_urdf, Robot.from_mjcf)
