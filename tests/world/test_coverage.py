"""Ray casting engines and camera coverage against analytic footprints."""

from __future__ import annotations

import dataclasses
import importlib.util
import math

import numpy as np
import pytest
import trimesh

from seasnake.world.coverage import (
    OCCLUSION_TOL_ABS_M,
    OCCLUSION_TOL_REL,
    CameraModel,
    CoverageError,
    CoverageMap,
    SphereGrid,
    grid_wall,
    subtriangle_centroids,
)
from seasnake.world.raycast import RayCaster, RayCastError, as_pose, available_engines

HAS_EMBREE = importlib.util.find_spec("embreex") is not None
HAS_RTREE = importlib.util.find_spec("rtree") is not None

CAM = CameraModel()  # 70 x 55 deg, 0.5-4 m, 60 deg, 1920 x 1080, 5 mm/px


def yaw(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose(R=np.eye(3), p=(0.0, 0.0, 0.0)) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, p
    return X


# ----------------------------------------------------------------------------- ray casting


def _scene() -> trimesh.Trimesh:
    """A box, a sphere and a tilted plate, so rays hit different faces at different depths."""
    box = trimesh.creation.box(extents=[1.0, 2.0, 0.5])
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.7).apply_translation([2.5, 0.3, -0.2])
    plate = trimesh.creation.box(extents=[3.0, 3.0, 0.02])
    plate.apply_transform(trimesh.transformations.rotation_matrix(0.4, [1, 1, 0]))
    plate.apply_translation([0.5, -2.5, 0.5])
    return trimesh.util.concatenate([box, ball, plate])


def _rays(mesh: trimesh.Trimesh, n: int = 3000):
    """Rays from a sphere of radius 6: two thirds aimed at random surface points (they hit
    something), one third at random points of the scene's box (many miss)."""
    g = np.random.default_rng(0)
    o = g.standard_normal((n, 3))
    o = 6.0 * o / np.linalg.norm(o, axis=1, keepdims=True)
    k = 2 * n // 3
    on_surface, _ = trimesh.sample.sample_surface(mesh, k, seed=1)
    target = np.vstack([on_surface, g.uniform([-1.0, -3.5, -1.0], [3.5, 1.5, 1.5], (n - k, 3))])
    return o, target - o


def _compare(a, b):
    np.testing.assert_array_equal(a.face, b.face)
    hit = a.face >= 0
    assert hit.mean() > 0.3  # the comparison is not vacuous
    np.testing.assert_allclose(a.distance[hit], b.distance[hit], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.point[hit], b.point[hit], rtol=0, atol=1e-9)
    assert np.isinf(a.distance[~hit]).all() and np.isinf(b.distance[~hit]).all()


@pytest.mark.skipif(not HAS_EMBREE, reason="embreex is not installed: the embree engine cannot run here")
def test_embree_and_numpy_engines_agree():
    mesh = _scene()
    o, d = _rays(mesh)
    em = RayCaster(mesh, engine="embree")
    npy = RayCaster(mesh, engine="numpy")
    assert em.engine == "embree" and npy.engine == "numpy"
    for max_range in (np.inf, 6.0):
        _compare(em.first_hits(o, d, max_range), npy.first_hits(o, d, max_range))


@pytest.mark.skipif(not HAS_EMBREE, reason="embreex is not installed: the embree engine cannot run here")
@pytest.mark.skipif(not HAS_RTREE, reason="rtree is not installed: trimesh's ray_triangle engine needs it")
def test_embree_and_trimesh_triangle_engines_agree():
    mesh = _scene()
    o, d = _rays(mesh, 500)
    _compare(RayCaster(mesh, engine="embree").first_hits(o, d), RayCaster(mesh, engine="triangle").first_hits(o, d))


