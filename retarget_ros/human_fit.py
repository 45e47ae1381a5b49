"""Fit the simplified human model to force plates: the paper's Eq. 1.

    min_b f(b) = integral |P_model(M, b, t) - P_actor(t)|^2 dt                     (Eq. 1)

P_actor is the net centre of pressure of the force plates (``MocapMotion.net_cop``, = ZMP on flat
ground), P_model the ZMP of ``human_model`` for the markers M and parameters b. The integral is a
mean over the usable frames (``plate_frames``): the plates carry load, every foot on the ground is
on a plate (a foot on the floor outside the plates would carry load the plates do not see), and
the model's derivatives are not at the edge of the data. The density is held constant at
mass / V(b0) (paper). b0 is the anthropometric default (``human_model.default_params``: de Leva
1996 segment masses turned into equivalent cylinders/spheres/boxes, scaled by the subject's height
and mass).

Solver: ``scipy.optimize.least_squares`` (trust-region reflective, bounded) on u = log(b / b0)
with physical bounds on b / b0 (``BOUNDS_RATIO``: radii 0.7-1.4 x the table, head 0.85-1.2,
foot height 0.6-1.8), plus a small ridge term ``regularization * |u|^2`` (default (10 mm)^2 per unit log-ratio)
that keeps poorly observed parameters (e.g. the hands in a walk) near the table. So the objective
is mean_t |P_model - P_actor|^2 + regularization |u|^2.

``scale = b / b0`` is what a fit teaches about a person's mass distribution; ``HumanModelParams.
rescaled`` transfers it to another subject's height and mass.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import least_squares

from .config import load_ros_params
from .errors import ConfigError, InputError
from .human_model import (
    DEFAULT_CUTOFF_HZ, N_PARAMS, PARAM_NAMES, HumanModelParams, ModelKinematics, default_params, model_density, segment_masses,
)
from .human_skeleton import HumanLandmarks, from_motion
from .motion import MocapMotion

log = logging.getLogger(__name__)

# Physical bounds on b / b0 (per parameter, paper's order). Radius ratios 0.7-1.4 allow segment
# masses from 0.5x to 2x the table's (people differ by far less: de Leva / Zatsiorsky report SDs of
# 10-20 % for segment mass fractions); the head (mostly bone) is held closer (0.85-1.2, i.e. mass
# 0.6x-1.7x); the foot box height, linear in mass, 0.6-1.8.
BOUNDS_RATIO = (
    (0.7, 1.4), (0.7, 1.4), (0.7, 1.4), (0.7, 1.4), (0.7, 1.4), (0.7, 1.4), (0.7, 1.4), (0.7, 1.4), (0.85, 1.2),
    (0.6, 1.8),
)
DEFAULT_REGULARIZATION = 0.01 ** 2


@dataclass
class FitResult:
    params: HumanModelParams          # fitted model (b, mass, height, density)
    b_default: np.ndarray             # b0
    rms_before_mm: float              # default model vs plates, on the fit frames
    rms_after_mm: float               # fitted model vs plates, on the fit frames
    fit_frames: np.ndarray            # (T,) bool
    times: np.ndarray                 # (T,) s
    cop_xy: np.ndarray                # (T,2) force-plate ZMP (NaN when unloaded)
    zmp_default: np.ndarray           # (T,2)
    zmp_fitted: np.ndarray            # (T,2)
    source: str = ""
    marker_set: str = ""
    success: bool = True
    message: str = ""
    cutoff_hz: float = DEFAULT_CUTOFF_HZ
    regularization: float = DEFAULT_REGULARIZATION
    density_kg_m3: float = float("nan")
    model_mass_kg: float = float("nan")
    segment_lengths: dict = field(default_factory=dict)
    rate_hz: float = 0.0

    @property
    def b(self) -> np.ndarray:
        return self.params.b

    @property
    def scale(self) -> np.ndarray:
        return self.params.b / self.b_default

    def summary(self) -> str:
        return (f"{self.source}: {int(self.fit_frames.sum())} frames on plates, ZMP RMS error "
                f"{self.rms_before_mm:.1f} mm (default model) -> {self.rms_after_mm:.1f} mm (fitted)")


def rms_mm(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """RMS of the planar distance between two (T,2) trajectories over ``mask`` (mm)."""
    d = np.linalg.norm(np.asarray(a)[:, :2] - np.asarray(b)[:, :2], axis=1)
    ok = np.isfinite(d) if mask is None else (np.asarray(mask, bool) & np.isfinite(d))
    return float(np.sqrt(np.mean(d[ok] ** 2)) * 1000.0) if ok.any() else float("nan")


# ---------------------------------------------------------------------------------------------
# frames usable for the fit
# ---------------------------------------------------------------------------------------------
def _inside(points_xy: np.ndarray, corners: np.ndarray, margin: float) -> np.ndarray:
    """(T,) points inside the convex polygon ``corners`` (4,>=2), shrunk by ``margin`` metres."""
    c = np.asarray(corners, float)[:, :2]
    inside = np.ones(len(points_xy), bool)
    n = len(c)
    e0, e1 = c[1] - c[0], c[2] - c[1]
    orient = 1.0 if e0[0] * e1[1] - e0[1] * e1[0] >= 0 else -1.0
    for i in range(n):
        e = c[(i + 1) % n] - c[i]
        en = np.array([e[1], -e[0]]) * orient  # outward normal (for ccw: right of the edge)
        en = en / np.linalg.norm(en)
        d = (points_xy - c[i]) @ en
        inside &= d <= -margin
    return inside


def foot_contacts(lm: HumanLandmarks, height_tol_m: float = 0.04, speed_tol_m_s: float = 0.6) -> dict[str, np.ndarray]:
    """Per foot ('l','r') and point ('heel','toe'): (T,) bool "this point is on the ground".

    A point is on the ground when it is within ``height_tol_m`` of its lowest height in the clip
    (2nd percentile) and moves horizontally slower than ``speed_tol_m_s``.
    """
    out = {}
    for s in "lr":
        for part in ("heel", "toe"):
            p = lm.point(f"{part}_{s}")
            z = p[:, 2]
            zr = np.nanpercentile(z, 2) if np.isfinite(z).any() else np.nan
            v = np.gradient(p[:, :2], 1.0 / lm.rate_hz, axis=0)
            speed = np.linalg.norm(v, axis=1)
            with np.errstate(invalid="ignore"):
                out[f"{part}_{s}"] = (z < zr + height_tol_m) & (speed < speed_tol_m_s)
    return out


def plate_frames(motion: MocapMotion, lm: HumanLandmarks | None = None, *, margin_m: float = -0.01,
                 min_force_fraction: float = 0.05) -> np.ndarray:
    """(T,) bool: the plates carry load and every foot point on the ground is over a plate.

    ``margin_m`` < 0 accepts points up to that far outside a plate's edge (markers sit on the
    skin, a few cm from where the sole touches). ``min_force_fraction``: total vertical force at
    least this fraction of body weight.
    """
    if not motion.force_plates:
        raise InputError("no force plates in this motion: the human model cannot be fitted", motion.source)
    lm = lm or from_motion(motion)
    cop = motion.net_cop()
    fz = sum(np.nan_to_num(p.force[:, 2]) for p in motion.force_plates)
    mass = lm.mass_kg or 70.0
    ok = np.isfinite(cop[:, :2]).all(axis=1) & (fz > min_force_fraction * mass * 9.81)
    contacts = foot_contacts(lm)
    for name, down in contacts.items():
        p = lm.point(name)[:, :2]
        on_plate = np.zeros(len(p), bool)
        finite = np.isfinite(p).all(axis=1)
        for plate in motion.force_plates:
            on_plate |= _inside(np.where(finite[:, None], p, 0.0), plate.corners, margin_m) & finite
        ok &= ~down | on_plate
    return ok


def _interior(kin: ModelKinematics) -> np.ndarray:
    """Frames at least one filter half-width away from the ends of their finite run."""
    ok = kin.valid.copy()
    M = kin.half_width
    d = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    for a, e in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        ok[a:min(e, a + M)] = False
        ok[max(a, e - M):e] = False
    return ok


def _as_mask(frames, T: int) -> np.ndarray:
    if frames is None:
        return np.ones(T, bool)
    f = np.asarray(frames)
    if f.dtype == bool:
        if f.shape != (T,):
            raise InputError(f"fit_frames mask has {f.shape[0]} entries for {T} frames")
        return f.copy()
    m = np.zeros(T, bool)
    m[f.astype(int)] = True
    return m


# ---------------------------------------------------------------------------------------------
# the fit
# ---------------------------------------------------------------------------------------------
def fit_human_model(motion: MocapMotion, fit_frames=None, *, landmarks: HumanLandmarks | None = None,
                    b0: np.ndarray | None = None, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                    bounds_ratio=BOUNDS_RATIO,
                    regularization: float = DEFAULT_REGULARIZATION) -> FitResult:
    """Eq. 1 on ``motion`` (markers + force plates). ``fit_frames``: bool mask or frame indices to
    restrict the fit to (intersected with ``plate_frames``); None = all usable frames."""
    lm = landmarks or from_motion(motion)
    if not motion.force_plates:
        raise InputError("no force plates in this motion: the human model cannot be fitted", motion.source)
    T = motion.frame_count
    kin = ModelKinematics(lm, cutoff_hz=cutoff_hz, ground_z=0.0)
    usable = plate_frames(motion, lm) & _interior(kin) & _as_mask(fit_frames, T)
    n = int(usable.sum())
    if n < 10:
        raise InputError(f"only {n} frames with the feet on the force plates: too few to fit the human model",
                         motion.source)
    cop = motion.net_cop()[:, :2]
    mass, height = float(lm.mass_kg), float(lm.height_m)
    b0 = default_params(height, mass) if b0 is None else np.asarray(b0, float)
    rho = model_density(mass, b0, kin.geometry)
    target = cop[usable]
    sq_lam = np.sqrt(regularization)
    br = np.asarray(bounds_ratio, float)
    if br.shape == (2,):
        br = np.tile(br, (N_PARAMS, 1))
    lo, hi = np.log(br[:, 0]), np.log(br[:, 1])

    def residuals(u):
        z = kin.zmp(b0 * np.exp(u), rho)[usable]
        return np.concatenate([((z - target) / np.sqrt(n)).ravel(), sq_lam * u])

    sol = least_squares(residuals, np.zeros(N_PARAMS), bounds=(lo, hi),
                        method="trf", diff_step=1e-4, xtol=1e-10, ftol=1e-12, max_nfev=400)
    b = b0 * np.exp(sol.x)
    z0 = kin.zmp(b0, rho)
    z1 = kin.zmp(b, rho)
    params = HumanModelParams(b, mass, height, rho, f"fit to force plates: {Path(motion.source).name}")
    res = FitResult(
        params=params, b_default=b0, rms_before_mm=rms_mm(z0, cop, usable), rms_after_mm=rms_mm(z1, cop, usable),
        fit_frames=usable, times=motion.times, cop_xy=cop, zmp_default=z0, zmp_fitted=z1, source=motion.source,
        marker_set=lm.marker_set, success=bool(sol.success), message=str(sol.message), cutoff_hz=cutoff_hz,
        regularization=regularization, density_kg_m3=rho,
        model_mass_kg=float(segment_masses(b, kin.geometry, rho).sum()), segment_lengths=kin.geometry.as_dict(),
        rate_hz=motion.rate_hz,
    )
    params.extras.update({"rms_before_mm": res.rms_before_mm, "rms_after_mm": res.rms_after_mm,
                          "fit_frames": n, "marker_set": lm.marker_set})
    return res


def evaluate_params(motion: MocapMotion, params: HumanModelParams | None, frames=None, *,
                    landmarks: HumanLandmarks | None = None, cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> dict:
    """ZMP RMS (mm) against the plates of ``motion`` for the defaults and for ``params`` (rescaled
    to this subject's height and mass), on its usable plate frames (further restricted by ``frames``)."""
    lm = landmarks or from_motion(motion)
    kin = ModelKinematics(lm, cutoff_hz=cutoff_hz, ground_z=0.0)
    usable = plate_frames(motion, lm) & _interior(kin) & _as_mask(frames, motion.frame_count)
    cop = motion.net_cop()[:, :2]
    b0 = default_params(lm.height_m, lm.mass_kg)
    out = {"frames": int(usable.sum()), "rms_default_mm": rms_mm(kin.zmp(b0), cop, usable)}
    if params is not None:
        p = params.rescaled(lm.height_m, lm.mass_kg)
        out["rms_fitted_mm"] = rms_mm(kin.zmp(p.b), cop, usable)
    return out


# ---------------------------------------------------------------------------------------------
# YAML (ROS parameter-file form)
# ---------------------------------------------------------------------------------------------
def _params_section(params: HumanModelParams, extra: dict) -> dict:
    b0 = default_params(params.height_m, params.mass_kg)
    section = {name: round(float(v), 6) for name, v in zip(PARAM_NAMES, params.b)}
    section.update({
        "param_order": list(PARAM_NAMES),
        "b": [round(float(v), 6) for v in params.b],
        "b_default": [round(float(v), 6) for v in b0],
        "scale": [round(float(v), 4) for v in params.b / b0],
        "mass_kg": float(params.mass_kg),
        "height_m": float(params.height_m),
        "source": str(params.source),
    })
    if params.density_kg_m3 is not None:
        section["density_kg_m3"] = round(float(params.density_kg_m3), 2)
    for k, v in extra.items():
        if v is None:
            continue
        section[k] = v
    return {"/**": {"ros__parameters": {"human_model": section}}}


def _dump(path: Path, doc: dict, header: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=120))


