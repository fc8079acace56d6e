"""Robot-terrain collision and clearance: one capsule per link against the terrain BVH.

The robot volume (an enclosing approximation, documented here once)
-----------------------------------------------------------------
Each link i is a capsule (a segment swept by a sphere of radius r_i), built from ``rm.spec``:

- Segment: along the link's x axis. An inner end of a link reaches to the joint axis in the
  middle of the neighbouring joint module (half a joint module beyond the link end); the nose of
  link 1 and the tail end of link N stay at the link ends. In straight shape the segments chain
  end to end, so the joint modules are covered; when a joint bends, the two capsules meet at the
  joint axis and their spherical ends cover the bent module.
- Radius: r_i = max(geometry.radius_m, max over the thrusters carried by link i of
  |(y, z)| + thruster_pod_radius_m). For EELY500 links 2-4 carry side thrusters 0.18 m off the
  axis, so r = 0.18 + 0.05 = 0.23 m; links 1 and 5 keep the hull radius 0.10 m.
- Conservative by construction: the capsule encloses the hull cylinder and the thruster pods, and
  its spherical caps add up to r_i beyond the nose and the tail end. Links 2-4 are thus treated
  as 0.23 m round all the way along, though the pods only stick out on two sides.

Clearance semantics
-------------------
``clearance(q)`` first runs a collide test per link (the same test as ``is_valid(q, 0)``).

- No link collides: ``distance_m`` = min over links of the exact capsule-mesh distance (coal,
  GJK per triangle under a BVH traversal), > 0, with the nearest points of that link.
- Some link collides: ``penetrating`` is True, ``contacts`` lists the triangles each colliding
  link intersects (up to ``max_contacts_per_link``), and ``distance_m`` = -(largest contact
  depth) <= 0. Terrain meshes are open surfaces, so the depth is coal's per-triangle EPA depth:
  the smallest translation that frees the capsule from that one triangle. It is bounded by the
  triangle size (it may escape sideways through an edge) and is an indicator of how far the
  surface is crossed, not an intrusion depth into a solid.

Culling (``clearance(q)``, default): only the capsules that can be the closest are queried.
Each thread keeps, per capsule, the last distance it computed and the capsule's segment centre
c and axis a then. A capsule's distance is 1-Lipschitz in its segment's points and every segment
point moves by at most |c' - c| + h |a' - a| (h: half length), so d_i(q) >= d_i(then) - that:
a lower bound L_i. Capsules are queried in increasing L_i and the rest skipped once L_i exceeds
the best distance found (plus ``CULL_MARGIN_M``, which covers coal's GJK tolerance at both
ends). If the best distance is within ``CULL_MARGIN_M`` of contact, the exhaustive path runs
(the collide test per link first, as described above). So the minimum distance, the closest
link (the lowest index among exact ties) and the nearest points are those of
``clearance(q, cull=False)``, whatever sequence of configurations the caller asks about: the
bounds hold for any jump, they only get looser. Along a trajectory sampled every 0.5 s most
capsules are skipped and the per-link collide tests are not needed.

Library choice: coal (3.0.3, the maintained successor of fcl that Pinocchio already depends on),
not python-fcl: on a 1M-triangle wall it builds the BVH faster (4.1 s vs 5.0 s measured) and
answers capsule distance queries faster (median 342 vs 405 us for 5 capsules), its
``CollisionRequest.security_margin`` makes ``is_valid(q, margin)`` a single collide traversal,
and it takes numpy arrays directly.

Thread safety: a ``TerrainCollider`` does not change after construction (but for a small
lock-guarded cache of per-margin collision requests and the thread-local distance memo of the
clearance cull). The BVH and the capsule geometries are
only read by queries, each query allocates its own coal result objects, and the Pinocchio
``Data`` used for forward kinematics is thread-local, so one collider may be shared by several
threads. Queries hold the GIL (measured: two threads take as long as the same queries run in
turn), so threads do not speed queries up; use processes for parallel batches.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin
import trimesh

from seasnake.errors import SeasnakeError, require_finite
from seasnake.robot.model import RobotModel
from seasnake.robot.spec import RobotSpec

# Radius of a thruster pod (m) around its position, added to the pod's distance from the axis.
THRUSTER_POD_RADIUS_M = 0.05
# Contacts kept per colliding link when penetrating (coal stops enumerating triangles there).
MAX_CONTACTS_PER_LINK = 64
# m: slack of the clearance cull (module docstring): coal's distances are exact to its GJK
# tolerance (1e-6 m), so a lower bound carried from an earlier query may be off by twice that.
CULL_MARGIN_M = 1e-4


class CollisionGeometryError(SeasnakeError, ValueError):
    """A mesh or configuration that collision queries cannot use; the message names it."""


@dataclass(frozen=True)
class LinkCapsule:
    """The capsule of one link, in that link's frame (x forward, y starboard, z down).

    link: 0-based link index. radius_m: sphere radius (m). half_length_m: half the segment
    length (m). offset_m: x of the segment centre relative to the link centre (m).
    """

    link: int
    radius_m: float
    half_length_m: float
    offset_m: float


@dataclass(frozen=True)
class Contact:
    """One robot-triangle intersection when penetrating.

    link: 0-based link index. face: triangle index into the mesh's faces. point_m (3,): contact
    point, NED m. normal (3,): unit normal pointing from the robot toward the terrain.
    depth_m: penetration depth >= 0 (m), coal's per-triangle EPA depth (see module docstring).
    """

    link: int
    face: int
    point_m: np.ndarray
    normal: np.ndarray
    depth_m: float


@dataclass(frozen=True)
class Clearance:
    """Minimum signed distance between the robot's link capsules and the terrain.

    distance_m: > 0 when free, <= 0 when penetrating (-(largest contact depth)).
    link: 0-based index of the closest (or most deeply penetrating) link.
    point_robot_m, point_terrain_m (3,): nearest points, NED m (for penetration: the deepest
    contact's witness points).
    penetrating: some capsule intersects the mesh. contacts: the contacts when penetrating,
    empty otherwise.
    """

    distance_m: float
    link: int
    point_robot_m: np.ndarray
    point_terrain_m: np.ndarray
    penetrating: bool
    contacts: tuple[Contact, ...] = ()


def link_capsules(spec: RobotSpec, thruster_pod_radius_m: float = THRUSTER_POD_RADIUS_M) -> tuple[LinkCapsule, ...]:
    """(N,) capsules enclosing each link and its thruster pods (module docstring).

    Segment of link i (1-based, length l_i, joint module length l_j) in its link frame:
    x in [-l_i/2 - l_j/2, l_i/2 + l_j/2], without the half module at the nose (i = 1) and at the
    tail end (i = N).
    """
    g = spec.geometry
    lengths = g.link_lengths_m
    n = len(lengths)
    half_module = 0.5 * g.joint_module_length_m
    caps = []
    for i, length in enumerate(lengths):
        front = 0.5 * length + (half_module if i > 0 else 0.0)
        back = -0.5 * length - (half_module if i < n - 1 else 0.0)
        radius = g.radius_m
        for t in spec.thrusters:
            if t.link == i + 1:
                radius = max(radius, float(np.hypot(t.position_m[1], t.position_m[2])) + thruster_pod_radius_m)
        caps.append(LinkCapsule(i, float(radius), 0.5 * (front - back), 0.5 * (front + back)))
    return tuple(caps)


def _mesh_arrays(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) float64 vertices and (F, 3) int64 faces of ``mesh``, checked for use in a BVH."""
    if not isinstance(mesh, trimesh.Trimesh):
        raise CollisionGeometryError(f"terrain mesh: expected trimesh.Trimesh, got {type(mesh).__name__}")
    vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    if faces.shape[0] == 0 or vertices.shape[0] == 0:
        raise CollisionGeometryError(
            f"terrain mesh: empty ({vertices.shape[0]} vertices, {faces.shape[0]} faces); no BVH to build"
        )
    if not np.all(np.isfinite(vertices)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(vertices), axis=1)))
        raise CollisionGeometryError(f"terrain mesh: {bad} vertices are not finite")
    if faces.min() < 0 or faces.max() >= vertices.shape[0]:
        raise CollisionGeometryError(
            f"terrain mesh: face indices span [{faces.min()}, {faces.max()}], vertices {vertices.shape[0]}"
        )
    return vertices, faces


