"""C3D markers and force plates through ezc3d, into a MocapMotion (metres, z up, lab frame).

Markers: model outputs stored as points (POINT:ANGLES/FORCES/MOMENTS/POWERS/SCALARS/REACTIONS and
any other POINT:TYPE_GROUPS list), unlabelled points (empty names, '*12', '#', 'Unlabeled 3') and
points never seen in the trial are dropped; their names are listed in ``motion.warnings``.
Samples with a negative residual or exactly (0, 0, 0) are unseen (NaN). Short gaps are filled
(see gaps.py).

Force plates: ezc3d computes each plate's force and moment in the lab frame at analog rate; we
average them over a box window of one marker period centred on each marker frame, convert to N and
N*m, check the sign (the force must be the ground reaction on the body: Fz > 0 while standing) and
compute the centre of pressure from the averaged force and moment (NaN while Fz < 20 N). The moment
is about the centre of the plate surface (mean of its corners), in the lab frame.

Every failure (missing, empty, truncated, corrupt file; no force plates when they are required;
wrong length units) raises InputError naming the file; ezc3d exceptions never escape.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..motion import ForcePlateSeries, MocapMotion
from . import _common as common
from .gaps import fill_gaps

MIN_COP_FORCE_N = 20.0
_UNLABELLED = re.compile(r"^\s*$|^\*\d*$|^#\d*$|^unlabell?ed[\s_\-]*\d*$|^unnamed[\s_\-]*\d*$", re.I)
_MODEL_OUTPUT_GROUPS = ("ANGLES", "FORCES", "MOMENTS", "POWERS", "SCALARS", "REACTIONS")


def is_unlabelled(name: str) -> bool:
    return bool(_UNLABELLED.match(name))


# ---------------------------------------------------------------------------------------------
# header / structure pre-check (ezc3d silently reads short data and can loop on a cut parameter
# section, so the layout is checked before ezc3d sees the file)
# ---------------------------------------------------------------------------------------------
def _dec_float(b: bytes) -> float:
    # DEC VAX F-float, as stored by C3D files from DEC processors: swap 16-bit words, /4.
    return struct.unpack("<f", b[2:4] + b[0:2])[0] / 4.0 if b != b"\x00\x00\x00\x00" else 0.0


def check_c3d_layout(path: Path) -> dict:
    """Validate the C3D header, parameter section chain and data size; return the header numbers."""
    src = str(path)
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(512)
        if len(head) < 512:
            raise InputError(f"too short for a C3D file ({size} bytes; the header alone is 512)", src)
        if head[1] != 0x50:
            raise InputError("not a C3D file (no C3D signature in the header): corrupt, or the wrong file type", src)
        pblock = head[0]
        if pblock < 2:
            raise InputError(f"corrupt C3D header (parameter section at block {pblock})", src)
        fh.seek((pblock - 1) * 512)
        phead = fh.read(4)
        if len(phead) < 4:
            raise InputError("truncated C3D file: the parameter section is missing", src)
        n_pblocks, proc = phead[2], phead[3]
        if proc not in (84, 85, 86):
            raise InputError(f"corrupt C3D parameter section (processor type {proc}, expected 84, 85 or 86)", src)
        endian = ">" if proc == 86 else "<"
        pstart = (pblock - 1) * 512
        pend = pstart + n_pblocks * 512
        if size < pend:
            raise InputError(
                f"truncated C3D file: the parameter section needs {pend} bytes, the file has {size}", src
            )
        fh.seek(pstart)
        params = fh.read(n_pblocks * 512)
    words = struct.unpack(endian + "256H", head)
    n_points = words[1]
    n_analog_total = words[2]
    first, last = words[3], words[4]
    scale_bytes = head[12:16]
    scale = _dec_float(scale_bytes) if proc == 85 else struct.unpack(endian + "f", scale_bytes)[0]
    data_start = words[8]
    rate_bytes = head[20:24]
    rate = _dec_float(rate_bytes) if proc == 85 else struct.unpack(endian + "f", rate_bytes)[0]
    # walk the parameter records: each must move forward inside the section
    ptr = 4
    steps = 0
    while ptr + 2 <= len(params):
        nlen = struct.unpack("b", params[ptr: ptr + 1])[0]
        if nlen == 0:
            break
        ptr_off = ptr + 2 + abs(nlen)
        if ptr_off + 2 > len(params):
            raise InputError("corrupt C3D parameter section (a record runs past its end)", src)
        off = struct.unpack(endian + "h", params[ptr_off: ptr_off + 2])[0]
        nxt = ptr_off + off
        gid = struct.unpack("b", params[ptr + 1: ptr + 2])[0]
        if gid > 0:  # a parameter: its data must fit in its record (else ezc3d allocates garbage sizes)
            q = ptr_off + 2
            if q + 2 > len(params):
                raise InputError("corrupt C3D parameter section (a parameter runs past its end)", src)
            ptype = struct.unpack("b", params[q: q + 1])[0]
            ndims = params[q + 1]
            if ptype not in (-1, 1, 2, 4) or q + 2 + ndims > len(params):
                raise InputError(f"corrupt C3D parameter section (parameter type {ptype}, {ndims} dimensions)", src)
            dims = params[q + 2: q + 2 + ndims]
            nbytes = abs(ptype) * int(np.prod([int(d) for d in dims])) if ndims else abs(ptype)
            limit = nxt if off > 0 else len(params)
            if q + 2 + ndims + nbytes > limit:
                raise InputError("corrupt C3D parameter section (a parameter's data runs past its record)", src)
        if off == 0:
            break
        if off < 0 or nxt <= ptr or nxt > len(params):
            raise InputError("corrupt C3D parameter section (broken record chain)", src)
        ptr = nxt
        steps += 1
        if steps > 20000:
            raise InputError("corrupt C3D parameter section (too many records)", src)
    frames = last - first + 1 if last >= first else 0
    if not np.isfinite(rate) or rate <= 0:
        raise InputError(f"corrupt C3D header (frame rate {rate})", src)
    if n_points == 0 and n_analog_total == 0:
        raise InputError("the C3D file holds no points and no analog data (empty recording)", src)
    if frames <= 0:
        raise InputError("the C3D file holds no frames (empty recording)", src)
    if data_start < 2:
        raise InputError(f"corrupt C3D header (data section at block {data_start})", src)
    value_bytes = 4 if scale < 0 else 2
    frame_bytes = (4 * n_points + n_analog_total) * value_bytes
    data_off = (data_start - 1) * 512
    needed = data_off + frames * frame_bytes
    if size < needed:
        whole = max(0, (size - data_off) // frame_bytes) if frame_bytes else 0
        raise InputError(
            f"truncated C3D file: {frames} frames declared, data for only {whole} "
            f"({size} of {needed} bytes)",
            src,
            frame=int(whole),
        )
    return {"points": n_points, "frames": frames, "rate": rate, "first_frame": first}


# ---------------------------------------------------------------------------------------------
def _param(params: dict, group: str, name: str, default=None):
    g = params[group] if group in params.keys() else None
    if g is None or not hasattr(g, "items"):
        return default
    for key, val in g.items():
        if key.upper() == name.upper() and isinstance(val, dict) and "value" in val:
            return val["value"]
    return default


def _first_number(value):
    try:
        arr = np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        return None
    if arr.size == 0 or not np.isfinite(arr[0]):
        return None
    return float(arr[0])


def _first_string(value):
    if isinstance(value, (list, tuple)) and value:
        return str(value[0]).strip()
    if isinstance(value, str):
        return value.strip()
    return None


def _subject_mass_height(params: dict) -> tuple[float | None, float | None, list[str]]:
    notes = []
    mass = None
    for group, name in (("PROCESSING", "Bodymass"), ("PROCESSING", "Body_Mass"), ("PROCESSING", "Mass"),
                        ("PROCESSING", "Weight"), ("SUBJECTS", "MASS"), ("SUBJECTS", "WEIGHT"),
                        ("SUBJECT", "MASS"), ("SUBJECT", "WEIGHT"), ("SUBJECT", "BODYMASS")):
        v = _first_number(_param(params, group, name))
        if v is not None and 10.0 <= v <= 400.0:
            mass = v
            notes.append(f"subject mass {v:g} kg from {group}:{name}")
            break
    height = None
    for group, name in (("PROCESSING", "Height"), ("SUBJECTS", "HEIGHT"), ("SUBJECT", "HEIGHT")):
        v = _first_number(_param(params, group, name))
        if v is None or v <= 0:
            continue
        # Plug-in Gait stores Height in mm; accept m, cm or mm by magnitude.
        h = v / 1000.0 if v > 300 else v / 100.0 if v > 3 else v
        if 0.5 <= h <= 2.6:
            height = h
            notes.append(f"subject height {h:.3g} m from {group}:{name} ({v:g})")
            break
    return mass, height, notes


def _c3d_up_axis(params: dict) -> tuple[str, str]:
    """The file's up axis from POINT:Y_SCREEN (the axis drawn upwards); 'z' when it does not say."""
    ys = _first_string(_param(params, "POINT", "Y_SCREEN"))
    if ys:
        letter = ys.strip().lstrip("+-").upper()[:1]
        if letter in ("X", "Y", "Z"):
            return letter.lower(), f"POINT:Y_SCREEN='{ys}'"
    return "z", "default (no POINT:Y_SCREEN)"


