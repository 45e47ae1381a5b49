"""Support phases and footprints of a captured human (paper Sec. III-B, first step).

Per foot, contact is decided from the HEIGHT above the floor AND the SPEED of its sole points
(heel and toe when given, else the sole centre), with hysteresis (see :class:`SupportOptions`);
the foot is down while any of its points is down (heel strike, toe-off and relevé count):

* a foot touches down when ``height < h_on`` and ``speed < v_on``;
* it lifts off when ``height > h_off`` or ``speed > v_off``;
* stances shorter than ``min_stance_s`` are dropped, swings shorter than ``min_swing_s`` merged.
  ``min_swing_s`` is 0.16 s (not in the paper, was 0.05 s): the CMU modern dance has shuffles
  (the left foot lifted 1 cm for 0.15 s at 3.0 s) that the robot cannot perform as steps -- the
  plan's multibody ZMP there was metres off and the simulated G1 was thrown into a flight and fell
  at 4.75 s; merged into the stance, it performs to 5.35 s with the measured ZMP inside the support
  92.7 % of the time (was 74.7 %). FunctionalWalk and the salsa are unchanged (their swings are
  longer). Set ``min_swing_s=0.05`` for the old behaviour.

Heights are measured from the floor: ``floor_z`` if given, else each point's own low percentile
of its height (so marker/joint offsets above the real floor cancel out).

A foot low on the floor (below ``h_off``) but too fast for contact (gliding, swivelling, as in
the CMU dances) is taken as the support in frames where no foot is at rest
(``glide_as_contact``), and so is a slow foot up to ``h_relaxed`` (relevé: standing on the ball
of the foot lifts the heel and toe landmarks). The paper assumes at least one foot on the ground: a flight phase
(no foot down) shorter than
``max_bridge_s`` (0.05 s) is bridged by keeping the lower foot down; a longer one raises
:class:`~retarget_ros.errors.InputError` naming its frames.

Direct foot-to-foot switches (``switch_double_s`` 0.1 s, not in the paper; 0: off): where the
support goes from one foot to the other with no frame on both (the glide rule above makes these,
1-3 frames apart in the CMU pirouette), both feet are kept down for ``switch_double_s`` around the
switch (never closing a swing: one swing frame is kept). Measured (G1, CMU modern dance): the
desired ZMP inside the support 94.5 % -> 99.8 % of the frames, measured ZMP inside in MuJoCo
88 % -> 93 %, ZMP RMS 57 -> 34 mm (the fall at ~5.7 s, in the pirouette, remains).

``merge_after_glide`` (off by default): merge the 1-3 frame swings the glide rule leaves; measured
worse (merging two footprints into their mean makes stance frames unreachable, 15 mm slide).

Short re-footings lengthened (``lengthen_short_swings``, on; not in the paper): a swing the glide
and switch rules leave shorter than ``min_swing_s`` grows into the foot's neighbouring stances,
a frame at a time on each side, where the other foot is down (:func:`_lengthen_short_swings`).
A swing leg cannot get anywhere in 10-40 ms: the one-to-four-frame swings of the CMU pirouette's
end gave the G1 swing hips 300-1100 rad/s^2 and the planned multibody ZMP metres of error; the
Talos salsa's deep squat moved a foot 20 cm in a one-frame swing. Measured (bench_real_clips,
bench_kinematic_limits; off -> on): planned multibody ZMP inside G1 modern 94.2 -> 95.5 %, salsa
66.7 -> 71.0 %, Talos modern 99.7 -> 99.4 %, salsa 90.8 -> 91.4 %; velocity violations G1 salsa
7 -> 0, Talos modern 13 -> 0, salsa 315 -> 209; stance slide Talos salsa 5.2 -> 1.4 mm, G1 salsa
4.0 -> 1.5 mm; the demo clip and FunctionalWalk (default and walk preset) unchanged; fall times
within 0.07 s.

Jitter-proof speed (``motion_cutoff_hz``, off by default; 5 Hz with ``motion_window_s`` 0.08 s):
the speed is the moving average of the NORM of the velocity, which mocap jitter raises (the CMU
modern dance's left toe stays on the floor in 0-4.7 s but jitters +-2 cm at 20-40 Hz: 1-2 m/s, 5
false swings at 120 Hz, 2 at 60 Hz, none at 30 Hz), and the one-sided differences of the first
frames read ~1 m/s on a foot at rest (the demo clip's left foot starts in swing). With the option
it is capped by the largest speed, within 0.08 s either side, of the position low-passed at 5 Hz
(mirrored ends), so a foot at rest stays down at every rate (modern dance, left: one stance 0-4.63
/ 4.68 / 4.73 s at 120 / 60 / 30 Hz, bench_support_rates.py); where the foot really moves the raw
speed's earlier lift-off is kept (FunctionalWalk and the salsa: contacts within 1-4 frames of the
raw speed). Measured (bench_real_clips, option on vs off): planned ZMP inside G1 default 99.2 ->
97.4 % (measured in MuJoCo 99.8 -> 98.2 %), modern 91.5 -> 86.7 %, salsa 55.0 -> 55.1 %, walk
91.0 = 91.0 %; Talos default 99.4 -> 99.8 % (controllers off: no fall, was a fall at 2.0 s),
modern 94.2 -> 94.4 %, salsa 67.5 -> 67.9 %, walk 97.8 = 97.8 %; bench_kinematic_limits
unchanged (G1 modern velocity violations 10 = 10: they come from the pirouette's one-frame
re-footings, which the glide rule makes). The G1 loses where the left foot, now one 4.6 s stance,
lifts off (4.70 s: swing-foot velocity spike, planned ZMP 0.37 m out) and at the clip start.
The spike is the dynamic mapping's riding swing leg (its ramp collapsed to a 2-3 frame jump; the
kinematic swing targets are the same with and without the option): with the dynamic mapping's
``swing_ride_targets`` it goes, G1 default 97.4 -> 98.6 %, modern 86.7 -> 90.5 %, still below the
91.5 / 99.2 % without both. The rest are double-support frames (0.01-0.04, 0.94, 1.27, 3.13 s,
35-45 mm out), not analysed; there the left footprint, now starting at frame 0, roots the
footprint chain, and the Eq. 2 hip correction in its (turned-out) heading frame puts the robot
feet 0.36 m apart instead of 0.24 m.
A 0 s window (the low-passed speed alone) gives the stances within a frame at 120/60/30 Hz but
G1 walk 71.2 %, modern 78.0 %.

Where the actor stands on more than its feet (:func:`actor_off_feet`): its CoM stays well outside
its stance feet for longer than a step's fall (the CMU salsa's floor move). Reported, not changed.

Footprints: one :class:`~retarget_ros.footprint.Footprint` per stance, position = mean sole centre
during the stance (z = the floor height of that foot), yaw = heading of the mean foot rotation.
No slip: the stance foot is fixed at its footprint (callers use ``stance_foot_trajectory``).

Pure numpy; inputs are (T,3) sole-centre positions and (T,3,3) foot rotations per foot.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import maximum_filter1d

from .errors import InputError
from .filters import lowpass
from .footprint import FEET, Footprint, support_from_contacts
from .support_polygon import points_hull_margin


@dataclass
class SupportOptions:
    h_on: float = 0.03  # m above the floor: may touch down below this
    h_off: float = 0.05  # m: lifts off above this
    v_on: float = 0.30  # m/s: may touch down below this sole-centre speed
    v_off: float = 0.60  # m/s: lifts off above this
    min_stance_s: float = 0.08  # shorter stances are dropped
    min_swing_s: float = 0.16  # shorter swings are merged into the stance (was 0.05; see the module doc)
    max_bridge_s: float = 0.05  # flight phases up to this are bridged (lower foot kept down)
    switch_double_s: float = 0.1  # a direct foot-to-foot switch becomes a double support this long (0: off; see _insert_switch_double_support)
    floor_z: float | None = None  # None: per-foot low percentile of the sole-centre height
    floor_percentile: float = 2.0
    glide_as_contact: bool = True  # no foot at rest: a foot low on the floor (< h_off) but moving supports
    h_relaxed: float = 0.10  # ... and so does a foot slower than v_off below this (relevé: heel and toe markers up)
    speed_filter_s: float = 0.05  # moving-average window on the speed
    motion_cutoff_hz: float | None = None  # cap the speed by that of the position low-passed at this (jitter-proof, 5.0; None: off, see the module doc)
    motion_window_s: float = 0.08  # ... at its largest within this either side (keeps the raw speed's lift-off timing)
    merge_after_glide: bool = False  # merge swings shorter than min_swing_s again after the glide rule (off: merging moves footprints, stance slide)
    lengthen_short_swings: bool = True  # swings the glide / switch rules leave shorter than min_swing_s take frames of the foot's neighbouring stances where the other foot is down (see _lengthen_short_swings; False: as left)


@dataclass
class SupportResult:
    support: np.ndarray  # (T,) int8 FLIGHT/LEFT/RIGHT/DOUBLE
    contact: dict[str, np.ndarray]  # foot -> (T,) bool
    footprints: list[Footprint]
    floor_z: dict[str, float]  # per-foot floor height used
    height: dict[str, np.ndarray]  # foot -> (T,) m above floor
    speed: dict[str, np.ndarray]  # foot -> (T,) m/s
    bridged_frames: int = 0
    glide_frames: int = 0
    notes: list[str] = field(default_factory=list)


def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return x
    k = np.ones(n) / n
    pad = n // 2
    xp = np.pad(x, (pad, n - 1 - pad), mode="edge")
    return np.convolve(xp, k, mode="valid")


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) index pairs of the True runs of a boolean array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def hysteresis_contact(height: np.ndarray, speed: np.ndarray, opts: SupportOptions) -> np.ndarray:
    """(T,) bool contact from height and speed with the on/off hysteresis (initial state from frame 0)."""
    T = len(height)
    out = np.zeros(T, bool)
    down = bool(height[0] < opts.h_off and speed[0] < opts.v_off) if T else False
    for t in range(T):
        h, v = height[t], speed[t]
        if down:
            if h > opts.h_off or v > opts.v_off:
                down = False
        elif h < opts.h_on and v < opts.v_on:
            down = True
        out[t] = down
    return out


def _clean_runs(contact: np.ndarray, min_stance: int, min_swing: int) -> np.ndarray:
    c = contact.copy()
    T = len(c)
    # merge short swings (gaps between stances)
    for a, b in runs(~c):
        if a > 0 and b < T - 1 and (b - a + 1) < min_swing:
            c[a:b + 1] = True
    # drop short stances
    for a, b in runs(c):
        if (b - a + 1) < min_stance:
            c[a:b + 1] = False
    return c


def foot_speed(position: np.ndarray, rate_hz: float, filter_s: float = 0.05, motion_cutoff_hz: float | None = None,
               motion_window_s: float = 0.08) -> np.ndarray:
    """(T,) speed of a sole point for the contact hysteresis (m/s): the moving average (``filter_s``)
    of |d position / dt|.

    ``motion_cutoff_hz`` (see the module doc): that raw speed is capped by the largest speed of
    the zero-phase low-passed position within ``motion_window_s`` either side. Jitter raises the
    raw speed (the norm rectifies it) but not the low-passed one, so a foot at rest stays slow; where
    the foot really moves the cap is above the raw speed, whose (earlier) lift-off the window lets
    through. It also caps the one-sided differences of the clip's first and last frames."""
    v = np.gradient(position, 1.0 / rate_hz, axis=0)
    raw = _moving_average(np.linalg.norm(v, axis=1), max(1, round(filter_s * rate_hz)))
    if not motion_cutoff_hz:
        return raw
    # mirrored ends: the odd extension turns a jittered first/last frame into a slope (~0.7 m/s)
    smooth_pos = lowpass(position, rate_hz, motion_cutoff_hz, padtype="even")
    smooth = np.linalg.norm(np.gradient(smooth_pos, 1.0 / rate_hz, axis=0), axis=1)
    return np.minimum(raw, maximum_filter1d(smooth, 2 * round(motion_window_s * rate_hz) + 1, mode="nearest"))


