"""Monitor and reference figures: coverage update per sample, clearance per call, trajectory
reference per call; each as the indexed / culled default against the exhaustive path the
same module keeps (``CoverageMap(index=False)``, ``clearance(q, cull=False)``), or for the
trajectory at 26 against 20 000 waypoints. Times are medians over the poses (or repeats).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

# The demo wall mission's camera: 2.5 m stand-off, 0.25 m/s along lines sampled at 2 Hz.
STANDOFF_M = 2.5
SAMPLE_STEP_M = 0.125


def _timed(fn, items) -> np.ndarray:
    """(len(items),) seconds of fn(item) each."""
    out = np.empty(len(items))
    for k, x in enumerate(items):
        t0 = time.perf_counter()
        fn(x)
        out[k] = time.perf_counter() - t0
    return out


def _wall_camera_sweep(params, n_poses: int, depth_m: float = 12.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Camera poses along a steep wall (terrain_gen.steep_wall: face near e = e0(d), water
    toward -e): a line along north at ``depth_m``, STANDOFF_M west of the nominal face,
    SAMPLE_STEP_M apart, looking east (camera x east, y south, z down)."""
    from seasnake.world.terrain_gen import wall_profile_east

    R = np.column_stack([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    e = float(wall_profile_east(params, np.array([depth_m]))[0]) - STANDOFF_M
    north = SAMPLE_STEP_M * (np.arange(n_poses) - n_poses / 2)
    return [(R, np.array([n, e, depth_m])) for n in north]


def _coverage_case(params, poses: list, brute_poses: int) -> dict[str, float]:
    from seasnake.world.coverage import CameraModel, CoverageMap
    from seasnake.world.raycast import RayCaster
    from seasnake.world.terrain_gen import steep_wall

    mesh, facts = steep_wall(params)
    f0, f1 = facts["face"]["face_index_range"]
    targets = np.arange(f0, f1)
    caster = RayCaster(mesh)
    caster.first_hits(np.zeros(3), np.array([[0.0, 1.0, 0.0]]))  # the first query builds the BVH

    brute = CoverageMap(mesh, targets, CameraModel(), caster=caster, index=False)

    def brute_sample(X):  # the cost before the index: all faces culled, the fraction a mean
        brute.update(X)
        return float(brute.face_area_m2 @ brute.seen_fraction()) / brute.target_area_m2

    t_brute = _timed(brute_sample, poses[:brute_poses])
    del brute
    t0 = time.perf_counter()
    cov = CoverageMap(mesh, targets, CameraModel(), caster=caster)
    build_s = time.perf_counter() - t0
    rays = []

    def sample(X):
        rays.append(cov.update(X).n_rays)
        cov.coverage_fraction()

    t_index = _timed(sample, poses)
    return {
        "target_faces": float(len(targets)),
        "per_sample_ms": 1e3 * float(np.median(t_index)),
        "per_sample_brute_ms": 1e3 * float(np.median(t_brute)),
        "rays_per_sample": float(np.median(rays)),
        "map_build_s": build_s,
        "raycast_engine_is_embree": float(caster.engine == "embree"),
    }


def coverage(n_poses: int = 64, brute_poses: int = 12) -> dict[str, float]:
    """Coverage cost per monitor sample (``update`` + ``coverage_fraction``), ms, on three
    targets of terrain_gen.steep_wall, each swept along the wall at the demo's stand-off:

    - ``demo``: the example wall's face, 38 400 faces (0.25 m grid, 40 m x 30 m).
    - ``1m_long``: the same generator 1040 m long: 998 400 target faces at the demo's density,
      so the faces in view (and the rays) are the demo's; the index makes the size not matter.
    - ``1m_dense``: the demo's 40 m x 30 m face on a 0.05 m grid: 960 000 target faces, 25x
      the demo's density, so ~40 000 samples in view, each needing an occlusion ray.

    ``*_per_sample_brute_ms`` is the cost before the index (every face culled each update, the
    fraction a mean over all samples); ``*_rays_per_sample`` the occlusion rays cast.
    """
    from seasnake.world.terrain_gen import WallParams

    out: dict[str, float] = {}
    cases = {
        "demo": WallParams(),
        "1m_long": WallParams(n_min_m=-520.0, n_max_m=520.0),
        "1m_dense": WallParams(face_step_m=0.05),
    }
    for name, params in cases.items():
        fig = _coverage_case(params, _wall_camera_sweep(params, n_poses), brute_poses)
        out.update({f"coverage_{name}_{k}": v for k, v in fig.items()})
    return out


def collision(n_queries: int = 200, seed: int = 0) -> dict[str, float]:
    """Whole-robot clearance per call, us (culled default and ``cull=False``), on two scenes:

    - ``demo``: the example steep wall (51 840 triangles), the robot as in the wall mission
      (head facing the wall 2.5 m off, joint 1 yawed -79 deg and joint 2 -11 deg so the body
      runs along the wall) flown along three lines at 5, 15 and 25 m depth, one query every
      SAMPLE_STEP_M (the mission's monitor rate).
    - ``rough1m``: a seeded 1M-triangle rough wall, ``n_queries`` independent poses 1-4 m off it
      (heading along it, yaw, pitch and joints within +-10 deg): every query a jump, so the
      cull has only loose bounds. Also ``is_valid`` (margin 0 and 0.5 m) and the BVH build.
    """
    import trimesh
    from scipy.spatial.transform import Rotation

    from seasnake.robot import build_model, eely500
    from seasnake.robot.quaternion import wxyz_from_matrix
    from seasnake.world.collision import TerrainCollider, rough_wall
    from seasnake.world.terrain_gen import WallParams, steep_wall, wall_profile_east

    rm = build_model(eely500())
    out: dict[str, float] = {}

    mesh, _ = steep_wall()
    demo = TerrainCollider(rm, trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))
    joints = np.radians([0.0, -79.0, 0.0, -11.0, 0.0, 0.0, 0.0, 0.0])
    head = wxyz_from_matrix(Rotation.from_euler("Z", 90.0, degrees=True).as_matrix())
    qs = []
    for depth in (5.0, 15.0, 25.0):
        e = float(wall_profile_east(WallParams(), np.array([depth]))[0]) - STANDOFF_M
        for n in np.arange(-12.0, 12.0, SAMPLE_STEP_M):
            qs.append(rm.configuration([n, e, depth], head, joints))
    for cull in (False, True):
        demo.clearance(qs[0], cull=cull)
        t = _timed(lambda q: demo.clearance(q, cull=cull), qs)
        out[f"collision_demo_clearance_{'us' if cull else 'nocull_us'}"] = 1e6 * float(np.median(t))
    out["collision_demo_queries"] = float(len(qs))

    rough = TerrainCollider(rm, rough_wall(seed=seed))
    rng = np.random.default_rng(seed + 1)
    small = np.radians(10.0)
    qs = []
    for _ in range(n_queries):
        p = [-rng.uniform(1.0, 4.0), rng.uniform(-30.0, 30.0), rng.uniform(5.0, 45.0)]
        R = Rotation.from_euler("ZY", [np.pi / 2 + rng.uniform(-small, small), rng.uniform(-small, small)]).as_matrix()
        qs.append(rm.configuration(p, wxyz_from_matrix(R), rng.uniform(-small, small, rm.n_joints)))
    penetrating = np.mean([rough.clearance(q).penetrating for q in qs])  # warm-up too
    t_cull = _timed(rough.clearance, qs)
    t_all = _timed(lambda q: rough.clearance(q, cull=False), qs)
    out.update({
        "collision_rough1m_triangles": float(rough.n_triangles),
        "collision_rough1m_bvh_build_s": float(rough.build_time_s),
        "collision_rough1m_clearance_us": 1e6 * float(np.median(t_cull)),
        "collision_rough1m_clearance_p95_us": 1e6 * float(np.percentile(t_cull, 95)),
        "collision_rough1m_clearance_nocull_us": 1e6 * float(np.median(t_all)),
        "collision_rough1m_is_valid_us": 1e6 * float(np.median(_timed(rough.is_valid, qs))),
        "collision_rough1m_is_valid_margin_0p5m_us": 1e6 * float(np.median(_timed(lambda q: rough.is_valid(q, 0.5), qs))),
        "collision_rough1m_penetrating_fraction": float(penetrating),
    })
    return out


def trajectory(calls: int = 4000, repeats: int = 9) -> dict[str, float]:
    """``PolylineTrajectory.at`` per call, us, at 26 and 20 000 waypoints (seeded random walks,
    1 m legs, 0.25 m/s), for three call patterns, the two sizes timed in turn ``repeats``
    times; medians and their ratio (20 000 / 26):

    - ``steps`` (the main figure): a control loop's calls, t advancing by 0.02 s from 0.
    - ``spread``: ``calls`` times spread evenly over each duration (with 20 000 waypoints every
      call lands on the next leg).
    - ``random``: uniform random times (the bisection every call; with 20 000 waypoints the
      cached arrays no longer sit in the cache).
    """
    from seasnake.guidance.trajectory import PolylineTrajectory

    rng = np.random.default_rng(0)
    tracks = {}
    for n in (26, 20_000):
        legs = rng.normal(size=(n - 1, 3))
        P = np.vstack([np.zeros(3), np.cumsum(legs / np.linalg.norm(legs, axis=1, keepdims=True), axis=0)])
        tracks[n] = PolylineTrajectory(P, 0.25)
    patterns = {
        "steps": lambda tr: (0.02 * np.arange(calls)).tolist(),
        "spread": lambda tr: np.linspace(0.0, tr.duration_s, calls).tolist(),
        "random": lambda tr: rng.uniform(0.0, tr.duration_s, calls).tolist(),
    }
    out: dict[str, float] = {}
    for name, times in patterns.items():
        per_call: dict[int, list[float]] = {n: [] for n in tracks}
        for _ in range(repeats):
            for n, tr in tracks.items():
                ts, at = times(tr), tr.at
                t0 = time.perf_counter()
                for t in ts:
                    at(t)
                per_call[n].append((time.perf_counter() - t0) / calls)
        small, big = (1e6 * statistics.median(per_call[n]) for n in tracks)
        tag = "" if name == "steps" else f"{name}_"
        out[f"trajectory_at_{tag}26_waypoints_us"] = small
        out[f"trajectory_at_{tag}20000_waypoints_us"] = big
        out[f"trajectory_at_{tag}ratio_20000_to_26"] = big / small
    return out
