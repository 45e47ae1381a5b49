"""Shared pieces of the importers: units, axes, licence terms, sanity checks.

World frame of every importer (REP-103): metres, z up, x forward, y left, right-handed.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from ..errors import InputError

# Metres per file unit for the unit names files use (and the ``units=`` option accepts).
UNIT_SCALES = {
    "m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0,
    "dm": 0.1,
    "cm": 0.01, "centimeter": 0.01, "centimeters": 0.01, "centimetre": 0.01, "centimetres": 0.01,
    "mm": 0.001, "millimeter": 0.001, "millimeters": 0.001, "millimetre": 0.001, "millimetres": 0.001,
    "in": 0.0254, "inch": 0.0254, "inches": 0.0254,
    "ft": 0.3048, "feet": 0.3048,
}

# Licence / attribution of the files we know, by file-name pattern (case-insensitive).
CMU_TERMS = (
    "CMU Graphics Lab Motion Capture Database, mocap.cs.cmu.edu; free for research and commercial use, "
    "no resale; created with funding from NSF EIA-0196217."
)
BTK_TERMS = "BTKData sample (Biomechanical ToolKit), BSD-3"
EZC3D_TERMS = "pyomeca/ezc3d test file, MIT"
UNKNOWN_TERMS = "unknown"
_TERMS_BY_NAME = [
    (re.compile(r"^cmu[_\-]", re.I), CMU_TERMS),
    (re.compile(r"functionalwalk", re.I), BTK_TERMS),
    (re.compile(r"ezc3d", re.I), EZC3D_TERMS),
]

# A person (or skeleton) seen in one frame spans between these sizes along its largest axis.
PERSON_MIN_EXTENT_M = 0.3
PERSON_MAX_EXTENT_M = 5.0


def terms_for(path: str | os.PathLike) -> str:
    name = Path(path).name
    for pattern, terms in _TERMS_BY_NAME:
        if pattern.search(name):
            return terms
    return UNKNOWN_TERMS


def unit_scale(units, source: str, what: str = "units") -> float:
    """Metres per file unit for a unit name ('mm', 'm', 'cm', 'in', ...) or a positive number."""
    if isinstance(units, (int, float)) and not isinstance(units, bool):
        if np.isfinite(units) and units > 0:
            return float(units)
        raise InputError(f"{what}={units!r}: a numeric scale must be a positive number of metres per unit", source)
    key = str(units).strip().lower()
    if key in UNIT_SCALES:
        return UNIT_SCALES[key]
    raise InputError(
        f"unknown {what} {units!r} (use one of m, cm, mm, in, or a number of metres per file unit)", source
    )


def units_name(scale: float) -> str:
    for name in ("m", "cm", "mm", "in"):
        if np.isclose(UNIT_SCALES[name], scale):
            return name
    return f"{scale:g} m per unit"


# Rotation taking a file's coordinates to z-up REP-103 coordinates, by the file's up axis. Y up (BVH,
# Acclaim, many C3D): the file's +z (the usual facing direction) becomes +x, its +x (the subject's
# left when facing +z) becomes +y and its +y becomes +z: a cyclic permutation, so right-handedness is
# kept (det = +1). X up: +x -> +z, +y -> +x, +z -> +y (also cyclic).
UP_AXIS_ROTATIONS = {
    "z": np.eye(3),
    "y": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "x": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
}


def up_axis_rotation(up_axis: str, source: str) -> np.ndarray:
    key = str(up_axis).strip().lower().lstrip("+")
    if key not in UP_AXIS_ROTATIONS:
        raise InputError(f"up_axis={up_axis!r}: use 'x', 'y' or 'z' (the file's vertical axis, pointing up)", source)
    return UP_AXIS_ROTATIONS[key]


def rotate_points(positions: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Apply a 3x3 rotation to (..., 3) points."""
    if np.allclose(rot, np.eye(3)):
        return positions
    return positions @ rot.T


