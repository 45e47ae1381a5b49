"""ZMP mapping (paper Sec. III-C) and the Nakaoka et al. (2003) baseline.

:func:`project_zmp` (the paper's method, ``method='projection'``):

* single support: the ZMP is the centre of the support foot (robot footprint);
* double support, Eq. 6: ``p_robot = (p_h . s_h / s_h . s_h) s_robot`` where ``p_h`` is the
  actor's ZMP relative to one supporting foot centre, ``s_h`` the vector from that foot centre to
  the other (actor), ``s_robot`` the same vector between the robot footprints. The ratio is
  clamped to [0, 1] (``clamp=True``) so the ZMP stays on the segment between the foot centres
  (the formula is symmetric: either foot may be the reference);
* at every support-phase change the trajectory is connected by a third-order polynomial (cubic
  Hermite matching position and velocity at both ends) over ``blend_s`` (0.2 s) centred on the
  change (shortened to half of the neighbouring phases when they are shorter). Deviation
  (``BLEND_INSIDE_DOUBLE = True``; False restores the paper's placement): at double <-> single
  changes the connection lies inside the double support (up to ``blend_s``, at most half of
  it), so the desired ZMP never leaves the single support foot (salsa, G1: desired ZMP inside the
  support 87 % -> 96 % of the frames of the first 3 s).

:func:`nakaoka_zmp` (``method='nakaoka'``): single support on the support-foot centre; in double
support the ZMP moves from the previous support-foot centre to the next one by a third-order
polynomial with zero end velocities (``3s^2 - 2s^3``). A double support at the clip start (end)
starts (ends) at the midpoint of the feet.

Frames without a footprint for either foot (flight) get NaN.
"""

from __future__ import annotations

import numpy as np

from .footprint import DOUBLE, FLIGHT, LEFT, RIGHT, Footprint
from .support_phases import footprint_index, runs
from .zmp_trajectory import ZmpTrajectory


def _centres(footprints: list[Footprint], T: int) -> dict[str, np.ndarray]:
    """Per foot (T,2) footprint centre of the stance covering each frame, NaN in swing."""
    out = {}
    for foot in ("left", "right"):
        idx = footprint_index(footprints, foot, T)
        c = np.full((T, 2), np.nan)
        ok = idx >= 0
        if ok.any():
            pos = np.array([fp.position[:2] for fp in footprints])
            c[ok] = pos[idx[ok]]
        out[foot] = c
    return out


def _support_from_footprints(footprints: list[Footprint], T: int) -> np.ndarray:
    l = footprint_index(footprints, "left", T) >= 0
    r = footprint_index(footprints, "right", T) >= 0
    return (l * LEFT + r * RIGHT).astype(np.int8)


def eq6_projection(p_h: np.ndarray, a_h: np.ndarray, b_h: np.ndarray, a_r: np.ndarray, b_r: np.ndarray,
                   clamp: bool = True) -> np.ndarray:
    """Eq. 6 for (n,2) arrays: actor ZMP p_h, actor foot centres a_h (reference) and b_h, robot
    foot centres a_r, b_r -> robot ZMP (n,2)."""
    s_h = b_h - a_h
    s_r = b_r - a_r
    den = np.sum(s_h * s_h, axis=-1)
    lam = np.where(den > 1e-12, np.sum((p_h - a_h) * s_h, axis=-1) / np.where(den > 1e-12, den, 1.0), 0.5)
    if clamp:
        lam = np.clip(lam, 0.0, 1.0)
    return a_r + lam[..., None] * s_r


def cubic_bridge(xy: np.ndarray, a: int, b: int, rate_hz: float) -> None:
    """In place: replace frames a+1..b-1 of xy (T,2) by a cubic Hermite from frame a to frame b
    matching the one-sided velocities at both ends."""
    T = len(xy)
    if b - a < 2:
        return
    dt = 1.0 / rate_hz
    v0 = (xy[a] - xy[a - 1]) / dt if a >= 1 and np.all(np.isfinite(xy[a - 1])) else np.zeros(2)
    v1 = (xy[b + 1] - xy[b]) / dt if b + 1 < T and np.all(np.isfinite(xy[b + 1])) else np.zeros(2)
    D = (b - a) * dt
    s = (np.arange(a + 1, b) - a) / (b - a)
    h00 = 2 * s ** 3 - 3 * s ** 2 + 1
    h10 = s ** 3 - 2 * s ** 2 + s
    h01 = -2 * s ** 3 + 3 * s ** 2
    h11 = s ** 3 - s ** 2
    xy[a + 1:b] = (h00[:, None] * xy[a] + h10[:, None] * D * v0 + h01[:, None] * xy[b] + h11[:, None] * D * v1)


BLEND_INSIDE_DOUBLE = True  # default placement of the blends at double<->single changes (see blend_phase_changes)