def _contact(link: int, c) -> Contact:
    # coal reports penetration_depth as a signed distance (< 0 inside); the normal goes o1 -> o2.
    return Contact(
        link=link,
        face=int(c.b2),
        point_m=np.array(c.pos, dtype=float),
        normal=np.array(c.normal, dtype=float),
        depth_m=max(0.0, -float(c.penetration_depth)),
    )


class TerrainCollider:
    """Collision and clearance of one robot against one terrain mesh (NED, metres).

    The coal BVH (OBBRSS) of the mesh is built once here and reused by every query; build one
    collider per terrain. ``build_time_s`` records how long that took. Thread safety: see the
    module docstring (shareable; queries hold the GIL).
    """

    def __init__(
        self,
        robot_model: RobotModel,
        mesh: trimesh.Trimesh,
        *,
        thruster_pod_radius_m: float = THRUSTER_POD_RADIUS_M,
        max_contacts_per_link: int = MAX_CONTACTS_PER_LINK,
    ):
        if max_contacts_per_link < 1:
            raise CollisionGeometryError(f"max_contacts_per_link must be >= 1, got {max_contacts_per_link}")
        self.robot_model = robot_model
        self.capsules = link_capsules(robot_model.spec, thruster_pod_radius_m)
        self._geoms = tuple(coal.Capsule(c.radius_m, 2.0 * c.half_length_m) for c in self.capsules)
        # A private copy of the model with one frame per capsule: origin at the segment centre,
        # z along the link x (coal capsules lie along their local z; columns (y, z, x) of the
        # link frame keep it right-handed). One FK pass then yields coal's transforms directly.
        self._model = pin.Model(robot_model.model)
        R_LC = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        frame_ids = []
        for c, jid, X_JL in zip(self.capsules, robot_model.link_joint_ids, robot_model.X_JL):
            X_JC = X_JL * pin.SE3(R_LC, np.array([c.offset_m, 0.0, 0.0]))
            frame_ids.append(self._model.addFrame(pin.Frame(f"capsule{c.link + 1}", jid, X_JC, pin.FrameType.OP_FRAME)))
        self._capsule_frame_ids = tuple(frame_ids)
        self._half_length_m = np.array([c.half_length_m for c in self.capsules])

        vertices, faces = _mesh_arrays(mesh)
        t0 = time.perf_counter()
        bvh = coal.BVHModelOBBRSS()
        bvh.beginModel(int(faces.shape[0]), int(vertices.shape[0]))
        bvh.addVertices(vertices)
        bvh.addTriangles(faces)
        bvh.endModel()
        self.build_time_s = time.perf_counter() - t0
        self._bvh = bvh
        self._identity = coal.Transform3s()
        self._point = coal.Sphere(1e-4)
        self.n_triangles = int(faces.shape[0])

        self._distance_request = coal.DistanceRequest()
        # Distances are only asked when no link collides, so the unsigned query (no EPA) will do.
        self._distance_request.enable_signed_distance = False
        self._collide_request = coal.CollisionRequest()  # boolean, stops at the first hit
        self._contact_request = coal.CollisionRequest()
        self._contact_request.enable_contact = True
        self._contact_request.num_max_contacts = int(max_contacts_per_link)
        self._margin_requests: dict[float, coal.CollisionRequest] = {}
        self._margin_lock = threading.Lock()
        self._local = threading.local()

    # -- kinematics --------------------------------------------------------------------------
    def _data(self) -> pin.Data:
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self._model.createData()
        return data

    def _capsule_placements(self, q: np.ndarray) -> list[pin.SE3]:
        """Per link: SE3 of its capsule frame in NED (origin = segment centre, z = link x)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self._model.nq,):
            raise CollisionGeometryError(f"configuration q: expected shape ({self._model.nq},), got {q.shape}")
        if not np.isfinite(q).all():
            require_finite("configuration q", q)
        data = self._data()
        pin.forwardKinematics(self._model, data, q)
        return [pin.updateFramePlacement(self._model, data, fid) for fid in self._capsule_frame_ids]

    def _transforms(self, q: np.ndarray) -> list[coal.Transform3s]:
        return [coal.Transform3s(X) for X in self._capsule_placements(q)]

    def placements(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per link (N entries): (capsule segment centre (3,) NED m, unit segment axis (3,)).

        The axis is the link's x axis; the centre is the link centre shifted by the capsule's
        ``offset_m`` along it (links 1 and N: their segments stop at the nose and tail end).
        """
        return [(X.translation.copy(), X.rotation[:, 2].copy()) for X in self._capsule_placements(q)]

    # -- queries -----------------------------------------------------------------------------
    def _collides(self, geom, tf, request) -> bool:
        return bool(coal.collide(geom, tf, self._bvh, self._identity, request, coal.CollisionResult()))

    def point_distance(self, p_n: np.ndarray) -> float:
        """m: distance from a point (NED) to the terrain surface (e.g. the camera's stand-off
        to the wall, measured against the mesh itself)."""
        p = np.asarray(p_n, dtype=float)
        require_finite("point p_n", p)
        res = coal.DistanceResult()
        tf = coal.Transform3s(np.eye(3), p)
        coal.distance(self._point, tf, self._bvh, self._identity, self._distance_request, res)
        return float(res.min_distance) + self._point.radius

    def is_valid(self, q: np.ndarray, margin_m: float = 0.0) -> bool:
        """True iff every link capsule is at least ``margin_m`` (m) from the terrain.

        margin 0: coal's boolean collide per link (first hit stops). margin > 0: the same collide
        with ``security_margin = margin_m``, which reports a collision when the distance is below
        the margin; one BVH traversal per link with inflated bounding volumes, cheaper than a
        distance query. Agrees with ``clearance(q).distance_m >= margin_m`` up to coal's GJK
        tolerance (~1e-9 m).
        """
        if margin_m < 0 or not np.isfinite(margin_m):
            raise CollisionGeometryError(f"margin_m must be finite and >= 0, got {margin_m}")
        request = self._collide_request if margin_m == 0.0 else self._margin_request(float(margin_m))
        for geom, tf in zip(self._geoms, self._transforms(q)):
            if self._collides(geom, tf, request):
                return False
        return True

    def _margin_request(self, margin_m: float) -> coal.CollisionRequest:
        request = self._margin_requests.get(margin_m)
        if request is None:
            request = coal.CollisionRequest()
            request.security_margin = margin_m
            with self._margin_lock:
                if len(self._margin_requests) > 64:  # callers sweeping margins: do not grow forever
                    self._margin_requests.clear()
                self._margin_requests[margin_m] = request
        return request

    def clearance(self, q: np.ndarray, *, cull: bool = True) -> Clearance:
        """Minimum signed robot-terrain distance for configuration ``q`` (nq,) (module docstring).

        cull: skip the capsules that cannot be the closest (default); False queries every
        capsule (same result, kept for comparison).
        """
        X = self._capsule_placements(q)
        tfs = [coal.Transform3s(x) for x in X]
        if not cull:
            return self._clearance_all(tfs)
        centre = np.array([x.translation for x in X])  # (N, 3) segment centres, NED m
        axis = np.array([x.rotation[:, 2] for x in X])  # (N, 3) unit segment axes
        memo = getattr(self._local, "memo", None)  # (distance (N,), centre (N, 3), axis (N, 3))
        if memo is None:
            memo = self._local.memo = (np.full(len(X), -np.inf), centre.copy(), axis.copy())
        known, c0, a0 = memo
        lower = known - (np.linalg.norm(centre - c0, axis=1) + self._half_length_m * np.linalg.norm(axis - a0, axis=1))
        best = None  # (distance, link, coal result)
        for i in np.argsort(lower, kind="stable"):
            if best is not None and lower[i] - CULL_MARGIN_M > best[0]:
                break  # this and every later capsule are farther than the best one
            result = coal.DistanceResult()
            d = coal.distance(self._geoms[i], tfs[i], self._bvh, self._identity, self._distance_request, result)
            known[i], c0[i], a0[i] = d, centre[i], axis[i]
            if best is None or (d, i) < best[:2]:
                best = (d, int(i), result)
        d, i, result = best
        if d <= CULL_MARGIN_M:  # touching or about to: the exhaustive path decides
            return self._clearance_all(tfs)
        return _separated(d, i, result)

    def _clearance_all(self, tfs: list[coal.Transform3s]) -> Clearance:
        """Every capsule: a collide test each, then contacts or the exact distance each."""
        colliding = [i for i, (g, tf) in enumerate(zip(self._geoms, tfs)) if self._collides(g, tf, self._collide_request)]
        if colliding:
            return self._penetration(colliding, tfs)
        best = None
        for i, (geom, tf) in enumerate(zip(self._geoms, tfs)):
            result = coal.DistanceResult()
            d = coal.distance(geom, tf, self._bvh, self._identity, self._distance_request, result)
            if best is None or d < best[0]:
                best = (d, i, result)
        d, i, result = best
        return _separated(d, i, result)

    def _penetration(self, links: list[int], tfs: list[coal.Transform3s]) -> Clearance:
        contacts: list[Contact] = []
        deepest = None  # (depth, link, coal contact)
        for i in links:
            result = coal.CollisionResult()
            coal.collide(self._geoms[i], tfs[i], self._bvh, self._identity, self._contact_request, result)
            for c in result.getContacts():
                contacts.append(_contact(i, c))
                if deepest is None or contacts[-1].depth_m > deepest[0]:
                    deepest = (contacts[-1].depth_m, i, c)
        if deepest is None:
            raise CollisionGeometryError(
                f"coal reported a collision of links {links} but returned no contact"
            )
        depth, link, c = deepest
        return Clearance(
            distance_m=-depth,
            link=link,
            point_robot_m=np.array(c.getNearestPoint1(), dtype=float),
            point_terrain_m=np.array(c.getNearestPoint2(), dtype=float),
            penetrating=True,
            contacts=tuple(contacts),
        )


