"""Robot files of the `cobot-ik` command: a preset by name, a URDF or MJCF file (through
`descriptions`), or a TOML or JSON file of the `Robot` fields, checked completely (`InputError`
with one sentence naming the file and field)."""

from __future__ import annotations

import json
import math
import sys
import tomllib
import warnings
from pathlib import Path

import numpy as np

from ..arm.robot import ARRAY_FIELDS, FIELD_SHAPES, LIMIT_UNITS, PRESETS, Robot
from ..files._file_kind import description_kind
from ._io import InputError

ROBOT_KEYS = ("name", *ARRAY_FIELDS)


def load_robot(spec: str, tip: str | None = None, tolerance: float | None = None) -> Robot:
    """A preset (`paper`, `iiwa7`, `iiwa14`), the arm of a URDF (`.urdf`) or MJCF (`.xml`) file
    (`Robot.from_urdf` / `from_mjcf` with `tip` the tip link, site or body and `tolerance`), or
    a robot read from a .toml or .json file of the `Robot` fields: d1, d3, d5, d7 (m,
    required), q_min, q_max, sign, offset (7 numbers each, rad), base, tool (4 x 4), qd_max
    and qdd_max (7 positive numbers each, rad/s and rad/s²; TOML's `inf` for a joint without a
    limit, the only keys that take it; omitted: no limits), name."""
    p = Path(spec)
    kind = description_kind(p)
    if kind is not None:
        return _description(spec, p, kind, tip, tolerance)
    if tip is not None or tolerance is not None:
        raise InputError(
            "--tip and --tolerance apply to .urdf and .xml (URDF or MJCF) robot files."
        )
    if spec.lower() in PRESETS:
        return PRESETS[spec.lower()]
    if p.suffix.lower() not in (".toml", ".json"):
        if p.is_file():
            raise InputError(
                f"robot file {spec}: unknown extension {p.suffix!r}; use .toml, .json, .urdf or"
                " .xml (MJCF)."
            )
        raise InputError(
            f"unknown robot {spec!r}: give one of {', '.join(PRESETS)} or a .toml, .json, .urdf"
            " or .xml (MJCF) file."
        )
    if not p.is_file():
        raise InputError(f"robot file {spec}: no such file.")
    try:
        text = p.read_text(encoding="utf-8")
        data = tomllib.loads(text) if p.suffix.lower() == ".toml" else json.loads(text)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"robot file {spec}: {' '.join(str(err).split())}") from None
    except RecursionError:  # (a file nested thousands of levels deep)
        raise InputError(f"robot file {spec}: nested too deeply to be a robot.") from None
    if not isinstance(data, dict):
        kind = type(data).__name__
        raise InputError(f"robot file {spec}: must hold a table of fields, got a {kind}.")
    unknown = sorted(set(data) - set(ROBOT_KEYS))
    if unknown:
        raise InputError(
            f"robot file {spec}: unknown key(s) {', '.join(unknown)}; allowed:"
            f" {', '.join(ROBOT_KEYS)}."
        )
    missing = [k for k in ("d1", "d3", "d5", "d7") if k not in data]
    if missing:
        raise InputError(f"robot file {spec}: missing link length(s) {', '.join(missing)} (m).")
    fields = {}
    for key, value in data.items():
        if key == "name":
            if not isinstance(value, str):
                raise InputError(f"robot file {spec}: name must be a string.")
            fields[key] = value
            continue
        if key in LIMIT_UNITS:
            fields[key] = _limits(value, LIMIT_UNITS[key], f"robot file {spec}: {key}")
            continue
        shape = FIELD_SHAPES[key]
        fields[key] = _numbers(value, shape, f"robot file {spec}: {key}")
    fields.setdefault("name", p.stem)
    try:
        return Robot(**fields)
    except ValueError as err:
        raise InputError(f"robot file {spec}: {' '.join(str(err).split())}") from None


def _description(spec: str, p: Path, kind: str, tip, tolerance) -> Robot:
    """The arm of a URDF or MJCF file (`kind`, see `description_kind`); its errors and
    `NearestSRSWarning` as one line."""
    from ..files import descriptions

    if not p.is_file():
        raise InputError(f"robot file {spec}: no such file.")
    options = {} if tolerance is None else {"tolerance": tolerance}
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", descriptions.NearestSRSWarning)
            if kind == "urdf":
                robot = descriptions.read_urdf(p, tip_link=tip, **options).robot
            else:
                robot = descriptions.read_mjcf(p, tip=tip, **options).robot
    except (ImportError, ValueError) as err:
        raise InputError(" ".join(str(err).split())) from None
    for w in caught:
        print(f"cobot-ik: warning: {' '.join(str(w.message).split())}", file=sys.stderr)
    return robot


def _numbers(value, shape: tuple[int, ...], where: str):
    """A number (shape ()) or nested lists of numbers of `shape`, as float64."""

    def ok(x, shape) -> bool:
        if not shape:
            return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
        return isinstance(x, list) and len(x) == shape[0] and all(ok(y, shape[1:]) for y in x)

    if not ok(value, shape):
        want = "a finite number" if not shape else f"{' x '.join(map(str, shape))} finite numbers"
        raise InputError(f"{where} must be {want}, got {value!r}.")
    return float(value) if not shape else np.asarray(value, dtype=np.float64)


def _limits(value, unit: str, where: str) -> np.ndarray:
    """7 positive numbers (inf allowed: no limit; NaN not), as float64; `unit` for the
    message."""

    def ok(x) -> bool:
        return isinstance(x, int | float) and not isinstance(x, bool) and x > 0  # (NaN fails)

    if not (isinstance(value, list) and len(value) == 7 and all(map(ok, value))):
        raise InputError(
            f"{where} must be 7 positive numbers ({unit}; inf for no limit), got {value!r}."
        )
    return np.asarray(value, dtype=np.float64)