def detect_support(sole_pos: dict[str, np.ndarray], foot_rot: dict[str, np.ndarray], rate_hz: float,
                   options: SupportOptions | None = None, source: str = "",
                   contact_points: dict[str, list[np.ndarray]] | None = None) -> SupportResult:
    """Support codes + footprints from per-foot sole-centre positions (T,3) and rotations (T,3,3).

    ``contact_points`` (optional): per foot a list of (T,3) points of the sole (e.g. heel and toe);
    the foot is down while ANY of its points is down (each point with its own floor level and the
    height/speed hysteresis), so heel strike and toe-off count as contact. Without them the sole
    centre is the only point.

    Raises InputError (with the frames) on flight phases longer than ``max_bridge_s`` and when no
    foot is ever down.
    """
    o = options or SupportOptions()
    T = len(sole_pos["left"])
    floor, height, speed, contact = {}, {}, {}, {}
    for f in FEET:
        p = np.asarray(sole_pos[f], float)
        if not np.all(np.isfinite(p)):
            bad = np.flatnonzero(~np.all(np.isfinite(p), axis=1))
            raise InputError(f"{f} foot position missing (NaN) in {len(bad)} frames", source, int(bad[0]))
        pts = [np.asarray(x, float) for x in (contact_points or {}).get(f, [])] or [p]
        down = np.zeros(T, bool)
        hs, vs, fl = [], [], []
        for x in pts:
            fz = float(o.floor_z) if o.floor_z is not None else float(np.percentile(x[:, 2], o.floor_percentile))
            h = x[:, 2] - fz
            v = foot_speed(x, rate_hz, o.speed_filter_s, o.motion_cutoff_hz, o.motion_window_s)
            down |= hysteresis_contact(h, v, o)
            hs.append(h)
            vs.append(v)
            fl.append(fz)
        floor[f] = float(o.floor_z) if o.floor_z is not None else float(np.percentile(p[:, 2], o.floor_percentile))
        height[f] = np.min(hs, axis=0)
        speed[f] = np.min(vs, axis=0)
        contact[f] = _clean_runs(down, max(1, round(o.min_stance_s * rate_hz)),
                                 max(1, round(o.min_swing_s * rate_hz)))
    notes: list[str] = []
    flight = ~(contact["left"] | contact["right"])
    if flight.all():
        raise InputError("no foot is ever on the ground (the mapping needs at least one support foot)", source, 0)
    glided = 0
    if o.glide_as_contact and flight.any():
        # a foot low on the floor but moving (gliding / swivelling) still supports the body: in
        # frames with no foot down, the lower foot counts as down if it is below h_off
        low_l = (height["left"] < o.h_off) | ((height["left"] < o.h_relaxed) & (speed["left"] < o.v_off))
        low_r = (height["right"] < o.h_off) | ((height["right"] < o.h_relaxed) & (speed["right"] < o.v_off))
        pick_l = flight & low_l & (~low_r | (height["left"] <= height["right"]))
        pick_r = flight & low_r & ~pick_l
        contact["left"] |= pick_l
        contact["right"] |= pick_r
        glided = int(pick_l.sum() + pick_r.sum())
        if glided:
            notes.append(f"{glided} frames with no foot at rest: the lower, gliding foot taken as support")
        flight = ~(contact["left"] | contact["right"])
    if o.merge_after_glide:
        # the glide rule adds single frames: merge the short swings it leaves (contact only grows)
        n_sw = max(1, round(o.min_swing_s * rate_hz))
        for f in FEET:
            for a, b in runs(~contact[f]):
                if a > 0 and b < T - 1 and (b - a + 1) < n_sw:
                    contact[f][a:b + 1] = True
        flight = ~(contact["left"] | contact["right"])
    bridged = 0
    max_bridge = round(o.max_bridge_s * rate_hz)
    long_flights = []
    for a, b in runs(flight):
        n = b - a + 1
        if n <= max_bridge or a == 0 or b == T - 1:
            # bridge: the lower foot stays down (clip ends: extend the first/last stance)
            lower = "left" if np.mean(height["left"][a:b + 1]) <= np.mean(height["right"][a:b + 1]) else "right"
            if a == 0 or b == T - 1:
                # the foot whose stance touches this edge gap
                nxt = b + 1 if a == 0 else a - 1
                cands = [f for f in FEET if contact[f][nxt]]
                lower = cands[0] if len(cands) == 1 else lower
                if n > max_bridge:
                    notes.append(f"flight at clip {'start' if a == 0 else 'end'} frames {a}-{b} bridged with the {lower} foot")
            contact[lower][a:b + 1] = True
            bridged += n
        else:
            long_flights.append((a, b))
    if long_flights:
        desc = ", ".join(f"{a}-{b} ({(b - a + 1) / rate_hz:.2f} s)" for a, b in long_flights[:8])
        more = f" and {len(long_flights) - 8} more" if len(long_flights) > 8 else ""
        raise InputError(f"flight phase (no foot on the ground) at frames {desc}{more}; the mapping assumes at "
                         f"least one foot down (longest bridged gap is {o.max_bridge_s:.2f} s)", source, long_flights[0][0])
    observed = {f: contact[f].copy() for f in FEET}
    switches = _insert_switch_double_support(contact, max(0, round(0.5 * o.switch_double_s * rate_hz)))
    if switches:
        notes.append(f"{switches} direct foot-to-foot switches given a double support of {o.switch_double_s:.2f} s")
    if o.lengthen_short_swings:
        lengthened = _lengthen_short_swings(contact, max(1, round(o.min_swing_s * rate_hz)))
        if lengthened:
            notes.append(f"{lengthened} swings shorter than {o.min_swing_s:.2f} s lengthened into the foot's stances "
                         "(the other foot down meanwhile)")
    support = support_from_contacts(contact["left"], contact["right"])
    footprints: list[Footprint] = []
    for f in FEET:
        R = np.asarray(foot_rot[f], float)
        p = np.asarray(sole_pos[f], float)
        for a, b in runs(contact[f]):
            seen = observed[f][a:b + 1]
            # the footprint is where the foot was seen down (not where an added double support began)
            pos = p[a:b + 1][seen].mean(axis=0) if seen.any() else p[a:b + 1].mean(axis=0)
            pos[2] = floor[f]
            footprints.append(Footprint(f, a, b, pos, mean_yaw(R[a:b + 1])))
    footprints.sort(key=lambda fp: (fp.start_frame, fp.foot))
    return SupportResult(support, contact, footprints, floor, height, speed, bridged_frames=bridged, glide_frames=glided, notes=notes)


