"""Deterministic generators of the example terrains in ``terrain/`` (NED, metres).

Two terrains, each written as a binary PLY mesh plus a JSON sidecar with the facts guidance and
coverage need (regions, depths, the pipe centreline). Everything is seeded; the noise is value
noise built from numpy's PCG64 stream and polynomial interpolation, so a run on the same machine
writes the same bytes.

- ``steep_wall``: a rock wall 40 m wide (n in [-20, 20]) from the top shelf at d = 0 down to the
  seabed at d = 30. The face looks toward -e (the water, where the robot works) and sits near
  e = 0. Its slope from horizontal follows a profile between 72 and 94 deg with an overhang band
  (slope > 90 deg, the face leaning over the water) at 4-10 m depth; roughness of 0.25-1 m
  lateral scale is added on top. An overhang is not a height field, so the face is a parametric
  grid: rows along depth, columns along north, east offset ``e(n, d)``. The seabed (15 m toward
  -e) and the top shelf (6 m toward +e) are grids stitched to the face's bottom and top rows.
- ``pipeline``: a 0.5 m pipe, 60 m long, along a straight-arc-straight centreline turning 25 deg
  to starboard in the middle, on a seabed at about 20 m with 0.3 m bumps. It rests embedded
  5 cm in the seabed except over a free span where the seabed dips 0.7 m below it.

Run ``python -m seasnake.world.terrain_gen [--out DIR]`` to (re)write the files.
"""

from __future__ import annotations

import argparse
import json
import re
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

_DOWN = np.array([0.0, 0.0, 1.0])  # NED +d


# --------------------------------------------------------------------------------------------
# numerical helpers


def _fade(t: np.ndarray) -> np.ndarray:
    """Quintic fade 6t^5 - 15t^4 + 10t^3: C2 interpolation weight on [0, 1]."""
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


def value_noise_2d(
    rng: np.random.Generator, x: np.ndarray, y: np.ndarray, cell_m: float
) -> np.ndarray:
    """Smooth value noise in [-1, 1] with lattice spacing ``cell_m`` (m) at points (x, y).

    x, y: arrays of the same shape (m). The lattice (uniform values in [-1, 1]) has a random
    phase so sample grids do not line up with it. Only + and * on float64: reproducible.
    """
    ox, oy = rng.uniform(0.0, cell_m, 2)
    gx = (x - x.min() + ox) / cell_m
    gy = (y - y.min() + oy) / cell_m
    nx, ny = int(np.floor(gx.max())) + 2, int(np.floor(gy.max())) + 2
    lattice = rng.uniform(-1.0, 1.0, (ny, nx))
    ix, iy = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)
    fx, fy = _fade(gx - ix), _fade(gy - iy)
    v00, v10 = lattice[iy, ix], lattice[iy, ix + 1]
    v01, v11 = lattice[iy + 1, ix], lattice[iy + 1, ix + 1]
    a = v00 + (v10 - v00) * fx
    b = v01 + (v11 - v01) * fx
    return a + (b - a) * fy


def fractal_noise_2d(
    rng: np.random.Generator,
    x: np.ndarray,
    y: np.ndarray,
    cells_m: tuple[float, ...],
    amplitudes_m: tuple[float, ...],
) -> np.ndarray:
    """Sum of value-noise octaves: sum_k a_k * noise(x, y; cell_k) (m)."""
    out = np.zeros(np.shape(x))
    for cell, amp in zip(cells_m, amplitudes_m):
        out += amp * value_noise_2d(rng, x, y, cell)
    return out


def smooth_interp(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """Interpolate (xp, fp) with smoothstep weights: C1, flat at the knots, never overshoots."""
    xp, fp = np.asarray(xp, float), np.asarray(fp, float)
    i = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, len(xp) - 2)
    t = np.clip((x - xp[i]) / (xp[i + 1] - xp[i]), 0.0, 1.0)
    return fp[i] + (fp[i + 1] - fp[i]) * (t * t * (3.0 - 2.0 * t))


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def grid_faces(rows: int, cols: int, offset: int = 0) -> np.ndarray:
    """Triangles (2 (rows-1) (cols-1), 3) of a row-major vertex grid starting at ``offset``.

    For vertex (i, j) at index offset + i cols + j, each quad (i, j)-(i+1, j+1) is split along
    the same diagonal; winding is (i,j) -> (i+1,j) -> (i,j+1), i.e. normal along
    d(row) x d(col).
    """
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = offset + i * cols + j
    b, c, d = a + cols, a + 1, a + cols + 1
    t1 = np.stack([a, b, c], axis=-1).reshape(-1, 3)
    t2 = np.stack([c, b, d], axis=-1).reshape(-1, 3)
    return np.stack([t1, t2], axis=1).reshape(-1, 3).astype(np.int64)


