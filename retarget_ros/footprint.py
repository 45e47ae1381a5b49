"""Support phases and footprints: the one home of both types.

A support code per frame says which feet carry the body; a Footprint is one stance of one foot
(where it stood, for which frames). Frames are indices into the clip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Support codes per frame (also used on the wire in retarget_msgs).
FLIGHT = 0
LEFT = 1
RIGHT = 2
DOUBLE = 3
SUPPORT_NAMES = {FLIGHT: "flight", LEFT: "left", RIGHT: "right", DOUBLE: "double"}

FEET = ("left", "right")
FOOT_BIT = {"left": LEFT, "right": RIGHT}  # a foot's bit in the support code


def other_foot(foot: str) -> str:
    return "right" if foot == "left" else "left"


def single_support(code: int) -> tuple[str, str] | None:
    """(stance foot, swing foot) of a single-support code; None in double support and flight."""
    stance = {LEFT: "left", RIGHT: "right"}.get(int(code))
    return None if stance is None else (stance, other_foot(stance))


@dataclass
class Footprint:
    """One stance: ``foot`` ('left'|'right') flat on the ground from start_frame to end_frame
    (inclusive) at sole-centre ``position`` (x, y, z in metres) with heading ``yaw`` (rad)."""

    foot: str
    start_frame: int
    end_frame: int
    position: np.ndarray
    yaw: float

    def __post_init__(self) -> None:
        if self.foot not in FEET:
            raise ValueError(f"foot must be 'left' or 'right', got {self.foot!r}")
        self.position = np.asarray(self.position, dtype=float).reshape(3)

    def covers(self, frame: int) -> bool:
        return self.start_frame <= frame <= self.end_frame


def support_from_contacts(left_down: np.ndarray, right_down: np.ndarray) -> np.ndarray:
    """Per-frame support codes from two boolean contact arrays."""
    left_down = np.asarray(left_down, bool)
    right_down = np.asarray(right_down, bool)
    return (left_down * LEFT + right_down * RIGHT).astype(np.int8)


def contacts_from_support(support: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    support = np.asarray(support)
    return (support & LEFT).astype(bool), (support & RIGHT).astype(bool)


def footprints_of(footprints: list[Footprint], foot: str) -> list[Footprint]:
    return sorted((f for f in footprints if f.foot == foot), key=lambda f: f.start_frame)
