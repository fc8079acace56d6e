"""Camera coverage of a target surface (a subset of a terrain mesh's faces), accumulated per frame.

Camera frame C (the head-camera link frame): optical axis +x, image right +y, image down +z.

Sampling scheme. Each target triangle is split into n^2 equal-area sub-triangles
(``subdivisions`` = n, by the lines parallel to its edges at 1/n steps) and one sample point is
put at each sub-triangle's centroid, carrying area/n^2. A sample is *seen* in a frame when it lies
inside the frustum, within [min_range, max_range], at incidence <= max_incidence, with a pixel
footprint <= the limit, and the first hit of the ray from the camera centre to it is not closer
than the sample (no occluder, including the rest of the terrain). Why samples rather than whole
faces: a face straddling the frustum edge then counts by the part of it that is seen, so the
covered area converges to the true one as O(h / n) for face size h, whatever the mesh; and
because samples are fixed points, the union over frames is exact at sample level (seeing half a
face in one frame and the other half in the next adds up, seeing the same half twice does not).

Cost per update: a box query of a uniform grid over the target faces' centroids (built once per
map) picks the faces that can touch the range-limited frustum, a conservative sphere test per
face against its range shell and side planes culls most of the rest, then a vectorised
range/frustum/incidence/footprint test over their samples and one ray per sample passing it
through the :class:`RayCaster` (embree when installed, otherwise trimesh's or the numpy
intersector, much slower). So the cost grows with the samples in view, not with the target
size. The seen area is accumulated per update (compensated sum), so ``coverage_fraction()`` is
O(1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from seasnake.errors import SeasnakeError
from seasnake.world.raycast import RayCaster, as_pose

# Occlusion tolerance: a first hit within this of the sample's own distance is the sample itself
# (a neighbour face across a shared edge), not an occluder. m = abs + rel * range.
OCCLUSION_TOL_ABS_M = 1e-4
OCCLUSION_TOL_REL = 1e-4
# Slack of the conservative face culls (m): covers the rounding of the per-sample tests, so a
# sample that passes them is never on a culled face (coordinates up to 1e6 m round at 1e-10 m).
CULL_SLACK_M = 1e-6


class CoverageError(SeasnakeError, ValueError):
    """Bad camera model, target selection or pose; the message names the field and value."""


@dataclass(frozen=True)
class CameraModel:
    """Head camera: pinhole model with visibility limits for useful inspection imagery.

    hfov_deg / vfov_deg: full horizontal / vertical field of view, deg (70 / 55).
    min_range_m / max_range_m: Euclidean distance window camera centre to surface, m (0.5 / 4.0;
        turbidity and lighting limit the useful range in water).
    max_incidence_deg: largest angle between the view ray and the surface normal, deg (60).
    image_width_px / image_height_px: image size, px (1920 x 1080).
    max_footprint_m_per_px: largest acceptable pixel footprint on the surface, m/px (0.005).

    Pixel footprint of a surface point at range r and incidence alpha: r / (f cos(alpha)), with
    f = min(f_x, f_y) the focal length in pixels (f_x = (W/2) / tan(hfov/2), likewise f_y): the
    length a pixel's angular pitch at the image centre spans, stretched by the tilt. It neglects
    the pinhole's smaller angular pitch off axis (cos^2 of the off-axis angle), so it errs on
    the conservative side near the image corners.
    """

    hfov_deg: float = 70.0
    vfov_deg: float = 55.0
    min_range_m: float = 0.5
    max_range_m: float = 4.0
    max_incidence_deg: float = 60.0
    image_width_px: int = 1920
    image_height_px: int = 1080
    max_footprint_m_per_px: float = 0.005

    def __post_init__(self):
        for name in ("hfov_deg", "vfov_deg"):
            v = getattr(self, name)
            if not 0 < v < 180:
                raise CoverageError(f"CameraModel.{name}: must be in (0, 180), got {v}")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise CoverageError(
                f"CameraModel: need 0 <= min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}"
            )
        if not 0 < self.max_incidence_deg <= 90:
            raise CoverageError(f"CameraModel.max_incidence_deg: must be in (0, 90], got {self.max_incidence_deg}")
        if self.image_width_px < 1 or self.image_height_px < 1:
            raise CoverageError(
                f"CameraModel: image size must be >= 1 px, got {self.image_width_px} x {self.image_height_px}"
            )
        if not self.max_footprint_m_per_px > 0:
            raise CoverageError(
                f"CameraModel.max_footprint_m_per_px: must be > 0, got {self.max_footprint_m_per_px}"
            )

    @property
    def focal_px(self) -> float:
        """min(f_x, f_y), px: the coarser pixel pitch, used for the footprint."""
        fx = 0.5 * self.image_width_px / math.tan(math.radians(self.hfov_deg) / 2)
        fy = 0.5 * self.image_height_px / math.tan(math.radians(self.vfov_deg) / 2)
        return min(fx, fy)

    def footprint_m_per_px(self, range_m, cos_incidence):
        """Pixel footprint r / (f cos(alpha)), m/px; arrays broadcast."""
        return np.asarray(range_m) / (self.focal_px * np.asarray(cos_incidence))

    def footprint_area_m2(self, distance_m: float) -> float:
        """Frustum cross-section on a plane facing the camera at distance d: 2 d tan(h/2) x 2 d tan(v/2)."""
        return (
            4.0
            * distance_m**2
            * math.tan(math.radians(self.hfov_deg) / 2)
            * math.tan(math.radians(self.vfov_deg) / 2)
        )


@dataclass(frozen=True)
class FrameCoverage:
    """What one update saw: visible_area_m2 (this frame), new_area_m2 (not seen before),
    n_visible (samples seen), n_rays (occlusion rays cast = samples passing the geometric tests)."""

    visible_area_m2: float
    new_area_m2: float
    n_visible: int
    n_rays: int


def subtriangle_centroids(n: int) -> np.ndarray:
    """(n^2, 2) barycentric (u, v) of the centroids of the n^2 equal-area sub-triangles.

    Point = A + u (B - A) + v (C - A). Upward sub-triangles (i, j), i + j <= n - 1, and
    downward ones, i + j <= n - 2.
    """
    up = [((i + 1 / 3) / n, (j + 1 / 3) / n) for i in range(n) for j in range(n - i)]
    down = [((i + 2 / 3) / n, (j + 2 / 3) / n) for i in range(n - 1) for j in range(n - 1 - i)]
    return np.array(up + down, dtype=float)


@dataclass(frozen=True)
class SphereGrid:
    """Uniform grid over N spheres (face centroids and bounding radii) for box queries.

    Each sphere of radius <= ``cell_m`` is filed under the cell of its centre; the few larger
    ones (``big``) are returned by every query. Cells are keyed by one int64 (x-major,
    z-minor) and the spheres sorted by key, so a box query is two binary searches per (x, y)
    column of cells in the box plus a gather: O(columns log N + returned), no per-cell storage.

    origin_m (3,): grid corner, m. cell_m: cell edge, m. dims (3,): cells per axis.
    keys (M,): sorted cell keys of the gridded spheres; items (M,): their indices.
    big (B,): indices of the spheres larger than a cell. pad_m: largest gridded radius, m.
    """

    origin_m: np.ndarray
    cell_m: float
    dims: np.ndarray
    keys: np.ndarray
    items: np.ndarray
    big: np.ndarray
    pad_m: float

    @classmethod
    def build(cls, centre_m: np.ndarray, radius_m: np.ndarray, cell_m: float) -> SphereGrid:
        """centre_m (N, 3), radius_m (N,), m; ``cell_m`` > 0 (enlarged if the grid would need
        more than 2^60 cells, so keys fit an int64)."""
        big = radius_m > cell_m
        idx = np.flatnonzero(~big)
        lo = centre_m[idx].min(axis=0) if len(idx) else np.zeros(3)
        hi = centre_m[idx].max(axis=0) if len(idx) else np.zeros(3)
        cell_m = max(float(cell_m), float(np.max(hi - lo)) / 2.0**20)
        dims = np.floor((hi - lo) / cell_m).astype(np.int64) + 1
        ijk = np.floor((centre_m[idx] - lo) / cell_m).astype(np.int64)
        key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
        order = np.argsort(key, kind="stable")
        return cls(
            origin_m=lo, cell_m=cell_m, dims=dims, keys=key[order], items=idx[order].astype(np.int64),
            big=np.flatnonzero(big).astype(np.int64), pad_m=float(radius_m[idx].max()) if len(idx) else 0.0,
        )

    def query(self, lo_m: np.ndarray, hi_m: np.ndarray) -> np.ndarray:
        """Sorted indices of a superset of the spheres that intersect the box [lo_m, hi_m] (3,)."""
        # floor((p - origin) / cell) is monotone in p, so a centre within pad of the box falls
        # in a cell between a and b
        a = np.floor((np.asarray(lo_m) - self.pad_m - self.origin_m) / self.cell_m)
        b = np.floor((np.asarray(hi_m) + self.pad_m - self.origin_m) / self.cell_m)
        a = np.maximum(a, 0).astype(np.int64)
        b = np.minimum(b, self.dims - 1).astype(np.int64)
        if np.any(a > b):
            return self.big
        ix = np.arange(a[0], b[0] + 1)
        iy = np.arange(a[1], b[1] + 1)
        column = ((ix[:, None] * self.dims[1] + iy[None, :]) * self.dims[2]).ravel()
        start = np.searchsorted(self.keys, column + a[2], side="left")
        n = np.searchsorted(self.keys, column + b[2], side="right") - start
        total = int(n.sum())
        # concatenated ranges [start_k, start_k + n_k): position within the output minus the
        # range's offset in the output, plus its start
        pos = np.arange(total) + np.repeat(start - (np.cumsum(n) - n), n)
        found = self.items[pos]
        if len(self.big):
            found = np.concatenate([found, self.big])
        return np.sort(found)


class CoverageMap:
    """Accumulated camera coverage of a target surface.

    Args:
        mesh: terrain mesh, NED m (the whole mesh occludes; only the targets are counted).
        target_faces: (F_t,) indices into ``mesh.faces`` of the surface to inspect; None = all.
        camera: the camera model.
        caster: a RayCaster of ``mesh`` to share (built here when None).
        subdivisions: n, giving n^2 samples per target face (default 2: 4 samples).
        two_sided: count faces seen from either side (default True: uploaded open meshes often
            have inconsistent winding); False counts only faces whose normal faces the camera.
        index: cull with a :class:`SphereGrid` over the target faces (default True); False tests
            every target face each update (same results, cost O(F_t); kept for comparison).

    Per-face arrays over the targets (for a heat map): ``seen_fraction()`` (F_t,) in [0, 1],
    ``view_count`` (F_t,) frames in which any part of the face was seen, ``best_footprint_m``
    (F_t,) smallest pixel footprint it was seen with (inf if never). ``face_values`` maps any of
    them onto all mesh faces.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        target_faces: np.ndarray | None = None,
        camera: CameraModel = CameraModel(),
        caster: RayCaster | None = None,
        subdivisions: int = 2,
        two_sided: bool = True,
        index: bool = True,
    ):
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise CoverageError("mesh: expected a non-empty trimesh.Trimesh")
        n_faces = len(mesh.faces)
        if target_faces is None:
            tf = np.arange(n_faces)
        else:
            tf = np.asarray(target_faces)
            if tf.ndim != 1 or tf.size == 0 or not np.issubdtype(tf.dtype, np.integer):
                raise CoverageError(f"target_faces: expected a non-empty 1-D integer array, got {tf.dtype} {tf.shape}")
            if tf.min() < 0 or tf.max() >= n_faces:
                raise CoverageError(
                    f"target_faces: indices must be in [0, {n_faces}), got [{tf.min()}, {tf.max()}]"
                )
            if len(np.unique(tf)) != len(tf):
                raise CoverageError(f"target_faces: {len(tf) - len(np.unique(tf))} duplicate indices")
        if not (isinstance(subdivisions, int) and subdivisions >= 1):
            raise CoverageError(f"subdivisions: must be an int >= 1, got {subdivisions}")
        if caster is None:
            caster = RayCaster(mesh)
        elif caster.mesh is not mesh:
            raise CoverageError("caster: was built for a different mesh")
        self.mesh = mesh
        self.camera = camera
        self.caster = caster
        self.two_sided = bool(two_sided)
        self.target_faces = tf.astype(np.int64)
        self.subdivisions = subdivisions
        tri = np.asarray(mesh.vertices, dtype=float)[np.asarray(mesh.faces)[self.target_faces]]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        dbl = np.linalg.norm(cross, axis=1)
        if np.any(dbl == 0):
            raise CoverageError(f"target_faces: {int(np.sum(dbl == 0))} faces have zero area")
        self.face_area_m2 = 0.5 * dbl
        self._normal = cross / dbl[:, None]
        uv = subtriangle_centroids(subdivisions)
        # samples (F_t, S, 3): A + u (B - A) + v (C - A)
        self.samples_W = (
            tri[:, None, 0]
            + uv[None, :, 0:1] * (tri[:, None, 1] - tri[:, None, 0])
            + uv[None, :, 1:2] * (tri[:, None, 2] - tri[:, None, 0])
        )
        self._centroid = tri.mean(axis=1)
        self._radius = np.linalg.norm(tri - self._centroid[:, None], axis=2).max(axis=1)
        self._sample_area_m2 = self.face_area_m2 / self.samples_per_face
        self.target_area_m2 = float(self.face_area_m2.sum())
        # Cell: an eighth of the range (a query then spans ~8^3 cells, ~100 binary searches),
        # or larger where the faces are (1 % of them at most outside the grid).
        self.grid = (
            SphereGrid.build(self._centroid, self._radius, max(camera.max_range_m / 8, float(np.quantile(self._radius, 0.99))))
            if index
            else None
        )
        th = math.tan(math.radians(camera.hfov_deg) / 2)
        tv = math.tan(math.radians(camera.vfov_deg) / 2)
        # Inward unit normals of the frustum's four side planes through the centre, camera frame.
        planes = np.array([[th, -1.0, 0.0], [th, 1.0, 0.0], [tv, 0.0, -1.0], [tv, 0.0, 1.0]])
        self._side_normals_C = planes / np.linalg.norm(planes, axis=1, keepdims=True)
        # Far corners of the frustum pyramid cut at x = max range (it holds every point within
        # the range that passes the frustum test, since x <= r), camera frame.
        self._far_corners_C = camera.max_range_m * np.array(
            [[1.0, sy * th, sz * tv] for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)]
        )
        self.reset()

    @property
    def samples_per_face(self) -> int:
        return self.subdivisions**2

    def reset(self) -> None:
        """Forget everything seen."""
        n, s = len(self.target_faces), self.samples_per_face
        self.seen_samples = np.zeros((n, s), dtype=bool)
        self.view_count = np.zeros(n, dtype=np.int64)
        self.best_footprint_m = np.full(n, np.inf)
        self._seen_m2 = 0.0  # running seen area and its Neumaier compensation, m^2
        self._seen_comp_m2 = 0.0

    # ------------------------------------------------------------------ queries

    def visible(self, X_WC) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Samples seen from camera pose X_WC (4x4, (R, p) or SE3), without accumulating.

        Returns (faces (M,) target-local face index, sample (M,) index within the face,
        footprint (M,) m/px) of the M visible samples, ordered by face, then sample.
        """
        f, s, fp, _ = self._visible(X_WC)
        return f, s, fp

    def _visible(self, X_WC):
        R, o = as_pose(X_WC)
        cam = self.camera
        faces = self._near_faces(R, o)
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), 0)
        if len(faces) == 0:
            return empty
        th = math.tan(math.radians(cam.hfov_deg) / 2)
        tv = math.tan(math.radians(cam.vfov_deg) / 2)
        s = self.samples_per_face
        c = (self.samples_W[faces] - o).reshape(-1, 3)  # (N, 3) camera centre -> sample, NED
        fidx = np.repeat(faces, s)
        sidx = np.tile(np.arange(s), len(faces))
        cam_xyz = c @ R  # in the camera frame
        x = cam_xyz[:, 0]
        r = np.linalg.norm(c, axis=1)
        ok = (x > 0) & (np.abs(cam_xyz[:, 1]) <= x * th) & (np.abs(cam_xyz[:, 2]) <= x * tv)
        ok &= (r >= cam.min_range_m) & (r <= cam.max_range_m)
        cos_inc = -np.einsum("ij,ij->i", c, self._normal[fidx]) / np.where(r > 0, r, 1.0)
        if self.two_sided:
            cos_inc = np.abs(cos_inc)
        ok &= cos_inc >= max(math.cos(math.radians(cam.max_incidence_deg)), 1e-12)
        fp = cam.footprint_m_per_px(r, np.where(cos_inc > 0, cos_inc, 1.0))
        ok &= fp <= cam.max_footprint_m_per_px
        keep = np.flatnonzero(ok)
        if len(keep) == 0:
            return empty
        d = c[keep] / r[keep, None]
        hits = self.caster.first_hits(o, d, cam.max_range_m * (1 + 1e-9) + OCCLUSION_TOL_ABS_M)
        own = self.target_faces[fidx[keep]]
        tol = OCCLUSION_TOL_ABS_M + OCCLUSION_TOL_REL * r[keep]
        clear = (hits.face == own) | (hits.distance >= r[keep] - tol)
        n_rays = len(keep)
        keep = keep[clear]
        return fidx[keep], sidx[keep], fp[keep], n_rays

    def _near_faces(self, R: np.ndarray, o: np.ndarray) -> np.ndarray:
        """Sorted target-local indices of a superset of the faces with a sample that can pass
        the per-sample range and frustum tests from camera (R, o) (R: camera axes as columns)."""
        if self.grid is None:
            faces = np.arange(len(self.target_faces))
        else:
            corners = o + self._far_corners_C @ R.T
            reach = self.camera.max_range_m + CULL_SLACK_M
            lo = np.maximum(np.minimum(corners.min(axis=0), o), o - reach) - CULL_SLACK_M
            hi = np.minimum(np.maximum(corners.max(axis=0), o), o + reach) + CULL_SLACK_M
            faces = self.grid.query(lo, hi)
            if len(faces) == 0:
                return faces
        # A face's samples lie within its bounding sphere: cull the spheres wholly outside the
        # range shell or behind one of the frustum's side planes.
        cc = self._centroid[faces] - o
        rad = self._radius[faces] + CULL_SLACK_M
        dc = np.linalg.norm(cc, axis=1)
        ok = (dc - rad <= self.camera.max_range_m) & (dc + rad >= self.camera.min_range_m)
        ok &= ((cc @ (R @ self._side_normals_C.T)) >= -rad[:, None]).all(axis=1)
        return faces[ok]

    def update(self, X_WC) -> FrameCoverage:
        """Add one camera frame at pose X_WC (camera axes in NED as columns; 4x4, (R, p), SE3)."""
        f, s, fp, n_rays = self._visible(X_WC)
        w = self._sample_area_m2
        new = ~self.seen_samples[f, s]
        self.seen_samples[f, s] = True
        faces_seen = f[np.flatnonzero(np.diff(f, prepend=-1))]  # f is sorted: its distinct values
        self.view_count[faces_seen] += 1
        np.minimum.at(self.best_footprint_m, f, fp)
        new_m2 = float(w[f[new]].sum())
        # Neumaier's compensated sum: the running area stays within rounding of the sum over
        # all seen samples however many frames are added
        t = self._seen_m2 + new_m2
        if abs(self._seen_m2) >= abs(new_m2):
            self._seen_comp_m2 += (self._seen_m2 - t) + new_m2
        else:
            self._seen_comp_m2 += (new_m2 - t) + self._seen_m2
        self._seen_m2 = t
        return FrameCoverage(float(w[f].sum()), new_m2, len(f), int(n_rays))

    def seen_fraction(self) -> np.ndarray:
        """(F_t,) fraction of each target face's area seen so far."""
        return self.seen_samples.mean(axis=1)

    def seen_area_m2(self) -> float:
        """m^2 seen so far: the running sum of the samples' areas, O(1) (equal to
        ``face_area_m2 @ seen_fraction()`` to rounding, ~1e-16 relative)."""
        return self._seen_m2 + self._seen_comp_m2

    def coverage_fraction(self) -> float:
        """Seen area / target area, in [0, 1]; O(1)."""
        return self.seen_area_m2() / self.target_area_m2

    def face_values(self, values: np.ndarray | None = None, fill: float = np.nan) -> np.ndarray:
        """(F,) array over all mesh faces: ``values`` (default seen_fraction()) on the targets,
        ``fill`` elsewhere; for colouring a heat map."""
        v = self.seen_fraction() if values is None else np.asarray(values, dtype=float)
        if v.shape != self.target_faces.shape:
            raise CoverageError(f"values: expected shape {self.target_faces.shape}, got {v.shape}")
        out = np.full(len(self.mesh.faces), fill, dtype=float)
        out[self.target_faces] = v
        return out


# ---------------------------------------------------------------------------- test and bench meshes


def grid_wall(width_m: float, height_m: float, nx: int, nz: int, x_m: float = 0.0) -> trimesh.Trimesh:
    """A flat wall in the plane x = x_m (facing -x, north), y in [-w/2, w/2], z in [-h/2, h/2],
    as nx x nz quads split into 2 nx nz triangles; NED m."""
    y = np.linspace(-width_m / 2, width_m / 2, nx + 1)
    z = np.linspace(-height_m / 2, height_m / 2, nz + 1)
    Y, Z = np.meshgrid(y, z, indexing="ij")
    verts = np.column_stack([np.full(Y.size, x_m), Y.ravel(), Z.ravel()])
    idx = np.arange(Y.size).reshape(nx + 1, nz + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return trimesh.Trimesh(verts, faces, process=False)
