"""Pure scene-building helpers for the 3D viewer: frames, display meshes, robot geometry,
thrust arrows, the camera frustum, plots and the mission document drawn in the browser.

Nothing here talks to viser: every function takes arrays and returns arrays (or bytes, or a
dict), so the viewer is a thin layer and these pieces are tested on their own.

Frames. The world is NED (x north, y east, z down, m). The viewer is Z-up; the scene puts
everything under one node ``/ned`` whose rotation R_VN = Rx(pi) = diag(1, -1, -1) maps NED to
the right-handed viewer frame V (x north, y west, z up). Children of ``/ned`` are placed in NED
directly; only the browser's click rays (and the camera, which viser keeps in V) cross the
boundary, in :func:`ray_viewer_to_ned` and :func:`ned_to_viewer`.

Quaternions are (w, x, y, z) at this API (viser's order, and the Recording's); Pinocchio's
configuration stores (x, y, z, w): :func:`configuration` is the one place that reorders.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from seasnake.errors import SeasnakeError
from seasnake.robot.model import RobotModel, frame_with_x_along


class SceneError(SeasnakeError, ValueError):
    """Bad input to a scene helper; the message names the argument and the failed check."""


# -------------------------------------------------------------------------------- frames

R_VN = np.diag([1.0, -1.0, -1.0])
"""(3, 3) rotation viewer <- NED: a rotation of pi about the north axis (det +1)."""

NED_NODE_WXYZ = (0.0, 1.0, 0.0, 0.0)
"""Quaternion (w, x, y, z) of R_VN: the orientation of the ``/ned`` scene node."""

UP_NED = np.array([0.0, 0.0, -1.0])
"""Unit 'straight up' vector in NED."""


def ned_to_viewer(p_n: np.ndarray) -> np.ndarray:
    """(..., 3) NED points or vectors (m) -> the same in the Z-up viewer frame."""
    return np.asarray(p_n, dtype=float) @ R_VN.T


def viewer_to_ned(p_v: np.ndarray) -> np.ndarray:
    """(..., 3) viewer-frame points or vectors -> NED (R_VN is its own inverse)."""
    return np.asarray(p_v, dtype=float) @ R_VN


def ray_viewer_to_ned(origin_v: Sequence[float], direction_v: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """A browser click ray (viser world frame, Z-up) as (origin (3,) m, unit direction (3,)) in
    NED. The only place a ray crosses from the viewer to the world."""
    o = np.asarray(origin_v, dtype=float)
    d = np.asarray(direction_v, dtype=float)
    if o.shape != (3,) or d.shape != (3,):
        raise SceneError(f"click ray: origin and direction must be 3-vectors, got {o.shape} and {d.shape}")
    n = np.linalg.norm(d)
    if not (np.all(np.isfinite(o)) and np.isfinite(n) and n > 0):
        raise SceneError(f"click ray: non-finite origin or zero/non-finite direction (|d| = {n})")
    return viewer_to_ned(o), viewer_to_ned(d / n)


def wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), w >= 0."""
    R = np.asarray(R, dtype=float)
    xyzw = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    wxyz = xyzw[:, [3, 0, 1, 2]]
    wxyz *= np.where(wxyz[:, :1] < 0, -1.0, 1.0)
    return wxyz.reshape(R.shape[:-2] + (4,))


def matrix_from_wxyz(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (w, x, y, z), any non-zero norm -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=float)
    R = Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix()
    return R.reshape(q.shape[:-1] + (3, 3))


def configuration(p_n: np.ndarray, quat_wxyz: np.ndarray, q_joints: np.ndarray) -> np.ndarray:
    """(nq,) Pinocchio configuration [p_n, quaternion x y z w, joints] from a recorded head
    position (3,) m NED, attitude (4,) w x y z and joint angles (n_j,) rad. The quaternion is
    normalised; joint angles are drawn as recorded (no limit check: the viewer shows what the
    run did)."""
    q = np.asarray(quat_wxyz, dtype=float)
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-9:
        raise SceneError(f"head quaternion: norm {n} is zero or not finite")
    q = q / n
    return np.concatenate([np.asarray(p_n, dtype=float), q[[1, 2, 3, 0]], np.asarray(q_joints, dtype=float)])


# ------------------------------------------------------------------------ recording rows