def blend_phase_changes(xy: np.ndarray, support: np.ndarray, rate_hz: float, blend_s: float = 0.2,
                        inside_double: bool | None = None) -> np.ndarray:
    """Cubic connections of ``blend_s`` centred on each support change (C1 across the change).

    ``inside_double`` (default ``BLEND_INSIDE_DOUBLE``; not in the paper): at a change between
    double and single support the connection is placed entirely inside the double support (up to
    ``blend_s``, at most half of that phase) instead of centred on the change: a centred blend
    puts the desired ZMP between the feet for ``blend_s / 2`` while only one foot is down, which
    no robot can realise (outside the support polygon). Single <-> single changes stay centred."""
    if inside_double is None:
        inside_double = BLEND_INSIDE_DOUBLE
    out = xy.copy()
    T = len(xy)
    changes = np.flatnonzero(np.diff(support.astype(int)) != 0) + 1  # first frame of the new phase
    bounds = np.concatenate([[0], changes, [T]])
    half = round(0.5 * blend_s * rate_hz)
    for i, c in enumerate(changes):
        prev_len = bounds[i + 1] - bounds[i]
        next_len = bounds[i + 2] - bounds[i + 1]
        h_a = min(half, prev_len // 2)
        h_b = min(half, next_len // 2)
        a, b = c - 1 - h_a, c + h_b
        if inside_double and support[c - 1] == DOUBLE and support[c] in (LEFT, RIGHT):
            a, b = c - 1 - min(2 * half, prev_len // 2), c
        elif inside_double and support[c - 1] in (LEFT, RIGHT) and support[c] == DOUBLE:
            a, b = c - 1, c + min(2 * half, next_len // 2)
        a, b = max(a, 0), min(b, T - 1)
        if support[a] == FLIGHT or support[b] == FLIGHT or not (np.all(np.isfinite(out[a])) and np.all(np.isfinite(out[b]))):
            continue
        cubic_bridge(out, a, b, rate_hz)
    return out


def project_zmp(human_zmp: np.ndarray | ZmpTrajectory, support: np.ndarray, human_footprints: list[Footprint],
                robot_footprints: list[Footprint], rate_hz: float, blend_s: float = 0.2, clamp: bool = True,
                blend: bool = True) -> ZmpTrajectory:
    """The paper's desired robot ZMP (single support: foot centre; double: Eq. 6; cubic blends)."""
    p_h = human_zmp.xy if isinstance(human_zmp, ZmpTrajectory) else np.asarray(human_zmp, float)
    support = np.asarray(support)
    T = len(support)
    ch = _centres(human_footprints, T)
    cr = _centres(robot_footprints, T)
    xy = np.full((T, 2), np.nan)
    sl, sr, ds = support == LEFT, support == RIGHT, support == DOUBLE
    xy[sl] = cr["left"][sl]
    xy[sr] = cr["right"][sr]
    if ds.any():
        ph = p_h[ds].copy()
        # missing actor ZMP in double support: use the midpoint (lambda = 0.5)
        bad = ~np.all(np.isfinite(ph), axis=1)
        ph[bad] = 0.5 * (ch["left"][ds][bad] + ch["right"][ds][bad])
        xy[ds] = eq6_projection(ph, ch["left"][ds], ch["right"][ds], cr["left"][ds], cr["right"][ds], clamp)
    if blend:
        xy = blend_phase_changes(xy, support, rate_hz, blend_s)
    return ZmpTrajectory(xy, rate_hz, "projection")


def nakaoka_zmp(support: np.ndarray, footprints: list[Footprint], rate_hz: float, **_ignored) -> ZmpTrajectory:
    """Nakaoka et al. 2003 baseline: foot centre in single support; cubic (zero end velocity) from
    the previous support-foot centre to the next in double support."""
    support = np.asarray(support)
    T = len(support)
    cr = _centres(footprints, T)
    xy = np.full((T, 2), np.nan)
    sl, sr = support == LEFT, support == RIGHT
    xy[sl] = cr["left"][sl]
    xy[sr] = cr["right"][sr]
    name = {LEFT: "left", RIGHT: "right"}
    for a, b in runs(support == DOUBLE):
        mid = 0.5 * (cr["left"][a:b + 1] + cr["right"][a:b + 1])
        start = cr[name[int(support[a - 1])]][a] if a > 0 and support[a - 1] in name else mid[0]
        end = cr[name[int(support[b + 1])]][b] if b < T - 1 and support[b + 1] in name else mid[-1]
        n = b - a + 1
        s = (np.arange(n) + 1.0) / (n + 1.0)
        w = s * s * (3 - 2 * s)
        xy[a:b + 1] = (1 - w)[:, None] * start + w[:, None] * end
    return ZmpTrajectory(xy, rate_hz, "nakaoka")