def _orient(vertices: np.ndarray, faces: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Flip all ``faces`` if their summed area vector points against ``direction``."""
    tri = vertices[faces]
    area_vec = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).sum(axis=0)
    return faces if area_vec @ direction > 0 else faces[:, ::-1].copy()


def _round(x, digits: int = 6):
    """Floats rounded for the JSON sidecars (1 um), recursively through lists."""
    if isinstance(x, (list, tuple)):
        return [_round(v, digits) for v in x]
    return round(float(x), digits)


# --------------------------------------------------------------------------------------------
# steep wall


@dataclass(frozen=True)
class WallParams:
    """Parameters of the steep rock wall (metres, degrees)."""

    seed: int = 20240501
    n_min_m: float = -20.0
    n_max_m: float = 20.0
    top_depth_m: float = 0.0
    seabed_depth_m: float = 30.0
    face_step_m: float = 0.25  # face grid spacing along n and d
    flat_step_m: float = 0.5  # seabed and shelf spacing away from the face
    seabed_extent_m: float = 15.0  # seabed width toward -e from the foot
    shelf_extent_m: float = 6.0  # top shelf width toward +e from the crest
    # slope from horizontal (deg) at depth knots (m): > 90 is an overhang
    slope_knots_depth_m: tuple[float, ...] = (0.0, 2.0, 4.5, 6.0, 9.0, 11.0, 16.0, 22.0, 27.0, 30.0)
    slope_knots_deg: tuple[float, ...] = (
        80.0, 82.0, 92.0, 94.0, 93.0, 88.0, 85.0, 78.0, 73.0, 72.0
    )  # fmt: skip
    waviness_cell_m: float = 10.0  # along-north meander of the face
    waviness_amplitude_m: float = 0.6
    roughness_cells_m: tuple[float, ...] = (1.0, 0.5, 0.25)
    roughness_amplitudes_m: tuple[float, ...] = (0.12, 0.06, 0.03)
    flat_roughness_cells_m: tuple[float, ...] = (3.0, 1.0)
    flat_roughness_amplitudes_m: tuple[float, ...] = (0.15, 0.05)


def wall_slope_deg(p: WallParams, d: np.ndarray) -> np.ndarray:
    """Nominal face slope from horizontal (deg) at depth d (m)."""
    return smooth_interp(d, np.array(p.slope_knots_depth_m), np.array(p.slope_knots_deg))


def wall_profile_east(p: WallParams, d: np.ndarray) -> np.ndarray:
    """Nominal face east position e0(d) (m), with mean 0 over the face depth range.

    With the face at e = e0(d) and the water on the -e side, the outward normal is proportional
    to (0, -1, de0/dd), so the slope from horizontal is 90 deg + atan(de0/dd): de0/dd > 0 (the
    face recedes going down) is an overhang.
    """
    fine = np.linspace(p.top_depth_m, p.seabed_depth_m, 6001)
    grad = np.tan(np.radians(wall_slope_deg(p, fine) - 90.0))
    e = np.concatenate([[0.0], np.cumsum(0.5 * (grad[1:] + grad[:-1]) * np.diff(fine))])
    e -= np.trapezoid(e, fine) / (fine[-1] - fine[0])
    return np.interp(d, fine, e)


def steep_wall(p: WallParams = WallParams()) -> tuple[trimesh.Trimesh, dict]:
    """The steep wall mesh (NED, m) and its sidecar facts."""
    rng = np.random.default_rng(p.seed)
    n = np.linspace(p.n_min_m, p.n_max_m, int(round((p.n_max_m - p.n_min_m) / p.face_step_m)) + 1)
    d = np.linspace(
        p.top_depth_m,
        p.seabed_depth_m,
        int(round((p.seabed_depth_m - p.top_depth_m) / p.face_step_m)) + 1,
    )
    nn, dd = np.meshgrid(n, d, indexing="ij")  # (cols, rows) -> transposed below
    nn, dd = nn.T, dd.T  # (rows along depth, cols along north)
    e0 = wall_profile_east(p, d)[:, None]
    wav = p.waviness_amplitude_m * value_noise_2d(rng, n, np.zeros_like(n), p.waviness_cell_m)
    rough = fractal_noise_2d(rng, nn, dd, p.roughness_cells_m, p.roughness_amplitudes_m)
    ee = e0 + wav[None, :] + rough
    rows, cols = dd.shape
    face_v = np.stack([nn, ee, dd], axis=-1).reshape(-1, 3)
    face_f = grid_faces(rows, cols)

    def flat(edge_e: np.ndarray, depth: float, extent: float, sign: float, below: bool):
        """Grid from an edge row of the face out to ``extent`` toward sign*e, sharing the edge."""
        s = np.linspace(0.0, extent, int(round(extent / p.flat_step_m)) + 1)
        ss, nf = np.meshgrid(s, n, indexing="ij")  # (rows along s, cols along north)
        bump = fractal_noise_2d(
            rng, nf, ss, p.flat_roughness_cells_m, p.flat_roughness_amplitudes_m
        )
        ramp = _smoothstep(ss / 2.0)  # zero at the shared edge so the seam is exact
        # the shelf stays at or below its depth (rock does not stick out of the water)
        dev = ramp * (bump if below else np.abs(bump))
        return np.stack([nf, edge_e[None, :] + sign * ss, depth + dev], axis=-1), s

    shelf_grid, _ = flat(ee[0], p.top_depth_m, p.shelf_extent_m, +1.0, below=False)
    bed_grid, _ = flat(ee[-1], p.seabed_depth_m, p.seabed_extent_m, -1.0, below=True)
    base = len(face_v)
    shelf_v = shelf_grid[1:].reshape(-1, 3)
    bed_v = bed_grid[1:].reshape(-1, 3)

    def stitched(n_rows: int, first_row: np.ndarray, offset: int) -> np.ndarray:
        # grid whose row 0 is an existing face row (indices first_row) and rows 1.. new vertices
        f = grid_faces(n_rows, cols, offset=0)
        idx = np.concatenate([first_row, offset + np.arange((n_rows - 1) * cols)])
        return idx[f]

    top_row = np.arange(cols)
    bottom_row = (rows - 1) * cols + np.arange(cols)
    shelf_f = stitched(shelf_grid.shape[0], top_row, base)
    bed_f = stitched(bed_grid.shape[0], bottom_row, base + len(shelf_v))
    vertices = np.concatenate([face_v, shelf_v, bed_v])
    face_f = _orient(vertices, face_f, np.array([0.0, -1.0, 0.0]))
    shelf_f = _orient(vertices, shelf_f, -_DOWN)
    bed_f = _orient(vertices, bed_f, -_DOWN)
    faces = np.concatenate([face_f, shelf_f, bed_f])
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)

    slope = wall_slope_deg(p, d)
    over = d[slope > 90.0]
    f1, f2 = len(face_f), len(face_f) + len(shelf_f)
    knots = np.arange(p.top_depth_m, p.seabed_depth_m + 1e-9, 1.0)
    facts = {
        "name": "steep_wall",
        "mesh": "steep_wall.ply",
        "frame": "NED",
        "units": "m",
        "generator": "seasnake.world.terrain_gen.steep_wall",
        "params": json.loads(json.dumps(asdict(p))),
        "triangles": int(len(faces)),
        "vertices": int(len(vertices)),
        "bounds_m": _round(mesh.bounds.tolist()),
        "top_depth_m": p.top_depth_m,
        "seabed_depth_m": p.seabed_depth_m,
        "face": {
            "face_index_range": [0, f1],
            "grid_shape": [rows, cols],  # the first rows*cols vertices, row-major (depth, north)
            "n_range_m": [p.n_min_m, p.n_max_m],
            "depth_range_m": [p.top_depth_m, p.seabed_depth_m],
            "nominal_east_m": 0.0,
            "east_range_m": _round([ee.min(), ee.max()]),
            "outward_normal_ned": [0.0, -1.0, 0.0],
            "overhang_depth_range_m": _round([over.min(), over.max()]),
            "slope_profile_deg": _round(np.stack([knots, wall_slope_deg(p, knots)], 1).tolist()),
            "east_profile_m": _round(np.stack([knots, wall_profile_east(p, knots)], 1).tolist()),
            "roughness_rms_m": _round(float(np.sqrt(np.mean(rough**2)))),
        },
        "top_shelf": {
            "face_index_range": [f1, f2],
            "depth_m": p.top_depth_m,
            "east_extent_m": p.shelf_extent_m,
        },
        "seabed": {
            "face_index_range": [f2, int(len(faces))],
            "depth_m": p.seabed_depth_m,
            "east_extent_m": p.seabed_extent_m,
            "depth_range_m": _round([bed_v[:, 2].min(), bed_v[:, 2].max()]),
        },
    }
    return mesh, facts


# --------------------------------------------------------------------------------------------
# pipeline


@dataclass(frozen=True)
class PipelineParams:
    """Parameters of the pipeline on an uneven seabed (metres, degrees)."""

    seed: int = 20240502
    diameter_m: float = 0.5
    length_m: float = 60.0
    bend_deg: float = 25.0  # heading change, to starboard (toward +e)
    bend_radius_m: float = 15.0
    seabed_depth_m: float = 20.0
    seabed_step_m: float = 0.3
    seabed_margin_m: float = 8.0  # seabed extends this far beyond the pipe's horizontal bounds
    bump_cells_m: tuple[float, ...] = (5.0, 2.0, 1.0)
    bump_amplitudes_m: tuple[float, ...] = (0.3, 0.12, 0.05)
    profile_cell_m: float = 12.0  # long-wave rise and fall of the pipe along its length
    profile_amplitude_m: float = 0.15
    embedment_m: float = 0.05  # pipe bottom this far below the seabed where supported
    corridor_m: float = 0.6  # seabed follows the pipe within this lateral distance
    blend_m: float = 3.0  # ... and blends back to the bumps by this distance
    span_centre_m: float = 44.0  # arc length of the free span's middle
    span_half_length_m: float = 3.0  # half length of the seabed dip
    span_gap_m: float = 0.7  # seabed below the pipe bottom at the middle of the span
    span_lateral_m: float = 1.0  # dip full depth within this lateral distance, gone at 4x
    ring_segments: int = 24
    ring_step_m: float = 0.25  # centreline sampling (m of arc length)


def pipeline_centreline(p: PipelineParams, s: np.ndarray) -> np.ndarray:
    """Horizontal centreline (len(s), 2) (n, e) at arc length s (m), middle of the arc at 0.

    Straight along +n, an arc of radius R turning by the bend angle toward +e, straight again;
    the arc is centred on s = L / 2.
    """
    beta = np.radians(p.bend_deg)
    R = p.bend_radius_m
    s1 = 0.5 * p.length_m - 0.5 * R * beta  # arc start
    s2 = s1 + R * beta  # arc end
    s = np.asarray(s, float)
    # heading psi(s) (from north toward east), and position by exact integration per piece
    t = np.clip(s - s1, 0.0, R * beta)
    psi = t / R
    n = np.minimum(s, s1) + R * np.sin(psi) + np.maximum(s - s2, 0.0) * np.cos(beta)
    e = R * (1.0 - np.cos(psi)) + np.maximum(s - s2, 0.0) * np.sin(beta)
    mid_t = 0.5 * R * beta
    n_mid = s1 + R * np.sin(mid_t / R)
    e_mid = R * (1.0 - np.cos(mid_t / R))
    return np.stack([n - n_mid, e - e_mid], axis=-1)


def span_dip(p: PipelineParams, s: np.ndarray) -> np.ndarray:
    """Seabed drop (m, +down) under the pipe at arc length s: (gap + embedment) (1 - x^2)^2."""
    x = (np.asarray(s, float) - p.span_centre_m) / p.span_half_length_m
    return np.where(np.abs(x) < 1.0, (p.span_gap_m + p.embedment_m) * (1.0 - x * x) ** 2, 0.0)


def free_span_interval(p: PipelineParams) -> tuple[float, float]:
    """Arc-length interval (m) where the seabed under the pipe is below its bottom.

    The seabed under the pipe is at the pipe bottom minus the embedment plus ``span_dip``, so
    the gap is positive where (gap + emb)(1 - x^2)^2 > emb: |x| < sqrt(1 - sqrt(emb/(gap+emb))).
    """
    x = np.sqrt(1.0 - np.sqrt(p.embedment_m / (p.span_gap_m + p.embedment_m)))
    half = x * p.span_half_length_m
    return p.span_centre_m - half, p.span_centre_m + half


def _closest_on_polyline(pts: np.ndarray, line: np.ndarray, s_line: np.ndarray):
    """For points (P, 2), the distance (P,) to a polyline (K, 2) and the arc length (P,) of the
    closest point, given the polyline's vertex arc lengths s_line (K,)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    dist = np.empty(len(pts))
    s_out = np.empty(len(pts))
    for lo in range(0, len(pts), 4096):
        q = pts[lo : lo + 4096, None, :]  # (P, 1, 2)
        t = np.clip(np.einsum("pkj,kj->pk", q - a, ab) / L2, 0.0, 1.0)
        c = a + t[..., None] * ab
        d2 = np.einsum("pkj,pkj->pk", q - c, q - c)
        k = np.argmin(d2, axis=1)
        r = np.arange(len(k))
        dist[lo : lo + 4096] = np.sqrt(d2[r, k])
        s_out[lo : lo + 4096] = s_line[k] + t[r, k] * (s_line[k + 1] - s_line[k])
    return dist, s_out


def pipeline(p: PipelineParams = PipelineParams()) -> tuple[trimesh.Trimesh, dict]:
    """The pipeline mesh (seabed grid + open tube, NED, m) and its sidecar facts."""
    rng = np.random.default_rng(p.seed)
    r = 0.5 * p.diameter_m
    s = np.linspace(0.0, p.length_m, int(round(p.length_m / p.ring_step_m)) + 1)
    ne = pipeline_centreline(p, s)
    prof = p.profile_amplitude_m * value_noise_2d(rng, s, np.zeros_like(s), p.profile_cell_m)
    bottom = p.seabed_depth_m + prof  # pipe bottom depth (m)
    centre = np.column_stack([ne, bottom - r])  # (K, 3) NED

    # seabed: bumps, flattened to the pipe in a corridor, dipped under the free span
    lo = ne.min(axis=0) - p.seabed_margin_m
    hi = ne.max(axis=0) + p.seabed_margin_m
    gn = np.arange(lo[0], hi[0] + 1e-9, p.seabed_step_m)
    ge = np.arange(lo[1], hi[1] + 1e-9, p.seabed_step_m)
    nn, ee = np.meshgrid(gn, ge, indexing="ij")  # rows along n, cols along e
    bumps = p.seabed_depth_m + fractal_noise_2d(rng, nn, ee, p.bump_cells_m, p.bump_amplitudes_m)
    rho, s_near = _closest_on_polyline(np.column_stack([nn.ravel(), ee.ravel()]), ne, s)
    rho, s_near = rho.reshape(nn.shape), s_near.reshape(nn.shape)
    under = np.interp(s_near, s, bottom) - p.embedment_m
    w = 1.0 - _smoothstep((rho - p.corridor_m) / (p.blend_m - p.corridor_m))
    g = 1.0 - _smoothstep((rho - p.span_lateral_m) / (3.0 * p.span_lateral_m))
    depth = w * under + (1.0 - w) * bumps + g * span_dip(p, s_near)
    bed_v = np.stack([nn, ee, depth], axis=-1).reshape(-1, 3)
    bed_f = _orient(bed_v, grid_faces(*nn.shape), -_DOWN)

    # tube: one ring per centreline sample, vertex 0 of each ring at the lowest point
    tangent = np.gradient(centre, s, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    low = _DOWN - (tangent @ _DOWN)[:, None] * tangent
    low /= np.linalg.norm(low, axis=1, keepdims=True)
    side = np.cross(tangent, low)
    phi = 2.0 * np.pi * np.arange(p.ring_segments) / p.ring_segments
    ring = (
        np.cos(phi)[None, :, None] * low[:, None, :] + np.sin(phi)[None, :, None] * side[:, None, :]
    )
    tube_v = (centre[:, None, :] + r * ring).reshape(-1, 3)
    # rows along s, cols around the ring, closed around: wrap the last column to the first
    k, m = len(s), p.ring_segments
    i, j = np.meshgrid(np.arange(k - 1), np.arange(m), indexing="ij")
    a = i * m + j
    b = (i + 1) * m + j
    c = i * m + (j + 1) % m
    dq = (i + 1) * m + (j + 1) % m
    tube_f = np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([c, b, dq], -1).reshape(-1, 3)]
    )
    # outward: the area vector of each face must point away from its ring's centre
    tri = tube_v[tube_f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    out = tri.mean(axis=1) - centre[tube_f[:, 0] // m]
    if np.sum(np.einsum("ij,ij->i", nrm, out)) < 0:
        tube_f = tube_f[:, ::-1].copy()
    tube_f = tube_f + len(bed_v)

    vertices = np.concatenate([bed_v, tube_v])
    faces = np.concatenate([bed_f, tube_f]).astype(np.int64)
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False)

    beta = np.radians(p.bend_deg)
    arc0 = 0.5 * p.length_m - 0.5 * p.bend_radius_m * beta
    span = free_span_interval(p)
    step = 0.5  # sidecar centreline spacing (m of arc length)
    s_out = np.linspace(0.0, p.length_m, int(round(p.length_m / step)) + 1)
    c_out = np.column_stack(
        [pipeline_centreline(p, s_out), np.interp(s_out, s, bottom) - r]
    )
    facts = {
        "name": "pipeline",
        "mesh": "pipeline.ply",
        "frame": "NED",
        "units": "m",
        "generator": "seasnake.world.terrain_gen.pipeline",
        "params": json.loads(json.dumps(asdict(p))),
        "triangles": int(len(faces)),
        "vertices": int(len(vertices)),
        "bounds_m": _round(mesh.bounds.tolist()),
        "seabed_depth_m": p.seabed_depth_m,
        "pipe_diameter_m": p.diameter_m,
        "pipe_length_m": p.length_m,
        "arc_length_note": "arc length is measured along the horizontal projection",
        "centreline_arc_length_m": _round(s_out.tolist()),
        "centreline_ned_m": _round(c_out.tolist()),
        "bend": {
            "arc_length_range_m": _round([arc0, arc0 + p.bend_radius_m * beta]),
            "angle_deg": p.bend_deg,
            "radius_m": p.bend_radius_m,
            "direction": "starboard (toward +e)",
        },
        "free_span_arc_length_m": _round(list(span)),
        "free_span_max_gap_m": p.span_gap_m,
        "embedment_m": p.embedment_m,
        "pipe": {"face_index_range": [len(bed_f), int(len(faces))]},
        "seabed": {
            "face_index_range": [0, len(bed_f)],
            "depth_range_m": _round([depth.min(), depth.max()]),
        },
    }
    return mesh, facts


# --------------------------------------------------------------------------------------------
# files

GENERATORS = {"steep_wall": steep_wall, "pipeline": pipeline}


def mesh_bytes(mesh: trimesh.Trimesh) -> bytes:
    """Binary little-endian PLY of ``mesh`` (float32 vertices, int32 faces), no extras."""
    return trimesh.exchange.ply.export_ply(
        mesh, encoding="binary", vertex_normal=False, include_attributes=False
    )


def sidecar_text(facts: dict) -> str:
    """JSON of ``facts``, indented, with innermost lists of numbers on one line."""
    text = json.dumps(facts, indent=1)
    return re.sub(r"\[[^\[\]{}\"]*\]", lambda m: " ".join(m.group(0).split()), text) + "\n"


def write_examples(out_dir: str | Path) -> dict[str, Path]:
    """Write ``<name>.ply`` and ``<name>.json`` for every example terrain into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    for name, gen in GENERATORS.items():
        mesh, facts = gen()
        (out / f"{name}.ply").write_bytes(mesh_bytes(mesh))
        (out / f"{name}.json").write_text(sidecar_text(facts))
        written[name] = out / f"{name}.ply"
    return written


def default_out_dir() -> Path:
    """The bundled ``terrain/`` folder (``seasnake.paths``)."""
    from seasnake.paths import TERRAIN_DIR

    return TERRAIN_DIR


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=default_out_dir(), help="output directory")
    args = ap.parse_args(argv)
    for name, path in write_examples(args.out).items():
        print(f"{name}: {path} ({path.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