@dataclass(frozen=True)
class Sample:
    """The recording interpolated at one time: t (s), p_n (3,) m NED, quat_wxyz (4,) unit,
    q_joints (n_j,) rad, thrust (T,) N, row (index of the sample at or before t)."""

    t: float
    p_n: np.ndarray
    quat_wxyz: np.ndarray
    q_joints: np.ndarray
    thrust: np.ndarray
    row: int


def sample_at(recording, t_s: float) -> Sample:
    """Linear interpolation of ``recording`` (a ``mission.recording.Recording``) at t_s, clamped
    to its time span; the quaternion by normalised linear interpolation on the short arc (the
    rows are 0.2 s apart, so the arc is small)."""
    times = recording.t
    if len(times) == 0:
        raise SceneError("recording: has no rows")
    i = recording.at_time(t_s)
    j = min(i + 1, len(times) - 1)
    dt = times[j] - times[i]
    a = 0.0 if j == i or dt <= 0 else float(np.clip((t_s - times[i]) / dt, 0.0, 1.0))

    def lerp(name):
        col = recording[name]
        return (1 - a) * col[i] + a * col[j]

    q0, q1 = recording["quat_nb"][i], recording["quat_nb"][j]
    if np.dot(q0, q1) < 0:
        q1 = -q1
    q = (1 - a) * q0 + a * q1
    q = q / np.linalg.norm(q)
    t = float(np.clip(t_s, times[0], times[-1]))
    return Sample(t, lerp("p_n"), q, lerp("q_joints"), lerp("thrust"), i)


def head_text(t_s: float, p_n: np.ndarray) -> str:
    """The pose line the GUI shows (and the browser test reads)."""
    n, e, d = (float(x) for x in p_n)
    return f"t = {t_s:.2f} s, head NED = ({n:.2f}, {e:.2f}, {d:.2f}) m"


# --------------------------------------------------------------------------- robot pose


@dataclass(frozen=True)
class RobotPose:
    """Placements in NED for drawing one configuration.

    link_positions (N, 3) m: link centres; link_R (N, 3, 3): link frames (x = link axis);
    link_lengths (N,) m; radius_m; joint_positions (N-1, 3) m: joint-module centres (the joint
    axes, mid-module); thruster_positions (T, 3) m; thruster_axes (T, 3) unit thrust directions;
    camera_position (3,) m; camera_R (3, 3): head camera frame (optical axis = x, image right
    = y, image down = z).
    """

    link_positions: np.ndarray
    link_R: np.ndarray
    link_lengths: np.ndarray
    radius_m: float
    joint_positions: np.ndarray
    thruster_positions: np.ndarray
    thruster_axes: np.ndarray
    camera_position: np.ndarray
    camera_R: np.ndarray

    @property
    def link_wxyz(self) -> np.ndarray:
        return wxyz_from_matrix(self.link_R)

    @property
    def head(self) -> np.ndarray:
        return self.link_positions[0]


def robot_pose(rm: RobotModel, data: pin.Data, q: np.ndarray) -> RobotPose:
    """Forward kinematics of configuration ``q`` (nq,) into a :class:`RobotPose` (``data`` is
    the caller's ``rm.model.createData()``, reused between calls)."""
    pin.framesForwardKinematics(rm.model, data, q)
    g = rm.spec.geometry
    links = [data.oMf[f] for f in rm.link_frame_ids]
    P = np.array([X.translation for X in links])
    R = np.array([X.rotation for X in links])
    L = np.asarray(g.link_lengths_m, dtype=float)
    # joint module k (between links k and k+1) sits l_k/2 + lj/2 behind link k's centre
    back = (L[:-1] + g.joint_module_length_m) / 2
    J = P[:-1] - R[:-1, :, 0] * back[:, None]
    th = [data.oMf[f] for f in rm.thruster_frame_ids]
    cam = data.oMf[rm.camera_frame_id]
    return RobotPose(
        link_positions=P,
        link_R=R,
        link_lengths=L,
        radius_m=float(g.radius_m),
        joint_positions=J,
        thruster_positions=np.array([X.translation for X in th]).reshape(-1, 3),
        thruster_axes=np.array([X.rotation[:, 0] for X in th]).reshape(-1, 3),
        camera_position=np.array(cam.translation),
        camera_R=np.array(cam.rotation),
    )


# ------------------------------------------------------------------- unit meshes (batched)