@pytest.mark.parametrize("engine", available_engines())
def test_first_hit_on_box_is_analytic(engine):
    """Rays along +x from x = -5 at a unit cube at the origin hit its x = -0.5 face at 4.5 m;
    rays beyond max_range or missing report inf / -1 / NaN."""
    caster = RayCaster(trimesh.creation.box(extents=[1.0, 1.0, 1.0]), engine=engine)
    o = np.array([[-5.0, 0.1, -0.2], [-5.0, 0.3, 0.4], [-5.0, 2.0, 0.0]])
    h = caster.first_hits(o, np.tile([2.0, 0.0, 0.0], (3, 1)))  # not unit: normalised inside
    np.testing.assert_allclose(h.distance[:2], 4.5, atol=1e-12)
    np.testing.assert_allclose(h.point[:2, 0], -0.5, atol=1e-12)
    assert (h.face[:2] >= 0).all() and h.face[2] == -1 and np.isinf(h.distance[2]) and np.isnan(h.point[2]).all()
    short = caster.first_hits(o[:1], np.array([[1.0, 0.0, 0.0]]), max_range=4.0)
    assert short.face[0] == -1 and np.isinf(short.distance[0])


def test_raycaster_rejects_bad_input():
    caster = RayCaster(trimesh.creation.box(), engine="numpy")
    with pytest.raises(RayCastError, match="zero length"):
        caster.first_hits(np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(RayCastError, match="engine"):
        RayCaster(trimesh.creation.box(), engine="optix")


# ----------------------------------------------------------------------------- sampling


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_subtriangle_centroids_partition_the_triangle(n):
    """n^2 distinct points inside the triangle whose mean is the centroid (equal-area parts)."""
    uv = subtriangle_centroids(n)
    assert uv.shape == (n * n, 2)
    assert (uv > 0).all() and (uv.sum(axis=1) < 1).all()
    assert len(np.unique(np.round(uv, 12), axis=0)) == n * n
    np.testing.assert_allclose(uv.mean(axis=0), [1 / 3, 1 / 3], atol=1e-12)


# ----------------------------------------------------------------------------- coverage


def fine_wall(d: float, width: float = 4.0, height: float = 3.0, h: float = 0.05) -> trimesh.Trimesh:
    return grid_wall(width, height, round(width / h), round(height / h), x_m=d)


def test_head_on_wall_covers_the_analytic_footprint():
    """Wall 2 m ahead, seen head-on: covered area = 2 d tan(hfov/2) x 2 d tan(vfov/2) to 1 %.

    Accuracy: h = 0.05 m faces, n^2 = 16 samples each. Projected on either wall axis, the sample
    counts of a grid quad deviate from the area fraction by at most 1 / (3 n) of a cell
    (their discrepancy), so a straight frustum edge miscounts at most a strip h / (3 n) = 4.2 mm
    wide: <= 4.2 mm x 9.8 m perimeter = 0.041 m^2 = 0.7 % of 5.83 m^2. Range (corner 2.65 m),
    incidence (corner 41 deg) and footprint (corner 3.4 mm/px) are all within the limits.
    """
    d = 2.0
    cov = CoverageMap(fine_wall(d), camera=CAM, subdivisions=4)
    frame = cov.update(pose())
    expected = 2 * d * math.tan(math.radians(35.0)) * 2 * d * math.tan(math.radians(27.5))
    assert expected == pytest.approx(CAM.footprint_area_m2(d))
    assert cov.seen_area_m2() == pytest.approx(expected, rel=0.01)
    assert frame.visible_area_m2 == pytest.approx(cov.seen_area_m2())
    assert cov.coverage_fraction() == pytest.approx(expected / 12.0, rel=0.01)
    seen = cov.seen_fraction() > 0
    assert np.all(np.abs(cov.samples_W[seen, :, 1]).min(axis=1) <= d * math.tan(math.radians(35.0)))
    # Heat-map arrays: seen faces were seen once, with footprints d / (f cos^2) in range.
    assert set(np.unique(cov.view_count)) == {0, 1}
    fp = cov.best_footprint_m[seen]
    assert fp.min() == pytest.approx(d / CAM.focal_px, rel=1e-3) and fp.max() < CAM.max_footprint_m_per_px


def test_heat_map_values_over_the_whole_mesh():
    wall = fine_wall(2.0, h=0.1)
    box = trimesh.creation.box(extents=[0.2, 0.2, 0.2]).apply_translation([5.0, 0.0, 0.0])
    mesh = trimesh.util.concatenate([wall, box])
    targets = np.arange(len(wall.faces))
    cov = CoverageMap(mesh, targets, CAM)
    cov.update(pose())
    v = cov.face_values()
    assert v.shape == (len(mesh.faces),)
    assert np.isnan(v[len(wall.faces) :]).all()
    np.testing.assert_array_equal(v[targets], cov.seen_fraction())


@pytest.mark.parametrize("engine", available_engines())
def test_engines_give_the_same_coverage(engine):
    """The coverage does not depend on the ray engine (small scene, so numpy stays fast)."""
    wall = grid_wall(4.0, 3.0, 16, 12, x_m=2.0)
    box = trimesh.creation.box(extents=[0.3, 0.3, 0.3]).apply_translation([1.2, 0.2, 0.1])
    mesh = trimesh.util.concatenate([wall, box])
    targets = np.arange(len(wall.faces))
    ref = CoverageMap(mesh, targets, CAM, caster=RayCaster(mesh, engine=available_engines()[0]))
    cov = CoverageMap(mesh, targets, CAM, caster=RayCaster(mesh, engine=engine))
    for X in (pose(), pose(yaw(0.2), (0.0, -0.5, 0.2))):
        ref.update(X)
        cov.update(X)
    np.testing.assert_array_equal(cov.seen_samples, ref.seen_samples)
    assert 0 < cov.coverage_fraction() < 1


def test_coverage_works_without_embree(monkeypatch):
    """With embreex (and rtree) unimportable, the default engine is numpy and the head-on
    footprint still comes out (0.2 m faces, 36 samples: bound h / (3 n) x perimeter = 1.9 %)."""
    import sys

    monkeypatch.setitem(sys.modules, "embreex", None)
    monkeypatch.setitem(sys.modules, "rtree", None)
    assert available_engines() == ("numpy",)
    with pytest.raises(RayCastError, match="not importable"):
        RayCaster(trimesh.creation.box(), engine="embree")
    cov = CoverageMap(fine_wall(2.0, h=0.2), camera=CAM, subdivisions=6)
    assert cov.caster.engine == "numpy"
    cov.update(pose())
    assert cov.seen_area_m2() == pytest.approx(CAM.footprint_area_m2(2.0), rel=0.02)


def test_faces_behind_the_camera_do_not_count():
    """Walls 2 m ahead and 2 m behind: only the one ahead is covered; turned around, only the other."""
    front, back = fine_wall(2.0, h=0.1), fine_wall(-2.0, h=0.1)
    mesh = trimesh.util.concatenate([front, back])
    nf = len(front.faces)
    cov = CoverageMap(mesh, camera=CAM)
    cov.update(pose())
    frac = cov.seen_fraction()
    assert frac[:nf].sum() > 0 and frac[nf:].sum() == 0
    cov.reset()
    cov.update(pose(yaw(math.pi)))
    frac = cov.seen_fraction()
    assert frac[:nf].sum() == 0 and frac[nf:].sum() > 0
    # A wall behind only: nothing at all.
    only_back = CoverageMap(back, camera=CAM)
    only_back.update(pose())
    assert only_back.coverage_fraction() == 0.0


def test_occluder_shadow_is_not_counted():
    """A 0.4 m cube centred 1.25 m ahead, wall at 2.5 m: the lost area is the cube's near face
    (x = 1.05 m) projected from the camera centre onto the wall, (0.4 * 2.5 / 1.05)^2."""
    d = 2.5
    wall = fine_wall(d, width=5.0, height=4.0)
    cube = trimesh.creation.box(extents=[0.4, 0.4, 0.4]).apply_translation([1.25, 0.0, 0.0])
    mesh = trimesh.util.concatenate([wall, cube])
    targets = np.arange(len(wall.faces))
    free = CoverageMap(wall, camera=CAM, subdivisions=3)
    blocked = CoverageMap(mesh, targets, CAM, subdivisions=3)
    free.update(pose())
    blocked.update(pose())
    shadow = (0.4 * d / 1.05) ** 2
    lost = free.seen_area_m2() - blocked.seen_area_m2()
    assert lost == pytest.approx(shadow, rel=0.03)
    # The faces in the shadow's core are not seen at all, those well outside it fully.
    c = blocked.samples_W.mean(axis=1)
    core = (np.abs(c[:, 1]) < 0.4) & (np.abs(c[:, 2]) < 0.4)
    ring = (np.abs(c[:, 1]) > 0.6) & (np.abs(c[:, 1]) < 1.0) & (np.abs(c[:, 2]) < 0.8)
    assert blocked.seen_fraction()[core].max() == 0.0
    assert blocked.seen_fraction()[ring].min() == 1.0


def test_wall_beyond_max_range_is_not_covered():
    cov = CoverageMap(fine_wall(4.5, h=0.1), camera=CAM)  # max range 4 m
    frame = cov.update(pose())
    assert cov.coverage_fraction() == 0.0 and frame.n_rays == 0


def test_range_limits_cut_a_disc():
    """Head-on at d: points within max range r form the disc of radius sqrt(r^2 - d^2); the min
    range removes the disc of radius sqrt(r_min^2 - d^2). Other limits relaxed."""
    d = 2.0
    loose = dict(max_incidence_deg=89.0, max_footprint_m_per_px=1.0)
    cov = CoverageMap(fine_wall(d), camera=CameraModel(max_range_m=2.2, **loose), subdivisions=3)
    cov.update(pose())
    disc = math.pi * (2.2**2 - d**2)  # radius 0.92 m < the 1.04 m half-height: inside the frustum
    assert cov.seen_area_m2() == pytest.approx(disc, rel=0.01)
    ring = CoverageMap(fine_wall(d), camera=CameraModel(min_range_m=2.2, max_range_m=10.0, **loose), subdivisions=3)
    ring.update(pose())
    assert ring.seen_area_m2() == pytest.approx(CAM.footprint_area_m2(d) - disc, rel=0.01)


def test_incidence_limit_cuts_a_disc_and_grazing_walls_count_nothing():
    """Head-on at d, incidence equals the off-axis angle: alpha <= 20 deg is the disc of radius
    d tan 20 deg. A wall whose normal is 75 deg off the optical axis, with a +-35 deg field of
    view, is seen at >= 40 deg incidence everywhere: nothing counts with a 30 deg limit."""
    d = 2.0
    cam = CameraModel(max_incidence_deg=20.0, max_footprint_m_per_px=1.0)
    cov = CoverageMap(fine_wall(d), camera=cam, subdivisions=3)
    cov.update(pose())
    assert cov.seen_area_m2() == pytest.approx(math.pi * (d * math.tan(math.radians(20.0))) ** 2, rel=0.01)
    wall = fine_wall(2.0, width=20.0, height=4.0, h=0.1)
    grazing = CoverageMap(wall, camera=CameraModel(max_incidence_deg=30.0, max_footprint_m_per_px=1.0))
    grazing.update(pose(yaw(math.radians(75.0))))
    assert grazing.coverage_fraction() == 0.0
    relaxed = CoverageMap(wall, camera=CameraModel(max_incidence_deg=85.0, max_footprint_m_per_px=1.0))
    relaxed.update(pose(yaw(math.radians(75.0))))
    assert relaxed.coverage_fraction() > 0.0


def test_footprint_limit_cuts_a_disc():
    """Head-on at d: footprint r / (f cos alpha) = r^2 / (f d) <= F keeps r^2 <= F f d, the disc of
    radius^2 = F f d - d^2 on the wall."""
    d = 2.0
    F = 4.81 / (CAM.focal_px * d)  # disc radius 0.9 m
    cov = CoverageMap(fine_wall(d), camera=CameraModel(max_footprint_m_per_px=F), subdivisions=3)
    cov.update(pose())
    assert cov.seen_area_m2() == pytest.approx(math.pi * (F * CAM.focal_px * d - d**2), rel=0.01)


def test_accumulation_over_frames_is_a_union():
    """Two frames 3 m apart along the wall (footprint 2.8 m wide) add up; a frame shifted by half
    a footprint adds half a footprint; repeating a frame adds nothing."""
    d = 2.0
    wall = fine_wall(d, width=10.0, height=3.0, h=0.1)
    w = 2 * d * math.tan(math.radians(35.0))

    def seen(*ys):
        cov = CoverageMap(wall, camera=CAM, subdivisions=3)
        frames = [cov.update(pose(p=(0.0, y, 0.0))) for y in ys]
        return cov.seen_area_m2(), frames

    one, _ = seen(-1.5)
    two, frames = seen(-1.5, 1.5)
    assert two == pytest.approx(2 * one, rel=1e-3)
    assert frames[1].new_area_m2 == pytest.approx(frames[1].visible_area_m2)
    half, frames = seen(0.0, w / 2)
    assert half == pytest.approx(1.5 * one, rel=0.01)
    assert frames[1].new_area_m2 == pytest.approx(0.5 * frames[1].visible_area_m2, rel=0.02)
    again, frames = seen(0.0, 0.0)
    assert again == pytest.approx(seen(0.0)[0]) and frames[1].new_area_m2 == 0.0
    cov = CoverageMap(wall, camera=CAM)
    cov.update(pose(p=(0.0, -1.5, 0.0)))
    cov.update(pose(p=(0.0, 1.5, 0.0)))
    assert cov.view_count.max() == 1


def test_one_sided_ignores_back_faces():
    """grid_wall faces have normals along +x or -x depending on winding; the camera at the
    origin sees the wall's side whose normal points to -x only when two_sided is False."""
    wall = fine_wall(2.0, h=0.1)
    n = wall.face_normals[:, 0]
    facing = n < 0  # normal toward the camera
    assert facing.all() or (~facing).all()
    one = CoverageMap(wall, camera=CAM, two_sided=False)
    one.update(pose())
    both = CoverageMap(wall, camera=CAM, two_sided=True)
    both.update(pose())
    assert both.coverage_fraction() > 0
    assert (one.coverage_fraction() > 0) == bool(facing.all())


def test_bad_arguments_name_the_field():
    wall = fine_wall(2.0, h=0.5)
    with pytest.raises(CoverageError, match="target_faces"):
        CoverageMap(wall, np.array([0, 10_000]))
    with pytest.raises(CoverageError, match="duplicate"):
        CoverageMap(wall, np.array([1, 1]))
    with pytest.raises(CoverageError, match="hfov_deg"):
        CameraModel(hfov_deg=200.0)
    with pytest.raises(CoverageError, match="caster"):
        CoverageMap(wall, caster=RayCaster(fine_wall(3.0, h=0.5)))
    with pytest.raises(RayCastError, match="orthonormal"):
        CoverageMap(wall).update(np.diag([2.0, 1.0, 1.0, 1.0]))


# ----------------------------------------------------------------------------- spatial index


class ReferenceCoverage:
    """The brute-force coverage map before the spatial index (d437b36), kept verbatim as the
    second algorithm: every target face culled by a numpy test each update, the seen area a
    mean over all samples each call."""

    def __init__(self, mesh, target_faces, camera, caster, subdivisions=2, two_sided=True):
        self.camera, self.caster, self.two_sided = camera, caster, two_sided
        self.target_faces = np.asarray(target_faces, np.int64)
        tri = np.asarray(mesh.vertices, dtype=float)[np.asarray(mesh.faces)[self.target_faces]]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        dbl = np.linalg.norm(cross, axis=1)
        self.face_area_m2 = 0.5 * dbl
        self._normal = cross / dbl[:, None]
        uv = subtriangle_centroids(subdivisions)
        self.samples_per_face = subdivisions**2
        self.samples_W = (
            tri[:, None, 0]
            + uv[None, :, 0:1] * (tri[:, None, 1] - tri[:, None, 0])
            + uv[None, :, 1:2] * (tri[:, None, 2] - tri[:, None, 0])
        )
        self._centroid = tri.mean(axis=1)
        self._radius = np.linalg.norm(tri - self._centroid[:, None], axis=2).max(axis=1)
        n, s = len(self.target_faces), self.samples_per_face
        self.seen_samples = np.zeros((n, s), dtype=bool)
        self.view_count = np.zeros(n, dtype=np.int64)
        self.best_footprint_m = np.full(n, np.inf)

    def _visible(self, X_WC):
        R, o = as_pose(X_WC)
        cam = self.camera
        cc = self._centroid - o
        dc = np.linalg.norm(cc, axis=1)
        near = (dc - self._radius <= cam.max_range_m) & (dc + self._radius >= cam.min_range_m)
        th = math.tan(math.radians(cam.hfov_deg) / 2)
        tv = math.tan(math.radians(cam.vfov_deg) / 2)
        half_diag = math.atan(math.hypot(th, tv))
        dcs = np.maximum(dc, 1e-12)
        ang = np.arccos(np.clip(cc @ R[:, 0] / dcs, -1.0, 1.0))
        near &= ang <= half_diag + np.arcsin(np.clip(self._radius / dcs, 0.0, 1.0))
        faces = np.flatnonzero(near)
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), 0)
        if len(faces) == 0:
            return empty
        s = self.samples_per_face
        c = (self.samples_W[faces] - o).reshape(-1, 3)
        fidx = np.repeat(faces, s)
        sidx = np.tile(np.arange(s), len(faces))
        cam_xyz = c @ R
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

    def update(self, X_WC):
        f, s, fp, n_rays = self._visible(X_WC)
        w = self.face_area_m2 / self.samples_per_face
        new = ~self.seen_samples[f, s]
        self.seen_samples[f, s] = True
        faces_seen = np.unique(f)
        self.view_count[faces_seen] += 1
        np.minimum.at(self.best_footprint_m, f, fp)
        return (float(w[f].sum()), float(w[f[new]].sum()), len(f), int(n_rays))

    def seen_fraction(self):
        return self.seen_samples.mean(axis=1)

    def coverage_fraction(self):
        return float(self.face_area_m2 @ self.seen_fraction()) / float(self.face_area_m2.sum())