def _insert_switch_double_support(contact: dict[str, np.ndarray], half: int) -> int:
    """In place: where the support goes straight from one foot to the other (no frame with both
    down), the leaving foot stays down ``half`` frames longer and the arriving one comes down
    ``half`` frames earlier, each without closing its own swing (one swing frame is kept: closing
    it would merge two footprints of a gliding foot into one, measured 54 mm stance slide on the
    modern dance). A direct switch asks the ZMP to jump between the feet in one frame (and its
    cubic blend puts the ZMP between them while one foot is down); the glide rule gives the CMU
    modern dance's pirouette such switches 1-3 frames apart. Returns the switches treated."""
    if half <= 0:
        return 0
    left, right = contact["left"], contact["right"]
    T = len(left)
    single = np.where(left & ~right, 1, np.where(right & ~left, 2, 0))
    n = 0
    for c in range(1, T):
        if single[c - 1] and single[c] and single[c - 1] != single[c]:
            leaving, arriving = (left, right) if single[c - 1] == 1 else (right, left)
            later = np.flatnonzero(leaving[c:])
            stop = c + int(later[0]) - 1 if later.size else T  # keep the frame before its next contact a swing
            leaving[c:min(c + half, stop)] = True
            earlier = np.flatnonzero(arriving[:c])
            start = int(earlier[-1]) + 2 if earlier.size else 0  # keep the frame after its last contact a swing
            arriving[max(c - half, start):c] = True
            n += 1
    return n