def _box_average(x: np.ndarray, ratio: int, n_frames: int) -> np.ndarray:
    """Average (A, 3) analog samples over one marker period centred on each marker frame -> (n_frames, 3).

    Marker frame i is at analog sample i*ratio. Odd ratio: `ratio` samples; even: ratio+1 with half weights at the ends.
    """
    a = x.shape[0]
    if ratio <= 1:
        out = x[: n_frames]
        if out.shape[0] < n_frames:
            out = np.vstack([out, np.full((n_frames - out.shape[0], x.shape[1]), np.nan)])
        return out
    if ratio % 2:
        w = np.ones(ratio)
    else:
        w = np.ones(ratio + 1)
        w[0] = w[-1] = 0.5
    half = (len(w) - 1) // 2
    out = np.full((n_frames, x.shape[1]), np.nan)
    centres = np.arange(n_frames) * ratio
    # vectorised windows with edge renormalisation
    idx = centres[:, None] + np.arange(-half, half + 1)[None, :]
    valid = (idx >= 0) & (idx < a)
    idx_c = np.clip(idx, 0, a - 1)
    ww = np.where(valid, w[None, :], 0.0)
    norm = ww.sum(axis=1)
    ok = norm > 0
    vals = x[idx_c]  # (n_frames, len(w), 3)
    out[ok] = (np.einsum("fw,fwc->fc", ww, vals)[ok]) / norm[ok, None]
    return out