def check_size_plausible(positions: np.ndarray, scale: float, units_label: str, option_hint: str, source: str,
                         kind: str = "markers", extra_hint: str = "") -> None:
    """Raise InputError when a person's per-frame bounding box says the length units are wrong.

    ``positions`` are already in metres (after ``scale``). The test is on the median over frames of
    the largest axis of each frame's bounding box, so a long walk does not trip it.
    """
    pos = np.asarray(positions, dtype=float)
    if pos.size == 0:
        return
    finite = np.isfinite(pos).all(axis=2)
    counts = finite.sum(axis=1)
    frames = counts >= 2
    if not frames.any():
        return
    lo = np.nanmin(np.where(finite[..., None], pos, np.nan)[frames], axis=1)
    hi = np.nanmax(np.where(finite[..., None], pos, np.nan)[frames], axis=1)
    extent = float(np.median(np.max(hi - lo, axis=1)))
    if PERSON_MIN_EXTENT_M <= extent <= PERSON_MAX_EXTENT_M:
        return
    raw_extent = extent / scale
    suggestion = None
    for name in ("m", "cm", "mm", "in"):
        e = raw_extent * UNIT_SCALES[name]
        if 0.5 <= e <= 2.5:
            suggestion = name
            break
    hint = f"; try {option_hint}='{suggestion}'" if suggestion else f"; pass {option_hint}= with the file's real length unit"
    raise InputError(
        f"the {kind} span {extent:.3g} m in a typical frame when read as '{units_label}' (a person spans "
        f"{PERSON_MIN_EXTENT_M}-{PERSON_MAX_EXTENT_M} m): this looks like the wrong units{hint}{extra_hint}",
        source,
    )


def _swap_case_like(word: str, like: str) -> str:
    if like.isupper():
        return word.upper()
    if like[0].isupper():
        return word.capitalize()
    return word.lower()


def left_right_pairs(names: list[str]) -> list[tuple[str, str]]:
    """(left, right) name pairs differing only by a side prefix/suffix (lThigh/rThigh, LeftUpLeg/RightUpLeg, L_HEE/R_HEE)."""
    have = set(names)
    pairs = []
    for name in names:
        cands = []
        if name[:4].lower() == "left" and len(name) > 4:
            cands.append(_swap_case_like("right", name[:4]) + name[4:])
        if name[-4:].lower() == "left" and len(name) > 4:
            cands.append(name[:-4] + _swap_case_like("right", name[-4:]))
        if name[:1] in ("l", "L") and len(name) > 1:
            cands.append(("R" if name[0] == "L" else "r") + name[1:])
        for c in cands:
            if c in have and c != name:
                pairs.append((name, c))
                break
    return pairs


def facing_yaw(positions0: np.ndarray, names: list[str], depth: dict[str, int]) -> tuple[float, tuple[str, str]] | None:
    """Yaw (rad) of the subject's forward direction at one frame, from the shallowest left/right joint pair.

    Forward = left x up (REP-103: x = y cross z). None when no usable pair exists.
    """
    idx = {n: i for i, n in enumerate(names)}
    pairs = sorted(left_right_pairs(names), key=lambda p: (depth.get(p[0], 99), p[0]))
    for left, right in pairs:
        d = positions0[idx[left]] - positions0[idx[right]]
        d[2] = 0.0
        if not np.isfinite(d).all() or np.hypot(d[0], d[1]) < 0.05:
            continue
        fwd = np.array([d[1], -d[0]])
        return float(np.arctan2(fwd[1], fwd[0])), (left, right)
    return None


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def elementary_rotations(axis: str, angles: np.ndarray) -> np.ndarray:
    """(T,3,3) rotation matrices about 'x', 'y' or 'z' by ``angles`` (radians, shape (T,))."""
    angles = np.asarray(angles, dtype=float)
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros(angles.shape + (3, 3))
    a = axis.lower()
    if a == "x":
        out[..., 0, 0] = 1
        out[..., 1, 1] = c
        out[..., 1, 2] = -s
        out[..., 2, 1] = s
        out[..., 2, 2] = c
    elif a == "y":
        out[..., 1, 1] = 1
        out[..., 0, 0] = c
        out[..., 0, 2] = s
        out[..., 2, 0] = -s
        out[..., 2, 2] = c
    elif a == "z":
        out[..., 2, 2] = 1
        out[..., 0, 0] = c
        out[..., 0, 1] = -s
        out[..., 1, 0] = s
        out[..., 1, 1] = c
    else:
        raise ValueError(f"rotation axis must be x, y or z, got {axis!r}")
    return out


def check_readable(path: str | os.PathLike) -> Path:
    p = Path(path)
    if not p.exists():
        raise InputError("file not found", str(p))
    if p.is_dir():
        raise InputError("is a folder, not a motion file", str(p))
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror})", str(p)) from None
    if size == 0:
        raise InputError("the file is empty (0 bytes)", str(p))
    return p


def read_text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror})", str(path)) from None
    if b"\x00" in raw[:4096]:
        raise InputError("not a text file (binary data found): corrupt, or the wrong file type", str(path))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    if not text.strip():
        raise InputError("the file is empty (only whitespace)", str(path))
    return text