def _lengthen_short_swings(contact: dict[str, np.ndarray], n_min: int) -> int:
    """In place: a swing between two stances of a foot shorter than ``n_min`` frames (the glide and
    switch rules make one-frame re-footings: a swing leg cannot get anywhere in 10 ms) grows into
    those stances, a frame at a time on alternate sides, where the other foot is down (no flight
    is made). A stance used up joins the swings on its two sides. Returns the swings lengthened."""
    T = len(contact["left"])
    count = 0
    for f, g in (("left", "right"), ("right", "left")):
        down, other = contact[f], contact[g]
        changed = True
        while changed:
            changed = False
            for a, b in runs(~down):
                if a == 0 or b == T - 1 or b - a + 1 >= n_min:
                    continue
                grew = False
                while b - a + 1 < n_min:
                    step = False
                    if a > 0 and down[a - 1] and other[a - 1]:
                        a -= 1
                        down[a] = False
                        step = True
                    if b - a + 1 < n_min and b < T - 1 and down[b + 1] and other[b + 1]:
                        b += 1
                        down[b] = False
                        step = True
                    if not step:
                        break
                    grew = True
                if grew:
                    count += 1
                    changed = True
                    break  # the runs changed: look again
    return count


def mean_yaw(R: np.ndarray) -> float:
    """Circular mean heading of a (n,3,3) stack of rotations (x axis projected on the ground)."""
    x = R[:, :, 0]
    return float(np.arctan2(np.sum(x[:, 1]), np.sum(x[:, 0])))