def _plate_frame(corners: np.ndarray) -> np.ndarray:
    """Orthonormal plate axes (columns e1, e2, n) from (4,3) lab corners, with n pointing up (+z lab)."""
    e1 = corners[0] - corners[1]
    e2 = corners[0] - corners[3]
    n = np.cross(e1, e2)
    if np.linalg.norm(n) < 1e-12 or np.linalg.norm(e1) < 1e-12:
        return np.eye(3)
    if n[2] < 0:
        n = -n
        e1, e2 = e2, e1
    e1 = e1 / np.linalg.norm(e1)
    n = n / np.linalg.norm(n)
    e2 = np.cross(n, e1)
    return np.column_stack([e1, e2, n])


def centre_of_pressure(force: np.ndarray, moment: np.ndarray, centre: np.ndarray, axes: np.ndarray,
                       min_fz: float = MIN_COP_FORCE_N) -> np.ndarray:
    """(T,3) COP on the plate surface from force/moment about ``centre`` (surface centre); NaN when unloaded."""
    f = force @ axes  # plate components
    m = moment @ axes
    cop = np.full(force.shape, np.nan)
    ok = np.isfinite(f).all(axis=1) & np.isfinite(m).all(axis=1) & (f[:, 2] > min_fz)
    local = np.zeros((int(ok.sum()), 3))
    local[:, 0] = -m[ok, 1] / f[ok, 2]
    local[:, 1] = m[ok, 0] / f[ok, 2]
    cop[ok] = centre + local @ axes.T
    return cop