def _separated(d: float, link: int, result: "coal.DistanceResult") -> Clearance:
    """The clearance of a robot apart from the terrain: distance d (m) from capsule ``link``."""
    return Clearance(
        distance_m=float(d),
        link=link,
        point_robot_m=np.array(result.getNearestPoint1(), dtype=float),
        point_terrain_m=np.array(result.getNearestPoint2(), dtype=float),
        penetrating=False,
    )


# -- test and bench meshes ------------------------------------------------------------------
def rough_wall(n_triangles: int = 1_000_000, width_m: float = 100.0, height_m: float = 50.0,
               roughness_m: float = 0.3, seed: int = 0) -> trimesh.Trimesh:
    """A vertical rough wall facing south (-x) with about ``n_triangles`` faces, NED metres.

    Grid over east in [-width/2, width/2] and down in [0, height]; the wall surface is at
    north x = roughness_m * N(0, 1) per vertex (seeded).
    """
    n = int(np.ceil(np.sqrt(n_triangles / 2.0))) + 1  # (n-1)^2 cells, 2 triangles each
    rng = np.random.default_rng(seed)
    east, down = np.meshgrid(np.linspace(-width_m / 2, width_m / 2, n), np.linspace(0.0, height_m, n), indexing="ij")
    north = roughness_m * rng.standard_normal(east.shape)
    vertices = np.column_stack([north.ravel(), east.ravel(), down.ravel()])
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return trimesh.Trimesh(vertices, faces, process=False)

