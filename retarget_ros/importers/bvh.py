"""BVH skeleton motion -> joint centres in world coordinates (metres, z up), by forward kinematics.

The hierarchy (joints, offsets, channel lists) is parsed by the ``bvh`` package from the text up to
``Frame Time:``; the frame values are parsed with numpy (the package's per-character tokenizer is
too slow for whole files). Forward kinematics is vectorised over frames with numpy.

Conventions:
- Each joint's local transform is ``T(offset) * R``; ``R`` is the product of its rotation channels in
  the order listed (``Zrotation Xrotation Yrotation`` -> Rz @ Rx @ Ry), any order and subset allowed.
  Position channels replace the matching offset components (usually only the root has them).
- Points are named by the file's joint names; an End Site becomes ``<parent>_end`` (``<parent>_end2``...
  if a joint has several). ``bones`` holds (parent, child) point pairs.
- BVH has no units field: ``units=None`` infers m / cm / mm / in from the skeleton size (a warning
  says so); pass ``units=`` to force. BVH is Y up: the fixed rotation (x, y, z) -> (z, x, y) makes it
  z up with its +z (the usual facing direction) as +x; then a yaw about z turns the subject to face
  +x at frame 0, from the shallowest left/right joint pair (e.g. lThigh/rThigh). Both are noted in
  ``motion.warnings``.
"""

from __future__ import annotations

import re

import numpy as np

from ..errors import InputError
from ..motion import MocapMotion
from . import _common as common

_MOTION_RE = re.compile(r"^[ \t]*MOTION[ \t]*\r?$", re.M)
_FRAMES_RE = re.compile(r"^[ \t]*Frames:[ \t]*(\S+)[ \t]*\r?$", re.M)
_FTIME_RE = re.compile(r"^[ \t]*Frame[ \t]+Time:[ \t]*(\S+)[ \t]*\r?$", re.M)
_ROT = {"xrotation": "x", "yrotation": "y", "zrotation": "z"}
_POS = {"xposition": 0, "yposition": 1, "zposition": 2}


class _Joint:
    __slots__ = ("name", "parent", "offset", "channels", "first_channel", "ends", "depth")

    def __init__(self, name, parent, offset, channels, first_channel, depth):
        self.name = name
        self.parent = parent
        self.offset = offset
        self.channels = channels
        self.first_channel = first_channel
        self.ends: list[np.ndarray] = []
        self.depth = depth


def _floats(tokens, what: str, src: str) -> np.ndarray:
    try:
        vals = np.array([float(t) for t in tokens], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"bad numbers in {what}: {' '.join(map(str, tokens))}", src) from None
    if not np.isfinite(vals).all():
        raise InputError(f"non-finite numbers in {what}: {' '.join(map(str, tokens))}", src)
    return vals


def parse_hierarchy(header: str, src: str) -> list[_Joint]:
    """Joints in file (depth-first) order, with offsets, channels and end sites, via the bvh package."""
    try:
        import bvh as bvh_pkg
    except ImportError as exc:  # pragma: no cover
        raise InputError(f"cannot read BVH files: the bvh package is not installed ({exc})", src) from None
    if header.count("{") != header.count("}"):
        raise InputError(f"corrupt BVH hierarchy: {header.count('{')} '{{' but {header.count('}')} '}}'", src)
    try:
        doc = bvh_pkg.Bvh(header)
        roots = list(doc.root.filter("ROOT"))
    except Exception as exc:  # noqa: BLE001 - the package raises IndexError & co on bad text
        raise InputError(f"corrupt BVH hierarchy ({type(exc).__name__}: {exc})", src) from None
    if not roots:
        raise InputError("no ROOT joint in the BVH HIERARCHY section", src)
    if len(roots) > 1:
        raise InputError(f"{len(roots)} ROOT joints: only one skeleton per BVH file is supported", src)
    joints: list[_Joint] = []
    names: set[str] = set()
    channel_count = 0

    def visit(node, parent: _Joint | None, depth: int):
        nonlocal channel_count
        if len(node.value) < 2:
            raise InputError(f"a {node.value[0]} has no name", src)
        name = " ".join(node.value[1:])
        if name in names:
            raise InputError(f"joint name '{name}' used twice", src)
        names.add(name)
        try:
            off = node["OFFSET"]
        except IndexError:
            off = None
        if off is None or len(off) < 3:
            raise InputError(f"joint '{name}' has no OFFSET x y z", src)
        offset = _floats(off[:3], f"OFFSET of '{name}'", src)
        try:
            ch = node["CHANNELS"]
        except IndexError:
            ch = ["0"]
        try:
            n = int(ch[0])
        except (TypeError, ValueError, IndexError):
            raise InputError(f"bad CHANNELS line for joint '{name}'", src) from None
        chans = [c.lower() for c in ch[1:]]
        if len(chans) != n:
            raise InputError(f"joint '{name}' declares {n} channels but lists {len(chans)}", src)
        for c in chans:
            if c not in _ROT and c not in _POS:
                raise InputError(f"joint '{name}' has an unknown channel '{c}'", src)
        j = _Joint(name, parent, offset, chans, channel_count, depth)
        channel_count += n
        joints.append(j)
        for child in node.children:
            key = child.value[0] if child.value else ""
            if key == "JOINT":
                visit(child, j, depth + 1)
            elif key == "End":
                try:
                    eo = child["OFFSET"]
                except IndexError:
                    eo = None
                if eo is None or len(eo) < 3:
                    raise InputError(f"End Site of '{name}' has no OFFSET", src)
                j.ends.append(_floats(eo[:3], f"End Site OFFSET of '{name}'", src))

    visit(roots[0], None, 0)
    return joints