def _force_plates(c3d, n_frames: int, marker_rate: float, length_scale: float, rot: np.ndarray,
                  src: str, notes: list[str]) -> list[ForcePlateSeries]:
    data = c3d["data"]
    platforms = list(data["platform"]) if "platform" in data.keys() else []
    if not platforms:
        return []
    analog_rate = float(c3d["header"]["analogs"]["frame_rate"])
    ratio = int(round(analog_rate / marker_rate)) if analog_rate > 0 else 1
    if ratio >= 1 and not np.isclose(analog_rate, ratio * marker_rate, rtol=1e-3):
        notes.append(f"analog rate {analog_rate:g} Hz is not a whole multiple of the marker rate {marker_rate:g} Hz")
    plates = []
    for i, pl in enumerate(platforms):
        name = f"FP{i + 1}"
        force_unit = str(pl.get("unit_force", "N")).strip() or "N"
        f_scale = {"n": 1.0, "kn": 1000.0}.get(force_unit.lower(), 1.0)
        force = np.asarray(pl["force"], dtype=float).T * f_scale
        moment = np.asarray(pl["moment"], dtype=float).T * f_scale * length_scale
        corners = np.asarray(pl["corners"], dtype=float).T * length_scale
        if np.isnan(force).any() or np.isnan(moment).any():
            bad = int(np.flatnonzero(np.isnan(force).any(axis=1) | np.isnan(moment).any(axis=1))[0])
            notes.append(f"force plate {name}: NaN analog samples (first at analog sample {bad}); those frames are NaN")
        force_f = _box_average(force, ratio, n_frames)
        moment_f = _box_average(moment, ratio, n_frames)
        # lab frame -> REP-103 world
        force_f = common.rotate_points(force_f, rot)
        moment_f = common.rotate_points(moment_f, rot)
        corners = common.rotate_points(corners, rot)
        loaded = np.abs(force_f[:, 2]) > MIN_COP_FORCE_N
        if loaded.any() and np.nanmedian(force_f[loaded, 2]) < 0:
            force_f = -force_f
            moment_f = -moment_f
            notes.append(f"force plate {name}: the file stores the force on the plate; negated to the reaction on the body")
        axes = _plate_frame(corners)
        centre = corners.mean(axis=0)
        cop = centre_of_pressure(force_f, moment_f, centre, axes)
        plates.append(ForcePlateSeries(name, force_f, moment_f, cop, corners))
    return plates