def footprint_of(footprints: list[Footprint], foot: str, frame: int) -> Footprint | None:
    for fp in footprints:
        if fp.foot == foot and fp.covers(frame):
            return fp
    return None


def footprint_index(footprints: list[Footprint], foot: str, T: int) -> np.ndarray:
    """(T,) index into ``footprints`` of the stance of ``foot`` covering each frame, -1 in swing."""
    idx = np.full(T, -1, dtype=int)
    for i, fp in enumerate(footprints):
        if fp.foot == foot:
            idx[fp.start_frame:fp.end_frame + 1] = i
    return idx


# The actor standing on more than its feet: floor work, a knee or a sliding foot as support, or a
# mocap error. Its CoM then stays off its stance feet for longer than any step's fall: walking
# leaves the stance foot by up to 0.29 m, for at most 0.11 s before each heel strike
# (FunctionalWalk); the CMU modern dance by 0.23 m for 0.13 s; the CMU salsa's floor move by
# 0.55 m for 1.9 s (5.92-7.86 s), its other excursions beyond 0.15 m last at most 0.15 s.
ACTOR_OFF_FEET_M = 0.15  # the CoM this far outside the hull of the stance feet's heel and toe points ...
ACTOR_OFF_FEET_S = 0.2  # ... for at least this long