def _convex_outward(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Faces of a convex solid re-wound so every normal points away from the vertex mean."""
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    inward = np.einsum("ij,ij->i", n, tri.mean(axis=1) - v.mean(axis=0)) < 0
    f = f.copy()
    f[inward] = f[inward][:, [0, 2, 1]]
    return f


def _frustum_solid(x0: float, x1: float, r0: float, r1: float, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """Closed solid of revolution about x between x0 (radius r0) and x1 (radius r1 >= 0)."""
    a = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    s = segments
    i = np.arange(s)
    j = (i + 1) % s
    c0 = 2 * s
    if r1 > 0:
        v = np.vstack([np.column_stack([np.full(s, x0), r0 * ring]), np.column_stack([np.full(s, x1), r1 * ring]),
                       [[x0, 0.0, 0.0], [x1, 0.0, 0.0]]])
        f = np.vstack([np.column_stack([i, i + s, j]), np.column_stack([j, i + s, j + s]),
                       np.column_stack([np.full(s, c0), i, j]), np.column_stack([np.full(s, c0 + 1), j + s, i + s])])
    else:  # cone: apex at x1
        v = np.vstack([np.column_stack([np.full(s, x0), r0 * ring]), [[x0, 0.0, 0.0], [x1, 0.0, 0.0]]])
        f = np.vstack([np.column_stack([np.full(s, s), i, j]), np.column_stack([i, np.full(s, s + 1), j])])
    return v, _convex_outward(v, f)


def cylinder_mesh(segments: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Closed unit cylinder along x: x in [-1/2, 1/2], radius 1. Returns vertices (V, 3),
    faces (F, 3) with outward winding. Scaled per instance by (length, r, r)."""
    return _frustum_solid(-0.5, 0.5, 1.0, 1.0, segments)


def arrow_mesh(segments: int = 16, head_fraction: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    """Unit arrow along +x from x = 0 (tail) to x = 1 (tip): shaft radius 1/2, head radius 1,
    head length ``head_fraction``; two closed solids (shaft, cone). Scaled per instance by
    (length, width, width), so a zero length hides the arrow."""
    xb = 1.0 - head_fraction
    v1, f1 = _frustum_solid(0.0, xb, 0.5, 0.5, segments)
    v2, f2 = _frustum_solid(xb, 1.0, 1.0, 0.0, segments)
    return np.vstack([v1, v2]), np.vstack([f1, f2 + len(v1)])


@dataclass(frozen=True)
class Instances:
    """Per-instance transforms of a batched unit mesh, all in NED: positions (N, 3) m,
    wxyz (N, 4), scales (N, 3)."""

    positions: np.ndarray
    wxyz: np.ndarray
    scales: np.ndarray

    def vertices(self, unit_vertices: np.ndarray) -> np.ndarray:
        """(N, V, 3) world vertices: p + R (s * v), the order three.js instancing applies."""
        R = matrix_from_wxyz(self.wxyz)
        local = unit_vertices[None, :, :] * self.scales[:, None, :]
        return np.einsum("nij,nvj->nvi", R, local) + self.positions[:, None, :]


def link_instances(pose: RobotPose) -> Instances:
    """Unit cylinders (``cylinder_mesh``) placed as the links: centre, link frame, (l, r, r)."""
    r = pose.radius_m
    scales = np.column_stack([pose.link_lengths, np.full(len(pose.link_lengths), r), np.full(len(pose.link_lengths), r)])
    return Instances(pose.link_positions, pose.link_wxyz, scales)


POD_LENGTH_M = 0.10
POD_RADIUS_M = 0.045


def thruster_instances(pose: RobotPose) -> Instances:
    """Unit cylinders as thruster ducts: centred on each thruster, axis along its thrust."""
    R = np.array([frame_with_x_along(a) for a in pose.thruster_axes]).reshape(-1, 3, 3)
    n = len(R)
    scales = np.tile([POD_LENGTH_M, POD_RADIUS_M, POD_RADIUS_M], (n, 1))
    return Instances(pose.thruster_positions, wxyz_from_matrix(R) if n else np.zeros((0, 4)), scales)


def thrust_arrow_instances(pose: RobotPose, thrust_n: np.ndarray, m_per_n: float, width_m: float = 0.04) -> Instances:
    """Unit arrows (``arrow_mesh``) for the produced thrust: from each thruster along
    sign(T) * axis, length |T| * m_per_n (m); a thruster at zero thrust has zero length."""
    T = np.asarray(thrust_n, dtype=float).reshape(-1)
    if T.shape != (len(pose.thruster_axes),):
        raise SceneError(f"thrust: expected {len(pose.thruster_axes)} values, got {T.shape}")
    direction = pose.thruster_axes * np.where(T < 0, -1.0, 1.0)[:, None]
    R = np.array([frame_with_x_along(d) for d in direction]).reshape(-1, 3, 3)
    length = np.abs(np.nan_to_num(T)) * m_per_n
    scales = np.column_stack([length, np.full(len(T), width_m), np.full(len(T), width_m)])
    return Instances(pose.thruster_positions, wxyz_from_matrix(R) if len(T) else np.zeros((0, 4)), scales)


def thrust_arrow_tips(pose: RobotPose, thrust_n: np.ndarray, m_per_n: float) -> np.ndarray:
    """(T, 3) arrow tips in NED: thruster position + T * m_per_n * axis."""
    return pose.thruster_positions + pose.thruster_axes * (np.asarray(thrust_n, float) * m_per_n)[:, None]


# ---------------------------------------------------------------------------- frustum

R_C_CV = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""(3, 3) OpenCV camera axes (x right, y down, z forward) expressed in the seasnake camera
frame (x optical axis, y image right, z image down): columns are the CV axes."""


@dataclass(frozen=True)
class Frustum:
    """What ``add_camera_frustum`` needs: fov (vertical, rad), aspect (width / height of the
    image plane), scale (viser's size parameter giving the asked depth), position (3,) m and
    wxyz (4,) of the OpenCV-convention frame, in NED."""

    fov: float
    aspect: float
    scale: float
    position: np.ndarray
    wxyz: np.ndarray


def frustum_scale(fov_rad: float, aspect: float, depth_m: float) -> float:
    """viser's frustum ``scale`` for a far plane at ``depth_m``: the client draws depth
    scale / cbrt(tan(fov/2)^2 aspect / 3) (volume-normalised), so invert that."""
    y = math.tan(fov_rad / 2)
    return depth_m * (y * y * aspect / 3.0) ** (1.0 / 3.0)


def camera_frustum(pose: RobotPose, hfov_deg: float, vfov_deg: float, depth_m: float) -> Frustum:
    """The head camera's frustum at ``pose`` out to ``depth_m``."""
    v = math.radians(vfov_deg)
    aspect = math.tan(math.radians(hfov_deg) / 2) / math.tan(v / 2)
    R = pose.camera_R @ R_C_CV
    return Frustum(v, aspect, frustum_scale(v, aspect, depth_m), pose.camera_position, wxyz_from_matrix(R))


def frustum_far_corners(fr: Frustum, depth_m: float) -> np.ndarray:
    """(4, 3) NED corners of the far rectangle at ``depth_m`` (for checks): CV (+-x, +-y, 1)
    scaled by depth tan(half-angles)."""
    y = math.tan(fr.fov / 2)
    x = y * fr.aspect
    local = np.array([[-x, -y, 1.0], [x, -y, 1.0], [x, y, 1.0], [-x, y, 1.0]]) * depth_m
    return fr.position + local @ matrix_from_wxyz(fr.wxyz).T


# ------------------------------------------------------------------ display terrain mesh


@dataclass(frozen=True)
class DisplayMesh:
    """A mesh for display: vertices (V, 3) m NED, faces (F, 3), source_face (F,) the index of
    an original face each display face came from (to carry per-face values), cell_m the
    clustering cell (0 when the mesh was not decimated)."""

    vertices: np.ndarray
    faces: np.ndarray
    source_face: np.ndarray
    cell_m: float

    @property
    def decimated(self) -> bool:
        return self.cell_m > 0


def _cluster(v: np.ndarray, f: np.ndarray, cell: float):
    lo = v.min(axis=0)
    ijk = np.floor((v - lo) / cell).astype(np.int64)
    dims = ijk.max(axis=0) + 1
    key = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
    _, inv = np.unique(key, return_inverse=True)
    inv = inv.reshape(-1)
    k = int(inv.max()) + 1
    count = np.bincount(inv, minlength=k).astype(float)
    reps = np.column_stack([np.bincount(inv, weights=v[:, c], minlength=k) for c in range(3)]) / count[:, None]
    g = inv[f]
    keep = (g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 0] != g[:, 2])
    src = np.flatnonzero(keep)
    g = g[keep]
    s = np.sort(g, axis=1)
    if k < (1 << 21):
        tri_key = (s[:, 0] * k + s[:, 1]) * k + s[:, 2]
        _, first = np.unique(tri_key, return_index=True)
    else:
        _, first = np.unique(s, axis=0, return_index=True)
    first = np.sort(first)
    return reps, g[first], src[first]


def decimate(vertices: np.ndarray, faces: np.ndarray, max_faces: int) -> DisplayMesh:
    """Vertex-clustering decimation to at most ``max_faces`` faces, for display only.

    Vertices are binned in a cubic grid of cell c; each occupied cell becomes one vertex at the
    mean of its members (so the result stays inside the original bounds, and every original
    vertex is within sqrt(3) c of its representative); faces are re-indexed, those that collapse
    (two corners in one cell) or repeat dropped. c starts at sqrt(2 A / max_faces) (a surface of
    area A binned at c has about 2 A / c^2 triangles) and grows until the cap holds. A mesh
    already under the cap is returned as is (cell_m = 0)."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise SceneError(f"decimate: expected vertices (V, 3) and faces (F, 3), got {v.shape} and {f.shape}")
    if max_faces < 1:
        raise SceneError(f"decimate: max_faces must be >= 1, got {max_faces}")
    if len(f) <= max_faces:
        return DisplayMesh(v, f, np.arange(len(f)), 0.0)
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    extent = float(np.max(v.max(axis=0) - v.min(axis=0)))
    cell = max(math.sqrt(2.0 * area / max_faces), extent * 1e-6)
    for _ in range(60):
        reps, g, src = _cluster(v, f, cell)
        if len(g) <= max_faces:
            used, remap = np.unique(g, return_inverse=True)
            return DisplayMesh(reps[used], remap.reshape(-1, 3), src, cell)
        cell *= max(1.05, math.sqrt(len(g) / max_faces) * 1.02)
    raise SceneError(f"decimate: could not reach {max_faces} faces (last {len(g)} at cell {cell:.3g} m)")


# ---------------------------------------------------------------------------- colours

DEPTH_COLORMAP = ((0.0, (226, 214, 170)), (0.3, (140, 180, 150)), (0.65, (62, 118, 160)), (1.0, (28, 40, 92)))
"""Shallow (sand) to deep (dark blue), knots (fraction, RGB)."""

COVERAGE_COLORMAP = ((0.0, (200, 45, 45)), (0.5, (240, 200, 60)), (1.0, (40, 170, 80)))
"""Seen fraction 0 (red) to 1 (green)."""

NO_DATA_RGB = (150, 150, 150)


def colormap(values: np.ndarray, vmin: float, vmax: float, knots=DEPTH_COLORMAP) -> np.ndarray:
    """(n,) values -> (n, 3) uint8 by piecewise-linear interpolation between ``knots`` over
    [vmin, vmax] (clamped); NaN -> ``NO_DATA_RGB``."""
    x = np.asarray(values, dtype=float)
    span = vmax - vmin
    u = np.clip((x - vmin) / span, 0.0, 1.0) if span > 0 else np.zeros_like(x)
    at = np.array([k[0] for k in knots])
    rgb = np.array([k[1] for k in knots], dtype=float)
    out = np.column_stack([np.interp(np.nan_to_num(u), at, rgb[:, c]) for c in range(3)])
    out[~np.isfinite(x)] = NO_DATA_RGB
    return np.round(out).astype(np.uint8)


def depth_colors(vertices_ned: np.ndarray) -> np.ndarray:
    """(V, 3) uint8: colour by depth (NED z) over the mesh's own depth range."""
    z = np.asarray(vertices_ned, dtype=float)[:, 2]
    return colormap(z, float(z.min()), float(z.max()), DEPTH_COLORMAP)


def coverage_vertex_colors(dm: DisplayMesh, face_values: np.ndarray) -> np.ndarray:
    """(V, 3) uint8 heat-map colours of the display mesh from per-face values over the
    ORIGINAL faces (F_orig,) in [0, 1], NaN off the target: a vertex takes the mean of the
    target faces around it; vertices with none keep a dimmed depth colour."""
    vals = np.asarray(face_values, dtype=float)[dm.source_face]
    target = np.isfinite(vals)
    nv = len(dm.vertices)
    idx = dm.faces[target].reshape(-1)
    w = np.repeat(vals[target], 3)
    s = np.bincount(idx, weights=w, minlength=nv)
    c = np.bincount(idx, minlength=nv)
    base = (depth_colors(dm.vertices).astype(float) * 0.45 + 60).astype(np.uint8)
    heat = colormap(np.where(c > 0, s / np.maximum(c, 1), np.nan), 0.0, 1.0, COVERAGE_COLORMAP)
    return np.where((c > 0)[:, None], heat, base)


LIGHT_NED = np.array([-0.3, -0.4, -1.0]) / np.linalg.norm([-0.3, -0.4, -1.0])
"""Unit direction toward the light baked into terrain colours: mostly from above, a little
from the north-west, so vertical walls facing any way keep some relief."""


def shaded_colors(vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray, *, light: np.ndarray = LIGHT_NED,
                  ambient: float = 0.45) -> np.ndarray:
    """(V, 3) uint8: ``colors`` times Lambert shading baked per vertex, ambient + (1 - ambient)
    |n . light| with n the area-weighted vertex normal (|.|: both sides of an open surface are
    lit). Drawn unlit, this shows the relief at a third of the per-pixel cost of the viewer's
    physically based lighting in a software-rendered browser."""
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 area: area weights
    vn = np.zeros_like(v)
    for k in range(3):
        np.add.at(vn, f[:, k], fn)
    norm = np.linalg.norm(vn, axis=1)
    vn = vn / np.where(norm > 0, norm, 1.0)[:, None]
    shade = ambient + (1.0 - ambient) * np.abs(vn @ np.asarray(light, dtype=float))
    return np.clip(np.round(np.asarray(colors, dtype=float) * shade[:, None]), 0, 255).astype(np.uint8)


# -------------------------------------------------------------------------------- GLB

_GL_FLOAT, _GL_UBYTE, _GL_UINT = 5126, 5121, 5125


def glb_bytes(vertices: np.ndarray, faces: np.ndarray, vertex_colors: np.ndarray | None = None, *,
              double_sided: bool = True, roughness: float = 0.9, unlit: bool = False) -> bytes:
    """A binary glTF 2.0 file of one triangle mesh: POSITION (float32), optional COLOR_0
    (RGB uint8 -> normalised RGBA), uint32 indices, one matte material (double-sided by
    default: terrain is an open surface seen from both sides; ``unlit`` adds
    KHR_materials_unlit, for colours with shading baked in). Coordinates as given (the
    viewer places it under the NED node)."""
    v = np.ascontiguousarray(vertices, dtype=np.float32)
    f = np.ascontiguousarray(faces, dtype=np.uint32)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise SceneError(f"glb: expected vertices (V, 3) and faces (F >= 1, 3), got {v.shape} and {f.shape}")
    if f.max() >= len(v):
        raise SceneError(f"glb: face index {int(f.max())} out of range for {len(v)} vertices")
    chunks: list[bytes] = []
    views, accessors = [], []
    offset = 0

    def add(data: bytes, target: int) -> int:
        nonlocal offset
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(data), "target": target})
        pad = (-len(data)) % 4
        chunks.append(data + b"\0" * pad)
        offset += len(data) + pad
        return len(views) - 1

    pos_view = add(v.tobytes(), 34962)
    accessors.append({"bufferView": pos_view, "componentType": _GL_FLOAT, "count": len(v), "type": "VEC3",
                      "min": v.min(axis=0).astype(float).tolist(), "max": v.max(axis=0).astype(float).tolist()})
    attributes = {"POSITION": 0}
    if vertex_colors is not None:
        c = np.asarray(vertex_colors, dtype=np.uint8)
        if c.shape != (len(v), 3):
            raise SceneError(f"glb: vertex_colors must be ({len(v)}, 3) uint8, got {c.shape}")
        rgba = np.ascontiguousarray(np.column_stack([c, np.full(len(v), 255, np.uint8)]))
        col_view = add(rgba.tobytes(), 34962)
        accessors.append({"bufferView": col_view, "componentType": _GL_UBYTE, "normalized": True,
                          "count": len(v), "type": "VEC4"})
        attributes["COLOR_0"] = len(accessors) - 1
    idx_view = add(f.reshape(-1).tobytes(), 34963)
    accessors.append({"bufferView": idx_view, "componentType": _GL_UINT, "count": int(f.size), "type": "SCALAR"})
    doc = {
        "asset": {"version": "2.0", "generator": "seasnake.server.scene"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": attributes, "indices": len(accessors) - 1, "material": 0, "mode": 4}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0,
                                                 "roughnessFactor": roughness}, "doubleSided": double_sided}],
        "buffers": [{"byteLength": offset}],
        "bufferViews": views,
        "accessors": accessors,
    }
    if unlit:
        doc["extensionsUsed"] = ["KHR_materials_unlit"]
        doc["materials"][0]["extensions"] = {"KHR_materials_unlit": {}}
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * ((-len(js)) % 4)
    binary = b"".join(chunks)
    total = 12 + 8 + len(js) + 8 + len(binary)
    return b"".join([
        struct.pack("<4sII", b"glTF", 2, total),
        struct.pack("<I4s", len(js), b"JSON"), js,
        struct.pack("<I4s", len(binary), b"BIN\0"), binary,
    ])


