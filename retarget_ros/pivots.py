"""Pivots on a supporting foot, removed from the actor motion (not in the paper).

A dancer turns on the ball of a loaded foot (the CMU modern dance's pirouette: the pelvis turns at
up to 8 rad/s over feet that stay on the floor). A robot sole cannot spin on the floor: its stance
is planted (no slip). Mapped as it is, the turn became one-frame re-footings, each setting a foot
down 0.5 rad turned, and hip yaw rates of 2-12 x their limits (the G1 and Talos fell there).

So where the supporting foot turns faster than ``PivotOptions.rate_min``, that turn is taken out
of the whole actor motion from that frame on: every landmark, segment frame and the human ZMP are
turned the other way about the pivot (the stance sole centre; in double support the midpoint of
the soles, by their mean turn). The actor's motion relative to its pivot foot is kept (the swing
leg, arms, the pelvis relative to the feet), the robot just faces another way afterwards. The
turn removed is an exact rigid motion about a vertical axis, composed frame by frame, so the clip
stays continuous and a clip without pivots is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .footprint import FEET, FOOT_BIT
from .lower_body import headings, rot_z_all


@dataclass
class PivotOptions:
    rate_min: float = 2.0  # rad/s: a supporting foot (and the pelvis) turning faster than this is pivoting
    # the yaw rate is taken from the foot frames over this window (s), centred: a pivot is a
    # sustained turn, mocap jitter of the heel-toe direction is not
    rate_window_s: float = 0.05
    # a foot pitched more than this (on its toes or heel) is not pivoting flat: its heel-toe
    # heading swings as the foot tilts (the salsa's deep squat: 3 rad in 0.1 s), which is no turn
    max_pitch_rad: float = 0.5
    # a pivot is a sustained turn: the steps of one (gaps up to gap_s bridged) turn the body at
    # least this far in all; shorter turns are left to the re-footing of the lower-body mapping
    min_turn_rad: float = 1.0
    gap_s: float = 0.05


@dataclass
class YawTransform:
    """Per frame a rigid motion about the vertical axis: x -> R_z(yaw) x + offset (xy only)."""

    yaw: np.ndarray  # (T,) rad
    offset: np.ndarray  # (T, 2) m
    pivot_frames: np.ndarray  # (T,) bool: frames whose turn was removed

    @property
    def removed_rad(self) -> float:
        return float(abs(self.yaw[-1])) if len(self.yaw) else 0.0

    @property
    def identity(self) -> bool:
        return not self.pivot_frames.any()

    def points(self, p: np.ndarray | None) -> np.ndarray | None:
        """(T, 3) positions (or (T, 2) ground points) moved."""
        if p is None:
            return None
        p = np.asarray(p, float)
        out = p.copy()
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        out[:, 0] = c * p[:, 0] - s * p[:, 1] + self.offset[:, 0]
        out[:, 1] = s * p[:, 0] + c * p[:, 1] + self.offset[:, 1]
        return out

    def rotations(self, R: np.ndarray | None) -> np.ndarray | None:
        """(T, 3, 3) world-from-segment rotations turned."""
        return None if R is None else np.einsum("tij,tjk->tik", rot_z_all(self.yaw), np.asarray(R, float))


def foot_yaw(foot_R: np.ndarray) -> np.ndarray:
    """Unwrapped heading of the heel->toe axis (x) of (T, 3, 3) foot frames."""
    return np.unwrap(headings(np.asarray(foot_R, float)))


def find_pivots(sole_pos: dict, foot_R: dict, pelvis_R: np.ndarray, support: np.ndarray, rate_hz: float,
                options: PivotOptions | None = None) -> YawTransform:
    """The transform that takes out every pivot of the supporting foot (see the module doc).

    ``sole_pos`` / ``foot_R``: foot -> (T, 3) sole centres / (T, 3, 3) foot frames of the actor;
    ``pelvis_R``: (T, 3, 3); ``support``: (T,) FLIGHT/LEFT/RIGHT/DOUBLE per frame."""
    o = options or PivotOptions()
    support = np.asarray(support)
    T = len(support)
    yaw = {f: foot_yaw(foot_R[f]) for f in FEET}
    half = max(1, int(round(0.5 * o.rate_window_s * rate_hz)))
    lo = np.clip(np.arange(T) - half, 0, T - 1)
    hi = np.clip(np.arange(T) + half, 0, T - 1)
    span = np.maximum(hi - lo, 1) / rate_hz

    def windowed_rate(angle):  # centred difference over the window (edges one-sided)
        return (angle[hi] - angle[lo]) / span

    rate = {f: windowed_rate(yaw[f]) for f in FEET}
    prev_rate = {f: np.roll(rate[f], 1) for f in FEET}  # at frame t-1 (frame 0 never steps)
    # the body turns with the foot: a foot twisting under a steady pelvis (or its frame flipping
    # in mocap) is no pivot, and the pelvis relative to the foot is kept either way
    pelvis_rate = windowed_rate(foot_yaw(pelvis_R))
    # per step t-1 -> t, the feet that support at both frames (a change of support foot keeps the
    # foot common to both): their mean turn, about the mean of their sole centres
    on = {f: (support & FOOT_BIT[f]) > 0 for f in FEET}
    both = {f: np.zeros(T, bool) for f in FEET}
    for f in FEET:
        both[f][1:] = on[f][1:] & on[f][:-1]
    count = sum(both[f].astype(float) for f in FEET)
    held = count > 0
    weight = {f: np.where(held, both[f] / np.maximum(count, 1.0), 0.0) for f in FEET}
    turn = sum(weight[f] * np.diff(yaw[f], prepend=yaw[f][:1]) for f in FEET)
    step_rate = sum(weight[f] * 0.5 * (rate[f] + prev_rate[f]) for f in FEET)
    centre = np.zeros((T, 2))
    centre[1:] = sum(weight[f][1:, None] * sole_pos[f][:-1, :2] for f in FEET)
    # a foot held at both frames must pivot itself, and the same way as the other held one: with
    # one foot turning and the other planted, turning the world would drag the planted one
    flat = {f: np.abs(np.asarray(foot_R[f], float)[:, 2, 0]) < np.sin(o.max_pitch_rad) for f in FEET}
    for f in FEET:
        turning = (np.abs(rate[f]) > o.rate_min) & (np.abs(prev_rate[f]) > o.rate_min) \
            & (np.sign(rate[f]) == np.sign(step_rate)) & flat[f] & np.roll(flat[f], 1)
        held &= ~both[f] | turning
    body = (np.abs(pelvis_rate) > o.rate_min) & (np.sign(pelvis_rate) == np.sign(step_rate))
    step = np.where(held & body & (np.abs(step_rate) > o.rate_min), turn, 0.0)
    step[0] = 0.0
    step = _sustained_turns(step, o.min_turn_rad, max(1, int(round(o.gap_s * rate_hz))))
    # Each step turns by d = -step about the pivot where the transform so far puts it,
    # R(yaw_{t-1}) c + o_{t-1}: o_t = R(d) (o_{t-1} - pivot) + pivot = o_{t-1} + (I - R(d)) R(yaw_{t-1}) c.
    # In complex numbers the offsets are then a cumulative sum.
    out_yaw = np.cumsum(-step)
    yaw_before = np.concatenate([[0.0], out_yaw[:-1]])
    moved = (1.0 - np.exp(-1j * step)) * np.exp(1j * yaw_before) * (centre[:, 0] + 1j * centre[:, 1])
    offset_c = np.cumsum(moved)
    offset = np.column_stack([offset_c.real, offset_c.imag])
    frames = np.zeros(T, bool)
    frames[1:] = step[1:] != 0.0
    return YawTransform(out_yaw, offset, frames)


def _sustained_turns(step: np.ndarray, min_turn: float, max_gap: int) -> np.ndarray:
    """``step`` with only the runs of non-zero steps (gaps up to max_gap frames bridged) whose
    sum reaches min_turn kept."""
    out = np.zeros_like(step)
    idx = np.flatnonzero(step)
    if not idx.size:
        return out
    breaks = np.flatnonzero(np.diff(idx) > max_gap + 1)
    for run in np.split(idx, breaks + 1):
        if abs(step[run].sum()) >= min_turn:
            out[run] = step[run]
    return out