def read_c3d(
    path,
    *,
    units=None,
    up_axis=None,
    require_force_plates: bool = False,
    max_gap_fill_s: float = 0.1,
    mass_kg: float | None = None,
    height_m: float | None = None,
    terms: str | None = None,
    check_units: bool = True,
) -> MocapMotion:
    """Markers (+ force plates) of a C3D file; see the module docstring."""
    p = common.check_readable(path)
    src = str(p)
    check_c3d_layout(p)
    try:
        import ezc3d
    except ImportError as exc:  # pragma: no cover - environment problem
        raise InputError(f"cannot read C3D files: the ezc3d package is not installed ({exc})", src) from None
    notes: list[str] = []
    try:
        c3d = ezc3d.c3d(src, extract_forceplat_data=True)
    except Exception as exc:  # noqa: BLE001 - ezc3d raises many types
        first_error = f"{type(exc).__name__}: {exc}"
        try:
            c3d = ezc3d.c3d(src, extract_forceplat_data=False)
        except Exception as exc2:  # noqa: BLE001
            raise InputError(f"corrupt C3D file (ezc3d: {type(exc2).__name__}: {exc2})", src) from None
        if require_force_plates:
            raise InputError(f"the force plates cannot be read (ezc3d: {first_error})", src) from None
        notes.append(f"force plates not read (ezc3d: {first_error})")
    try:
        params = c3d["parameters"]
        pts = np.asarray(c3d["data"]["points"], dtype=float)
        residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=float)
        labels = list(_param(params, "POINT", "LABELS", []) or [])
        rate = float(c3d["header"]["points"]["frame_rate"])
    except Exception as exc:  # noqa: BLE001
        raise InputError(f"corrupt C3D file ({type(exc).__name__}: {exc})", src) from None
    n_points = pts.shape[1] if pts.ndim == 3 else 0
    n_frames = pts.shape[2] if pts.ndim == 3 else 0
    if n_frames == 0:
        raise InputError("the C3D file holds no frames", src)
    if not np.isfinite(rate) or rate <= 0:
        raise InputError(f"bad marker frame rate {rate}", src)
    if len(labels) < n_points:  # labels beyond 255 are in LABELS2, LABELS3...
        for k in range(2, 10):
            more = _param(params, "POINT", f"LABELS{k}")
            if not more:
                break
            labels += list(more)
    labels = [str(x).strip() for x in labels[:n_points]] + [f"*{i}" for i in range(len(labels), n_points)]

    # which points are markers
    model_outputs = set()
    groups = list(_MODEL_OUTPUT_GROUPS)
    tg = _param(params, "POINT", "TYPE_GROUPS")
    if isinstance(tg, (list, tuple)):
        groups += [str(g).strip().upper() for g in tg[0::2]]
    for g in dict.fromkeys(groups):
        vals = _param(params, "POINT", g)
        if isinstance(vals, (list, tuple)):
            model_outputs.update(str(v).strip() for v in vals if str(v).strip())
    xyz = np.transpose(pts[:3], (2, 1, 0)).copy()  # (T, N, 3)
    res = residuals[0].T if residuals.ndim == 3 else np.zeros((n_frames, n_points))
    unseen = (res < 0) | np.all(xyz == 0.0, axis=2) | ~np.isfinite(xyz).all(axis=2)
    xyz[unseen] = np.nan
    keep, dropped_unlabelled, dropped_model, dropped_unseen, dup = [], [], [], [], []
    seen_names = set()
    for j, name in enumerate(labels):
        if name in model_outputs:
            dropped_model.append(name)
        elif is_unlabelled(name):
            dropped_unlabelled.append(name or "(empty)")
        elif unseen[:, j].all():
            dropped_unseen.append(name)
        elif name in seen_names:
            dup.append(name)
        else:
            keep.append(j)
            seen_names.add(name)
    if dropped_model:
        notes.append(f"dropped {len(dropped_model)} model outputs stored as points (angles, forces, moments, powers): "
                     + ", ".join(dropped_model))
    if dropped_unlabelled:
        notes.append(f"dropped {len(dropped_unlabelled)} unlabelled points: " + ", ".join(dropped_unlabelled))
    if dropped_unseen:
        notes.append(f"dropped {len(dropped_unseen)} markers never seen in the trial: " + ", ".join(dropped_unseen))
    if dup:
        notes.append(f"dropped later copies of duplicate marker labels: {', '.join(dup)}")
    if not keep:
        what = []
        if dropped_unlabelled:
            what.append(f"{len(dropped_unlabelled)} unlabelled")
        if dropped_unseen:
            what.append(f"{len(dropped_unseen)} never seen")
        if dropped_model:
            what.append(f"{len(dropped_model)} model outputs")
        raise InputError(
            "no usable labelled markers" + (f" ({', '.join(what)})" if what else " (the file has no 3D points)")
            + ": label the markers in the capture software first",
            src,
        )
    names = [labels[j] for j in keep]
    xyz = xyz[:, keep, :]

    # units
    file_units = _first_string(_param(params, "POINT", "UNITS")) or ""
    if units is None:
        if file_units:
            scale = common.unit_scale(file_units, src, "POINT:UNITS")
            units_label = file_units
        else:
            scale, units_label = 0.001, "mm"
            notes.append("POINT:UNITS missing: assuming millimetres")
    else:
        scale = common.unit_scale(units, src)
        units_label = str(units)
        if file_units and not np.isclose(common.UNIT_SCALES.get(file_units.lower(), -1), scale):
            notes.append(f"units={units!r} overrides POINT:UNITS='{file_units}'")
    xyz *= scale

    # axes
    if up_axis is None:
        up, why = _c3d_up_axis(params)
    else:
        up, why = str(up_axis), "up_axis option"
    rot = common.up_axis_rotation(up, src)
    if up.lower().lstrip("+-") != "z":
        notes.append(f"lab frame is {up.lstrip('+-').upper()} up ({why}): rotated to z up")
    xyz = common.rotate_points(xyz, rot)
    if check_units:
        common.check_size_plausible(xyz, scale, units_label, "units", src, "markers")

    # gaps
    xyz, long_gaps, n_filled = fill_gaps(xyz, names, rate, max_gap_fill_s)
    if n_filled:
        notes.append(f"filled {n_filled} marker gaps of at most {max_gap_fill_s:g} s by cubic spline")
    if long_gaps:
        notes.append(f"{sum(len(v) for v in long_gaps.values())} longer gaps in {len(long_gaps)} markers left NaN "
                     "(see motion.gaps)")

    plates = _force_plates(c3d, n_frames, rate, scale, rot, src, notes)
    if require_force_plates and not plates:
        raise InputError("no force plates in this C3D file (FORCE_PLATFORM:USED is 0 or missing), "
                         "but require_force_plates=True", src)

    mass, height, mh_notes = _subject_mass_height(params)
    notes += mh_notes
    if mass_kg is not None:
        mass = float(mass_kg)
    if height_m is not None:
        height = float(height_m)
    try:
        return MocapMotion(
            point_names=names, positions=xyz, rate_hz=rate, kind="markers", source=src,
            terms=terms if terms is not None else common.terms_for(p), subject_mass_kg=mass,
            subject_height_m=height, force_plates=plates, bones=[], gaps=long_gaps, warnings=notes,
        )
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise InputError(f"cannot build the motion ({type(exc).__name__}: {exc})", src) from None
