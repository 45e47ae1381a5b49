"""The simplified human model of Kim et al. (Sec. II) and its ZMP, offline and streaming.

Model (Fig. 1 of the paper): head and hands are spheres; trunk, pelvis, neck, upper arms, forearms,
thighs and shanks are cylinders; feet are boxes. Segment lengths and frames come from the
landmarks (``human_skeleton.HumanLandmarks``) in every frame; the unknowns are

    b = [calf_radius, thigh_radius, pelvis_radius, trunk_radius, neck_radius, upper_arm_radius,
         forearm_radius, hand_radius, head_radius, foot_height]          (metres, paper's order)

left and right sharing a value. Segments (landmarks at the ends, frame used for the spin axes):

============ ========= ======================== ====================
segment      shape     geometry                 frame
============ ========= ======================== ====================
shank_l/r    cylinder  knee -> ankle            shank_l/r
thigh_l/r    cylinder  hip -> knee              thigh_l/r
pelvis       cylinder  pelvis -> lumbar         pelvis
trunk        cylinder  lumbar -> thorax         torso
neck         cylinder  thorax -> neck           head
upper_arm_l/r cylinder shoulder -> elbow        upper_arm_l/r
forearm_l/r  cylinder  elbow -> wrist           forearm_l/r
hand_l/r     sphere    centre at hand           hand_l/r
head         sphere    centre at head           head
foot_l/r     box       heel -> toe (length), width from the markers (1st-5th metatarsal) or
                       0.055 H, height = foot_height; centre at mid heel-toe   foot_l/r
============ ========= ======================== ====================

A cylinder's length is the clip median of the distance between its end landmarks (a rigid body
keeps its mass; per-frame lengths would make the mass flicker with marker noise); its centre of
mass is the midpoint of the end landmarks in each frame; its axis frame is z along the segment,
x from the named landmark frame (orthogonalised). Box length = median heel-toe distance.

Density (paper, Sec. II): constant ``rho = mass_kg / V(b0)`` where ``V(b0)`` is the total volume
of the model with the *initial* parameters ``b0`` (the anthropometric defaults of
``default_params`` unless given) and this clip's segment lengths. Segment mass ``m_i = rho
V_i(b)``; the model's total mass therefore equals the subject's mass only at ``b = b0``.
Inertia about the segment CoM: cylinder (axis z) I_z = m r^2/2, I_x = I_y = m (3 r^2 + L^2)/12;
sphere 2/5 m r^2; box (l, w, h along x, y, z) I_x = m (w^2+h^2)/12 etc.

ZMP on flat ground at height z_g (Kajita et al., "Introduction to Humanoid Robotics", Springer
2014, Sec. 3.4, eq. 3.61-3.62; Vukobratovic & Borovac, Int. J. Humanoid Robotics 1:157, 2004),
summed over segments i with CoM (x_i, y_i, z_i) and rate of angular momentum about its own CoM
dH_i/dt = I_i w_i' + w_i x (I_i w_i) (world frame):

    p_x = [sum m_i (z_i'' + g) x_i - sum m_i x_i'' (z_i - z_g) - sum dH_iy/dt] / sum m_i (z_i'' + g)
    p_y = [sum m_i (z_i'' + g) y_i - sum m_i y_i'' (z_i - z_g) + sum dH_ix/dt] / sum m_i (z_i'' + g)

Differentiation: a cubic Savitzky-Golay filter (half-width M frames) gives the smoothed CoMs,
their second derivatives, and the smoothed segment rotations with their first and second
derivatives (w^ = R' R^T, w' = vee(skew(R'' R^T))). M is designed numerically so that the
filter's second-derivative gain is 1/sqrt(2) at ``cutoff_hz`` (``sg_half_width``): the acceleration
filter sets the ZMP's bandwidth. Default ``DEFAULT_CUTOFF_HZ`` = 4 Hz (M = 10 at 120 Hz, 17 at
200 Hz). Measured ZMP RMS of the default model against the plates (3 / 4 / 5 / 6 Hz):
FunctionalWalk 40 / 54 / 66 / 73 mm, ezc3d_Qualisys 56 / 51 / 51 / 54 mm; at 4 Hz the fitted model
beat the defaults on every held-out split (test_human_model.py), at 3 Hz and 5-6 Hz it did not.
(The cut-off is specified on the acceleration gain, not on the position gain.)
Offline, the filter runs over each run of finite frames (mode 'interp' at the run ends); the
streaming estimator evaluates the same centred filter, so in the interior both give the same
numbers, M frames late (``StreamingZmpEstimator.latency_frames``, ~85 ms at 4 Hz at any rate).

The kinematic terms do not depend on b: ``ModelKinematics`` computes them once and evaluates the
ZMP for any b with a few matrix products (the fit in ``human_fit`` calls it thousands of times).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.signal import savgol_coeffs, savgol_filter

from .errors import ConfigError, InputError
from .human_skeleton import HumanLandmarks
from .zmp_trajectory import ZmpTrajectory

G = 9.81

PARAM_NAMES: tuple[str, ...] = (
    "calf_radius", "thigh_radius", "pelvis_radius", "trunk_radius", "neck_radius", "upper_arm_radius",
    "forearm_radius", "hand_radius", "head_radius", "foot_height",
)
N_PARAMS = len(PARAM_NAMES)

CYLINDER, SPHERE, BOX = "cylinder", "sphere", "box"
SG_POLYORDER = 3
DEFAULT_CUTOFF_HZ = 4.0


@dataclass(frozen=True)
class Segment:
    name: str
    shape: str
    param: int          # index into b
    a: str              # landmark: cylinder proximal/top end, sphere centre, box heel
    b: str              # landmark: cylinder distal/bottom end, box toe ('' for spheres)
    frame: str          # landmark frame for the spin axes


SEGMENTS: tuple[Segment, ...] = (
    Segment("shank_l", CYLINDER, 0, "knee_l", "ankle_l", "shank_l"),
    Segment("shank_r", CYLINDER, 0, "knee_r", "ankle_r", "shank_r"),
    Segment("thigh_l", CYLINDER, 1, "hip_l", "knee_l", "thigh_l"),
    Segment("thigh_r", CYLINDER, 1, "hip_r", "knee_r", "thigh_r"),
    Segment("pelvis", CYLINDER, 2, "lumbar", "pelvis", "pelvis"),
    Segment("trunk", CYLINDER, 3, "thorax", "lumbar", "torso"),
    Segment("neck", CYLINDER, 4, "neck", "thorax", "head"),
    Segment("upper_arm_l", CYLINDER, 5, "shoulder_l", "elbow_l", "upper_arm_l"),
    Segment("upper_arm_r", CYLINDER, 5, "shoulder_r", "elbow_r", "upper_arm_r"),
    Segment("forearm_l", CYLINDER, 6, "elbow_l", "wrist_l", "forearm_l"),
    Segment("forearm_r", CYLINDER, 6, "elbow_r", "wrist_r", "forearm_r"),
    Segment("hand_l", SPHERE, 7, "hand_l", "", "hand_l"),
    Segment("hand_r", SPHERE, 7, "hand_r", "", "hand_r"),
    Segment("head", SPHERE, 8, "head", "", "head"),
    Segment("foot_l", BOX, 9, "heel_l", "toe_l", "foot_l"),
    Segment("foot_r", BOX, 9, "heel_r", "toe_r", "foot_r"),
)
SEGMENT_NAMES = tuple(s.name for s in SEGMENTS)
_S = len(SEGMENTS)
_PARAM_OF = np.array([s.param for s in SEGMENTS])
_IS_CYL = np.array([s.shape == CYLINDER for s in SEGMENTS])
_IS_SPH = np.array([s.shape == SPHERE for s in SEGMENTS])
_IS_BOX = np.array([s.shape == BOX for s in SEGMENTS])

# ---------------------------------------------------------------------------------------------
# anthropometric defaults
# ---------------------------------------------------------------------------------------------
# de Leva (1996), "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters", J Biomech
# 29:1223-1230, Table 4: mean of the male and female values. Mass in % of body mass, length as a
# fraction of stature (male 1741 mm, female 1735 mm). Trunk = upper + middle trunk, pelvis = lower
# trunk (MIDH-OMPH). The head+neck mass (6.81 %) is split 81 % head sphere / 19 % neck cylinder (our
# assumption); the neck length (thorax landmark ~C7/jugular to skull base) is 0.055 H and the foot
# box width 0.055 H (typical foot breadth, assumption).
ANTHRO_TABLE: dict[str, tuple[float, float]] = {
    # param: (mass fraction of body mass, length fraction of height)
    "calf_radius": (0.0457, 0.2492),
    "thigh_radius": (0.1447, 0.2275),
    "pelvis_radius": (0.1182, 0.0941),
    "trunk_radius": (0.3120, 0.2563),
    "neck_radius": (0.0681 * 0.19, 0.055),
    "upper_arm_radius": (0.0263, 0.1602),
    "forearm_radius": (0.0150, 0.1534),
    "hand_radius": (0.00585, 0.0),
    "head_radius": (0.0681 * 0.81, 0.0),
    "foot_height": (0.0133, 0.1399),
}
FOOT_WIDTH_FRACTION = 0.055
REFERENCE_DENSITY = 1050.0  # kg/m^3, typical whole-body density: sets only the absolute sizes of b0


def default_params(height_m: float, mass_kg: float) -> np.ndarray:
    """Anthropometric b (paper's order) for a subject: de Leva segment masses -> equivalent shapes.

    Cylinder radius r = sqrt(m / (rho pi L)), sphere radius (3 m / (4 pi rho))^(1/3), foot box
    height m / (rho l w), with m = mass fraction * mass_kg, L = length fraction * height_m and
    rho = REFERENCE_DENSITY. So radii scale as sqrt(mass / height) (spheres as mass^(1/3)).
    """
    if not (height_m and height_m > 0 and mass_kg and mass_kg > 0):
        raise InputError(f"height {height_m} m and mass {mass_kg} kg must be positive")
    b = np.zeros(N_PARAMS)
    rho = REFERENCE_DENSITY
    for i, name in enumerate(PARAM_NAMES):
        fm, fl = ANTHRO_TABLE[name]
        m = fm * mass_kg
        if name in ("hand_radius", "head_radius"):
            b[i] = (3.0 * m / (4.0 * np.pi * rho)) ** (1.0 / 3.0)
        elif name == "foot_height":
            b[i] = m / (rho * fl * height_m * FOOT_WIDTH_FRACTION * height_m)
        else:
            b[i] = np.sqrt(m / (rho * np.pi * fl * height_m))
    return b


@dataclass
class HumanModelParams:
    """A parameterised model: b (paper's order), the subject's mass and height, density.

    ``scale = b / default_params(height_m, mass_kg)`` is what transfers to another subject
    (``rescaled``). ``density_kg_m3`` None means "mass / V(b) on the clip it is used with".
    """

    b: np.ndarray
    mass_kg: float
    height_m: float
    density_kg_m3: float | None = None
    source: str = "anthropometric defaults (de Leva 1996)"
    extras: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.b = np.asarray(self.b, dtype=float).reshape(-1)
        if self.b.shape != (N_PARAMS,):
            raise ConfigError(f"human model needs {N_PARAMS} parameters ({', '.join(PARAM_NAMES)}), got {self.b.size}")
        if not np.all(np.isfinite(self.b)) or np.any(self.b <= 0):
            raise ConfigError(f"human model parameters must be positive numbers, got {self.b.tolist()}")

    @property
    def scale(self) -> np.ndarray:
        return self.b / default_params(self.height_m, self.mass_kg)

    @classmethod
    def default(cls, height_m: float, mass_kg: float) -> "HumanModelParams":
        return cls(default_params(height_m, mass_kg), float(mass_kg), float(height_m))

    def rescaled(self, height_m: float, mass_kg: float) -> "HumanModelParams":
        """The same shape corrections (b / defaults) applied to another subject's defaults."""
        b = self.scale * default_params(height_m, mass_kg)
        return HumanModelParams(b, float(mass_kg), float(height_m), None, f"{self.source} (rescaled)", dict(self.extras))

    def as_dict(self) -> dict:
        return {name: float(v) for name, v in zip(PARAM_NAMES, self.b)}


# ---------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------
@dataclass
class ModelGeometry:
    """Clip-constant sizes: lengths[s] (cylinder length or box length), box widths (m)."""

    lengths: np.ndarray   # (S,) cylinders: length; boxes: length; spheres: 0
    widths: np.ndarray    # (S,) boxes: width; others 0

    @classmethod
    def from_landmarks(cls, lm: HumanLandmarks) -> "ModelGeometry":
        lengths = np.zeros(_S)
        widths = np.zeros(_S)
        H = lm.height_m or 1.70
        for k, seg in enumerate(SEGMENTS):
            if seg.shape == SPHERE:
                continue
            d = np.linalg.norm(lm.point(seg.a) - lm.point(seg.b), axis=1)
            d = d[np.isfinite(d)]
            if d.size == 0:
                raise InputError(f"segment {seg.name}: landmarks {seg.a}/{seg.b} never seen", lm.source)
            lengths[k] = float(np.median(d))
            if seg.shape == BOX:
                side = seg.name[-1]
                widths[k] = float(lm.extras.get(f"foot_width_{side}_m", FOOT_WIDTH_FRACTION * H))
        return cls(lengths, widths)

    def as_dict(self) -> dict:
        return {s.name: float(L) for s, L in zip(SEGMENTS, self.lengths) if s.shape != SPHERE}


def segment_volumes(b: np.ndarray, geom: ModelGeometry) -> np.ndarray:
    """(S,) volumes (m^3) of the segments for parameters b."""
    p = np.asarray(b, float)[_PARAM_OF]
    v = np.zeros(_S)
    v[_IS_CYL] = np.pi * p[_IS_CYL] ** 2 * geom.lengths[_IS_CYL]
    v[_IS_SPH] = 4.0 / 3.0 * np.pi * p[_IS_SPH] ** 3
    v[_IS_BOX] = p[_IS_BOX] * geom.lengths[_IS_BOX] * geom.widths[_IS_BOX]
    return v


def model_density(mass_kg: float, b0: np.ndarray, geom: ModelGeometry) -> float:
    """The paper's constant density: body mass / initial model volume."""
    return float(mass_kg / segment_volumes(b0, geom).sum())


def segment_masses(b: np.ndarray, geom: ModelGeometry, density: float) -> np.ndarray:
    return density * segment_volumes(b, geom)


def segment_inertias(b: np.ndarray, geom: ModelGeometry, density: float) -> np.ndarray:
    """(S,3) principal moments of inertia about each segment's CoM, in its axis frame (kg m^2)."""
    p = np.asarray(b, float)[_PARAM_OF]
    m = segment_masses(b, geom, density)
    L, W = geom.lengths, geom.widths
    inertia = np.zeros((_S, 3))
    c = _IS_CYL
    inertia[c, 0] = inertia[c, 1] = m[c] * (3 * p[c] ** 2 + L[c] ** 2) / 12.0
    inertia[c, 2] = m[c] * p[c] ** 2 / 2.0
    s = _IS_SPH
    inertia[s, :] = (0.4 * m[s] * p[s] ** 2)[:, None]
    bx = _IS_BOX
    l, w, h = L[bx], W[bx], p[bx]
    inertia[bx, 0] = m[bx] * (w ** 2 + h ** 2) / 12.0
    inertia[bx, 1] = m[bx] * (l ** 2 + h ** 2) / 12.0
    inertia[bx, 2] = m[bx] * (l ** 2 + w ** 2) / 12.0
    return inertia


# ---------------------------------------------------------------------------------------------
# per-frame segment signals (shared by offline and streaming)
# ---------------------------------------------------------------------------------------------
_LM_INDEX: dict[str, int] = {}
for _seg in SEGMENTS:
    for _n in (_seg.a, _seg.b):
        if _n and _n not in _LM_INDEX:
            _LM_INDEX[_n] = len(_LM_INDEX)
_LM_ORDER = tuple(_LM_INDEX)
_A = np.array([_LM_INDEX[s.a] for s in SEGMENTS])
_B = np.array([_LM_INDEX[s.b] if s.b else _LM_INDEX[s.a] for s in SEGMENTS])
_FRAME_ORDER = tuple(dict.fromkeys(s.frame for s in SEGMENTS))
_F = np.array([_FRAME_ORDER.index(s.frame) for s in SEGMENTS])
REQUIRED_LANDMARKS = _LM_ORDER
REQUIRED_ROTATIONS = _FRAME_ORDER


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.sqrt(np.sum(v * v, axis=-1, keepdims=True))
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross over the last axis without its axis bookkeeping (hot path of the streaming push)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def segment_signals(points: np.ndarray, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CoMs (...,S,3) and axis frames (...,S,3,3) from landmark points (...,L,3) in ``_LM_ORDER``
    and landmark frames (...,F,3,3) in ``_FRAME_ORDER``."""
    pa, pb = points[..., _A, :], points[..., _B, :]
    com = 0.5 * (pa + pb)
    R = frames[..., _F, :, :].copy()
    # cylinders: z along the segment (a is the top/proximal end), x from the landmark frame
    z = _unit(pa - pb)
    x_hint = R[..., :, 0]
    y = _unit(_cross(z, x_hint))
    x = _cross(y, z)
    Rc = np.stack([x, y, z], axis=-1)
    R[..., _IS_CYL, :, :] = Rc[..., _IS_CYL, :, :]
    return com, R


def landmark_arrays(lm: HumanLandmarks) -> tuple[np.ndarray, np.ndarray]:
    """(T,L,3) points and (T,F,3,3) frames in the model's order."""
    missing = [n for n in _LM_ORDER if n not in lm.positions] + [n for n in _FRAME_ORDER if n not in lm.rotations]
    if missing:
        raise InputError(f"landmarks missing for the human model: {', '.join(missing)}", lm.source)
    pts = np.stack([lm.positions[n] for n in _LM_ORDER], axis=1)
    frs = np.stack([lm.rotations[n] for n in _FRAME_ORDER], axis=1)
    return pts, frs


@lru_cache(maxsize=64)
def sg_half_width(rate_hz: float, cutoff_hz: float) -> int:
    """Half-width M of the cubic Savitzky-Golay filter whose SECOND-DERIVATIVE gain falls to
    1/sqrt(2) of the ideal (2 pi f)^2 at ``cutoff_hz`` (designed numerically on the filter's
    frequency response: the acceleration filter is what sets the ZMP's bandwidth)."""
    if cutoff_hz <= 0 or rate_hz <= 0:
        raise ValueError("cutoff and rate must be positive")
    w = 2.0 * np.pi * min(cutoff_hz, 0.45 * rate_hz)
    for M in range(3, 2000):
        c = savgol_coeffs(2 * M + 1, SG_POLYORDER, deriv=2, delta=1.0 / rate_hz, use="dot")
        k = np.arange(-M, M + 1) / rate_hz
        gain = abs(np.sum(c * np.exp(1j * w * k))) / w ** 2
        if gain <= 1.0 / np.sqrt(2.0):
            return M
    return 2000


def _vee_skew(M: np.ndarray) -> np.ndarray:
    """vee of the skew-symmetric part of (...,3,3)."""
    return 0.5 * np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], axis=-1)


def dynamics_terms(com, com_dd, R, R_d, R_dd, ground_z: float):
    """b-independent ZMP terms. Shapes: com/com_dd (...,S,3), R* (...,S,3,3).

    Returns (Ax, Ay, D, Gx, Gy): Ax = (z''+g) x - x'' (z - z_g), Ay likewise, D = z'' + g, all
    (...,S); Gx/Gy (...,S,3): x / y components of the per-principal-axis angular momentum rate,
    so dH_i/dt = sum_k I_ik G_ik.
    """
    D = com_dd[..., 2] + G
    h = com[..., 2] - ground_z
    Ax = D * com[..., 0] - com_dd[..., 0] * h
    Ay = D * com[..., 1] - com_dd[..., 1] * h
    w = _vee_skew(R_d @ np.swapaxes(R, -1, -2))            # (...,S,3)
    wd = _vee_skew(R_dd @ np.swapaxes(R, -1, -2))
    cols = _unit(np.swapaxes(R, -1, -2))                   # (...,S,k,3): principal axes r_k
    rw = np.einsum("...kj,...j->...k", cols, w)            # r_k . w
    rwd = np.einsum("...kj,...j->...k", cols, wd)          # r_k . w'
    Gk = cols * rwd[..., None] + _cross(np.broadcast_to(w[..., None, :], cols.shape), cols) * rw[..., None]
    return Ax, Ay, D, Gk[..., 0], Gk[..., 1]


def zmp_from_terms(terms, masses: np.ndarray, inertias: np.ndarray) -> np.ndarray:
    """(...,2) ZMP from ``dynamics_terms`` and segment masses (S,) / inertias (S,3)."""
    Ax, Ay, D, Gx, Gy = terms
    den = D @ masses
    hdot_y = np.einsum("...sk,sk->...", Gy, inertias)
    hdot_x = np.einsum("...sk,sk->...", Gx, inertias)
    px = (Ax @ masses - hdot_y) / den
    py = (Ay @ masses + hdot_x) / den
    return np.stack([px, py], axis=-1)


def _finite_runs(ok: np.ndarray) -> list[tuple[int, int]]:
    d = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


def _sg_runs(x: np.ndarray, half: int, dt: float, derivs=(0, 1, 2)) -> list[np.ndarray]:
    """Savitzky-Golay (cubic) value/derivatives of (T,K) x over each run of finite frames."""
    ok = np.isfinite(x).all(axis=1)
    outs = [np.full_like(x, np.nan) for _ in derivs]
    for a, e in _finite_runs(ok):
        n = e - a
        w = min(2 * half + 1, n if n % 2 == 1 else n - 1)
        if w < 5:
            continue
        seg = x[a:e]
        for o, d in zip(outs, derivs):
            o[a:e] = savgol_filter(seg, w, SG_POLYORDER, deriv=d, delta=dt, axis=0, mode="interp")
    return outs


class ModelKinematics:
    """b-independent kinematics of the model over a clip: evaluate ZMP/CoM for any b quickly."""

    def __init__(self, lm: HumanLandmarks, cutoff_hz: float = DEFAULT_CUTOFF_HZ, ground_z: float | None = None,
                 geometry: ModelGeometry | None = None):
        self.rate_hz = lm.rate_hz
        self.cutoff_hz = cutoff_hz
        self.ground_z = lm.ground_z if ground_z is None else ground_z
        self.geometry = geometry or ModelGeometry.from_landmarks(lm)
        self.half_width = sg_half_width(lm.rate_hz, cutoff_hz)
        pts, frs = landmark_arrays(lm)
        com, R = segment_signals(pts, frs)
        T = com.shape[0]
        flat = np.concatenate([com.reshape(T, -1), R.reshape(T, -1)], axis=1)
        v0, v1, v2 = _sg_runs(flat, self.half_width, 1.0 / lm.rate_hz)
        n3 = _S * 3
        self.com = v0[:, :n3].reshape(T, _S, 3)
        self.com_raw = com
        com_dd = v2[:, :n3].reshape(T, _S, 3)
        R0, R1, R2 = (v[:, n3:].reshape(T, _S, 3, 3) for v in (v0, v1, v2))
        self.terms = dynamics_terms(self.com, com_dd, R0, R1, R2, self.ground_z)
        self.valid = np.isfinite(v2).all(axis=1)

    @property
    def frame_count(self) -> int:
        return self.com.shape[0]

    def zmp(self, b: np.ndarray, density: float = 1000.0) -> np.ndarray:
        """(T,2) ZMP for parameters b (density cancels out of the ZMP; kept for symmetry)."""
        m = segment_masses(b, self.geometry, density)
        inertia = segment_inertias(b, self.geometry, density)
        return zmp_from_terms(self.terms, m, inertia)

    def com_of(self, b: np.ndarray, density: float = 1000.0, smoothed: bool = False) -> np.ndarray:
        m = segment_masses(b, self.geometry, density)
        c = self.com if smoothed else self.com_raw
        return np.einsum("tsj,s->tj", c, m) / m.sum()


# ---------------------------------------------------------------------------------------------
# public functions
# ---------------------------------------------------------------------------------------------
def _resolve_params(b_or_params, mass_kg: float | None, lm: HumanLandmarks | None):
    if isinstance(b_or_params, HumanModelParams):
        return b_or_params.b, (mass_kg if mass_kg is not None else b_or_params.mass_kg), b_or_params.density_kg_m3
    if b_or_params is None:
        if lm is None or lm.height_m is None:
            raise InputError("no model parameters and no subject height to derive the defaults from")
        mass = mass_kg if mass_kg is not None else lm.mass_kg
        return default_params(lm.height_m, mass), mass, None
    return np.asarray(b_or_params, float), mass_kg, None


def segment_table(lm: HumanLandmarks, b, mass_kg: float, density: float | None = None) -> dict:
    """Per segment: shape, parameter, length, width, volume, mass, inertia (S,3) for this clip."""
    b, mass_kg, dens = _resolve_params(b, mass_kg, lm)
    geom = ModelGeometry.from_landmarks(lm)
    rho = density or dens or model_density(mass_kg, b, geom)
    vol = segment_volumes(b, geom)
    m = rho * vol
    inertia = segment_inertias(b, geom, rho)
    return {
        s.name: {"shape": s.shape, "param": PARAM_NAMES[s.param], "length_m": float(geom.lengths[k]),
                 "width_m": float(geom.widths[k]), "volume_m3": float(vol[k]), "mass_kg": float(m[k]),
                 "inertia_kgm2": inertia[k].tolist()}
        for k, s in enumerate(SEGMENTS)
    }


def segment_coms(lm: HumanLandmarks) -> dict[str, np.ndarray]:
    """(T,3) centre of mass of every segment (independent of b)."""
    pts, frs = landmark_arrays(lm)
    com, _ = segment_signals(pts, frs)
    return {s.name: com[:, k] for k, s in enumerate(SEGMENTS)}


def model_com(lm: HumanLandmarks, b=None, mass_kg: float | None = None, density: float | None = None) -> np.ndarray:
    """(T,3) whole-body CoM of the model (unsmoothed); b: array, HumanModelParams or None (defaults)."""
    b, mass_kg, _ = _resolve_params(b, mass_kg, lm)
    geom = ModelGeometry.from_landmarks(lm)
    m = segment_masses(b, geom, density or 1000.0)
    pts, frs = landmark_arrays(lm)
    com, _ = segment_signals(pts, frs)
    return np.einsum("tsj,s->tj", com, m) / m.sum()


def model_zmp(lm: HumanLandmarks, b=None, mass_kg: float | None = None, *, density: float | None = None,
              cutoff_hz: float = DEFAULT_CUTOFF_HZ, ground_z: float | None = None) -> ZmpTrajectory:
    """ZMP of the simplified model over the clip (see the module docstring for the formula).

    ``b``: (10,) parameters in the paper's order, a ``HumanModelParams``, or None for the
    anthropometric defaults of the landmarks' height and mass. ``mass_kg`` and ``density`` only
    scale the masses (the ZMP does not depend on them). NaN in frames where a landmark is missing.
    """
    b, mass_kg, _ = _resolve_params(b, mass_kg, lm)
    kin = ModelKinematics(lm, cutoff_hz=cutoff_hz, ground_z=ground_z)
    zmp = kin.zmp(b, density or 1000.0)
    return ZmpTrajectory(zmp, lm.rate_hz, "human-model", kin.ground_z)


def human_zmp(lm: HumanLandmarks, params: HumanModelParams | None = None, cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> ZmpTrajectory:
    """ZMP of an actor with a fitted model (its shape corrections rescaled to this actor's height and
    mass from the landmarks), or with the defaults when ``params`` is None."""
    if params is None:
        p = HumanModelParams.default(lm.height_m, lm.mass_kg)
    else:
        p = params.rescaled(lm.height_m, lm.mass_kg)
    return model_zmp(lm, p.b, lm.mass_kg, cutoff_hz=cutoff_hz)


def estimate_zmp(lm: HumanLandmarks, motion=None, human_params=None, cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> ZmpTrajectory:
    """Human ZMP without force plates (pipeline entry point).

    ``human_params``: None (anthropometric defaults), a ``HumanModelParams``, or a YAML path / name
    under config/humans (e.g. 'functional_walk'); a fitted model's shape corrections are rescaled
    to this actor's height and mass. ``motion`` is accepted for symmetry and not needed.
    """
    params = human_params
    if isinstance(human_params, str) or hasattr(human_params, "__fspath__"):
        from .human_fit import load_human_params

        params = load_human_params(human_params)
    return human_zmp(lm, params, cutoff_hz=cutoff_hz)


# ---------------------------------------------------------------------------------------------
# streaming
# ---------------------------------------------------------------------------------------------
class StreamingZmpEstimator:
    """One frame at a time: ``push_all(frame, t) -> [(t_k, zmp_xy, com_xyz), ...]``, ``flush()`` at the end.

    ``frame`` is ``HumanLandmarks.frame(i)``: ``{'positions': {name: (3,)}, 'rotations': {name:
    (3,3)}}`` with at least ``REQUIRED_LANDMARKS`` / ``REQUIRED_ROTATIONS``. Each output is for the
    frame pushed ``latency_frames`` (= the Savitzky-Golay half-width M) pushes earlier, and none
    while a frame in the window is incomplete (NaN). Per push: one (3 x W) @ (W x 192) product and a
    few small array operations.

    The clip's edges are estimated as the offline :func:`human_zmp` does (savgol mode 'interp': the
    first and the last window's polynomial evaluated at the edge frames), so a whole clip streamed
    gives the offline ZMP on every frame: the first output catches up from the first frame, and
    ``flush()`` gives the last M frames. Without the edges, a clip that starts mid-walk held its
    first estimate for 0.16 s and planned a desired ZMP up to 0.2 m off the actor's.
    ``push(frame, t) -> (zmp_xy | None, com_xyz | None)`` is the centre output only (its time in
    ``output_time``).

    ``model_params``: HumanModelParams (e.g. ``human_fit.load_human_params(...).rescaled(height,
    mass)``), a dict with 'b' (and 'mass_kg', 'height_m'), or a (10,) b.
    ``geometry``: segment lengths; when None they are the medians of the first
    ``calibration_frames`` frames (outputs wait for them), then frozen.
    ``rate_hz``: None = from the first two time stamps.
    """

    def __init__(self, model_params, mass: float | None = None, *, rate_hz: float | None = None,
                 cutoff_hz: float = DEFAULT_CUTOFF_HZ, ground_z: float = 0.0, geometry: ModelGeometry | None = None,
                 calibration_frames: int = 30, foot_width_m: float | None = None, height_m: float | None = None):
        if isinstance(model_params, dict):
            model_params = HumanModelParams(model_params["b"], model_params.get("mass_kg", mass or 70.0),
                                            model_params.get("height_m", height_m or 1.7),
                                            model_params.get("density_kg_m3"))
        if isinstance(model_params, HumanModelParams):
            self.b = model_params.b.copy()
            self.mass = float(mass if mass is not None else model_params.mass_kg)
            height_m = height_m or model_params.height_m
        else:
            self.b = np.asarray(model_params, float).reshape(N_PARAMS)
            self.mass = float(mass if mass is not None else 70.0)
        self.height_m = height_m or 1.70
        self.cutoff_hz = cutoff_hz
        self.ground_z = ground_z
        self.rate_hz = rate_hz
        self.geometry = geometry
        self.calibration_frames = max(1, int(calibration_frames))
        self.foot_width_m = foot_width_m or FOOT_WIDTH_FRACTION * self.height_m
        self._calib: list[np.ndarray] = []
        self._t0: float | None = None
        self._coeffs = None
        self._buf = None
        self._times = None
        self._count = 0
        self._history: list | None = []  # every row until the first output, for the start's catch-up
        self.output_time: float | None = None
        self._masses = None
        self._inertias = None
        if geometry is not None:
            self._set_geometry(geometry)
        if rate_hz is not None:
            self._setup(rate_hz)

    @property
    def latency_frames(self) -> int:
        if self.rate_hz is None:
            raise RuntimeError("rate not known yet (push two frames or pass rate_hz)")
        return sg_half_width(self.rate_hz, self.cutoff_hz)

    @property
    def latency_s(self) -> float:
        return self.latency_frames / self.rate_hz

    def _setup(self, rate_hz: float) -> None:
        self.rate_hz = float(rate_hz)
        M = sg_half_width(self.rate_hz, self.cutoff_hz)
        W = 2 * M + 1
        dt = 1.0 / self.rate_hz
        # savgol_coeffs(use='dot') expects samples in time order for the centre point
        self._coeffs = np.stack([savgol_coeffs(W, SG_POLYORDER, deriv=d, delta=dt, use="dot") for d in (0, 1, 2)])
        # the window's polynomial at each of its positions (the edge frames, as savgol mode 'interp')
        self._edge_coeffs = [np.stack([savgol_coeffs(W, SG_POLYORDER, deriv=d, pos=i, delta=dt, use="dot")
                                       for d in (0, 1, 2)]) for i in range(W)]
        K = _S * 12
        self._buf = np.full((W, K), np.nan)
        self._times = np.full(W, np.nan)
        self._W, self._M = W, M

    def _set_geometry(self, geom: ModelGeometry) -> None:
        self.geometry = geom
        rho = model_density(self.mass, self.b, geom)
        self._masses = segment_masses(self.b, geom, rho)
        self._inertias = segment_inertias(self.b, geom, rho)

    @staticmethod
    def _arrays(frame: dict) -> tuple[np.ndarray, np.ndarray]:
        pos = frame["positions"] if "positions" in frame else frame
        rot = frame.get("rotations", {})
        pts = np.array([pos[n] for n in _LM_ORDER], dtype=float)
        frs = np.array([rot[n] if n in rot else np.full((3, 3), np.nan) for n in _FRAME_ORDER], dtype=float)
        return pts, frs

    def push(self, frame: dict, t: float):
        """The centre output of :meth:`push_all` (None, None while there is none)."""
        outs = self.push_all(frame, t)
        if not outs:
            return None, None
        self.output_time, zmp, com = outs[-1]
        return zmp, com

    def push_all(self, frame: dict, t: float) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """Add one frame; returns the outputs it completes, in time order: usually one, none
        while the window fills, and at the first output every frame since the clip's first."""
        pts, frs = self._arrays(frame)
        if self.rate_hz is None:
            if self._t0 is None:
                self._t0 = float(t)
            else:
                dt = float(t) - self._t0
                if dt <= 0:
                    raise InputError(f"time stamps must increase (got {t} after {self._t0})")
                self._setup(1.0 / dt)
        if self.geometry is None:
            if np.isfinite(pts).all():
                self._calib.append(pts)
            if len(self._calib) >= self.calibration_frames:
                P = np.array(self._calib)
                lengths = np.zeros(_S)
                widths = np.zeros(_S)
                d = np.linalg.norm(P[:, _A] - P[:, _B], axis=-1)
                lengths = np.median(d, axis=0) * (~_IS_SPH)
                widths[_IS_BOX] = self.foot_width_m
                self._set_geometry(ModelGeometry(lengths, widths))
        com, R = segment_signals(pts[None], frs[None])
        row = np.concatenate([com.reshape(-1), R.reshape(-1)])
        if self._buf is None:  # rate unknown yet: keep the first frame for later
            self._pending = (row, float(t))
            return []
        if getattr(self, "_pending", None) is not None:
            r0, t0 = self._pending
            self._pending = None
            self._roll(r0, t0)
        self._roll(row, float(t))
        if self._count < self._W or self._masses is None:
            return []
        M = self._M
        if self._history is not None:  # the first output: every frame from the clip's first
            rows = np.array([r for r, _ in self._history])
            times = [tk for _, tk in self._history]
            self._history = None
            outs = [self._output(rows[:self._W], self._edge_coeffs[i], i, times[i]) for i in range(M)]
            outs += [self._output(rows[c - M:c + M + 1], self._coeffs, M, times[c]) for c in range(M, len(rows) - M)]
            return [o for o in outs if o is not None]
        out = self._output(self._buf, self._coeffs, M, float(self._times[M]))
        return [] if out is None else [out]

    def flush(self) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """The clip's last M frames (call once, after its last push): the last window's polynomial
        at them, as the offline estimate's edge. [] if the clip never filled a window."""
        if self._count < self._W or self._masses is None or self._history is not None:
            return []
        outs = [self._output(self._buf, self._edge_coeffs[i], i, float(self._times[i]))
                for i in range(self._M + 1, self._W)]
        return [o for o in outs if o is not None]

    def _output(self, window: np.ndarray, coeffs: np.ndarray, at: int, t: float):
        """(t, zmp, body CoM) of window row ``at`` through the (3, W) value/derivative coefficients;
        None when a frame in the window is incomplete."""
        if not np.isfinite(window).all():
            return None
        vals = coeffs @ window  # (3, K)
        n3 = _S * 3
        com0 = vals[0, :n3].reshape(1, _S, 3)
        com2 = vals[2, :n3].reshape(1, _S, 3)
        R0, R1, R2 = (vals[d, n3:].reshape(1, _S, 3, 3) for d in (0, 1, 2))
        terms = dynamics_terms(com0, com2, R0, R1, R2, self.ground_z)
        zmp = zmp_from_terms(terms, self._masses, self._inertias)[0]
        com_raw = window[at, :n3].reshape(_S, 3)
        return t, zmp, self._masses @ com_raw / self._masses.sum()

    def _roll(self, row: np.ndarray, t: float) -> None:
        self._buf[:-1] = self._buf[1:]
        self._buf[-1] = row
        self._times[:-1] = self._times[1:]
        self._times[-1] = t
        self._count += 1
        if self._history is not None:
            self._history.append((row, t))
            if len(self._history) > self.calibration_frames + 4 * self._W:
                # no output yet long after calibration (incomplete frames): stop keeping rows for
                # a catch-up, a long stream must not grow the estimator
                self._history = None

    def reset(self) -> None:
        if self._buf is not None:
            self._buf[:] = np.nan
            self._times[:] = np.nan
        self._count = 0
        self._history = []
        self.output_time = None
