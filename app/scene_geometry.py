"""The 3D scene's geometry, without a scene: the path colours by tracking error, the flown path's
finite points, framing a run (the points to frame, a camera that fits them, projection), the
labels that merge, the grid's spacing."""

from __future__ import annotations

import math

import numpy as np

import quadsim

TARGET_MAX_T_S = 600.0  # the target line covers at most this long (the panel allows ≤ 120 s)
ERROR_COLOR_MAX_M = 0.2  # path colour saturates (red) at this tracking error
PATH_STRIDE = 2  # draw every 2nd 0.01 s sample of the flown path
LABEL_MERGE_M = 0.08  # markers closer than this (or 3 % of the grid's width) share one label
GRID_STEPS_M = (0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0)  # grid cell sizes: the smallest giving ≤ GRID_MAX_CELLS
GRID_MAX_CELLS = 32


def error_colors(err_m: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 colours green (0) → yellow → red (≥ ERROR_COLOR_MAX_M) for errors err_m (N,) [m]."""
    u = np.clip(np.nan_to_num(err_m, nan=ERROR_COLOR_MAX_M) / ERROR_COLOR_MAX_M, 0.0, 1.0)
    r = np.clip(2.0 * u, 0.0, 1.0)
    g = np.clip(2.0 * (1.0 - u), 0.0, 1.0)
    b = np.full_like(u, 0.15)
    srgb = np.column_stack([r * 0.9 + 0.05, g * 0.75 + 0.05, b])
    # three.js takes vertex colours as linear (uniform colours are converted from sRGB for us).
    return np.round(srgb**2.2 * 255).astype(np.uint8)


def segments(points: np.ndarray) -> np.ndarray:
    """(N, 3) polyline → (N-1, 2, 3) segments (at least one, degenerate if needed)."""
    p = np.asarray(points, dtype=np.float32)
    if len(p) < 2:
        p = np.vstack([p, p]) if len(p) else np.zeros((2, 3), np.float32)
    return np.stack([p[:-1], p[1:]], axis=1)


def finite_path(pos_m: np.ndarray, stride: int = PATH_STRIDE) -> np.ndarray:
    """Every `stride`-th position (and the last) of a run with finite coordinates (a diverged
    run's path up to where it stopped)."""
    p = np.asarray(pos_m, dtype=float)
    if not len(p):
        return p.reshape(0, 3)
    idx = np.unique(np.r_[np.arange(0, len(p), stride), len(p) - 1])
    p = p[idx]
    return p[np.isfinite(p).all(axis=1)]


def hex_rgb(color: str) -> tuple[int, int, int]:
    """'#rrggbb' → (r, g, b)."""
    c = color.lstrip("#")
    return int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)


FRAME_FOV_RAD = math.radians(50.0)  # viser's default vertical field of view
FRAME_FILL = 0.85  # framed content spans at most this share of the view (a margin around it)
FRAME_MIN_HALF_M = 0.45  # framed at least ±0.45 m around its centre (a step test, a hover: no view of spheres only)


def framing_points(reference_m: np.ndarray, flown_m: np.ndarray | None = None) -> np.ndarray:
    """Points a camera should frame: the reference and the flown path's finite samples (a diverged
    run's path up to where it stopped, bounded by the divergence checks' 10 m), so neither runs
    off-screen."""
    ref = np.asarray(reference_m, dtype=float).reshape(-1, 3)
    ref = ref[np.isfinite(ref).all(axis=1)]
    if flown_m is None or not len(flown_m):
        return ref
    p = np.asarray(flown_m, dtype=float).reshape(-1, 3)
    return np.vstack([ref, p[np.isfinite(p).all(axis=1)]])


def camera_basis(position, look_at, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, forward) unit vectors of a camera at `position` looking at `look_at` (z-up world)."""
    f = np.asarray(look_at, dtype=float) - np.asarray(position, dtype=float)
    f /= np.linalg.norm(f)
    r = np.cross(f, np.asarray(up, dtype=float))
    if np.linalg.norm(r) < 1e-9:  # looking straight down or up
        r = np.cross(f, np.array([0.0, 1.0, 0.0]))
    r /= np.linalg.norm(r)
    return r, np.cross(r, f), f


def project(points: np.ndarray, position, look_at, *, fov_rad: float = FRAME_FOV_RAD,
            aspect: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection of points (N, 3) [m] by a camera (vertical field of view fov_rad, width /
    height aspect): ((N, 2) view coordinates, in [-1, 1] inside the view; (N,) depths [m])."""
    r, u, f = camera_basis(position, look_at)
    q = np.asarray(points, dtype=float).reshape(-1, 3) - np.asarray(position, dtype=float)
    depth = q @ f
    ty = math.tan(fov_rad / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = np.column_stack([(q @ r) / (depth * ty * aspect), (q @ u) / (depth * ty)])
    return xy, depth


def view_direction(points: np.ndarray) -> np.ndarray:
    """From the content's centre towards the camera: along the bounding box's thinnest direction
    (a planar helix is seen face-on), from at least slightly above."""
    lo, hi = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
    ext = np.maximum(hi - lo, 0.05)
    w = 1.0 / (ext + 0.4 * ext.max())
    d = np.array([w[0], -w[1], w[2]])
    d /= np.linalg.norm(d)
    d[2] = max(d[2], 0.45)
    return d / np.linalg.norm(d)


def bbox_camera(points: np.ndarray, fov_rad: float = FRAME_FOV_RAD, *, aspect: float = 1.0,
                fill: float = FRAME_FILL, min_half_m: float = FRAME_MIN_HALF_M) -> tuple[np.ndarray, np.ndarray]:
    """(camera position, look-at point) whose view (vertical fov_rad, width / height aspect; the
    default 1 fits any landscape view) contains every point (N, 3) [m] within `fill` of its half
    widths, at the smallest such distance along `view_direction`. The content is at least
    ±min_half_m around its centre (the corners of that cube are framed too), so a step test or a
    hover is not a close-up of its markers.

    Distance: a point q (from the look-at point c) seen from c + D·d has depth D − q·d and view
    coordinates q·r / (depth·tan(fov_x/2)), q·u / (depth·tan(fov_y/2)); it is inside `fill` when
    D ≥ q·d + |q·r| / (fill·tan(fov_x/2)) and likewise for u: D is the largest of these bounds."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if not len(pts):
        pts = np.zeros((1, 3))
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center = (lo + hi) / 2.0
    half = np.maximum((hi - lo) / 2.0, min_half_m)
    corners = center + half * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    pts = np.vstack([pts, corners]) if np.any(half > (hi - lo) / 2.0) else pts
    d = view_direction(np.vstack([lo, hi]))
    r, u, _ = camera_basis(center + d, center)
    q = pts - center
    ty = fill * math.tan(fov_rad / 2.0)
    tx = ty * aspect
    need = q @ d + np.maximum(np.abs(q @ r) / tx, np.abs(q @ u) / ty)
    dist = float(np.max(need))
    near = float(np.max(q @ d)) + 0.1  # every point at least 10 cm in front of the camera
    return center + max(dist, near) * d, center


def run_points(result: quadsim.Result, ghost: quadsim.Result | None = None) -> np.ndarray:
    """What a view of `result` must contain: its reference over the flight (or the trajectory's
    duration), its start and goal, its flown path up to where it stopped, and the ghost's path."""
    sc = result.scenario
    t_end = max(sc.trajectory.duration_s, float(result.t_s[-1]) if len(result.t_s) else 0.0)
    t_end = min(t_end, TARGET_MAX_T_S) if math.isfinite(t_end) else TARGET_MAX_T_S
    ref = sc.trajectory.evaluate(np.linspace(0.0, t_end, 400)).pos_m
    parts = [ref, np.asarray([sc.start, sc.stop], dtype=float), finite_path(result.pos_m, 1)]
    if ghost is not None:
        parts.append(finite_path(ghost.pos_m, 1))
    return framing_points(np.vstack(parts[:2]), np.vstack(parts[2:]))


def look_at_wxyz(position, look_at) -> np.ndarray:
    """viser's camera orientation (OpenCV convention: +x right, +y down, +z forward) of a camera at
    `position` looking at `look_at` with +z up."""
    from viser import transforms as tf

    r, u, f = camera_basis(position, look_at)
    return tf.SO3.from_matrix(np.stack([r, -u, f], axis=1)).wxyz


def merge_labels(items, tol_m: float = LABEL_MERGE_M) -> list[tuple[str, list[int]]]:
    """Labels for markers that may coincide: items = [(text, position)], in priority order. Markers
    within tol_m of a group's first marker join it: one label per group, its members' texts joined
    by " = " (a figure-8's start and goal: "start = goal"). Returns [(text, member indices)], the
    label drawn at the first member."""
    groups: list[tuple[np.ndarray, list[int]]] = []
    for k, (_, pos) in enumerate(items):
        p = np.asarray(pos, dtype=float)
        for anchor, members in groups:
            if np.all(np.isfinite(p)) and float(np.linalg.norm(p - anchor)) < tol_m:
                members.append(k)
                break
        else:
            groups.append((p, [k]))
    return [(" = ".join(items[k][0] for k in members), members) for _, members in groups]


def grid_spacing(width_m: float) -> tuple[float, float]:
    """(cell size, section size) [m] of a grid width_m across: the smallest GRID_STEPS_M cell
    giving at most GRID_MAX_CELLS cells, a section (the bold lines) of 4 or 5 cells."""
    cell = next((c for c in GRID_STEPS_M if width_m / c <= GRID_MAX_CELLS), GRID_STEPS_M[-1])
    return cell, cell * (4.0 if cell in (0.25, 0.5) else 5.0)


def grid_text(cell_m: float, section_m: float) -> str:
    """The grid's scale label."""
    return f"grid: {cell_m:g} m squares, bold lines every {section_m:g} m"