# ------------------------------------------------------------------------------- paths


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(K, 3) polyline -> (K-1, 2, 3) segments for ``add_line_segments`` (empty if K < 2)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(p) < 2:
        return np.zeros((0, 2, 3))
    return np.stack([p[:-1], p[1:]], axis=1)


def offset_point(hit_ned: np.ndarray, face_normal: np.ndarray, ray_dir_ned: np.ndarray, mode: str, offset_m: float) -> np.ndarray:
    """A waypoint from a click's hit point (3,) NED: ``mode="standoff"`` puts it ``offset_m``
    along the face normal turned toward the viewer (against the click ray), ``"altitude"``
    ``offset_m`` straight up."""
    hit = np.asarray(hit_ned, dtype=float)
    if mode == "standoff":
        n = np.asarray(face_normal, dtype=float)
        n = n / np.linalg.norm(n)
        if np.dot(n, ray_dir_ned) > 0:
            n = -n
        return hit + offset_m * n
    if mode == "altitude":
        return hit + offset_m * UP_NED
    raise SceneError(f"offset mode: {mode!r} is not 'standoff' or 'altitude'")


# ---------------------------------------------------------------------- mission document

PATTERNS = ("waypoints", "lawnmower", "wall_mapping")


def _convex_order_problem(ne: np.ndarray) -> str | None:
    """None if the polygon (k, 2) is strictly convex in the order given, else why not."""
    k = len(ne)
    cross = []
    for i in range(k):
        a, b, c = ne[i], ne[(i + 1) % k], ne[(i + 2) % k]
        cross.append((b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]))
    cross = np.array(cross)
    if np.any(np.abs(cross) < 1e-9):
        i = int(np.argmin(np.abs(cross)))
        return f"point {(i + 1) % k + 1} lies on the line through its neighbours"
    if not (np.all(cross > 0) or np.all(cross < 0)):
        major = np.sign(np.sum(np.sign(cross)))
        i = int(np.flatnonzero(np.sign(cross) != major)[0])
        return f"the polygon is not convex: it turns the other way at point {(i + 1) % k + 1}"
    return None


