"""The one ZMP trajectory type: ground-plane ZMP over the frames of a clip."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .timebase import SampledAtRate


@dataclass
class ZmpTrajectory(SampledAtRate):
    """xy (T,2) metres in the world frame at ``rate_hz``; ``method`` names how it was made
    ('human-model', 'force-plates', 'projection' (Eq. 6), 'nakaoka', 'multibody', 'measured')."""

    xy: np.ndarray
    rate_hz: float
    method: str = ""
    ground_z: float = 0.0

    def __post_init__(self) -> None:
        self.xy = np.asarray(self.xy, dtype=float)
        if self.xy.ndim != 2 or self.xy.shape[1] != 2:
            raise ValueError(f"ZMP xy must be (frames, 2), got {self.xy.shape}")

    @property
    def frame_count(self) -> int:
        return self.xy.shape[0]

    def points3(self) -> np.ndarray:
        return np.column_stack([self.xy, np.full(self.frame_count, self.ground_z)])

    def rms_distance(self, other: "ZmpTrajectory", mask: np.ndarray | None = None) -> float:
        d = np.linalg.norm(self.xy - other.xy, axis=1)
        ok = np.isfinite(d) if mask is None else (np.asarray(mask, bool) & np.isfinite(d))
        return float(np.sqrt(np.mean(d[ok] ** 2))) if ok.any() else float("nan")