def save_human_yaml(path: str | Path, result: FitResult) -> Path:
    """Write a fitted model as a ROS parameter file (``/**: ros__parameters: human_model: {...}``)."""
    path = Path(path)
    extra = {
        "marker_set": result.marker_set,
        "rms_before_mm": round(float(result.rms_before_mm), 2),
        "rms_after_mm": round(float(result.rms_after_mm), 2),
        "fit_frames": int(result.fit_frames.sum()),
        "cutoff_hz": float(result.cutoff_hz),
        "regularization": float(result.regularization),
        "model_mass_kg": round(float(result.model_mass_kg), 3),
        "segment_lengths_m": {k: round(v, 4) for k, v in result.segment_lengths.items()},
    }
    header = (f"# Simplified human model (Kim et al. Sec. II) fitted to the force plates of {Path(result.source).name}\n"
              f"# by retarget_ros.human_fit (Eq. 1). b in the paper's order: {', '.join(PARAM_NAMES)} (m).\n"
              f"# ZMP RMS on {int(result.fit_frames.sum())} plate frames: {result.rms_before_mm:.1f} mm (defaults) -> "
              f"{result.rms_after_mm:.1f} mm (fitted).\n")
    _dump(path, _params_section(result.params, extra), header)
    return path


def save_default_yaml(path: str | Path, height_m: float = 1.75, mass_kg: float = 70.0) -> Path:
    """Anthropometric defaults for a subject (scale = 1): config/humans/default.yaml."""
    p = HumanModelParams.default(height_m, mass_kg)
    header = ("# Simplified human model (Kim et al. Sec. II): anthropometric defaults.\n"
              "# de Leva (1996) segment masses (mean of male and female tables) turned into equivalent\n"
              f"# cylinders/spheres/boxes at {p.b.size} parameters in the paper's order; density "
              f"{1050:.0f} kg/m^3; radii scale as sqrt(mass/height).\n"
              "# Use with HumanModelParams.rescaled(height, mass) for another subject (scale stays 1).\n")
    _dump(Path(path), _params_section(p, {"marker_set": "any"}), header)
    return Path(path)


