"""The paper's arm in a robot file's chain: exact SRS detection, and the nearest SRS arm.

An arm is SRS (spherical shoulder, revolute elbow, spherical wrist, no offsets) when its seven
revolute axes at any configuration (here: the file's zero) satisfy, within a tolerance:

- consecutive axes are perpendicular (alpha_i = ±π/2) and intersect (a_i = 0);
- the axes of joints 1 and 3 meet axis 2 in one point, the shoulder S (d2 = 0); those of 3 and 5
  meet axis 4 in one point, the elbow E (d4 = 0); those of 5 and 7 meet axis 6 in one point, the
  wrist centre W (d6 = 0);
- S, E and W are distinct (d3, d5 > 0).

Each of these is a property of two consecutive links, the same at every configuration. The arm's
numbers follow from S, E, W and the axes: d3 = |E - S|, d5 = |W - E|, d1 from the base frame's
origin to S along axis 1, d7 from W to the tip along axis 7, and `base`, `tool`, `sign`,
`offset` from the frames (`fit`).

Conventions, pinned so that a KUKA iiwa file gives the presets' numbers (`IIWA14`, `IIWA7`):
z0, z2, z4 and z6 point from the base to S, S to E, E to W and W to the tip (so that
d1, d3, d5, d7 > 0); offset_1 = offset_7 = 0 (the base and the tool take the rest); of the eight
choices of direction of z1, z3, z5 the one with the fewest non-zero offsets, then the fewest
`sign = -1`, then `+1` on the earlier joints. Offsets within `min(tolerance, 1e-9)` of a multiple
of π/2, and base and tool rotations within it of a signed permutation, are taken as exact (files
write π as 3.14159265359).
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np

from ._chain import ALPHA, Chain, chain_fk, chain_of, robot_origins

__all__ = ["SRS_RULES", "Fit", "fit"]

SRS_RULES = (
    "cobot-ik solves 7-DOF arms without offsets (SRS): seven revolute joints, axes 1-2-3 meeting"
    " in the shoulder, 3-4-5 in the elbow, 5-6-7 in the wrist, consecutive axes perpendicular"
)

EXACT = 1e-9
"""Deviations up to this (m, rad) are rounding in the file: below it, a file is SRS as it is."""

SAMPLES = 4096
"""Random configurations (within the limits) over which the FK deviation is measured."""


class Fit(NamedTuple):
    """The SRS arm found in a chain.

    Attributes:
        fields: the `Robot` fields (d1, d3, d5, d7, sign, offset, base, tool and the limits).
        position_deviation: the largest distance, m, between the tip of the file and the tip of
            the arm over `SAMPLES` random configurations within the limits (and q = 0).
        rotation_deviation: the largest angle, rad, between their orientations there.
        miss: the largest geometric miss found (m or rad), 0 for an exact SRS arm.
    """

    fields: dict
    position_deviation: float
    rotation_deviation: float
    miss: float


def _closest(p1, a1, p2, a2):
    """The points of two non-parallel lines (unit directions) closest to each other."""
    w = p1 - p2
    b, d, e = a1 @ a2, a1 @ w, a2 @ w
    den = 1.0 - b * b
    return p1 + (b * e - d) / den * a1, p2 + (e - b * d) / den * a2


def _geometry(chain: Chain, tolerance: float, where: str):
    """(S, E, W, miss) of the chain, or a `ValueError` listing what is not SRS."""
    names, a, p = chain.names, chain.axes, chain.anchors
    if len(names) != 7:
        raise ValueError(
            f"{where}: found {len(names)} revolute joints from {chain.base!r} to"
            f" {chain.tip_name!r} ({', '.join(names) or 'none'}); {SRS_RULES} (name the tip, or"
            " the base, to choose the chain)."
        )

    for k, name in enumerate(names):
        if not (np.all(np.isfinite(a[k])) and np.all(np.isfinite(p[k]))):
            raise ValueError(f"{where}: joint {k + 1} ({name}) has a non-finite origin or axis.")
    if not np.all(np.isfinite(chain.tip)):
        raise ValueError(f"{where}: the tip {chain.tip_name!r} has a non-finite pose.")

    def pair(k: int) -> str:
        return f"joints {k + 1} and {k + 2} ({names[k]}, {names[k + 1]})"

    problems, misses, feet = [], [0.0], []
    for k in range(6):
        c = min(abs(float(a[k] @ a[k + 1])), 1.0)
        misses.append(np.arcsin(c))
        if c > 1.0 - 1e-9:
            problems.append(f"the axes of {pair(k)} are parallel, not perpendicular")
            feet.append(None)
            continue
        if np.arcsin(c) > tolerance:
            angle = np.degrees(np.arccos(c))
            problems.append(f"the axes of {pair(k)} are at {angle:.6g}°, not 90°")
        f1, f2 = _closest(p[k], a[k], p[k + 1], a[k + 1])
        gap = float(np.linalg.norm(f1 - f2))
        misses.append(gap)
        if gap > tolerance:
            problems.append(f"the axes of {pair(k)} are {gap:.6g} m apart (they must intersect)")
        feet.append((f1, f2))
    centres = []
    if all(f is not None for f in feet):
        for j, part in ((1, "shoulder"), (3, "elbow"), (5, "wrist")):
            gap = float(np.linalg.norm(feet[j - 1][1] - feet[j][0]))
            misses.append(gap)
            if gap > tolerance:
                problems.append(
                    f"the axes of joints {j} and {j + 2} meet the axis of joint {j + 1}"
                    f" ({names[j]}) {gap:.6g} m apart (the {part} must be one point)"
                )
            centres.append(np.mean([*feet[j - 1], *feet[j]], axis=0))
        S, E, W = centres
        for length, what in ((E - S, "shoulder and elbow"), (W - E, "elbow and wrist")):
            if np.linalg.norm(length) <= tolerance:
                problems.append(f"the {what} are one point")
    if problems:
        raise ValueError(
            f"{where}: not an SRS arm within tolerance {tolerance:g} (m, rad): "
            + "; ".join(problems)
            + f". {SRS_RULES}; a file that is SRS up to a small error loads as the nearest SRS"
            " arm with a larger tolerance."
        )
    return (*centres, max(misses))


def _unit(x):
    return x / np.linalg.norm(x)


def _offsets(a, z, base_rot):
    """The DH angles theta_1..theta_6 at q = 0 that turn the chain's z axes onto `z[1..6]`."""
    R, theta = base_rot, []
    for i in range(1, 7):
        u = R.T @ z[i]
        s = np.sin(ALPHA[i - 1])
        th = float(np.arctan2(u[0] * s, -u[1] * s))
        theta.append(th)
        c, sn = np.cos(th), np.sin(th)
        rz = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
        ca, sa = np.cos(ALPHA[i - 1]), s
        rx = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
        R = R @ rz @ rx
    return np.array([*theta, 0.0])