def actor_off_feet(com_xy: np.ndarray, contact: dict[str, np.ndarray], sole_pos: dict[str, np.ndarray],
                   rate_hz: float, contact_points: dict[str, list[np.ndarray]] | None = None,
                   off_m: float = ACTOR_OFF_FEET_M, min_s: float = ACTOR_OFF_FEET_S):
    """Where the actor is not standing on its feet alone: its CoM ``com_xy`` (T, 2) more than
    ``off_m`` outside the convex hull of its stance feet (``contact``: foot -> (T,) bool from
    detect_support) for at least ``min_s``. The hull is of each stance foot's heel and toe points
    (``contact_points`` foot -> [heel (T,3), toe (T,3)]) or its sole centre (``sole_pos``).

    A robot standing on its feet cannot follow the actor there: the plan's CoM has to leave the
    actor's, and its ZMP the desired one (plan_windows names these windows as a cause).
    Returns ``(distance (T,), windows)``: the CoM's distance outside the hull (0 inside; NaN in
    flight and where the CoM is unknown), and the windows as inclusive frame pairs (NaN frames
    inside a window do not split it)."""
    com_xy = np.asarray(com_xy, float)
    points = {f: ([np.asarray(p, float)[:, :2] for p in contact_points[f]] if contact_points and contact_points.get(f)
                  else [np.asarray(sole_pos[f], float)[:, :2]]) for f in FEET}
    down = {f: np.asarray(contact[f], bool) for f in FEET}
    # a foot in swing repeats the other foot's points, which leaves the hull as it is
    V = np.concatenate([np.stack([np.where(down[f][:, None], p, q) for p, q in zip(points[f], points[other])], axis=1)
                        for f, other in (("left", "right"), ("right", "left"))], axis=1)
    margin = points_hull_margin(np.where(np.isfinite(com_xy), com_xy, 0.0), V, ~(down["left"] | down["right"]))
    distance = np.maximum(-margin, 0.0)
    distance[~np.all(np.isfinite(com_xy), axis=1) | ~np.all(np.isfinite(V), axis=(1, 2))] = np.nan
    n_min = max(1, int(round(min_s * rate_hz)))
    off = np.nan_to_num(distance) > off_m
    windows = []
    for a, b in runs(off | np.isnan(distance)):  # a gap in the CoM or a bridged flight does not split a window
        inside = np.flatnonzero(off[a:b + 1])
        if len(inside) >= n_min:
            windows.append((a + int(inside[0]), a + int(inside[-1])))
    return distance, windows
