"""Acclaim ASF (skeleton) + AMC (motion), e.g. the CMU database, -> joint centres (metres, z up).

Parsed here (the format is small). Forward kinematics, vectorised over frames:

- Each bone has ``axis ax ay az ORDER`` -> C, and per-frame dof angles -> M (missing dofs are 0).
  Both are composed about fixed axes in the ORDER given (``XYZ`` -> Rz @ Ry @ Rx); the AMC values
  are matched to the bone's ``dof`` list by name. The bone's world rotation is
  ``R = R_parent @ C @ M @ C^-1`` and its far end is ``start + R @ (direction * length)``.
- The root's translation is the AMC's TX TY TZ (the ASF ``position`` when the AMC has none) and its
  rotation uses the ``:root order`` rotation channels and ``orientation`` / ``axis``.
- Points: ``root`` and, for every bone, a point named by the bone at its START (the joint it turns
  about: ``lfemur`` = hip centre, ``ltibia`` = knee, ``lfoot`` = ankle, ``ltoes`` = toe base, ``head``
  = top of the neck), plus ``<bone>_end`` at the far end of every bone without children (``ltoes_end``
  toe tip, ``head_end`` head top, ``lfingers_end``, ``lthumb_end``...). Bones with the same parent
  start at the same place (``lhipjoint``, ``rhipjoint`` and ``lowerback`` coincide with ``root``).
- Units: CMU's ``:units length L`` means the file's lengths are inches / L (``length 0.45`` ->
  0.0254 / 0.45 = 0.056444 m per unit); no ``length`` -> inches. ``units=`` overrides with a unit
  name or a number of metres per file unit. ``angle deg|rad`` from the ASF (an AMC ``:RADIANS`` /
  ``:DEGREES`` line wins).
- Axes: ASF/AMC is Y up: (x, y, z) -> (z, x, y), then a yaw so the subject faces +x at frame 0
  (from lfemur/rfemur), as for BVH.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..motion import MocapMotion
from . import _common as common
from .bvh import align_to_rep103

_DOF_AXES = {"rx": "x", "ry": "y", "rz": "z"}
_TRANS = {"tx": 0, "ty": 1, "tz": 2}


@dataclass
class AsfBone:
    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray  # degrees (or radians, per the file's angle unit)
    axis_order: str  # e.g. "XYZ"
    dof: list[str] = field(default_factory=list)  # e.g. ["rx", "ry", "rz"]
    parent: str = "root"
    children: list[str] = field(default_factory=list)


@dataclass
class AsfSkeleton:
    source: str
    length_unit: float | None  # the :units length value (None if absent)
    angle_unit: str  # "deg" | "rad"
    root_order: list[str]  # e.g. ["tx", "ty", "tz", "rx", "ry", "rz"]
    root_axis_order: str
    root_position: np.ndarray
    root_orientation: np.ndarray
    bones: dict[str, AsfBone]
    order: list[str]  # bones parents-first (hierarchy order)
    root_children: list[str]

    def metres_per_unit(self) -> float:
        return 0.0254 / self.length_unit if self.length_unit else 0.0254


def _axis_order(text: str, src: str, line: int) -> str:
    order = text.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise InputError(f"bad rotation order '{text}' (line {line}): use a permutation of XYZ", src)
    return order


def _nums3(tokens, what, src, line=None) -> np.ndarray:
    v = _nums(tokens[:3], what, src, line)
    if v.size != 3:
        raise InputError(f"{what} needs 3 numbers" + (f" (line {line})" if line else ""), src)
    return v


def _nums(tokens, what, src, line=None) -> np.ndarray:
    try:
        v = np.array([float(t) for t in tokens], dtype=float)
    except ValueError:
        raise InputError(f"bad numbers in {what}" + (f" (line {line})" if line else "") + f": {' '.join(tokens)}",
                         src) from None
    if not np.isfinite(v).all():
        raise InputError(f"NaN/inf in {what}" + (f" (line {line})" if line else ""), src)
    return v


def read_asf(path) -> AsfSkeleton:
    p = common.check_readable(path)
    src = str(p)
    text = common.read_text(p)
    lines = text.splitlines()
    section = None
    length_unit = None
    angle_unit = "deg"
    root_order = ["tx", "ty", "tz", "rx", "ry", "rz"]
    root_axis = "XYZ"
    root_pos = np.zeros(3)
    root_ori = np.zeros(3)
    bones: dict[str, AsfBone] = {}
    cur: dict | None = None
    hierarchy: list[tuple[str, list[str], int]] = []
    saw_bonedata = False
    for ln_no, raw in enumerate(lines, start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith(":"):
            parts = line.split()
            section = parts[0][1:].lower()
            if section == "bonedata":
                saw_bonedata = True
            continue
        toks = line.split()
        key = toks[0].lower()
        if section == "units":
            if key == "length" and len(toks) > 1:
                length_unit = float(_nums(toks[1:2], "units length", src, ln_no)[0])  # toks[1] exists
                if length_unit <= 0:
                    raise InputError(f"units length must be positive (line {ln_no})", src)
            elif key == "angle" and len(toks) > 1:
                angle_unit = "rad" if toks[1].lower().startswith("rad") else "deg"
        elif section == "root":
            if key == "order":
                root_order = [t.lower() for t in toks[1:]]
                bad = [t for t in root_order if t not in _DOF_AXES and t not in _TRANS]
                if bad or len(set(root_order)) != len(root_order):
                    raise InputError(f"bad root order {' '.join(toks[1:])} (line {ln_no})", src)
            elif key == "axis" and len(toks) > 1:
                root_axis = _axis_order(toks[1], src, ln_no)
            elif key == "position":
                root_pos = _nums3(toks[1:], "root position", src, ln_no)
            elif key == "orientation":
                root_ori = _nums3(toks[1:], "root orientation", src, ln_no)
        elif section == "bonedata":
            if key == "begin":
                cur = {"line": ln_no}
            elif key == "end":
                if cur is None:
                    raise InputError(f"'end' without 'begin' in :bonedata (line {ln_no})", src)
                if "name" not in cur:
                    raise InputError(f"a bone without a name (line {cur['line']})", src)
                for need in ("direction", "length"):
                    if need not in cur:
                        raise InputError(f"bone '{cur['name']}' has no {need} (line {cur['line']})", src)
                b = AsfBone(cur["name"], cur["direction"], cur["length"], cur.get("axis", np.zeros(3)),
                            cur.get("axis_order", "XYZ"), cur.get("dof", []))
                if b.name in bones or b.name == "root":
                    raise InputError(f"bone name '{b.name}' used twice (line {cur['line']})", src)
                bones[b.name] = b
                cur = None
            elif cur is not None:
                if key == "name" and len(toks) > 1:
                    cur["name"] = toks[1]
                elif key == "direction":
                    cur["direction"] = _nums3(toks[1:], "bone direction", src, ln_no)
                elif key == "length":
                    v = _nums(toks[1:2], "bone length", src, ln_no)
                    if v.size != 1:
                        raise InputError(f"bone length needs a number (line {ln_no})", src)
                    cur["length"] = float(v[0])
                elif key == "axis":
                    cur["axis"] = _nums3(toks[1:], "bone axis", src, ln_no)
                    cur["axis_order"] = _axis_order(toks[4] if len(toks) > 4 else "XYZ", src, ln_no)
                elif key == "dof":
                    dof = [t.lower() for t in toks[1:]]
                    bad = [d for d in dof if d not in _DOF_AXES and d not in _TRANS and d != "l"]
                    if bad:
                        raise InputError(f"unknown dof {', '.join(bad)} (line {ln_no})", src)
                    cur["dof"] = dof
        elif section == "hierarchy":
            if key in ("begin", "end"):
                continue
            hierarchy.append((toks[0], toks[1:], ln_no))
    if not saw_bonedata or not bones:
        raise InputError("not an ASF skeleton: no :bonedata bones", src)
    if not hierarchy:
        raise InputError("the ASF has no :hierarchy", src)
    root_children: list[str] = []
    for parent, children, ln_no in hierarchy:
        if parent != "root" and parent not in bones:
            raise InputError(f"hierarchy names an unknown bone '{parent}' (line {ln_no})", src)
        for c in children:
            if c not in bones:
                raise InputError(f"hierarchy names an unknown bone '{c}' (line {ln_no})", src)
            bones[c].parent = parent
            if parent == "root":
                root_children.append(c)
            else:
                bones[parent].children.append(c)
    order: list[str] = []

    def visit(name: str, trail: set):
        if name in trail:
            raise InputError(f"the hierarchy has a loop through '{name}'", src)
        order.append(name)
        for c in bones[name].children:
            visit(c, trail | {name})

    for c in root_children:
        visit(c, set())
    missing = [n for n in bones if n not in order]
    if missing:
        raise InputError(f"bones not connected to the root: {', '.join(missing)}", src)
    return AsfSkeleton(src, length_unit, angle_unit, root_order, root_axis, root_pos, root_ori, bones, order,
                       root_children)


def _euler(order: str, angles: np.ndarray) -> np.ndarray:
    """(T,3,3) rotation about fixed axes applied in ``order`` (first letter first): XYZ -> Rz@Ry@Rx.

    ``angles`` (T,3) are given in x, y, z slots (radians).
    """
    slot = {"x": 0, "y": 1, "z": 2}
    rot = None
    for ax in order.lower():
        r = common.elementary_rotations(ax, angles[:, slot[ax]])
        rot = r if rot is None else r @ rot
    return rot


def read_amc_values(path, skel: AsfSkeleton) -> tuple[np.ndarray, dict[str, np.ndarray], str | None, list[str]]:
    """Per-frame root values (T, len(root_order)) and bone dof values {bone: (T, len(dof))}."""
    p = common.check_readable(path)
    src = str(p)
    text = common.read_text(p)
    angle_override = None
    notes: list[str] = []
    frame_rows: list[dict[str, list[str]]] = []
    cur: dict[str, list[str]] | None = None
    frame_numbers: list[int] = []
    for ln_no, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith(":"):
            key = line[1:].split()[0].upper() if len(line) > 1 else ""
            if key == "RADIANS":
                angle_override = "rad"
            elif key == "DEGREES":
                angle_override = "deg"
            continue
        toks = line.split()
        if len(toks) == 1 and toks[0].isdigit():
            cur = {}
            frame_rows.append(cur)
            frame_numbers.append(int(toks[0]))
            continue
        if cur is None:
            raise InputError(f"motion values before the first frame number (line {ln_no}): not an AMC file?", src)
        name = toks[0]
        frame = len(frame_rows) - 1
        if name != "root" and name not in skel.bones:
            raise InputError(f"the AMC moves bone '{name}', which the ASF {Path(skel.source).name} does not define "
                             f"(line {ln_no}): wrong skeleton file?", src, frame=frame)
        if name in cur:
            raise InputError(f"bone '{name}' given twice in one frame (line {ln_no})", src, frame=frame)
        cur[name] = toks[1:] + [str(ln_no)]
    if not frame_rows:
        raise InputError("no frames in the AMC file (empty motion)", src)
    n = len(frame_rows)
    if frame_numbers != list(range(frame_numbers[0], frame_numbers[0] + n)):
        notes.append("AMC frame numbers are not consecutive; frames taken in file order")

    def collect(name: str, width: int) -> np.ndarray:
        out = np.zeros((n, width))
        if width == 0:
            return out
        missing = 0
        for f, row in enumerate(frame_rows):
            vals = row.get(name)
            if vals is None:
                missing += 1
                if f > 0:
                    out[f] = out[f - 1]
                continue
            ln_no = vals[-1]
            toks = vals[:-1]
            if len(toks) != width:
                raise InputError(f"bone '{name}' has {len(toks)} values, its dof needs {width} (line {ln_no})",
                                 src, frame=f)
            try:
                out[f] = [float(t) for t in toks]
            except ValueError:
                raise InputError(f"not a number in bone '{name}' (line {ln_no}): {' '.join(toks)}", src,
                                 frame=f) from None
            if not np.isfinite(out[f]).all():
                raise InputError(f"NaN/inf in bone '{name}' (line {ln_no})", src, frame=f)
        if missing:
            notes.append(f"bone '{name}' missing in {missing} frames: previous values held")
        return out

    root_vals = collect("root", len(skel.root_order))
    dofs = {b: collect(b, len(skel.bones[b].dof)) for b in skel.order if skel.bones[b].dof}
    return root_vals, dofs, angle_override, notes


def forward_kinematics(skel: AsfSkeleton, root_vals: np.ndarray, dofs: dict[str, np.ndarray], angle_unit: str,
                       scale: float):
    n = root_vals.shape[0]
    to_rad = (lambda a: np.deg2rad(a)) if angle_unit == "deg" else (lambda a: np.asarray(a, dtype=float))
    # root
    trans = np.broadcast_to(skel.root_position, (n, 3)).copy()
    rot_ang = np.zeros((n, 3))
    rot_order = ""
    has_t = False
    for k, ch in enumerate(skel.root_order):
        if ch in _TRANS:
            if not has_t:
                trans[:] = 0.0
                has_t = True
            trans[:, _TRANS[ch]] = root_vals[:, k]
        elif ch in _DOF_AXES:
            rot_ang[:, "xyz".index(_DOF_AXES[ch])] = root_vals[:, k]
            rot_order += _DOF_AXES[ch]
    if not has_t:
        trans = np.broadcast_to(skel.root_position, (n, 3)).copy()
    c_root = _euler(skel.root_axis_order, to_rad(skel.root_orientation)[None, :])[0]
    m_root = _euler(rot_order or "xyz", to_rad(rot_ang))
    r_root = c_root @ m_root @ c_root.T
    names = ["root"]
    positions = [trans * scale]
    depth = {"root": 0}
    start: dict[str, np.ndarray] = {}
    grot: dict[str, np.ndarray] = {"root": r_root}
    gend: dict[str, np.ndarray] = {"root": trans * scale}
    bones_out: list[tuple[str, str]] = []
    point_of = {"root": "root"}
    for bname in skel.order:
        b = skel.bones[bname]
        parent = b.parent
        c = _euler(b.axis_order, to_rad(b.axis)[None, :])[0]
        ang = np.zeros((n, 3))
        if bname in dofs:
            vals = dofs[bname]
            for k, d in enumerate(b.dof):
                if d in _DOF_AXES:
                    ang[:, "xyz".index(_DOF_AXES[d])] = vals[:, k]
        m = _euler(b.axis_order, to_rad(ang))
        r = grot[parent] @ (c @ m @ c.T)
        s = gend[parent]
        start[bname] = s
        vec = b.direction * b.length * scale
        e = s + np.einsum("tij,j->ti", r, vec)
        grot[bname] = r
        gend[bname] = e
        names.append(bname)
        positions.append(s)
        depth[bname] = depth[point_of[parent]] + 1
        point_of[bname] = bname
        bones_out.append((point_of[parent], bname))
        if not b.children:
            en = f"{bname}_end"
            names.append(en)
            positions.append(e)
            depth[en] = depth[bname] + 1
            bones_out.append((bname, en))
    return np.stack(positions, axis=1), names, bones_out, depth


def read_asf_amc(
    amc_path,
    asf=None,
    *,
    units=None,
    up_axis=None,
    mass_kg: float | None = None,
    height_m: float | None = None,
    terms: str | None = None,
    face_x: bool = True,
    rate_hz: float = 120.0,
    check_units: bool = True,
) -> MocapMotion:
    """Joint centres of an AMC motion with its ASF skeleton; see the module docstring.

    ``asf``: the skeleton file; by default the single .asf beside the .amc (same name, or the
    CMU ``<subject>_<trial>.amc`` -> ``<subject>.asf`` / ``<subject>_*.asf`` pattern).
    """
    amc = common.check_readable(amc_path)
    src = str(amc)
    asf_path = Path(asf) if asf is not None else find_asf(amc)
    skel = read_asf(asf_path)
    root_vals, dofs, angle_override, notes = read_amc_values(amc, skel)
    angle_unit = angle_override or skel.angle_unit
    if units is None:
        scale = skel.metres_per_unit()
        units_label = (f"ASF length {skel.length_unit:g} ({scale:.6g} m per unit)" if skel.length_unit
                       else "inches (ASF has no :units length)")
        notes.append(f"lengths: {units_label}")
    else:
        scale = common.unit_scale(units, src)
        units_label = str(units)
    pos, names, bones, depth = forward_kinematics(skel, root_vals, dofs, angle_unit, scale)
    if check_units:
        common.check_size_plausible(pos, scale, units_label, "units", src, "joints",
                                    "" if units is None else " (or leave units unset to use the ASF :units length)")
    pos = align_to_rep103(pos, names, depth, up_axis or "y", src, notes, face_x)
    notes.append(f"skeleton: {asf_path}")
    notes.append(f"AMC files carry no frame rate: {rate_hz:g} Hz assumed (the CMU database's rate)")
    t = terms if terms is not None else common.terms_for(amc)
    if t == common.UNKNOWN_TERMS:
        t = common.terms_for(asf_path)
    return MocapMotion(
        point_names=names, positions=pos, rate_hz=float(rate_hz), kind="joints", source=src, terms=t,
        subject_mass_kg=float(mass_kg) if mass_kg is not None else None,
        subject_height_m=float(height_m) if height_m is not None else None,
        bones=bones, gaps={}, warnings=notes,
    )


def find_asf(amc: Path) -> Path:
    src = str(amc)
    folder = amc.parent
    stem = amc.stem
    cands = [folder / f"{stem}.asf"]
    m = re.match(r"^(.*?)(\d+)_(\d+)(.*)$", stem)
    if m:
        pre, subj = m.group(1), m.group(2)
        cands.append(folder / f"{pre}{subj}.asf")
        cands += sorted(folder.glob(f"{pre}{subj}_*.asf"))
        cands += sorted(folder.glob(f"{pre}{subj}.asf"))
    for c in cands:
        if c.is_file():
            return c
    others = sorted(folder.glob("*.asf"))
    if len(others) == 1:
        return others[0]
    if not others:
        raise InputError("no .asf skeleton beside the .amc motion: pass asf=<path to the .asf>", src)
    raise InputError(f"several .asf files beside the .amc ({', '.join(o.name for o in others)}): pass asf=", src)