def load_human_params(path: str | Path) -> HumanModelParams:
    """Read a human model YAML (``save_human_yaml`` / ``save_default_yaml``) into HumanModelParams.

    ``path``: a YAML file, or a name under config/humans ('default', 'functional_walk')."""
    from .config import resolve_named

    path = resolve_named("humans", str(path))
    params = load_ros_params(path)
    if "human_model" not in params or not isinstance(params["human_model"], dict):
        raise ConfigError(f"{path}: no 'human_model' section under ros__parameters")
    hmsec = params["human_model"]
    try:
        if "b" in hmsec:
            b = [float(v) for v in hmsec["b"]]
        else:
            b = [float(hmsec[name]) for name in PARAM_NAMES]
        mass = float(hmsec["mass_kg"])
        height = float(hmsec["height_m"])
    except KeyError as exc:
        raise ConfigError(f"{path}: human_model is missing '{exc.args[0]}'") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: human_model has a non-numeric value ({exc})") from None
    if len(b) != N_PARAMS:
        raise ConfigError(f"{path}: human_model.b needs {N_PARAMS} values ({', '.join(PARAM_NAMES)}), got {len(b)}")
    extras = {k: v for k, v in hmsec.items() if k not in set(PARAM_NAMES) | {"b", "mass_kg", "height_m"}}
    try:
        return HumanModelParams(np.array(b), mass, height, hmsec.get("density_kg_m3"),
                                str(hmsec.get("source", Path(path).name)), extras)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