def mission_document(
    pattern: str,
    points_ned: np.ndarray,
    *,
    terrain_id: str | None,
    name: str = "drawn mission",
    offset_m: float = 2.5,
    speed_m_s: float = 0.3,
    hits_ned: np.ndarray | None = None,
    terrain_depth_range_m: tuple[float, float] | None = None,
) -> dict:
    """The MissionSpec (version 1) document for a drawn pattern.

    pattern: ``"waypoints"`` (points (k >= 2, 3) NED, m), ``"lawnmower"`` (the points' north/east
    as a convex polygon, k >= 3, altitude ``offset_m``) or ``"wall_mapping"`` (k >= 2 clicks
    on the wall: width = their horizontal span, margins from their depth range within
    ``terrain_depth_range_m`` (top, bottom depth of the terrain, m), stand-off ``offset_m``; the
    region is centred on the wall, as the segment defines it).
    The start pose is at the first point, heading along the first leg. Raises SceneError
    naming the problem (too few points, repeated points, non-convex polygon)."""
    p = np.asarray(points_ned, dtype=float).reshape(-1, 3)
    if pattern not in PATTERNS:
        raise SceneError(f"pattern: {pattern!r} is not one of {PATTERNS}")
    need = {"waypoints": 2, "lawnmower": 3, "wall_mapping": 2}[pattern]
    if len(p) < need:
        raise SceneError(f"{pattern}: needs at least {need} points, has {len(p)}")
    if not np.all(np.isfinite(p)):
        raise SceneError("points: contain non-finite values")
    for i in range(1, len(p)):
        if np.linalg.norm(p[i] - p[i - 1]) < 1e-3:
            raise SceneError(f"points {i} and {i + 1} coincide ({p[i].round(3).tolist()})")
    leg = p[1] - p[0]
    yaw = math.degrees(math.atan2(leg[1], leg[0])) if np.hypot(leg[0], leg[1]) > 1e-6 else 0.0
    start = {"position_ned_m": [round(float(x), 4) for x in p[0]], "yaw_deg": round(yaw, 3)}
    speed = float(speed_m_s)
    if pattern == "waypoints":
        seg: dict[str, Any] = {"type": "waypoints", "points_ned_m": [[round(float(x), 4) for x in q] for q in p],
                               "speed_m_s": speed}
    elif pattern == "lawnmower":
        ne = p[:, :2]
        why = _convex_order_problem(ne)
        if why:
            raise SceneError(f"lawnmower area: {why}; click the corners in order around the area")
        seg = {"type": "lawnmower", "polygon_ne_m": [[round(float(a), 4), round(float(b), 4)] for a, b in ne],
               "altitude_m": float(offset_m), "speed_m_s": speed}
    else:
        h = p if hits_ned is None else np.asarray(hits_ned, dtype=float).reshape(-1, 3)
        ne = h[:, :2]
        span = float(np.max(np.linalg.norm(ne[:, None, :] - ne[None, :, :], axis=2)))
        if span < 0.5:
            raise SceneError(f"wall region: the clicks span {span:.2f} m along the wall; need at least 0.5 m")
        seg = {"type": "wall_mapping", "standoff_m": float(offset_m), "width_m": round(span, 3), "speed_m_s": speed}
        if terrain_depth_range_m is not None:
            top, bottom = terrain_depth_range_m
            seg["margin_top_m"] = round(max(0.0, float(h[:, 2].min()) - top), 3)
            seg["margin_bottom_m"] = round(max(0.0, bottom - float(h[:, 2].max())), 3)
    doc: dict[str, Any] = {"version": 1, "name": name or "drawn mission", "start": start, "segments": [seg]}
    if terrain_id is not None:
        doc["terrain"] = str(terrain_id)
    return doc


