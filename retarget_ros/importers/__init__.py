"""Motion capture importers: C3D (markers + force plates), BVH and Acclaim ASF/AMC (skeletons).

Every importer returns a :class:`retarget_ros.motion.MocapMotion` in the project's world frame:
metres, z up, x forward, y left (REP-103, right-handed); bad input raises
:class:`retarget_ros.errors.InputError` naming the file, the problem and, where known, the frame.

>>> motion = load_motion("FunctionalWalk.c3d", require_force_plates=True)   # doctest: +SKIP
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError
from ..motion import MocapMotion
from . import _common
from .asf_amc import find_asf, read_asf, read_asf_amc
from .bvh import read_bvh
from .c3d import read_c3d
from .gaps import fill_gaps

__all__ = ["load_motion", "read_c3d", "read_bvh", "read_asf_amc", "read_asf", "find_asf", "fill_gaps",
           "SUPPORTED_EXTENSIONS"]

SUPPORTED_EXTENSIONS = (".c3d", ".bvh", ".amc")


def load_motion(
    path: str | os.PathLike,
    *,
    units: str | float | None = None,
    up_axis: str | None = None,
    require_force_plates: bool = False,
    max_gap_fill_s: float = 0.1,
    mass_kg: float | None = None,
    height_m: float | None = None,
    asf: str | os.PathLike | None = None,
    terms: str | None = None,
    check_units: bool = True,
) -> MocapMotion:
    """Read a motion capture file, dispatching on its extension (.c3d, .bvh, .amc).

    units: the file's length unit ('m', 'cm', 'mm', 'in' or metres per unit), overriding what the
        file says (C3D POINT:UNITS, ASF :units length) or what is inferred (BVH).
    up_axis: the file's vertical axis ('x', 'y', 'z'); default: C3D POINT:Y_SCREEN else z; BVH and
        ASF/AMC y.
    require_force_plates: raise InputError unless the file has readable force plates (C3D only:
        BVH/AMC never have them).
    max_gap_fill_s: marker gaps up to this long are filled by cubic spline (C3D); longer ones stay
        NaN and are listed in ``motion.gaps``.
    mass_kg, height_m: the subject's, overriding the file's (C3D PROCESSING:Bodymass/Height).
    asf: the skeleton for an .amc (default: the .asf beside it).
    terms: licence/attribution string, overriding the built-in table of known files.
    check_units: raise InputError when the subject's per-frame size (largest bounding-box side,
        median over frames) is outside 0.3-5 m, i.e. the length unit looks wrong. Turn off only for
        captures that are not a whole person (e.g. a foot-only marker set).

    Frame numbers in errors and in ``motion.gaps`` are 0-based indices into the motion's frames.
    """
    p = Path(path)
    src = str(p)
    ext = p.suffix.lower()
    if ext not in SUPPORTED_EXTENSIONS:
        hint = " (an .asf is the skeleton: load the .amc motion, it finds the .asf beside it)" if ext == ".asf" else ""
        raise InputError(
            f"unknown motion file type '{p.suffix or '(no extension)'}': supported are "
            f"{', '.join(SUPPORTED_EXTENSIONS)}{hint}",
            src,
        )
    if max_gap_fill_s is None or max_gap_fill_s < 0:
        raise InputError(f"max_gap_fill_s must be >= 0, got {max_gap_fill_s}", src)
    _common.check_readable(p)
    if ext == ".c3d":
        return read_c3d(p, units=units, up_axis=up_axis, require_force_plates=require_force_plates,
                        max_gap_fill_s=max_gap_fill_s, mass_kg=mass_kg, height_m=height_m, terms=terms,
                        check_units=check_units)
    if require_force_plates:
        raise InputError(f"{ext} files carry no force plates, but require_force_plates=True", src)
    if ext == ".bvh":
        return read_bvh(p, units=units, up_axis=up_axis, mass_kg=mass_kg, height_m=height_m, terms=terms,
                        check_units=check_units)
    return read_asf_amc(p, asf, units=units, up_axis=up_axis, mass_kg=mass_kg, height_m=height_m, terms=terms,
                        check_units=check_units)