# ---------------------------------------------------------------------------------------------
# plot (paper's Fig. 2)
# ---------------------------------------------------------------------------------------------
def plot_fit(result: FitResult, path: str | Path, title: str | None = None) -> Path:
    """PNG with x and y over time: force-plate ZMP, default model ZMP, fitted model ZMP."""
    from .figures import pyplot, save

    plt = pyplot()

    t = result.times
    loaded = np.isfinite(result.cop_xy).all(axis=1)
    if loaded.any():
        lo, hi = t[loaded][0] - 0.15, t[loaded][-1] + 0.15
    else:
        lo, hi = t[0], t[-1]
    view = (t >= lo) & (t <= hi)
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k, (ax, lab) in enumerate(zip(axes, ("x", "y"))):
        ax.plot(t[view], result.cop_xy[view, k], "k-", lw=2.0, label="force plates (P)")
        ax.plot(t[view], result.zmp_default[view, k], "b--", lw=1.2,
                label=f"default model ({result.rms_before_mm:.0f} mm RMS)")
        ax.plot(t[view], result.zmp_fitted[view, k], "r-", lw=1.2,
                label=f"fitted model P$^{{approx}}$ ({result.rms_after_mm:.0f} mm RMS)")
        f = result.fit_frames
        if f.any():
            ymin, ymax = ax.get_ylim()
            ax.fill_between(t, ymin, ymax, where=f, color="0.9", zorder=0, step="mid")
            ax.set_ylim(ymin, ymax)
        ax.set_ylabel(f"ZMP {lab} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)   (grey: frames used in the fit)")
    fig.suptitle(title or f"Simplified human model vs force plates: {Path(result.source).name}")
    return save(fig, path)


