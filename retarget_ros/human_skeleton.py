"""Anatomical landmarks of the actor: the one landmark type every downstream module uses.

``HumanLandmarks`` holds, per frame, standard named points (joint centres and a few surface points)
and segment frames (rotation matrices), computed from a ``MocapMotion`` by ``from_motion``. It is
the input of the simplified human model (``human_model``), of the kinematic mapper (feet, pelvis,
arms) and of anything that needs "where is the actor's left ankle".

Conventions
-----------
World frame of ``MocapMotion``: metres, seconds, z up, x forward, y left (REP-103). Every array is
indexed by frame first. NaN marks a value that could not be computed in that frame (a marker it
needs is unseen in a gap too long to fill); short gaps are filled (see ``from_motion``).

Landmark positions (``positions[name]``, (T,3) m), ``LANDMARK_NAMES``:

=================== =====================================================================
``pelvis``          midpoint of the two hip joint centres
``hip_l/_r``        hip joint centres
``knee_l/_r``       knee joint centres
``ankle_l/_r``      ankle joint centres
``heel_l/_r``       back of the heel (markers: the heel marker, i.e. skin surface ~2-5 cm
                    above the sole; skeletons: estimated at sole level, see below)
``toe_l/_r``        forefoot / toe (markers: toe marker on the 2nd metatarsal head, or the
                    mean of the 1st and 5th metatarsal heads; skeletons: toe end site, or
                    toe base when the file has no end site)
``lumbar``          top of the pelvis segment (~L5/S1 level): pelvis + 0.094 H along the
                    pelvis z axis (markers) or the first spine joint (skeletons)
``thorax``          top of the trunk, ~C7 level: mid C7-jugular notch (markers), the neck
                    base joint (skeletons)
``neck``            top of the neck, ~skull base (C1): head centre - 0.045 H along head z
                    (markers), the head joint (skeletons)
``head``            head centre: mean of the 4 head markers (markers); head joint +
                    0.045 H along head z (skeletons)
``head_top``        vertex: head + 0.07 H along head z (head end site when the file has one)
``shoulder_l/_r``   gleno-humeral joint centres: acromion marker moved 17 % of the
                    bi-acromial distance down the torso z axis (Rab et al., Gait Posture
                    16:113, 2002), or the shoulder joint (skeletons)
``elbow_l/_r``      elbow joint centres (mid epicondyles, or the lateral marker moved
                    medially by half the elbow width 0.042 H + marker radius)
``wrist_l/_r``      mid radial/ulnar styloid markers, or the wrist joint
``hand_l/_r``       hand centre: midpoint of the wrist and the knuckles (finger marker,
                    mean of 2nd/5th metacarpal heads, or the finger base joint)
=================== =====================================================================

Segment frames (``rotations[name]``, (T,3,3) world-from-segment, columns = segment x, y, z axes
in world coordinates), ``ROTATION_NAMES``. In a neutral upright stance with arms hanging, palms
towards the thighs, every frame is close to the identity (x forward, y left, z up):

* ``pelvis``: x forward, y left (right->left hip / ASIS), z up. For marker data the anatomical
  ASIS/PSIS frame is corrected by one constant rotation so that the clip-median pelvis z is
  vertical (removes the ~10 deg anatomical tilt of the ASIS/PSIS plane; the robot's pelvis must not
  copy it). Skeleton data use the skeleton's own pelvis (hip axis and first spine bone).
* ``torso``: z from mid-trunk (T10/xiphoid, or lumbar) to ``thorax``, x forward, y left.
* ``head``: z up through the head, x forward (front head markers / eyes), y left.
* ``foot_l/_r``: x along the foot heel->toe, z up (towards the ankle), y left.
* ``thigh_l/_r``, ``shank_l/_r``, ``upper_arm_l/_r``, ``forearm_l/_r``: z along the segment from
  the distal to the proximal joint (so "up" when standing); y along the flexion axis pointing
  left (on both sides), x = y cross z (forward). Thigh/shank/upper arm y comes from the lateral
  (and medial) markers, or, for skeletons, from the knee/elbow flexion plane blended with the
  pelvis/torso y when the joint is nearly straight.
* ``hand_l/_r`` and the forearm's x: z from hand centre to wrist, x from the ulnar to the radial
  (thumb) side, y = z cross x.

Marker sets recognised (``HumanLandmarks.marker_set``)
-----------------------------------------------------
* ``plug-in-gait`` (Vicon Plug-in Gait: LASI RASI LPSI RPSI|SACR LKNE LANK LHEE LTOE ...; upper
  body LFHD RFHD LBHD RBHD C7 T10 CLAV STRN LSHO LELB LWRA LWRB LFIN ... optional). Hip joint
  centres by the Harrington et al. (J Biomech 40:595, 2007) regression on pelvis width and depth
  (Bell et al. 1990 fractions when no PSIS/SACR marker). Knee and ankle centres by the Plug-in Gait
  "chord" construction: the joint centre is at (joint width / 2 + marker radius 7 mm) from the
  lateral marker, at a right angle seen from the proximal joint centre, in the plane of the
  proximal joint centre, the lateral marker and the wand marker (THI, TIB), on the medial side;
  widths default to knee 0.0595 H and ankle 0.039 H (H = height) unless medial markers exist
  (then the midpoint). Accuracy ~1-2 cm, enough for the model.
* ``qualisys`` (anatomical landmark names as in ezc3d_Qualisys.c3d: L_IAS L_IPS L_FLE L_FME
  L_FAL L_TAM L_FCC L_FM1 L_FM5, upper body L_HDF L_HDB CV7 SNJ TV8 SXS L_SAJ L_HLE L_HME L_RSP
  L_UHE L_HM2 L_HM5): hip joint centres as above, knee/ankle/elbow/wrist at the midpoints of the
  epicondyles / malleoli / styloids.
* Skeletons (``MocapMotion.kind == 'joints'``): ``cmu-bvh`` (MotionBuilder names: Hips LeftUpLeg
  LeftLeg LeftFoot LeftToeBase Spine Neck Head LeftArm LeftForeArm LeftHand ...),
  ``cmu-bvh-poser`` (hip lThigh lShin lFoot abdomen chest neck head lShldr lForeArm lHand ...) and
  ``cmu-asf`` (root lfemur ltibia lfoot ltoes upperback lowerneck head lhumerus lradius lhand
  lfingers lthumb ...: the point named after a bone is where the bone starts, as
  ``importers.asf_amc`` writes them; CMU's forearm is lradius + lwrist, so the wrist is the start of
  lhand; the "point = bone end" convention is also detected, from the root-to-femur distance).
  End sites ``<Parent>_end`` are used when present. Skeletons have no heel point: the heel is
  placed 0.03 H behind the ankle at floor level (median over the flat-foot frames: ankle and toe
  both within 1.5 cm of their lowest heights), then follows the ankle -> toe-base frame rigidly
  (the toe tip when there is no toe base; toes bend) and is listed in ``estimated``; the ``foot``
  frame's x then runs heel -> toe base. The floor (``ground_z``) is the 2nd percentile of the toe
  heights. 'head' is placed 0.045 H above the head joint along the head axis (``estimated``).
  Skeleton rotations come from joint positions only (the importers give points): limb y axes from
  the flexion planes, blended with the pelvis/torso y when the joint is nearly straight.

Streaming in batches: every clip constant (pelvis width/depth and tilt correction, height, mass,
heel offsets, floor, head pitch, foot widths) is stored in ``extras['calibration']``; pass it back
as ``from_motion(batch, calibration=...)`` so short batches get exactly the landmarks of the whole
clip (tested).

Missing upper body: when a marker set has its lower body but no head/trunk/arm markers (the
FunctionalWalk.c3d take has them only as empty labels), ``from_motion`` (with
``fill_missing_upper_body=True``, the default) places the upper-body landmarks on the pelvis
centre in an upright frame (world z up, heading of the pelvis x axis; the pelvis roll/pitch
oscillations of gait are not copied), upright stance with arms hanging, from standard proportions of
height (Winter, "Biomechanics and Motor Control of Human Movement", Fig. 4.1, after Drillis &
Contini): thorax 0.31 H, neck 0.355 H, head 0.40 H, head top 0.47 H, shoulders 0.26 H, elbows
0.10 H, wrists -0.045 H, hands -0.10 H above the pelvis; shoulders +-0.105 H, elbows +-0.115 H,
wrists and hands +-0.12 H to the side. These names are listed in ``HumanLandmarks.estimated``; with
``fill_missing_upper_body=False`` they are NaN instead.

Height and mass (``height_m``, ``mass_kg``, ``height_source``, ``mass_source``): the motion's
subject values when given; else height from the landmark chain ankle-knee-hip-thorax-head
(divided by 0.891, the standing fraction of height of the head centre above the ankle in Winter's
proportions), or ankle-knee-hip / 0.491 without an upper body; mass from the force plates (mean
total vertical force / g over loaded frames) when there are plates, else 70 kg * (H / 1.75 m)^2.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .motion import MocapMotion
from .timebase import SampledAtRate

log = logging.getLogger(__name__)

G = 9.81

LANDMARK_NAMES: tuple[str, ...] = (
    "pelvis", "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r", "heel_l", "heel_r", "toe_l", "toe_r",
    "lumbar", "thorax", "neck", "head", "head_top", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r",
    "wrist_l", "wrist_r", "hand_l", "hand_r",
)
ROTATION_NAMES: tuple[str, ...] = (
    "pelvis", "torso", "head", "foot_l", "foot_r", "hand_l", "hand_r", "upper_arm_l", "upper_arm_r",
    "forearm_l", "forearm_r", "thigh_l", "thigh_r", "shank_l", "shank_r",
)
UPPER_BODY_LANDMARKS: tuple[str, ...] = (
    "thorax", "neck", "head", "head_top", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r",
    "wrist_l", "wrist_r", "hand_l", "hand_r",
)
UPPER_BODY_ROTATIONS: tuple[str, ...] = (
    "torso", "head", "hand_l", "hand_r", "upper_arm_l", "upper_arm_r", "forearm_l", "forearm_r",
)

# Fractions of height (Winter Fig. 4.1 / de Leva 1996), see the module docstring.
LUMBAR_ABOVE_PELVIS = 0.094          # de Leva lower trunk (MIDH-OMPH), mean of male/female
HEAD_TO_NECK = 0.045                  # head centre (0.93 H) to skull base (0.885 H)
HEAD_TO_TOP = 0.07                    # head centre to vertex
KNEE_WIDTH = 0.0595
ANKLE_WIDTH = 0.039
ELBOW_HALF_WIDTH = 0.021              # half elbow width (~73 mm at 1.74 m)
MARKER_RADIUS = 0.007
HEEL_BEHIND_ANKLE = 0.03
ANKLE_TO_HEAD_FRACTION = 0.891       # (0.93 - 0.039)
ANKLE_TO_HIP_FRACTION = 0.491        # (0.53 - 0.039)
ANKLE_TO_NECK_FRACTION = 0.846       # (0.885 - 0.039)
DEFAULT_MASS_KG = 70.0
DEFAULT_MASS_HEIGHT_M = 1.75

# Upright upper body on the pelvis (x fwd, y left, z up), fractions of height.
UPPER_BODY_TEMPLATE: dict[str, tuple[float, float, float]] = {
    "thorax": (0.0, 0.0, 0.31),
    "neck": (0.0, 0.0, 0.355),
    "head": (0.0, 0.0, 0.40),
    "head_top": (0.0, 0.0, 0.47),
    "shoulder_l": (0.0, 0.105, 0.26),
    "shoulder_r": (0.0, -0.105, 0.26),
    "elbow_l": (0.0, 0.115, 0.10),
    "elbow_r": (0.0, -0.115, 0.10),
    "wrist_l": (0.0, 0.12, -0.045),
    "wrist_r": (0.0, -0.12, -0.045),
    "hand_l": (0.0, 0.12, -0.10),
    "hand_r": (0.0, -0.12, -0.10),
}


# ---------------------------------------------------------------------------------------------
# the type
# ---------------------------------------------------------------------------------------------
@dataclass
class HumanLandmarks(SampledAtRate):
    """Standard anatomical landmarks and segment frames over ``frame_count`` frames at ``rate_hz``.

    ``positions``: name -> (T,3) metres (names in ``LANDMARK_NAMES``); ``rotations``: name ->
    (T,3,3) world-from-segment rotation matrices (names in ``ROTATION_NAMES``). NaN where a value
    could not be computed. ``estimated`` names the landmarks/rotations synthesised from a template
    rather than measured; ``marker_set`` which recognised set (or skeleton) they came from.
    """

    rate_hz: float
    positions: dict[str, np.ndarray]
    rotations: dict[str, np.ndarray]
    source: str = ""
    marker_set: str = ""
    estimated: tuple[str, ...] = ()
    height_m: float | None = None
    mass_kg: float | None = None
    height_source: str = ""
    mass_source: str = ""
    ground_z: float = 0.0
    extras: dict = field(default_factory=dict)  # e.g. foot_width_m

    def __post_init__(self) -> None:
        frames = {np.asarray(v).shape[0] for v in self.positions.values()}
        frames |= {np.asarray(v).shape[0] for v in self.rotations.values()}
        if len(frames) > 1:
            raise InputError(f"landmark arrays have different frame counts {sorted(frames)}", self.source)

    @property
    def frame_count(self) -> int:
        for v in self.positions.values():
            return int(v.shape[0])
        for v in self.rotations.values():
            return int(v.shape[0])
        return 0

    def point(self, name: str) -> np.ndarray:
        """(T,3) trajectory of one landmark."""
        try:
            return self.positions[name]
        except KeyError:
            raise InputError(f"unknown landmark '{name}' (have: {', '.join(self.positions)})", self.source) from None

    def rotation(self, name: str) -> np.ndarray:
        """(T,3,3) world-from-segment rotations of one segment frame."""
        try:
            return self.rotations[name]
        except KeyError:
            raise InputError(f"unknown segment frame '{name}' (have: {', '.join(self.rotations)})", self.source) from None

    def has(self, *names: str) -> bool:
        return all(n in self.positions for n in names)

    def frame(self, i: int) -> dict:
        """One frame as ``{'positions': {name: (3,)}, 'rotations': {name: (3,3)}}`` (for streaming)."""
        return {
            "positions": {k: v[i] for k, v in self.positions.items()},
            "rotations": {k: v[i] for k, v in self.rotations.items()},
        }

    def slice(self, start: int, stop: int) -> "HumanLandmarks":
        return HumanLandmarks(
            self.rate_hz, {k: v[start:stop].copy() for k, v in self.positions.items()},
            {k: v[start:stop].copy() for k, v in self.rotations.items()}, self.source, self.marker_set,
            self.estimated, self.height_m, self.mass_kg, self.height_source, self.mass_source, self.ground_z,
            dict(self.extras),
        )

    def valid_frames(self, names: tuple[str, ...] | None = None) -> np.ndarray:
        """(T,) bool: every listed landmark (default all) is finite in the frame."""
        names = tuple(self.positions) if names is None else names
        ok = np.ones(self.frame_count, bool)
        for n in names:
            ok &= np.isfinite(self.point(n)).all(axis=1)
        return ok

    @staticmethod
    def from_motion(motion: MocapMotion, **kwargs) -> "HumanLandmarks":
        """See the module function ``from_motion``."""
        return from_motion(motion, **kwargs)


# ---------------------------------------------------------------------------------------------
# small vector helpers (all vectorised over frames, (T,3))
# ---------------------------------------------------------------------------------------------
def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 1e-12, v / n, np.nan)


def _mid(*pts: np.ndarray) -> np.ndarray:
    return sum(pts) / len(pts)


def _axes_frame(exact: int, hint: int, v: np.ndarray, v_hint: np.ndarray) -> np.ndarray:
    """Rotation (...,3,3) whose axis ``exact`` (0 x, 1 y, 2 z) is v and whose axis ``hint`` is
    v_hint orthogonalised against it; the third axis completes a right-handed frame."""
    third = 3 - exact - hint
    e = _unit(v)
    axes = [None, None, None]
    axes[exact] = e
    if (hint - exact) % 3 == 1:  # hint follows exact cyclically: third = exact x hint
        axes[third] = _unit(np.cross(e, v_hint))
        axes[hint] = np.cross(axes[third], e)
    else:
        axes[third] = _unit(np.cross(v_hint, e))
        axes[hint] = np.cross(e, axes[third])
    return np.stack(axes, axis=-1)


def _frame_zx(z: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """z exact, x from the hint (orthogonalised)."""
    return _axes_frame(2, 0, z, x_hint)


def _frame_zy(z: np.ndarray, y_hint: np.ndarray) -> np.ndarray:
    """z exact, y from the hint (orthogonalised)."""
    return _axes_frame(2, 1, z, y_hint)


def _frame_yx(y: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """y exact, x from the hint (orthogonalised)."""
    return _axes_frame(1, 0, y, x_hint)


def _frame_xz(x: np.ndarray, z_hint: np.ndarray) -> np.ndarray:
    """x exact, z from the hint (orthogonalised)."""
    return _axes_frame(0, 2, x, z_hint)


def _rot_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation taking unit vector a to unit vector b (3,)->(3,3)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -0.999999:
        return np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def _cv(cal: dict, key: str, fn):
    """Calibration value: reuse ``cal[key]`` when given (streaming batches), else compute and store."""
    if cal.get(key) is not None:
        return cal[key]
    v = fn()
    cal[key] = v
    return v


def _median_norm(v: np.ndarray) -> float:
    n = np.linalg.norm(v, axis=-1)
    n = n[np.isfinite(n)]
    return float(np.median(n)) if n.size else float("nan")


def _apply(R: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """R (T,3,3) @ offset (3,) -> (T,3)."""
    return np.einsum("tij,j->ti", R, offset)


def _chord(proximal: np.ndarray, marker: np.ndarray, offset: float, medial: np.ndarray,
           plane_point: np.ndarray | None = None) -> np.ndarray:
    """Plug-in Gait chord: point J at ``offset`` from ``marker`` with (proximal-J) _|_ (marker-J).

    J is in the plane (proximal, marker, plane_point) (or the plane containing ``medial`` when no
    plane point), on the side of ``medial``.
    """
    a = marker - proximal
    L = np.linalg.norm(a, axis=-1, keepdims=True)
    ah = a / L
    if plane_point is not None:
        n = np.cross(plane_point - proximal, a)
        n_ok = np.isfinite(n).all(axis=-1, keepdims=True) & (np.linalg.norm(n, axis=-1, keepdims=True) > 1e-9)
        n = np.where(n_ok, n, np.cross(medial, a))
    else:
        n = np.cross(medial, a)
    u = _unit(np.cross(n, ah))
    s = np.sign(np.sum(u * medial, axis=-1, keepdims=True))
    s = np.where(s == 0, 1.0, s)
    cb = np.clip(offset / L, 0.0, 1.0)
    sb = np.sqrt(1.0 - cb ** 2)
    return marker + offset * (-cb * ah + sb * s * u)


def _hinge_y(proximal: np.ndarray, joint: np.ndarray, distal: np.ndarray, fallback_y: np.ndarray,
             leg: bool, straight_deg: float = 20.0) -> np.ndarray:
    """Flexion-axis direction (pointing left) from a 3-point chain, blended with a fallback when straight."""
    if leg:
        n = np.cross(distal - joint, proximal - joint)
    else:
        n = np.cross(proximal - joint, distal - joint)
    den = np.linalg.norm(proximal - joint, axis=-1) * np.linalg.norm(distal - joint, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.linalg.norm(n, axis=-1) / den
    w = np.clip(s / np.sin(np.radians(straight_deg)), 0.0, 1.0)[:, None]
    w = np.where(np.isfinite(w), w, 0.0)
    nh = _unit(n)
    nh = np.where(np.isfinite(nh), nh, 0.0)
    fb = _unit(fallback_y)
    return _unit(w * nh + (1.0 - w) * fb)


def _fill_short_gaps(arr: np.ndarray, max_frames: int) -> np.ndarray:
    """Cubic-spline fill of interior NaN runs of at most ``max_frames`` in a (T,3) array."""
    if max_frames <= 0:
        return arr
    seen = np.isfinite(arr).all(axis=1)
    if seen.all() or seen.sum() < 4:
        return arr
    from scipy.interpolate import CubicSpline

    out = arr.copy()
    d = np.diff(np.concatenate([[0], (~seen).astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    idx = np.flatnonzero(seen)
    for a, b in zip(starts, ends):
        if a == 0 or b == len(arr) - 1 or b - a + 1 > max_frames:
            continue
        k = np.searchsorted(idx, a)
        sup = np.concatenate([idx[max(0, k - 8):k], idx[k:k + 8]])
        if sup.size >= 4:
            out[a:b + 1] = CubicSpline(sup, arr[sup], axis=0)(np.arange(a, b + 1))
    return out


# ---------------------------------------------------------------------------------------------
# marker / joint set definitions
# ---------------------------------------------------------------------------------------------
_PIG_CORE = ("LASI", "RASI", "LKNE", "RKNE", "LANK", "RANK", "LHEE", "RHEE", "LTOE", "RTOE")
_PIG_UPPER = ("LFHD", "RFHD", "LBHD", "RBHD", "C7", "CLAV", "LSHO", "RSHO", "LELB", "RELB",
              "LWRA", "LWRB", "RWRA", "RWRB")
_QTM_CORE = ("L_IAS", "R_IAS", "L_IPS", "R_IPS", "L_FLE", "L_FME", "R_FLE", "R_FME", "L_FAL", "L_TAM",
             "R_FAL", "R_TAM", "L_FCC", "R_FCC", "L_FM1", "L_FM5", "R_FM1", "R_FM5")
_QTM_UPPER = ("L_HDF", "L_HDB", "R_HDF", "R_HDB", "CV7", "SNJ", "L_SAJ", "R_SAJ", "L_HLE", "L_HME",
              "R_HLE", "R_HME", "L_RSP", "L_UHE", "R_RSP", "R_UHE")

# Skeletons: standard role -> joint name. Roles: pelvis_root, hip, knee, ankle, toe_base, toe_tip,
# lumbar, thorax, neck, head_end, shoulder, elbow, wrist, knuckle, thumb (sided roles use {s}).
_BVH_MB = {
    "side": {"l": "Left", "r": "Right"},
    "hip": "{S}UpLeg", "knee": "{S}Leg", "ankle": "{S}Foot", "toe_base": "{S}ToeBase", "toe_tip": "{S}ToeBase_end",
    "lumbar": ("Spine", "LowerBack"), "thorax": ("Neck",), "neck": ("Head",), "head_end": ("Head_end",),
    "shoulder": "{S}Arm", "elbow": "{S}ForeArm", "wrist": "{S}Hand",
    "knuckle": ("{S}FingerBase", "{S}HandIndex1", "{S}Hand_end"), "thumb": ("{s}Thumb", "{S}HandThumb1"),
    "eye": None,
}
_BVH_POSER = {
    "side": {"l": "l", "r": "r"},
    "hip": "{s}Thigh", "knee": "{s}Shin", "ankle": "{s}Foot", "toe_base": None, "toe_tip": "{s}Foot_end",
    "lumbar": ("abdomen",), "thorax": ("neck",), "neck": ("head",), "head_end": ("head_end",),
    "shoulder": "{s}Shldr", "elbow": "{s}ForeArm", "wrist": "{s}Hand",
    "knuckle": ("{s}Mid1", "{s}Index1", "{s}Hand_end"), "thumb": ("{s}Thumb1",),
    "eye": ("leftEye", "rightEye"),
}
# ASF, "point = bone start" (the point named after a bone is where that bone starts).
_ASF_START = {
    "side": {"l": "l", "r": "r"},
    "hip": "{s}femur", "knee": "{s}tibia", "ankle": "{s}foot", "toe_base": "{s}toes", "toe_tip": "{s}toes_end",
    "lumbar": ("upperback", "lowerback"), "thorax": ("lowerneck",), "neck": ("head",), "head_end": ("head_end",),
    "shoulder": "{s}humerus", "elbow": "{s}radius", "wrist": "{s}hand",   # CMU: radius + wrist = forearm
    "knuckle": ("{s}fingers", "{s}hand_end"), "thumb": ("{s}thumb_end", "{s}thumb"),
    "eye": None,
}
# ASF, "point = bone end".
_ASF_END = {
    "side": {"l": "l", "r": "r"},
    "hip": "{s}hipjoint", "knee": "{s}femur", "ankle": "{s}tibia", "toe_base": "{s}foot", "toe_tip": "{s}toes",
    "lumbar": ("lowerback",), "thorax": ("thorax",), "neck": ("upperneck",), "head_end": ("head",),
    "shoulder": "{s}clavicle", "elbow": "{s}humerus", "wrist": "{s}wrist",
    "knuckle": ("{s}hand",), "thumb": ("{s}thumb",),
    "eye": None,
}


class _Points:
    """Named (T,3) lookup with short-gap filling and a 'seen at all' test."""

    def __init__(self, motion: MocapMotion, max_gap_frames: int):
        self.motion = motion
        self.max_gap = max_gap_frames
        self._cache: dict[str, np.ndarray] = {}
        self.present = {
            n for i, n in enumerate(motion.point_names) if np.isfinite(motion.positions[:, i, :]).all(axis=1).any()
        }

    def has(self, *names: str) -> bool:
        return all(n in self.present for n in names)

    def missing(self, names) -> list[str]:
        return [n for n in names if n not in self.present]

    def __call__(self, name: str) -> np.ndarray:
        if name not in self._cache:
            self._cache[name] = _fill_short_gaps(self.motion.point(name), self.max_gap)
        return self._cache[name]

    def first(self, names) -> str | None:
        for n in names:
            if n in self.present:
                return n
        return None


# ---------------------------------------------------------------------------------------------
# builders
# ---------------------------------------------------------------------------------------------
def _pelvis_upright_correction(R: np.ndarray) -> np.ndarray:
    """Constant (3,3) C so that R @ C has its z vertical at the clip median pelvis orientation."""
    up_in_pelvis = R[:, 2, :]  # row 2 of R = world z expressed in pelvis coordinates
    ok = np.isfinite(up_in_pelvis).all(axis=1)
    if not ok.any():
        return np.eye(3)
    u = np.median(up_in_pelvis[ok], axis=0)
    return _rot_between(np.array([0.0, 0.0, 1.0]), u)


def _hip_centres(lasi, rasi, psis_mid, source: str, cal: dict):
    """Harrington (2007) hip joint centres (or Bell 1990 without PSIS); returns (hip_l, hip_r, R_anat)."""
    asis_mid = _mid(lasi, rasi)
    pw = _cv(cal, "pelvis_width_m", lambda: _median_norm(lasi - rasi))
    if psis_mid is not None:
        R = _frame_yx(lasi - rasi, asis_mid - psis_mid)
        pd = _cv(cal, "pelvis_depth_m", lambda: _median_norm(asis_mid - psis_mid))
        back, down, side = 0.24 * pd + 0.0099, 0.30 * pw + 0.0109, 0.33 * pw + 0.0073
    else:
        # No posterior marker: use world up to build the frame; Bell et al. (1990) fractions of PW.
        up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), lasi.shape)
        R = _frame_yx(lasi - rasi, np.cross(lasi - rasi, up))
        back, down, side = 0.19 * pw, 0.30 * pw, 0.36 * pw
    if not np.isfinite(pw):
        raise InputError("pelvis markers never seen together: cannot place the hip joint centres", source)
    hip_l = asis_mid + _apply(R, np.array([-back, side, -down]))
    hip_r = asis_mid + _apply(R, np.array([-back, -side, -down]))
    return hip_l, hip_r, R


def _leg_chain_height(pos: dict) -> float:
    legs = []
    for s in "lr":
        legs.append(_median_norm(pos[f"hip_{s}"] - pos[f"knee_{s}"]) + _median_norm(pos[f"knee_{s}"] - pos[f"ankle_{s}"]))
    return float(np.nanmean(legs))


def _build_markers(P: _Points, set_name: str, height: float | None, fill_upper: bool, source: str, cal: dict):
    pos: dict[str, np.ndarray] = {}
    rot: dict[str, np.ndarray] = {}
    estimated: list[str] = []
    extras: dict = {}
    T = P.motion.frame_count

    if set_name == "plug-in-gait":
        m = {
            "lasi": "LASI", "rasi": "RASI", "kne": "{S}KNE", "kne_med": "{S}KNEin", "thi": "{S}THI", "ank": "{S}ANK",
            "ank_med": "{S}ANKin", "tib": "{S}TIB", "hee": "{S}HEE",
        }
        psis = None
        if P.has("LPSI", "RPSI"):
            psis = _mid(P("LPSI"), P("RPSI"))
        elif P.has("SACR"):
            psis = P("SACR")
        lasi, rasi = P("LASI"), P("RASI")
    else:
        m = {
            "kne": "{S}_FLE", "kne_med": "{S}_FME", "thi": None, "ank": "{S}_FAL", "ank_med": "{S}_TAM", "tib": None,
            "hee": "{S}_FCC",
        }
        psis = _mid(P("L_IPS"), P("R_IPS"))
        lasi, rasi = P("L_IAS"), P("R_IAS")

    hip_l, hip_r, R_anat = _hip_centres(lasi, rasi, psis, source, cal)
    C = np.asarray(_cv(cal, "pelvis_correction", lambda: _pelvis_upright_correction(R_anat).tolist()), float)
    R_pelvis = R_anat @ C
    pos["hip_l"], pos["hip_r"] = hip_l, hip_r
    pos["pelvis"] = _mid(hip_l, hip_r)
    rot["pelvis"] = R_pelvis
    extras["pelvis_tilt_correction_deg"] = float(np.degrees(np.arccos(np.clip(C[2, 2], -1, 1))))

    # height: needed for default widths; estimate provisionally from the legs if unknown
    def nm(key, S):
        v = m.get(key)
        return None if v is None else v.format(S=S)

    def legs(Hk: float) -> None:
        for s, S in (("l", "L"), ("r", "R")):
            lat_sign = 1.0 if s == "l" else -1.0
            medial = -lat_sign * R_pelvis[:, :, 1]
            kne = P(nm("kne", S))
            kmed = nm("kne_med", S)
            k_off = KNEE_WIDTH * Hk / 2 + MARKER_RADIUS
            if kmed and P.has(kmed):
                knee = _mid(kne, P(kmed))
                knee = np.where(np.isfinite(knee), knee, _chord(pos[f"hip_{s}"], kne, k_off, medial))
            else:
                thi = nm("thi", S)
                plane = P(thi) if thi and P.has(thi) else None
                knee = _chord(pos[f"hip_{s}"], kne, k_off, medial, plane)
            ank = P(nm("ank", S))
            amed = nm("ank_med", S)
            a_off = ANKLE_WIDTH * Hk / 2 + MARKER_RADIUS
            if amed and P.has(amed):
                ankle = _mid(ank, P(amed))
                ankle = np.where(np.isfinite(ankle), ankle, _chord(knee, ank, a_off, medial))
            else:
                tib = nm("tib", S)
                plane = P(tib) if tib and P.has(tib) else None
                ankle = _chord(knee, ank, a_off, medial, plane)
            pos[f"knee_{s}"], pos[f"ankle_{s}"] = knee, ankle
            # segment frames: y pointing left = lateral marker - centre (left), centre - lateral (right)
            rot[f"thigh_{s}"] = _frame_zy(pos[f"hip_{s}"] - knee, lat_sign * (kne - knee))
            rot[f"shank_{s}"] = _frame_zy(knee - ankle, lat_sign * (ank - ankle))
            pos[f"heel_{s}"] = P(nm("hee", S))
            if set_name == "plug-in-gait":
                pos[f"toe_{s}"] = P(f"{S}TOE")
            else:
                pos[f"toe_{s}"] = _mid(P(f"{S}_FM1"), P(f"{S}_FM5"))
                extras[f"foot_width_{s}_m"] = _cv(cal, f"foot_width_{s}_m",
                                                  lambda S=S: _median_norm(P(f"{S}_FM1") - P(f"{S}_FM5")) + 0.02)
            rot[f"foot_{s}"] = _frame_xz(pos[f"toe_{s}"] - pos[f"heel_{s}"], ankle - pos[f"heel_{s}"])

    H = height if height is not None else cal.get("height_m")
    if H is None:
        legs(1.70)  # provisional widths, then size the subject from the legs and redo
        H = _leg_chain_height(pos) / ANKLE_TO_HIP_FRACTION
        if not np.isfinite(H):
            raise InputError("legs never seen together: cannot size the subject", source)
    legs(H)
    Hk = H

    pos["lumbar"] = pos["pelvis"] + LUMBAR_ABOVE_PELVIS * Hk * R_pelvis[:, :, 2]

    # upper body
    if set_name == "plug-in-gait":
        upper_ok = P.has(*_PIG_UPPER)
        missing_upper = P.missing(_PIG_UPPER)
    else:
        upper_ok = P.has(*_QTM_UPPER)
        missing_upper = P.missing(_QTM_UPPER)

    if upper_ok:
        if set_name == "plug-in-gait":
            hf_l, hf_r, hb_l, hb_r = P("LFHD"), P("RFHD"), P("LBHD"), P("RBHD")
            c7, jug = P("C7"), P("CLAV")
            low_back = P("T10") if P.has("T10") else None
            low_front = P("STRN") if P.has("STRN") else None
            acr = {"l": P("LSHO"), "r": P("RSHO")}
            ep_lat = {"l": P("LELB"), "r": P("RELB")}
            ep_med = {s: None for s in "lr"}
            rad = {"l": P("LWRA"), "r": P("RWRA")}
            uln = {"l": P("LWRB"), "r": P("RWRB")}
            knuck = {s: (P(f"{S}FIN") if P.has(f"{S}FIN") else None) for s, S in (("l", "L"), ("r", "R"))}
            knuck_rad = {s: None for s in "lr"}
        else:
            hf_l, hf_r, hb_l, hb_r = P("L_HDF"), P("R_HDF"), P("L_HDB"), P("R_HDB")
            c7, jug = P("CV7"), P("SNJ")
            low_back = P("TV8") if P.has("TV8") else None
            low_front = P("SXS") if P.has("SXS") else None
            acr = {"l": P("L_SAJ"), "r": P("R_SAJ")}
            ep_lat = {"l": P("L_HLE"), "r": P("R_HLE")}
            ep_med = {"l": P("L_HME"), "r": P("R_HME")}
            rad = {"l": P("L_RSP"), "r": P("R_RSP")}
            uln = {"l": P("L_UHE"), "r": P("R_UHE")}
            knuck = {s: (_mid(P(f"{S}_HM2"), P(f"{S}_HM5")) if P.has(f"{S}_HM2", f"{S}_HM5") else None)
                     for s, S in (("l", "L"), ("r", "R"))}
            knuck_rad = {s: (P(f"{S}_HM2") - P(f"{S}_HM5") if P.has(f"{S}_HM2", f"{S}_HM5") else None)
                         for s, S in (("l", "L"), ("r", "R"))}
        thorax = _mid(c7, jug)
        if low_back is not None and low_front is not None:
            mid_trunk = _mid(low_back, low_front)
            fwd = _mid(jug, low_front) - _mid(c7, low_back)
        else:
            mid_trunk = pos["lumbar"]
            fwd = jug - c7
        R_torso = _frame_zx(thorax - mid_trunk, fwd)
        head = _mid(hf_l, hf_r, hb_l, hb_r)
        R_head = _frame_yx(_mid(hf_l, hb_l) - _mid(hf_r, hb_r), _mid(hf_l, hf_r) - _mid(hb_l, hb_r))
        if height is None and cal.get("height_m") is None:
            chain = _leg_chain_height(pos) + _median_norm(thorax - pos["pelvis"]) + _median_norm(head - thorax)
            if np.isfinite(chain):
                Hk = chain / ANKLE_TO_HEAD_FRACTION
                H = Hk
                pos["lumbar"] = pos["pelvis"] + LUMBAR_ABOVE_PELVIS * Hk * R_pelvis[:, :, 2]
        pos["thorax"] = thorax
        pos["head"] = head
        pos["neck"] = head - HEAD_TO_NECK * Hk * R_head[:, :, 2]
        pos["head_top"] = head + HEAD_TO_TOP * Hk * R_head[:, :, 2]
        rot["torso"], rot["head"] = R_torso, R_head
        biacromial = _cv(cal, "biacromial_m", lambda: _median_norm(acr["l"] - acr["r"]))
        for s in "lr":
            lat_sign = 1.0 if s == "l" else -1.0
            sh = acr[s] - 0.17 * biacromial * R_torso[:, :, 2]
            wrist = _mid(rad[s], uln[s])
            if ep_med[s] is not None:
                elbow = _mid(ep_lat[s], ep_med[s])
            else:
                # lateral epicondyle marker moved medially along the flexion axis
                yl = _hinge_y(sh, ep_lat[s], wrist, R_torso[:, :, 1], leg=False)
                elbow = ep_lat[s] - lat_sign * (ELBOW_HALF_WIDTH * Hk + MARKER_RADIUS) * yl
            hand = _mid(wrist, knuck[s]) if knuck[s] is not None else wrist + 0.04 * Hk * _unit(wrist - elbow)
            pos[f"shoulder_{s}"], pos[f"elbow_{s}"], pos[f"wrist_{s}"], pos[f"hand_{s}"] = sh, elbow, wrist, hand
            rot[f"upper_arm_{s}"] = _frame_zy(sh - elbow, lat_sign * (ep_lat[s] - elbow))
            radial = rad[s] - uln[s]
            rot[f"forearm_{s}"] = _frame_zx(elbow - wrist, radial)
            rot[f"hand_{s}"] = _frame_zx(wrist - hand, knuck_rad[s] if knuck_rad[s] is not None else radial)
    else:
        if missing_upper and len(missing_upper) < len(_PIG_UPPER if set_name == "plug-in-gait" else _QTM_UPPER):
            log.warning("%s: upper-body markers incomplete (missing %s): upper body %s", source,
                        ", ".join(missing_upper), "estimated from the pelvis" if fill_upper else "left NaN")
        if fill_upper:
            # upright and facing like the pelvis (heading only): the trunk does not copy the pelvic
            # obliquity and tilt oscillations of gait, which a rigid upper body would amplify
            fwd = R_pelvis[:, :, 0].copy()
            fwd[:, 2] = 0.0
            R_up = _frame_zx(np.broadcast_to(np.array([0.0, 0.0, 1.0]), fwd.shape), fwd)
            for name, off in UPPER_BODY_TEMPLATE.items():
                pos[name] = pos["pelvis"] + _apply(R_up, Hk * np.array(off))
                estimated.append(name)
            for name in UPPER_BODY_ROTATIONS:
                rot[name] = R_up.copy()
                estimated.append(name)
        else:
            nan3 = np.full((T, 3), np.nan)
            for name in UPPER_BODY_TEMPLATE:
                pos[name] = nan3.copy()
            for name in UPPER_BODY_ROTATIONS:
                rot[name] = np.full((T, 3, 3), np.nan)
        extras["missing_upper_body_markers"] = missing_upper
    return pos, rot, estimated, extras, H


def _side_name(pattern: str, table: dict, s: str) -> str:
    side = table["side"][s]
    return pattern.replace("{S}", side).replace("{s}", side)


def _detect_skeleton(P: _Points):
    """Pick the joint table matching the point names; returns (name, table) or raises."""
    candidates = [("cmu-bvh", _BVH_MB), ("cmu-bvh-poser", _BVH_POSER)]
    if P.has("root", "lfemur", "rfemur"):
        d = _median_norm(P("root") - P("lfemur"))
        candidates.insert(0, ("cmu-asf", _ASF_START if d < 0.25 else _ASF_END))
    else:
        candidates.append(("cmu-asf", _ASF_START))
    best = None
    for name, tab in candidates:
        need = []
        for role in ("hip", "knee", "ankle", "shoulder", "elbow", "wrist"):
            for s in "lr":
                need.append(_side_name(tab[role], tab, s))
        for role in ("lumbar", "thorax", "neck"):
            if P.first(tab[role]) is None:
                need.append(tab[role][0])
        toe = [_side_name(tab[r], tab, "l") for r in ("toe_tip", "toe_base") if tab.get(r)]
        if not any(P.has(t) for t in toe):
            need.append(toe[0])
        missing = P.missing(need)
        if not missing:
            return name, tab
        if best is None or len(missing) < len(best[2]):
            best = (name, tab, missing)
    raise InputError(
        f"skeleton not recognised: closest is {best[0]}, missing joints {', '.join(best[2])} "
        f"(known: CMU BVH MotionBuilder or Poser names, CMU ASF/AMC bones)", P.motion.source)


def _build_skeleton(P: _Points, set_name: str, tab: dict, height: float | None, source: str, cal: dict):
    pos: dict[str, np.ndarray] = {}
    rot: dict[str, np.ndarray] = {}
    estimated: list[str] = []
    extras: dict = {}
    T = P.motion.frame_count
    up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (T, 3))

    def J(role, s=None):
        if s is None:
            n = P.first(tab[role])
            return P(n) if n else None
        n = _side_name(tab[role], tab, s) if isinstance(tab[role], str) else P.first([_side_name(x, tab, s) for x in tab[role]])
        return P(n) if n and P.has(n) else None

    foot_ref: dict[str, np.ndarray] = {}
    for s in "lr":
        pos[f"hip_{s}"], pos[f"knee_{s}"], pos[f"ankle_{s}"] = J("hip", s), J("knee", s), J("ankle", s)
        toe = None
        for role in ("toe_tip", "toe_base"):
            if tab.get(role):
                toe = J(role, s)
                if toe is not None:
                    break
        pos[f"toe_{s}"] = toe
        base = J("toe_base", s) if tab.get("toe_base") else None
        foot_ref[s] = base if base is not None else toe  # rigid with the foot (toes may bend)
    pos["pelvis"] = _mid(pos["hip_l"], pos["hip_r"])
    pos["lumbar"], pos["thorax"], pos["neck"] = J("lumbar"), J("thorax"), J("neck")

    for s in "lr":
        pos[f"shoulder_{s}"], pos[f"elbow_{s}"], pos[f"wrist_{s}"] = J("shoulder", s), J("elbow", s), J("wrist", s)

    # height from the chain (pose independent: median segment lengths)
    chain = (_leg_chain_height(pos) + _median_norm(pos["lumbar"] - pos["pelvis"])
             + _median_norm(pos["thorax"] - pos["lumbar"]) + _median_norm(pos["neck"] - pos["thorax"]))
    H = height if height is not None else _cv(cal, "height_m", lambda: float(chain / ANKLE_TO_NECK_FRACTION))
    extras["height_from_chain_m"] = float(chain / ANKLE_TO_NECK_FRACTION)

    # pelvis and torso
    rot["pelvis"] = _frame_yx(pos["hip_l"] - pos["hip_r"], np.cross(pos["hip_l"] - pos["hip_r"], pos["lumbar"] - pos["pelvis"]))
    shoulder_axis = pos["shoulder_l"] - pos["shoulder_r"]
    rot["torso"] = _frame_zy(pos["thorax"] - pos["lumbar"], shoulder_axis)

    # head
    head_end = J("head_end")
    eyes = tab.get("eye")
    if eyes and P.has(*eyes):
        el, er = P(eyes[0]), P(eyes[1])
        y = _unit(el - er)
        w = _mid(el, er) - pos["neck"]
        Rw = _frame_yx(y, w)  # x along the eye direction (tilted up)
        # constant pitch: median angle of the eye direction above the torso's horizontal plane
        tz = rot["torso"][:, :, 2]
        with np.errstate(invalid="ignore"):
            ang = np.arcsin(np.clip(np.sum(Rw[:, :, 0] * tz, axis=1), -1, 1))
        pitch = _cv(cal, "head_pitch_rad", lambda: float(np.nanmedian(ang)) if np.isfinite(ang).any() else 0.0)
        c, s_ = np.cos(pitch), np.sin(pitch)
        Ry = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]])  # rotate about y by +pitch (x tilts down)
        rot["head"] = Rw @ Ry
    elif head_end is not None:
        rot["head"] = _frame_zx(head_end - pos["neck"], rot["torso"][:, :, 0])
    else:
        rot["head"] = _frame_zx(pos["neck"] - pos["thorax"], rot["torso"][:, :, 0])
    hz = rot["head"][:, :, 2]
    pos["head"] = pos["neck"] + HEAD_TO_NECK * H * hz
    pos["head_top"] = pos["head"] + HEAD_TO_TOP * H * hz

    # arms
    for s in "lr":
        sh, el, wr = pos[f"shoulder_{s}"], pos[f"elbow_{s}"], pos[f"wrist_{s}"]
        knuck = J("knuckle", s)
        thumb = J("thumb", s)
        pos[f"hand_{s}"] = _mid(wr, knuck) if knuck is not None else wr + 0.04 * H * _unit(wr - el)
        if knuck is None:
            estimated.append(f"hand_{s}")
        y_arm = _hinge_y(sh, el, wr, rot["torso"][:, :, 1], leg=False)
        rot[f"upper_arm_{s}"] = _frame_zy(sh - el, y_arm)
        hz_ = wr - pos[f"hand_{s}"]
        if thumb is not None:
            x_hint = thumb - wr
        else:
            # no thumb: radial side taken as the forward direction of the elbow's flexion frame
            x_hint = np.cross(y_arm, hz_) * 1.0
        rot[f"hand_{s}"] = _frame_zx(hz_, x_hint)
        rot[f"forearm_{s}"] = _frame_zx(el - wr, rot[f"hand_{s}"][:, :, 0])

    # legs and feet
    floor_candidates = [pos[f"toe_{s}"][:, 2] for s in "lr"] + [pos[f"ankle_{s}"][:, 2] for s in "lr"]
    zs = np.concatenate([z[np.isfinite(z)] for z in floor_candidates[:2]])
    floor = _cv(cal, "floor_z_m", lambda: float(np.percentile(zs, 2)) if zs.size else 0.0)
    extras["floor_z_m"] = floor
    for s in "lr":
        hip, knee, ankle, toe = pos[f"hip_{s}"], pos[f"knee_{s}"], pos[f"ankle_{s}"], pos[f"toe_{s}"]
        y_leg = _hinge_y(hip, knee, ankle, rot["pelvis"][:, :, 1], leg=True)
        rot[f"thigh_{s}"] = _frame_zy(hip - knee, y_leg)
        rot[f"shank_{s}"] = _frame_zy(knee - ankle, y_leg)
        fr = foot_ref[s]
        # foot frame for the heel: x along ankle -> toe (base), z in the vertical plane through x
        # (the shank direction would make it swing with the ankle angle)
        F = _frame_xz(fr - ankle, up)
        # stance frames: ankle and toe both low; in each, the heel would be HEEL_BEHIND_ANKLE*H behind
        # the ankle (horizontally, along the foot) at floor level; its median in the foot frame is kept
        def _heel_local(s=s, fr=fr, F=F, toe=toe, ankle=ankle):
            ok = np.isfinite(toe[:, 2] + ankle[:, 2]) & np.isfinite(F).all(axis=(1, 2))
            if not ok.any():
                raise InputError(f"{'left' if s == 'l' else 'right'} foot never seen", source)
            # flat-foot frames: ankle and toe (base) both within 1.5 cm of their lowest heights (a dancer
            # may keep a foot pointed most of the time, so a percentile of the frames is not enough)
            low = (ok & (ankle[:, 2] <= np.percentile(ankle[ok, 2], 1) + 0.015)
                   & (fr[:, 2] <= np.percentile(fr[ok, 2], 1) + 0.015))
            if low.sum() < 3:
                low = ok & (ankle[:, 2] <= np.percentile(ankle[ok, 2], 3))
            fwd = fr[low] - ankle[low]
            fwd[:, 2] = 0.0
            fwd = _unit(fwd)
            heel_ref = ankle[low] - HEEL_BEHIND_ANKLE * H * fwd
            heel_ref[:, 2] = floor
            heel_local = np.median(np.einsum("tji,tj->ti", F[low], heel_ref - ankle[low]), axis=0)
            return heel_local.tolist()

        heel_local = np.asarray(_cv(cal, f"heel_local_{s}", _heel_local), float)
        pos[f"heel_{s}"] = ankle + _apply(F, heel_local)
        estimated.append(f"heel_{s}")
        rot[f"foot_{s}"] = _frame_xz(fr - pos[f"heel_{s}"], ankle - pos[f"heel_{s}"])
    estimated += ["head", "head_top"]
    return pos, rot, estimated, extras, H


# ---------------------------------------------------------------------------------------------
# entry point
# ---------------------------------------------------------------------------------------------
def detect_marker_set(motion: MocapMotion) -> str:
    """'plug-in-gait' | 'qualisys' | 'cmu-bvh' | 'cmu-bvh-poser' | 'cmu-asf'; InputError otherwise."""
    P = _Points(motion, 0)
    if motion.kind == "joints":
        return _detect_skeleton(P)[0]
    pig_missing = P.missing(_PIG_CORE)
    qtm_missing = P.missing(_QTM_CORE)
    if not pig_missing:
        return "plug-in-gait"
    if not qtm_missing:
        return "qualisys"
    if len(pig_missing) <= len(qtm_missing):
        raise InputError(
            f"marker set not recognised: closest is Plug-in Gait, missing markers {', '.join(pig_missing)}", motion.source)
    raise InputError(
        f"marker set not recognised: closest is the Qualisys anatomical set, missing markers {', '.join(qtm_missing)}",
        motion.source)


def _mass_from_plates(motion: MocapMotion) -> float | None:
    if not motion.force_plates:
        return None
    fz = sum(np.nan_to_num(p.force[:, 2]) for p in motion.force_plates)
    ok = fz > 20.0
    if ok.sum() < 0.2 * motion.rate_hz:
        return None
    return float(np.mean(fz[ok]) / G)


def from_motion(motion: MocapMotion, *, max_gap_s: float = 0.1, fill_missing_upper_body: bool = True,
                calibration: dict | None = None) -> HumanLandmarks:
    """Landmarks and segment frames of ``motion`` (markers or joint centres); see the module docstring.

    ``max_gap_s``: interior gaps of input points up to this long are filled by cubic spline before
    the landmarks are computed (longer gaps, and gaps at the ends, stay NaN).
    ``fill_missing_upper_body``: when the marker set has no upper body, place a template upper body
    on the pelvis (names in ``estimated``) instead of leaving it NaN.
    ``calibration``: the clip constants (pelvis width/depth and tilt correction, height, heel
    offsets, floor, ...) of an earlier call, ``landmarks.extras['calibration']``. Pass it when the
    motion arrives in short batches (a streaming node) so every batch uses the same constants as
    the first (which should span a second or more); missing keys are computed from this motion.
    Raises InputError naming the missing markers/joints when the set is not recognised.
    """
    cal: dict = dict(calibration) if calibration else {}
    set_name = detect_marker_set(motion)
    P = _Points(motion, int(np.floor(max_gap_s * motion.rate_hz + 1e-9)))
    height = motion.subject_height_m if motion.subject_height_m and motion.subject_height_m > 0 else None
    if motion.kind == "joints":
        name, tab = _detect_skeleton(P)
        pos, rot, estimated, extras, H = _build_skeleton(P, set_name, tab, height, motion.source, cal)
    else:
        pos, rot, estimated, extras, H = _build_markers(P, set_name, height, fill_missing_upper_body, motion.source,
                                                        cal)
    if not (H and np.isfinite(H) and 0.5 < H < 2.6):
        raise InputError(f"implausible subject height {H} m estimated from the landmarks", motion.source)
    height_source = "motion" if height is not None else "estimated from the landmark chain"
    cal.setdefault("height_m", float(H))

    mass = motion.subject_mass_kg if motion.subject_mass_kg and motion.subject_mass_kg > 0 else None
    mass_source = "motion"
    if mass is None and cal.get("mass_kg") is not None:
        mass, mass_source = float(cal["mass_kg"]), str(cal.get("mass_source", "calibration"))
    if mass is None:
        mass = _mass_from_plates(motion)
        mass_source = "force plates (mean vertical force / g)"
    if mass is None:
        mass = DEFAULT_MASS_KG * (H / DEFAULT_MASS_HEIGHT_M) ** 2
        mass_source = f"default {DEFAULT_MASS_KG:g} kg scaled by (height / {DEFAULT_MASS_HEIGHT_M} m)^2"

    T = motion.frame_count
    # own copies (never views of the motion's arrays)
    positions = {n: np.array(pos[n], dtype=float).reshape(T, 3) for n in LANDMARK_NAMES}
    rotations = {n: np.array(rot[n], dtype=float).reshape(T, 3, 3) for n in ROTATION_NAMES}
    # a frame is valid only if finite everywhere: make partially-NaN rows fully NaN
    for v in positions.values():
        bad = ~np.isfinite(v).all(axis=1)
        if bad.any():
            v[bad] = np.nan
    for v in rotations.values():
        bad = ~np.isfinite(v).all(axis=(1, 2))
        if bad.any():
            v[bad] = np.nan
    cal.setdefault("mass_kg", float(mass))
    cal.setdefault("mass_source", mass_source)
    extras["calibration"] = cal
    ground_z = float(extras.get("floor_z_m", cal.get("floor_z_m", 0.0))) if motion.kind == "joints" else 0.0
    return HumanLandmarks(
        rate_hz=motion.rate_hz, positions=positions, rotations=rotations, source=motion.source,
        marker_set=set_name, estimated=tuple(dict.fromkeys(estimated)), height_m=float(H), mass_kg=float(mass),
        height_source=height_source, mass_source=mass_source, ground_z=ground_z, extras=extras,
    )