def parse_frames(body: str, n_frames: int, n_channels: int, src: str) -> np.ndarray:
    """(frames, channels) values from the text after ``Frame Time:``; errors name the frame."""
    lines = [ln for ln in body.splitlines() if ln.strip()]
    if n_frames == 0:
        raise InputError("the BVH MOTION section declares 0 frames (empty motion)", src)
    if len(lines) < n_frames:
        raise InputError(
            f"truncated BVH: 'Frames: {n_frames}' but the data ends after {len(lines)} frames", src, frame=len(lines)
        )
    lines = lines[:n_frames]
    try:
        values = np.array(" ".join(lines).split(), dtype=float)
    except ValueError:
        values = None
    if values is None or values.size != n_frames * n_channels:
        for i, ln in enumerate(lines):
            toks = ln.split()
            if len(toks) != n_channels:
                raise InputError(
                    f"frame has {len(toks)} values, the hierarchy needs {n_channels}"
                    + (" (file cut short?)" if i == n_frames - 1 else ""), src, frame=i)
            try:
                [float(t) for t in toks]
            except ValueError:
                bad = next(t for t in toks if not _is_float(t))
                raise InputError(f"not a number: '{bad}'", src, frame=i) from None
        raise InputError("cannot parse the MOTION values", src)  # pragma: no cover
    values = values.reshape(n_frames, n_channels)
    bad = ~np.isfinite(values)
    if bad.any():
        f, c = np.argwhere(bad)[0]
        raise InputError(
            f"NaN/inf in the motion data (channel {c}; {int(bad.any(axis=1).sum())} frames affected)", src, frame=int(f)
        )
    return values


def _is_float(t: str) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def local_rotations(channels: list[str], values: np.ndarray, degrees: bool = True) -> np.ndarray | None:
    """(T,3,3) product of the rotation channels in listed order; None when there are none."""
    rot = None
    for k, ch in enumerate(channels):
        if ch not in _ROT:
            continue
        ang = np.deg2rad(values[:, k]) if degrees else values[:, k]
        r = common.elementary_rotations(_ROT[ch], ang)
        rot = r if rot is None else rot @ r
    return rot


def forward_kinematics(joints: list[_Joint], values: np.ndarray, length_scale: float):
    """World positions (T, P, 3) in file axes and metres, point names, bones, depth per point."""
    n_frames = values.shape[0]
    names: list[str] = []
    bones: list[tuple[str, str]] = []
    depth: dict[str, int] = {}
    pos_list = []
    glob_rot: dict[str, np.ndarray] = {}
    glob_pos: dict[str, np.ndarray] = {}
    eye = np.broadcast_to(np.eye(3), (n_frames, 3, 3))
    for j in joints:
        vals = values[:, j.first_channel: j.first_channel + len(j.channels)]
        trans = np.broadcast_to(j.offset, (n_frames, 3)).copy()
        for k, ch in enumerate(j.channels):
            if ch in _POS:
                trans[:, _POS[ch]] = vals[:, k]
        trans *= length_scale
        rot = local_rotations(j.channels, vals)
        if j.parent is None:
            p = trans
            r = rot if rot is not None else eye
        else:
            rp = glob_rot[j.parent.name]
            p = glob_pos[j.parent.name] + np.einsum("tij,tj->ti", rp, trans)
            r = rp @ rot if rot is not None else rp
            bones.append((j.parent.name, j.name))
        glob_rot[j.name] = r
        glob_pos[j.name] = p
        names.append(j.name)
        depth[j.name] = j.depth
        pos_list.append(p)
        for e, off in enumerate(j.ends):
            ename = f"{j.name}_end" if e == 0 else f"{j.name}_end{e + 1}"
            pe = p + np.einsum("tij,j->ti", r, off * length_scale)
            names.append(ename)
            depth[ename] = j.depth + 1
            bones.append((j.name, ename))
            pos_list.append(pe)
    return np.stack(pos_list, axis=1), names, bones, depth


