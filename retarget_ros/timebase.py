"""The time axis every sampled trajectory type shares (mocap, landmarks, ZMP, robot motion)."""

from __future__ import annotations

import numpy as np


class SampledAtRate:
    """Mixin: ``duration_s`` and ``times`` from the class's ``frame_count`` and ``rate_hz`` (Hz)."""

    frame_count: int
    rate_hz: float

    @property
    def duration_s(self) -> float:
        return self.frame_count / self.rate_hz

    @property
    def times(self) -> np.ndarray:
        """Frame times (s) from the first frame."""
        return np.arange(self.frame_count) / self.rate_hz
