"""Support polygons: the one home. Convex hull of the sole rectangles of the feet in contact.

A sole is a ``foot_length`` x ``foot_width`` rectangle centred on the sole-centre pose (x forward
along the foot's x axis), projected on the ground plane. Margins are signed distances in metres:
positive inside the polygon (distance to the nearest edge), negative outside (minus the distance
to the polygon), NaN in flight frames.

Vectorised over frames with the support-function identity
``margin(p) = min_{|n|=1} (h_K(n) - n.p)``, h_K(n) = max over the hull points of n.v; the minimum
is attained at an edge normal (p inside, or p closest to an edge) or at the direction from the
nearest vertex to p, so checking those finitely many candidate directions is exact.
"""

from __future__ import annotations

import numpy as np

from .footprint import DOUBLE, FLIGHT, LEFT, RIGHT
from .rowwise import row_norm

_PAIRS = np.triu_indices(8, 1)


def quat_to_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw -> (..., 3, 3); normalises."""
    q = np.asarray(quat_xyzw, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) quaternions xyzw (the project's convention)."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, float)
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat().reshape(R.shape[:-2] + (4,))


def sole_corners_3d(position: np.ndarray, R: np.ndarray, foot_length: float, foot_width: float) -> np.ndarray:
    """World corners (..., 4, 3) of the sole rectangle(s) at ``position`` (..., 3) with rotation
    ``R`` (..., 3, 3), counter-clockwise seen from above when the sole is level."""
    hl, hw = 0.5 * foot_length, 0.5 * foot_width
    local = np.array([[hl, hw, 0.0], [-hl, hw, 0.0], [-hl, -hw, 0.0], [hl, -hw, 0.0]])
    return np.asarray(position, float)[..., None, :] + np.einsum("...ij,kj->...ki", np.asarray(R, float), local)


def lowest_corner_z(position: np.ndarray, R: np.ndarray, foot_length: float, foot_width: float) -> np.ndarray:
    """(...) height of the lowest corner of the sole rectangle(s) at ``position`` (..., 3), ``R``
    (..., 3, 3)."""
    return sole_corners_3d(position, R, foot_length, foot_width)[..., 2].min(axis=-1)


GROUNDED_TOL_M = 0.005  # a sole corner this much higher than the sole's lowest one is not in contact


def grounded_corners(position, quat_xyzw, foot_length: float, foot_width: float) -> np.ndarray:
    """Ground-plane corners (T, 4, 2) of the sole in contact: a corner more than GROUNDED_TOL_M
    above the sole's lowest corner (a tilted sole: on an edge or a corner) is replaced by that
    lowest corner, so the polygon is only what touches the floor (flat soles: all four)."""
    c = sole_corners_3d(np.asarray(position, float).reshape(-1, 3), quat_to_matrix(np.asarray(quat_xyzw, float).reshape(-1, 4)),
                        foot_length, foot_width)
    z = c[:, :, 2]
    lowest = np.argmin(z, axis=1)
    up = z > z[np.arange(len(z)), lowest][:, None] + GROUNDED_TOL_M
    xy = c[:, :, :2]
    return np.where(up[:, :, None], xy[np.arange(len(z)), lowest][:, None, :], xy)


def _contact_points(left_pos, left_quat, right_pos, right_quat, support, foot_length, foot_width):
    """(T, 8, 2) grounded corner points of the feet in contact (a foot not in contact repeats
    the other's corners) and the (T,) flight mask."""
    support = np.asarray(support).reshape(-1)
    cl = grounded_corners(left_pos, left_quat, foot_length, foot_width)
    cr = grounded_corners(right_pos, right_quat, foot_length, foot_width)
    left_down = (support & LEFT).astype(bool)
    right_down = (support & RIGHT).astype(bool)
    a = np.where(left_down[:, None, None], cl, cr)
    b = np.where(right_down[:, None, None], cr, cl)
    return np.concatenate([a, b], axis=1), support == FLIGHT


def signed_margin(points_xy: np.ndarray, left_pos, left_quat, right_pos, right_quat, support,
                  foot_length: float, foot_width: float) -> np.ndarray:
    """(T,) signed distance (m) of each frame's point to that frame's support polygon."""
    return signed_margins([points_xy], left_pos, left_quat, right_pos, right_quat, support, foot_length, foot_width)[0]


def signed_margins(points_xy: list, left_pos, left_quat, right_pos, right_quat, support,
                   foot_length: float, foot_width: float) -> list[np.ndarray]:
    """:func:`signed_margin` of several (T,2) point sets on the same feet: the polygons and their
    edge normals are built once."""
    return _margins(points_xy, *_contact_points(left_pos, left_quat, right_pos, right_quat, support, foot_length,
                                                foot_width))


def _margins(points_xy: list, V: np.ndarray, flight: np.ndarray) -> list[np.ndarray]:
    """signed_margins from the contact points and flight mask of _contact_points."""
    _, K, _ = V.shape
    i, j = _PAIRS if K == 8 else np.triu_indices(K, 1)
    e = np.take(V, j, axis=1) - np.take(V, i, axis=1)  # (T, P, 2); np.take: V[:, j]'s values, 2x faster
    n = np.stack([e[..., 1], -e[..., 0]], axis=-1)
    ln = row_norm(n)[..., None]
    edge_ok = ln[..., 0] > 1e-9
    P = e.shape[1]
    # candidate directions (T, D, 2): the edge normals both ways, then (per point set, written
    # into the same array: concatenating them cost as much as the support function) the
    # vertex -> point directions
    dirs = np.empty((len(V), 2 * P + K, 2))
    np.divide(n, np.where(ln > 1e-9, ln, 1.0), out=dirs[:, :P])
    np.negative(dirs[:, :P], out=dirs[:, P:2 * P])
    ok = np.empty((len(V), 2 * P + K), bool)
    ok[:, :P] = ok[:, P:2 * P] = edge_ok
    out = []
    for points in points_xy:
        p = np.asarray(points, float).reshape(-1, 2)
        d = p[:, None, :] - V  # vertex -> point directions
        ld = row_norm(d)[..., None]
        ok[:, 2 * P:] = ld[..., 0] > 1e-12
        np.divide(d, np.where(ld > 1e-12, ld, 1.0), out=dirs[:, 2 * P:])
        # support function h_K(n): vertices x directions (T, K, D), the max over the middle axis
        # (numpy reduces a short last axis several times slower)
        h = (V @ np.swapaxes(dirs, 1, 2)).max(axis=1)
        val = h - (dirs @ p[:, :, None])[:, :, 0]
        val = np.where(ok, val, np.inf)
        margin = val.min(axis=1)
        # a point on a vertex exactly: only edge directions; fine. Flight: undefined.
        margin[flight] = np.nan
        out.append(margin)
    return out


def pull_inside(points_xy: np.ndarray, left_pos, left_quat, right_pos, right_quat, support,
                foot_length: float, foot_width: float, margin_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(points, moved mask): each frame's point that lies less than ``margin_m`` inside its
    support polygon is moved to the nearest point of the polygon's boundary and from there
    towards the polygon's centroid until it is ``margin_m`` inside (at most to the centroid).
    Flight frames and frames already inside keep their points."""
    p = np.array(points_xy, float).reshape(-1, 2)
    V, flight = _contact_points(left_pos, left_quat, right_pos, right_quat, support, foot_length, foot_width)
    margin = _margins([p], V, flight)[0]
    moved = np.isfinite(margin) & np.isfinite(p).all(axis=1) & (margin < margin_m)
    if not moved.any():
        return p, moved
    bisect = []  # (frame, boundary point, to the centroid, hull vertices, inward edge normals)
    for t in np.flatnonzero(moved):
        hull = convex_hull(V[t])
        centroid = hull.mean(axis=0)
        if len(hull) == 1:
            p[t] = hull[0]
            continue
        a, b = hull, np.roll(hull, -1, axis=0)
        e = b - a
        s = np.clip(np.einsum("ij,ij->i", p[t] - a, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-18), 0.0, 1.0)
        near = a + s[:, None] * e
        q = near[np.argmin(np.linalg.norm(near - p[t], axis=1))]
        if len(hull) < 3:  # a line contact (a sole on its edge): no area to keep a margin in
            p[t] = q
            continue
        # then towards the centroid, the least way that meets the margin (bisection: the margin
        # is concave along a line through a convex polygon); at most to the centroid
        to_c = centroid - q
        normals = inward_normals(hull)
        if hull_margin(centroid, a, normals) <= margin_m:
            p[t] = centroid
            continue
        bisect.append((t, q, to_c, a, normals))
    if bisect:
        _bisect_to_margin(p, bisect, margin_m)
    return p, moved


def _bisect_to_margin(p: np.ndarray, bisect: list, margin_m: float) -> None:
    """pull_inside's last step for all its frames at once (a frame by frame loop of 40 steps
    cost ~0.2 ms a frame): p[t] = q + s to_c with the least s (40 bisection steps in [0, 1]) whose
    point is ``margin_m`` inside the polygon. The hulls are padded to one size by repeating their
    first edge, which leaves each minimum over the edges as it is."""
    k = max(len(b[3]) for b in bisect)
    pad = lambda x: np.concatenate([x, np.repeat(x[:1], k - len(x), axis=0)])  # noqa: E731
    frames = np.array([b[0] for b in bisect])
    q, to_c = np.array([b[1] for b in bisect]), np.array([b[2] for b in bisect])
    vertices, normals = np.array([pad(b[3]) for b in bisect]), np.array([pad(b[4]) for b in bisect])
    lo, hi = np.zeros(len(frames)), np.ones(len(frames))
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        inside = hull_margin(q + mid[:, None] * to_c, vertices, normals) >= margin_m
        hi = np.where(inside, mid, hi)
        lo = np.where(inside, lo, mid)
    p[frames] = q + hi[:, None] * to_c


def inward_normals(hull: np.ndarray) -> np.ndarray:
    """(k, 2) inward unit normals of the edges of a counter-clockwise convex polygon (k >= 2
    distinct vertices), edge i from vertex i to i + 1."""
    e = np.roll(hull, -1, axis=0) - hull
    return np.stack([-e[:, 1], e[:, 0]], axis=1) / np.linalg.norm(e, axis=1, keepdims=True)


def hull_margin(p: np.ndarray, vertices: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Distance of ``p`` (..., 2) inside a counter-clockwise convex polygon (k >= 3; negative
    outside) given by its vertices (..., k, 2) and the inward unit normals (..., k, 2) of the
    edges from each (leading axes: one polygon per point)."""
    return np.min(np.einsum("...ij,...ij->...i", normals, p[..., None, :] - vertices), axis=-1)


def points_hull_margin(points_xy: np.ndarray, vertices: np.ndarray, flight: np.ndarray | None = None) -> np.ndarray:
    """(T,) signed distance of each frame's point (T, 2) to the convex hull of that frame's points
    ``vertices`` (T, K, 2), any K >= 1 (a segment or a single point has no inside: minus the
    distance to it); NaN where ``flight``. The feet's margins (signed_margin) with other points:
    the actor's heel and toe landmarks (support_phases.actor_off_feet)."""
    V = np.asarray(vertices, float)
    no_support = np.zeros(len(V), bool) if flight is None else np.asarray(flight, bool)
    return _margins([points_xy], V, no_support)[0]


def fraction_inside(margin: np.ndarray, min_margin_m: float = 0.0) -> float:
    """Share of the supported (non-NaN) frames whose margin is >= ``min_margin_m``."""
    m = np.asarray(margin, float)
    ok = np.isfinite(m)
    return float(np.mean(m[ok] >= min_margin_m)) if ok.any() else float("nan")


def convex_hull(points_xy: np.ndarray) -> np.ndarray:
    """Counter-clockwise hull (k, 2) of a small 2-D point set (Andrew's monotone chain)."""
    pts = np.unique(np.round(np.asarray(points_xy, float), 12), axis=0)
    if len(pts) <= 2:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(tuple(p))
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(tuple(p))
    return np.array(lower[:-1] + upper[:-1])


def support_polygon(left_pos, left_quat, right_pos, right_quat, support: int,
                    foot_length: float, foot_width: float) -> np.ndarray:
    """One frame's support polygon, (k, 2) counter-clockwise vertices; empty (0, 2) in flight."""
    if int(support) == FLIGHT:
        return np.zeros((0, 2))
    V, _ = _contact_points(np.reshape(left_pos, (1, 3)), np.reshape(left_quat, (1, 4)),
                           np.reshape(right_pos, (1, 3)), np.reshape(right_quat, (1, 4)),
                           np.array([support]), foot_length, foot_width)
    return convex_hull(V[0])


def motion_margin(motion, robot, points_xy: np.ndarray | None = None) -> np.ndarray:
    """Signed margins of ``points_xy`` (default: the motion's desired ZMP) for a RobotMotion,
    with the sole size of ``robot`` (anything with foot_length/foot_width)."""
    pts = motion.zmp_desired.xy if points_xy is None else points_xy
    return signed_margin(pts, motion.left_foot_position, motion.left_foot_quat, motion.right_foot_position,
                         motion.right_foot_quat, motion.support, robot.foot_length, robot.foot_width)


__all__ = [
    "DOUBLE",
    "FLIGHT",
    "LEFT",
    "RIGHT",
    "convex_hull",
    "fraction_inside",
    "motion_margin",
    "points_hull_margin",
    "pull_inside",
    "quat_to_matrix",
    "signed_margin",
    "signed_margins",
    "grounded_corners",
    "hull_margin",
    "inward_normals",
    "lowest_corner_z",
    "sole_corners_3d",
    "support_polygon",
]