# -------------------------------------------------------------------------------- plots


def decimate_series(n: int, max_points: int) -> np.ndarray:
    """Indices of at most ``max_points`` rows spread evenly over n rows (first and last kept)."""
    if n <= max_points:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max_points)).astype(int))


def cursor_plot_data(t: np.ndarray, series: Sequence[np.ndarray], t_now: float, y_range: tuple[float, float]) -> tuple[np.ndarray, ...]:
    """uPlot data (x, y_1..y_m, cursor) with a vertical line at ``t_now``: two rows at
    x = t_now are inserted (the series interpolated there) and the cursor series is NaN except
    at those two rows, where it spans ``y_range``."""
    t = np.asarray(t, dtype=float)
    k = int(np.searchsorted(t, t_now))
    x = np.concatenate([t[:k], [t_now, t_now], t[k:]])
    ys = []
    for y in series:
        y = np.asarray(y, dtype=float)
        yi = float(np.interp(t_now, t, y)) if len(t) else np.nan
        ys.append(np.concatenate([y[:k], [yi, yi], y[k:]]))
    cur = np.full(len(x), np.nan)
    cur[k], cur[k + 1] = y_range
    return (x, *ys, cur)


def y_range(series: Sequence[np.ndarray], pad: float = 0.05) -> tuple[float, float]:
    """Finite (min, max) over the series, padded by ``pad`` of the span (never empty)."""
    vals = np.concatenate([np.asarray(s, dtype=float).reshape(-1) for s in series]) if series else np.zeros(0)
    vals = vals[np.isfinite(vals)]
    if len(vals) == 0:
        return (-1.0, 1.0)
    lo, hi = float(vals.min()), float(vals.max())
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    d = (hi - lo) * pad
    return (lo - d, hi + d)


def summary_markdown(summary: Mapping[str, Any]) -> str:
    """A run summary (nested dict of numbers, strings, lists) as a two-column markdown table."""
    if not summary:
        return "_no summary_"
    rows = []

    def fmt(v):
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, float):
            return "NaN" if math.isnan(v) else f"{v:.4g}"
        if isinstance(v, (list, tuple)):
            return ", ".join(fmt(x) for x in v[:8]) + (" ..." if len(v) > 8 else "")
        return str(v).replace("|", "/")

    def walk(prefix, d):
        for k, v in d.items():
            key = f"{prefix}{k}"
            if isinstance(v, Mapping):
                walk(key + ".", v)
            else:
                rows.append(f"| {key} | {fmt(v)} |")

    walk("", summary)
    return "| quantity | value |\n| --- | --- |\n" + "\n".join(rows)
