"""Pipeline inspection in U-shape (issue guidance, mission check 3): the middle link straddles
the pipe at a height above its top, the head hangs on one side with the camera tilted in and
down at the pipe; one pass along the whole pipe, a 180 deg turn of the U about the vertical
beyond the far end, and a pass back with the head on the other side.

Why two passes: a camera with a 60 deg incidence limit sees from one side at most about 2/3 of
the pipe's upper half (the far upper quarter is hidden or too oblique), so the far side needs a
view from the other side. The shape puts the camera at about 45 deg elevation, ~1.7 m from the
pipe axis: from one side it sees the faces from the near side's equator to a little past the
top, and the two passes overlap across the top.

Frames NED, metres, seconds. The body point tracked is the centre of link 3 (the control link),
exactly over the pipe axis (lateral offset 0): that is the point ``pipeline_track`` raises over
the pipe, and the lateral error is measured there (the camera's offset from its nominal
~1.2 m to the side is reported as well: it follows from link 3 and the held shape).
Lateral figures are taken only while link 3 is over the pipe (its foot on the centreline
strictly between the ends), not in the overrun and turn beyond the far end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from seasnake.errors import SeasnakeError
from seasnake.guidance.patterns import pipeline_from_sidecar, pipeline_track
from seasnake.robot.model import RobotModel
from seasnake.sim.inspection import InspectionRun

DOWN = np.array([0.0, 0.0, 1.0])


class PipelineMissionError(SeasnakeError, ValueError):
    """A shape, mesh or run that cannot make the pipeline inspection; names the check and value."""


def pipeline_shape(robot: RobotModel, head_pitch_deg: float = 75.0, neck_pitch_deg: float = 60.0) -> np.ndarray:
    """(n_joints,) rad: the inspection U. Joints 3 and 4 (tail side) at the U-shape's 45 deg;
    joint 2 pitch ``neck_pitch_deg`` and joint 1 pitch ``head_pitch_deg`` curl the head in, so
    with link 3 level the camera axis points in and down at 45 deg from about 1.2 m to the side
    and 1.7 m below link 3 (75/60 deg: the pipe axis is 2.87 m below link 3 on the camera axis,
    1.67 m from the camera; ``camera_geometry`` gives the figures)."""
    q = np.asarray(robot.u_shape(), float).copy()
    q[0], q[2] = math.radians(head_pitch_deg), math.radians(neck_pitch_deg)
    return q


def camera_geometry(robot: RobotModel, q_joints: np.ndarray) -> dict[str, float]:
    """Camera in the frame of link 3 (x toward the head side, z down) for the shape ``q_joints``:
    where its axis crosses the plane x = 0 (the vertical plane of the pipe axis under link 3).

    Keys: depth_below_link3_m (of that crossing: the pipe axis depth below link 3 that centres
    the pipe in the image), range_m (camera to the crossing), elevation_deg (camera axis below
    horizontal), camera_x_m, camera_z_m.
    """
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(q_joints=q_joints))
    C = data.oMf[robot.link_frame_ids[2]].actInv(data.oMf[robot.camera_frame_id])
    x, z = C.translation[0], C.translation[2]
    ax, az = C.rotation[0, 0], C.rotation[2, 0]
    if ax >= 0:
        raise PipelineMissionError(f"q_joints: the camera axis points away from the U's middle (x component {ax:.3f})")
    t = -x / ax
    return {
        "depth_below_link3_m": float(z + t * az), "range_m": float(t),
        "elevation_deg": float(math.degrees(math.atan2(az, -ax))), "camera_x_m": float(x), "camera_z_m": float(z),
    }


def upper_half_faces(mesh, sidecar: dict) -> np.ndarray:
    """(F,) indices of the pipe's tube faces whose outward normal points up (normal_d < 0):
    the target surface. The tube faces are the sidecar's ``pipe.face_index_range``; outward
    is checked against the direction from the pipe axis (the generator orients them so)."""
    lo, hi = sidecar["pipe"]["face_index_range"]
    idx = np.arange(lo, hi)
    n = mesh.face_normals[idx]
    C, _ = pipeline_from_sidecar(sidecar)
    c = mesh.triangles_center[idx]
    # nearest centreline sample (0.5 m spacing; a ring lies within 0.25 m of one)
    k = np.argmin(((c[:, None, :2] - C[None, :, :2]) ** 2).sum(-1), axis=1)
    radial = c - C[k]
    out = np.einsum("ij,ij->i", n, radial)
    if np.mean(out > 0) < 0.99:
        raise PipelineMissionError(f"pipeline mesh: only {np.mean(out > 0):.1%} of the tube normals point outward")
    return idx[n[:, 2] < 0]


def _smoothstep(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class UTurnReference:
    """Two passes over a track with a turn in place between them: the reference of the
    control link (position and rotation) against reference time.

    track_n: (K, 3) NED points (the control link over the pipe axis), travelled forward, then
    ``overrun_m`` further along the end's horizontal tangent (free water beyond the pipe end),
    a ``turn_s`` turn of the U by 180 deg about the vertical there (the head swings through the
    side beyond the end, away from the pipe), and back along the same points. The control link's
    x axis is horizontal, across the track, on the starboard side of the direction of travel
    (so the head is on opposite sides in the two passes); its tangent is the chord over
    +-``tangent_window_m`` (smooth through the bend)."""

    track_n: np.ndarray
    speed_m_s: float
    overrun_m: float = 2.5
    turn_s: float = 120.0
    tangent_window_m: float = 1.0

    def __post_init__(self):
        P = np.asarray(self.track_n, float)
        t_end = P[-1] - P[-2]
        t_end[2] = 0.0
        t_end /= np.linalg.norm(t_end)
        P = np.vstack([P, P[-1] + self.overrun_m * t_end])
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
        object.__setattr__(self, "_P", P)
        object.__setattr__(self, "_cum", cum)

    @property
    def pass_s(self) -> float:
        return float(self._cum[-1] / self.speed_m_s)

    @property
    def duration_s(self) -> float:
        return 2.0 * self.pass_s + self.turn_s

    def _point(self, s: float) -> np.ndarray:
        s = min(max(s, 0.0), self._cum[-1])
        return np.array([np.interp(s, self._cum, self._P[:, j]) for j in range(3)])

    def _across(self, s: float) -> np.ndarray:
        """Horizontal unit vector starboard of the forward tangent at arc length s."""
        w = self.tangent_window_m
        t = self._point(s + w) - self._point(s - w)
        t[2] = 0.0
        x = np.cross(DOWN, t / np.linalg.norm(t))
        return x / np.linalg.norm(x)

    def _rotation(self, x: np.ndarray) -> np.ndarray:
        return np.column_stack([x, np.cross(DOWN, x), DOWN])

    def first_pass(self) -> "UTurnFirstPass":
        """This reference's first pass only."""
        return UTurnFirstPass(self)

    def phase(self, t: float) -> tuple[int, float]:
        """(0: pass out, 1: turn, 2: pass back, arc length s along the forward path m)."""
        T, L = self.pass_s, self._cum[-1]
        if t < T:
            return 0, self.speed_m_s * max(t, 0.0)
        if t < T + self.turn_s:
            return 1, L
        return 2, max(0.0, L - self.speed_m_s * (t - T - self.turn_s))

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(p (3,) m, v (3,) m/s) of the control link at reference time t."""
        ph, s = self.phase(t)
        p = self._point(s)
        if ph == 1 or (ph == 2 and s <= 0.0):
            return p, np.zeros(3)
        k = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(self._cum) - 2))
        d = self._P[k + 1] - self._P[k]
        v = d / np.linalg.norm(d) * self.speed_m_s
        return p, (v if ph == 0 else -v)

    def attitude(self, t: float) -> np.ndarray:
        """(3, 3) rotation of the control link (NED) at reference time t."""
        ph, s = self.phase(t)
        x_out = self._across(s)
        if ph == 0:
            return self._rotation(x_out)
        if ph == 2:
            return self._rotation(-x_out)
        # turn: yaw from x_out to -x_out through the forward tangent (the head swings beyond
        # the pipe end); x_out is starboard of the tangent, so the yaw decreases by pi
        a = -math.pi * _smoothstep((t - self.pass_s) / self.turn_s)
        c, sn = math.cos(a), math.sin(a)
        Rz = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
        return self._rotation(Rz @ x_out)


@dataclass(frozen=True)
class UTurnFirstPass:
    """The first pass of a UTurnReference only (a pipeline mission with ``two_passes: false``):
    held at the far end (before the turn) once the pass is done."""

    ref: UTurnReference

    @property
    def duration_s(self) -> float:
        return self.ref.pass_s

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return self.ref.at(min(t, self.ref.pass_s))

    def attitude(self, t: float) -> np.ndarray:
        return self.ref.attitude(min(t, self.ref.pass_s - 1e-9))


@dataclass(frozen=True)
class PipelineResult:
    lateral_rms_m: float  # RMS horizontal offset of link 3 from the pipe axis, over both passes
    lateral_max_m: float
    camera_lateral_rms_m: float  # RMS of the camera's horizontal offset minus its nominal
    coverage: float  # seen share of the pipe's upper half
    coverage_pass1: float  # after the first pass (one side)
    min_clearance_m: float
    collided: bool
    sim_time_s: float
    mean_speed_m_s: float  # along the pipe, over both passes
    cpu_s: float
    run: InspectionRun


def _horizontal_offsets(points: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(signed horizontal distance (n,) m to the centreline polyline, starboard of its
    direction positive; fractional arc parameter (n,) in [0, K-1]) of points (n, 3)."""
    A, B = centre[:-1, :2], centre[1:, :2]
    d = B - A
    L2 = (d**2).sum(1)
    p = points[:, None, :2]
    u = np.clip(((p - A) * d).sum(-1) / L2, 0.0, 1.0)
    foot = A + u[..., None] * d
    dist2 = ((p - foot) ** 2).sum(-1)
    k = np.argmin(dist2, axis=1)
    i = np.arange(len(points))
    side = np.sign(d[k, 0] * (p[i, 0, 1] - A[k, 1]) - d[k, 1] * (p[i, 0, 0] - A[k, 0]))
    return side * np.sqrt(dist2[i, k]), k + u[i, k]