def infer_length_scale(joints: list[_Joint]) -> tuple[float, float]:
    """Metres per unit from the skeleton's rest-pose size (largest extent of joints + end sites)."""
    pts = {}
    allp = []
    for j in joints:
        base = pts[j.parent.name] if j.parent is not None else np.zeros(3)
        p = base + (j.offset if j.parent is not None else 0.0)
        pts[j.name] = p
        allp.append(p)
        for off in j.ends:
            allp.append(p + off)
    allp = np.array(allp)
    extent = float(np.max(allp.max(axis=0) - allp.min(axis=0))) if len(allp) > 1 else 0.0
    for name in ("m", "cm", "mm", "in"):
        if 0.4 <= extent * common.UNIT_SCALES[name] <= 2.6:
            return common.UNIT_SCALES[name], extent
    return 1.0, extent


def align_to_rep103(positions: np.ndarray, names: list[str], depth: dict[str, int], up_axis: str, src: str,
                    notes: list[str], face_x: bool = True) -> np.ndarray:
    rot = common.up_axis_rotation(up_axis, src)
    pos = common.rotate_points(positions, rot)
    if up_axis.lower().lstrip("+") != "z":
        notes.append(f"file is {up_axis.upper().lstrip('+')} up: fixed rotation to z up "
                     "(file (x, y, z) -> world (z, x, y))" if up_axis.lower().lstrip('+') == 'y' else
                     f"file is {up_axis.upper()} up: rotated to z up")
    if face_x:
        fy = common.facing_yaw(pos[0], names, depth)
        if fy is None:
            notes.append("no left/right joint pair found: heading left as in the file")
        else:
            yaw, pair = fy
            pos = common.rotate_points(pos, common.rot_z(-yaw))
            notes.append(f"rotated {np.rad2deg(-yaw):+.1f} deg about z so the subject faces +x at frame 0 "
                         f"(from {pair[0]}/{pair[1]})")
    return pos


def read_bvh(
    path,
    *,
    units=None,
    up_axis=None,
    mass_kg: float | None = None,
    height_m: float | None = None,
    terms: str | None = None,
    face_x: bool = True,
    check_units: bool = True,
) -> MocapMotion:
    """Joint centres of a BVH file; see the module docstring."""
    p = common.check_readable(path)
    src = str(p)
    text = common.read_text(p)
    if not re.search(r"^\s*HIERARCHY\b", text, re.M):
        raise InputError("not a BVH file: no HIERARCHY section", src)
    m = _MOTION_RE.search(text)
    if not m:
        raise InputError("no MOTION section: the BVH file holds a skeleton but no motion (or was cut short)", src)
    header, motion = text[: m.start()], text[m.end():]
    fm = _FRAMES_RE.search(motion)
    tm = _FTIME_RE.search(motion)
    if not fm or not tm or tm.start() < fm.start():
        raise InputError("the MOTION section needs 'Frames: N' then 'Frame Time: dt' lines", src)
    try:
        n_frames = int(fm.group(1))
        dt = float(tm.group(1))
    except ValueError:
        raise InputError(f"bad 'Frames:' or 'Frame Time:' value ({fm.group(1)!r}, {tm.group(1)!r})", src) from None
    if n_frames < 0:
        raise InputError(f"negative frame count {n_frames}", src)
    if not np.isfinite(dt) or dt <= 0:
        raise InputError(f"Frame Time must be positive, got {tm.group(1)}", src)
    joints = parse_hierarchy(header, src)
    n_channels = sum(len(j.channels) for j in joints)
    if n_channels == 0:
        raise InputError("the hierarchy has no channels: nothing moves", src)
    values = parse_frames(motion[tm.end():], n_frames, n_channels, src)
    notes: list[str] = []
    if units is None:
        scale, extent = infer_length_scale(joints)
        units_label = common.units_name(scale)
        notes.append(f"BVH has no units field: '{units_label}' inferred from the skeleton size "
                     f"({extent:.3g} file units); pass units= to override")
    else:
        scale = common.unit_scale(units, src)
        units_label = str(units)
    pos, names, bones, depth = forward_kinematics(joints, values, scale)
    rate = 1.0 / dt
    if abs(rate - round(rate)) < 0.01:
        rate = float(round(rate))
    if check_units:
        common.check_size_plausible(pos, scale, units_label, "units", src, "joints")
    pos = align_to_rep103(pos, names, depth, up_axis or "y", src, notes, face_x)
    return MocapMotion(
        point_names=names, positions=pos, rate_hz=rate, kind="joints", source=src,
        terms=terms if terms is not None else common.terms_for(p),
        subject_mass_kg=float(mass_kg) if mass_kg is not None else None,
        subject_height_m=float(height_m) if height_m is not None else None,
        bones=bones, gaps={}, warnings=notes,
    )