def wall_sweep(rng, n_poses: int, standoff_m: float = 2.5) -> list[tuple[np.ndarray, np.ndarray]]:
    """Camera poses over the example steep wall (face near e = 0, water toward -e): lines along
    north at the stand-off, looking east with +-15 deg of yaw, pitch and roll and 0.3 m of
    position noise, plus looks up at the shelf edge, down at the seabed and away from the wall."""
    from scipy.spatial.transform import Rotation

    base = np.column_stack([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # x east, y -north
    poses = []
    for k in range(n_poses):
        p = np.array([rng.uniform(-22.0, 22.0), -standoff_m, rng.uniform(-1.0, 31.0)]) + rng.normal(0, 0.3, 3)
        tilt = Rotation.from_euler("xyz", rng.uniform(-15, 15, 3), degrees=True).as_matrix()
        if k % 10 == 7:  # toward the seabed, the shelf, or away from the wall
            tilt = Rotation.from_euler("y", rng.choice([-70.0, 70.0, 180.0]), degrees=True).as_matrix()
        poses.append((base @ tilt, p))
    return poses


@pytest.fixture(scope="module")
def example_wall():
    from seasnake.world.terrain_gen import steep_wall

    mesh, facts = steep_wall()
    f0, f1 = facts["face"]["face_index_range"]
    return mesh, np.arange(f0, f1), RayCaster(mesh)


def assert_same_as_reference(cov: CoverageMap, ref: ReferenceCoverage, poses) -> list:
    frames = []
    for X in poses:
        got, want = cov.update(X), ref.update(X)
        assert dataclasses.astuple(got) == want
        assert abs(cov.coverage_fraction() - ref.coverage_fraction()) <= 1e-14
        frames.append(want)
    np.testing.assert_array_equal(cov.seen_samples, ref.seen_samples)
    np.testing.assert_array_equal(cov.view_count, ref.view_count)
    np.testing.assert_array_equal(cov.best_footprint_m, ref.best_footprint_m)
    np.testing.assert_array_equal(cov.seen_fraction(), ref.seen_fraction())
    return frames


@pytest.mark.parametrize("index", [True, False])
def test_indexed_coverage_equals_the_brute_force_reference(example_wall, index):
    """Over a sweep of the example wall (rough, overhanging, occluding itself), the grid-culled
    map sees exactly the samples the brute-force one does, frame by frame; the running coverage
    fraction equals the mean over all samples to 1e-14."""
    mesh, targets, caster = example_wall
    poses = wall_sweep(np.random.default_rng(7), 60)
    cov = CoverageMap(mesh, targets, CAM, caster=caster, index=index)
    assert (cov.grid is not None) == index
    frames = assert_same_as_reference(cov, ReferenceCoverage(mesh, targets, CAM, caster), poses)
    rays = [f[3] for f in frames]
    assert sum(r > 500 for r in rays) > 30 and sum(r == 0 for r in rays) >= 1  # views and misses
    assert 0.2 < cov.coverage_fraction() < 1.0


def test_indexed_coverage_equals_the_reference_with_large_faces_and_one_sided():
    """A fine wall with two huge triangles among the targets (outside the grid, tested every
    update; one faces the camera and shadows the wall, one faces away), three samples a side, one-sided: still the
    reference's samples."""
    wall = grid_wall(12.0, 6.0, 120, 60, x_m=2.5)
    wall = trimesh.Trimesh(wall.vertices, wall.faces[:, ::-1], process=False)  # normals toward -x
    big = trimesh.Trimesh([[2.0, 2.0, -1.5], [2.0, -2.0, -1.5], [2.3, 0.0, 1.5], [1.5, -4, 0], [3.5, 4, 0], [2.5, 0, 3]],
                          [[0, 1, 2], [3, 4, 5]], process=False)
    assert wall.face_normals[0, 0] < 0 and big.face_normals[0, 0] < 0 < big.face_normals[1, 0]
    mesh = trimesh.util.concatenate([wall, big])
    caster = RayCaster(mesh)
    cov = CoverageMap(mesh, camera=CAM, caster=caster, subdivisions=3, two_sided=False)
    assert len(cov.grid.big) == 2
    poses = [pose(yaw(a), (0.0, y, z)) for a, y, z in zip(np.linspace(-0.4, 0.4, 15), np.linspace(-6, 6, 15), np.linspace(-2, 2, 15))]
    frames = assert_same_as_reference(cov, ReferenceCoverage(mesh, np.arange(len(mesh.faces)), CAM, caster, 3, False), poses)
    assert all(f[3] > 0 for f in frames)
    # the big face toward the camera was seen, the other not (so the test covers both cases)
    assert cov.seen_fraction()[-2] > 0 and cov.seen_fraction()[-1] == 0


def test_sphere_grid_query_is_a_tight_superset():
    """Every sphere that intersects a box is returned (checked by brute force), and little else:
    the returned centres lie within the box grown by the pad plus one cell."""
    rng = np.random.default_rng(3)
    centre = rng.uniform(-20, 20, (20_000, 3)) * [1.0, 1.0, 0.2]
    radius = rng.uniform(0.0, 0.3, len(centre))
    radius[:5] = 8.0  # larger than a cell: returned by every query
    grid = SphereGrid.build(centre, radius, 0.5)
    assert set(grid.big) == set(range(5))
    returned_share = []
    for _ in range(200):
        lo = rng.uniform(-25, 20, 3) * [1.0, 1.0, 0.3]
        hi = lo + rng.uniform(0.0, 6.0, 3)
        got = grid.query(lo, hi)
        assert np.all(np.diff(got) > 0)  # sorted, distinct
        gap = np.linalg.norm(np.maximum(0, np.maximum(lo - centre, centre - hi)), axis=1)
        assert set(np.flatnonzero(gap <= radius)) <= set(got)
        near = np.all((centre[got] >= lo - grid.pad_m - grid.cell_m) & (centre[got] <= hi + grid.pad_m + grid.cell_m), axis=1)
        assert near[radius[got] <= grid.cell_m].all()
        returned_share.append(len(got) / len(centre))
    assert np.median(returned_share) < 0.05


def test_coverage_fraction_does_not_scan_the_samples():
    """coverage_fraction() is O(1): it answers without the per-sample array (the running sum),
    and that sum equals the area of the seen samples."""
    cov = CoverageMap(fine_wall(2.0, h=0.1), camera=CAM)
    cov.update(pose())
    cov.update(pose(p=(0.0, 0.7, 0.1)))
    want = float(cov.face_area_m2 @ cov.seen_fraction()) / cov.target_area_m2
    seen, cov.seen_samples = cov.seen_samples, None
    assert cov.coverage_fraction() == pytest.approx(want, rel=1e-15, abs=0)
    cov.seen_samples = seen
    cov.reset()
    assert cov.coverage_fraction() == 0.0
