"""The one in-memory type for captured human motion: named 3D points over time.

Conventions: metres, seconds, world frame z up, x forward, y left (REP-103). ``positions`` holds
NaN where a point was not seen in a frame. Markers (C3D) and skeleton joint centres (BVH, ASF/AMC)
share the type; ``kind`` says which.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .timebase import SampledAtRate


@dataclass
class ForcePlateSeries:
    """One force plate resampled to the motion's frame times, lab frame, SI units.

    force (T,3) N and moment (T,3) N*m are the reaction on the body at the plate origin expressed
    in the lab frame; cop (T,3) m is the centre of pressure on the plate surface (NaN while the
    plate is unloaded); corners (4,3) m outline the plate.
    """

    name: str
    force: np.ndarray
    moment: np.ndarray
    cop: np.ndarray
    corners: np.ndarray

    def loaded(self, min_vertical_force_n: float = 20.0) -> np.ndarray:
        return self.force[:, 2] > min_vertical_force_n


@dataclass
class MocapMotion(SampledAtRate):
    """Named points (markers or joint centres) over ``frame_count`` frames at ``rate_hz``."""

    point_names: list[str]
    positions: np.ndarray  # (T, N, 3) metres, NaN = unseen
    rate_hz: float
    kind: str = "markers"  # "markers" | "joints"
    source: str = ""
    terms: str = ""
    subject_mass_kg: float | None = None
    subject_height_m: float | None = None
    force_plates: list[ForcePlateSeries] = field(default_factory=list)
    # Pairs (parent, child) of point names for drawing a skeleton (joints) or stick figure.
    bones: list[tuple[str, str]] = field(default_factory=list)
    # Gaps left unfilled (too long to interpolate): point name -> [(first_frame, last_frame), ...].
    gaps: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    # Notes from the importer a user should see (dropped markers, filled gaps, conversions).
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=float)
        if self.positions.ndim != 3 or self.positions.shape[2] != 3:
            raise InputError(f"positions must be (frames, points, 3), got {self.positions.shape}", self.source)
        if self.positions.shape[1] != len(self.point_names):
            raise InputError(
                f"{len(self.point_names)} point names but {self.positions.shape[1]} points per frame", self.source
            )
        if len(set(self.point_names)) != len(self.point_names):
            dup = sorted({n for n in self.point_names if self.point_names.count(n) > 1})
            raise InputError(f"duplicate point names: {', '.join(dup)}", self.source)
        if not np.isfinite(self.rate_hz) or self.rate_hz <= 0:
            raise InputError(f"frame rate must be positive, got {self.rate_hz}", self.source)

    @property
    def frame_count(self) -> int:
        return self.positions.shape[0]

    @property
    def has_force_plates(self) -> bool:
        return bool(self.force_plates)

    def index(self, name: str) -> int:
        try:
            return self.point_names.index(name)
        except ValueError:
            raise InputError(f"unknown point '{name}' (have: {', '.join(self.point_names[:12])}...)", self.source) from None

    def point(self, name: str) -> np.ndarray:
        """(T,3) trajectory of one named point."""
        return self.positions[:, self.index(name), :]

    def has(self, *names: str) -> bool:
        return all(n in self.point_names for n in names)

    def net_cop(self, min_vertical_force_n: float = 20.0) -> np.ndarray:
        """(T,3) net centre of pressure of all plates (= ZMP on flat ground); NaN when unloaded."""
        if not self.force_plates:
            raise InputError("no force plates in this motion", self.source)
        fz = np.zeros(self.frame_count)
        weighted = np.zeros((self.frame_count, 3))
        for plate in self.force_plates:
            ok = plate.loaded(min_vertical_force_n)
            f = np.where(ok, plate.force[:, 2], 0.0)
            weighted += np.where(ok[:, None], np.nan_to_num(plate.cop) * f[:, None], 0.0)
            fz += f
        cop = np.full((self.frame_count, 3), np.nan)
        loaded = fz > min_vertical_force_n
        cop[loaded] = weighted[loaded] / fz[loaded, None]
        return cop

    def every(self, step: int) -> "MocapMotion":
        """Every ``step``-th frame (a lower-rate copy of the same take)."""
        if step < 1:
            raise ValueError(f"step must be >= 1, got {step}")
        plates = [ForcePlateSeries(p.name, p.force[::step], p.moment[::step], p.cop[::step], p.corners)
                  for p in self.force_plates]
        return MocapMotion(
            list(self.point_names), self.positions[::step].copy(), self.rate_hz / step, self.kind, self.source,
            self.terms, self.subject_mass_kg, self.subject_height_m, plates, list(self.bones),
            {k: [(a // step, b // step) for a, b in v] for k, v in self.gaps.items()}, list(self.warnings),
        )

    def slice(self, start: int, stop: int) -> "MocapMotion":
        """Frames [start, stop), sharing metadata."""
        plates = [
            ForcePlateSeries(p.name, p.force[start:stop], p.moment[start:stop], p.cop[start:stop], p.corners)
            for p in self.force_plates
        ]
        return MocapMotion(
            list(self.point_names), self.positions[start:stop].copy(), self.rate_hz, self.kind, self.source,
            self.terms, self.subject_mass_kg, self.subject_height_m, plates, list(self.bones),
            {k: [(a - start, b - start) for a, b in v if b >= start and a < stop] for k, v in self.gaps.items()},
            list(self.warnings),
        )