def _snap_angle(x: float, snap: float) -> float:
    k = np.round(x / (np.pi / 2))
    if abs(x - k * np.pi / 2) > snap:
        return x
    return float(np.pi) if int(k) % 4 == 2 else float(k * (np.pi / 2))


def _snap_pose(T: np.ndarray, snap: float) -> np.ndarray:
    T = T.copy()
    R = T[:3, :3]
    if np.all(np.minimum(np.abs(R), np.abs(1.0 - np.abs(R))) <= snap):
        T[:3, :3] = np.round(R)
    T[:3, 3] = np.where(np.abs(T[:3, 3]) <= snap, 0.0, T[:3, 3])
    return T


def _rotation_angle(R: np.ndarray) -> np.ndarray:
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    skew = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                     R[..., 1, 0] - R[..., 0, 1]], axis=-1)  # fmt: skip
    return np.arctan2(np.linalg.norm(skew, axis=-1) / 2.0, c)


class _Arm(NamedTuple):
    d: tuple
    sign: np.ndarray
    offset: np.ndarray
    base: np.ndarray


def fit(chain: Chain, tolerance: float, where: str) -> Fit:
    """The SRS arm of `chain` (module docstring), or a `ValueError` naming what misses."""
    S, E, W, miss = _geometry(chain, tolerance, where)
    a, tip = chain.axes, chain.tip[:3, 3]
    snap = min(tolerance, EXACT)
    foot = S - (S @ a[0]) * a[0]  # the base frame's origin, projected onto axis 1
    h = float((S - foot) @ a[0])
    z = [a[0] if h >= 0 else -a[0], None, None, None, None, None, None]
    upper, fore = E - S, W - E
    z[2] = a[2] if upper @ a[2] > 0 else -a[2]
    z[4] = a[4] if fore @ a[4] > 0 else -a[4]
    z[6] = a[6] if (tip - W) @ a[6] >= 0 else -a[6]
    d3, d5 = float(upper @ z[2]), float(fore @ z[4])
    fallback = 0.25 * (d3 + d5)  # d1, d7 where the base or the tip sits at S or W
    d1 = abs(h) if abs(h) > snap else fallback
    d7 = float((tip - W) @ z[6])
    d7 = d7 if d7 > snap else fallback
    best = None
    for flips in itertools.product((1.0, -1.0), repeat=3):
        z[1], z[3], z[5] = flips[0] * a[1], flips[1] * a[3], flips[2] * a[5]
        y0 = -_unit(z[1] - (z[1] @ z[0]) * z[0])
        base = np.eye(4)
        base[:3, :3] = np.stack([np.cross(y0, z[0]), y0, z[0]], axis=-1)
        base[:3, 3] = S - d1 * z[0]
        base = _snap_pose(base, snap)
        offset = np.array([_snap_angle(x, snap) for x in _offsets(a, z, base[:3, :3])])
        offset[0] = offset[6] = 0.0
        sign = np.array([1.0 if z[k] @ a[k] > 0 else -1.0 for k in range(7)])
        score = (int(np.sum(offset != 0.0)), int(np.sum(sign < 0)), tuple(sign < 0))
        if best is None or score < best[0]:
            best = (score, _Arm((d1, d3, d5, d7), sign, offset, base))
    arm = best[1]
    # (sums of a file's decimals, e.g. 0.081 + 0.045, come out an ulp off: 15 digits are exact)
    fields = {k: float(f"{d:.15g}") for k, d in zip(("d1", "d3", "d5", "d7"), arm.d, strict=True)}
    fields.update(sign=arm.sign, offset=arm.offset + 0.0, base=arm.base + 0.0, tool=np.eye(4))
    flange = chain_of(*robot_origins(_Fields(fields))).tip
    fields["tool"] = _snap_pose(np.linalg.solve(flange, chain.tip), snap)
    fields.update(q_min=chain.q_min, q_max=chain.q_max, qd_max=chain.qd_max)
    pos, rot = _deviation(chain, chain_of(*robot_origins(_Fields(fields))))
    return Fit(fields, pos, rot, float(miss))


class _Fields:
    """The fields of an arm as attributes (what `robot_origins` reads)."""

    def __init__(self, fields: dict):
        self.__dict__.update(fields)


def _deviation(file: Chain, arm: Chain) -> tuple[float, float]:
    """The largest tip distance (m) and angle (rad) between two chains over random
    configurations within the file's limits (±π where a limit is wider)."""
    rng = np.random.default_rng(0)
    low, high = np.maximum(file.q_min, -np.pi), np.minimum(file.q_max, np.pi)
    q = np.concatenate([np.zeros((1, 7)), rng.uniform(low, high, (SAMPLES, 7))])
    T1, T2 = chain_fk(file, q), chain_fk(arm, q)
    pos = np.linalg.norm(T1[:, :3, 3] - T2[:, :3, 3], axis=-1)
    rot = _rotation_angle(np.swapaxes(T1[:, :3, :3], -1, -2) @ T2[:, :3, :3])
    return float(pos.max()), float(rot.max())