# ---------------------------------------------------------------------------------------------
# CLI helper
# ---------------------------------------------------------------------------------------------
def run_fit_human(c3d_path: str | Path, out_yaml: str | Path, plot_path: str | Path | None = None, *,
                  cutoff_hz: float = DEFAULT_CUTOFF_HZ, quiet: bool = False) -> dict:
    """``retarget-ros fit-human FILE.c3d -o OUT.yaml``: load, fit, write YAML (+ PNG), print RMS."""
    from .importers import load_motion

    motion = load_motion(str(c3d_path))
    result = fit_human_model(motion, cutoff_hz=cutoff_hz)
    save_human_yaml(out_yaml, result)
    if plot_path:
        plot_fit(result, plot_path)
    summary = {
        "source": str(c3d_path), "yaml": str(out_yaml), "plot": str(plot_path) if plot_path else None,
        "frames": int(result.fit_frames.sum()), "rms_before_mm": result.rms_before_mm,
        "rms_after_mm": result.rms_after_mm, "b": result.b.tolist(), "scale": result.scale.tolist(),
        "mass_kg": result.params.mass_kg, "height_m": result.params.height_m, "success": result.success,
    }
    if not quiet:
        print(f"{Path(c3d_path).name}: {summary['frames']} frames with the feet on the plates")
        print(f"ZMP RMS error: default model {result.rms_before_mm:.1f} mm -> fitted {result.rms_after_mm:.1f} mm")
        print("b: " + ", ".join(f"{n}={v * 1000:.1f}mm" for n, v in zip(PARAM_NAMES, result.b)))
        print(f"wrote {out_yaml}" + (f" and {plot_path}" if plot_path else ""))
    return summary