def _figures(robot, run: InspectionRun, centre, geo, sample_every_s, cpu_s) -> PipelineResult:
    every = max(1, int(round(sample_every_s / (run.t[1] - run.t[0]))))
    data = robot.model.createData()
    Q, t_s = run.q[::every], run.t[::every]
    p3, pc = np.zeros((len(Q), 3)), np.zeros((len(Q), 3))
    for i, q in enumerate(Q):
        pin.framesForwardKinematics(robot.model, data, q)
        p3[i] = data.oMf[robot.link_frame_ids[2]].translation
        pc[i] = data.oMf[robot.camera_frame_id].translation
    lat3, u3 = _horizontal_offsets(p3, centre)
    latc, _ = _horizontal_offsets(pc, centre)
    # over the pipe: link 3's foot strictly inside the centreline (not the overrun and turn)
    end = len(centre) - 1
    on = (u3 > 0.0) & (u3 < end)
    if not on.any():
        raise PipelineMissionError("pipeline mission: link 3 never came over the pipe")
    # the camera's nominal offset is geo camera_x_m on the head's side (either pass)
    cam_err = np.abs(latc) - abs(geo["camera_x_m"])
    # the first pass ends when link 3 first passes the far end of the pipe
    k_end = int(np.argmax(u3 >= end)) if np.any(u3 >= end) else len(u3) - 1
    j = min(int(np.searchsorted(run.t_monitor, t_s[k_end])), len(run.coverage) - 1)
    back = np.flatnonzero(on & (np.arange(len(u3)) > k_end))
    t_pass = (t_s[k_end] - t_s[np.flatnonzero(on)[0]]) + (np.ptp(t_s[back]) if len(back) else 0.0)
    length = float(np.sum(np.linalg.norm(np.diff(centre[:, :2], axis=0), axis=1)))
    return PipelineResult(
        lateral_rms_m=float(np.sqrt(np.mean(lat3[on] ** 2))),
        lateral_max_m=float(np.max(np.abs(lat3[on]))),
        camera_lateral_rms_m=float(np.sqrt(np.mean(cam_err[on] ** 2))),
        coverage=float(run.coverage[-1]),
        coverage_pass1=float(run.coverage[j]),
        min_clearance_m=float(np.nanmin(run.clearance_m)),
        collided=bool(run.collided),
        sim_time_s=float(run.t[-1]),
        mean_speed_m_s=(2.0 if len(back) else 1.0) * length / max(t_pass, 1e-9),
        cpu_s=cpu_s,
        run=run,
    )
