"""The thesis case studies (chapters 4-5, SPEC.md) and the numbers that judge them.

Each case: a shape (straight or U), a commanded axis (surge, sway, heave), full joystick
for 20 s, 60 s rest, full joystick the other way for 20 s, with all thrusters or with
thruster 7 failed. ``run_profile`` runs every case under one damping profile (SPEC.md:
``physical`` and ``thesis_eq260``); ``findings`` turns those runs into the six findings of
SPEC.md, each with the measured figures, the threshold, whether it holds and, where it does
not, the physical reason (a finding that does not hold for no stated reason is a regression).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from seasnake.control.allocation import attainable_scale
from seasnake.control.speed import drag_exponent
from seasnake.physics.hydro import LinkHydro
from seasnake.physics.simulator import Plant
from seasnake.robot.model import RobotModel, build_model
from seasnake.robot.spec import HYDRO_PROFILES, RobotSpec, eely500
from seasnake.sim.engine import Trace, simulate
from seasnake.sim.joystick import thesis_schedule
from seasnake.sim.laws import JoystickController

AXES = ("surge", "sway", "heave")
SHAPES = ("straight", "U")
LEAD_S, COMMAND_S, REST_S = 2.0, 20.0, 60.0
DURATION_S = LEAD_S + 2 * COMMAND_S + REST_S + 10.0
FINDINGS_DURATION_S = LEAD_S + COMMAND_S
"""The findings read the first command window only; a run this long gives them the same
numbers (the runs are deterministic) at a fifth of the cost (tests use it)."""
REST_TILT_S = 1500.0  # simulated rest of finding 5 (converged to 0.5% at 600 s in both profiles)
STEADY_S = 5.0  # end of the first command window taken as steady state (finding 6)
FAILED_THRUSTER = 7
PROFILES = HYDRO_PROFILES  # ("physical", "thesis_eq260"): every case runs in both
# BODY axis about which the heading turns: z when straight; in U-shape the head points down,
# so the heading is the BODY roll angle (thesis 4.3, Figure 4.19)
HEADING_AXIS = {"straight": 2, "U": 0}


@dataclass(frozen=True)
class Case:
    shape: str
    axis: str
    failed: tuple[int, ...] = ()
    feedforward: bool | None = None  # None: as the robot file says

    @property
    def name(self) -> str:
        f = f"_t{'_'.join(map(str, self.failed))}_failed" if self.failed else ""
        ff = "" if self.feedforward is None else ("_ff" if self.feedforward else "_thesis_gains")
        return f"{self.shape}_{self.axis}{f}{ff}"


def shape_joints(robot: RobotModel, shape: str) -> np.ndarray:
    if shape == "straight":
        return robot.straight()
    if shape == "U":
        return robot.u_shape()
    raise ValueError(f"unknown shape {shape!r}: use 'straight' or 'U'")


def initial_configuration(robot: RobotModel, shape: str) -> np.ndarray:
    """Head at the origin; in U-shape the head is pitched -90 deg so the middle link is level
    (SPEC.md: the BODY frame is pitched 90 deg, head and tail pointing down)."""
    qj = shape_joints(robot, shape)
    if shape == "U":
        half = -np.pi / 4  # Ry(-90 deg) as a quaternion w, x, y, z
        return robot.configuration(quat_wxyz=[np.cos(half), 0.0, np.sin(half), 0.0], q_joints=qj)
    return robot.configuration(q_joints=qj)


def run_case(
    case: Case, robot: RobotModel | None = None, plant_kw: dict | None = None, duration_s: float = DURATION_S
) -> Trace:
    robot = robot or build_model(eely500())
    plant = Plant.create(robot, case.failed, **(plant_kw or {}))
    schedule = thesis_schedule(AXES.index(case.axis), COMMAND_S, REST_S, LEAD_S)
    return _fly(plant, schedule, duration_s, case.shape, case.feedforward)


def _fly(plant: Plant, schedule, duration_s: float, shape: str, feedforward: bool | None = None) -> Trace:
    """One case through the engine: joystick speed PID, from rest in the case's shape."""
    q0 = initial_configuration(plant.robot, shape)
    ctrl = JoystickController(plant, schedule, feedforward)
    return simulate(plant, ctrl, duration_s, state0=plant.initial_state(q0), shape=shape_joints(plant.robot, shape))


def run_rest(shape: str, robot: RobotModel, duration_s: float = DURATION_S) -> Trace:
    """The same closed loop with the joystick released throughout: the drift of the unforced
    robot (in U-shape, the swing toward finding 5's rest tilt) against which a case's
    rotations are read."""
    return _fly(Plant.create(robot), (), duration_s, shape)


def command_window(run: Trace, which: int = 0) -> np.ndarray:
    """Boolean mask of the first (0) or the reversed (1) command window."""
    t0 = LEAD_S if which == 0 else LEAD_S + COMMAND_S + REST_S
    return (run.t >= t0) & (run.t < t0 + COMMAND_S)


def body_rotation_vectors(run: Trace) -> np.ndarray:
    """(n, 3) rad: attitude relative to the start, as the rotation vector log(R0^T R(t))
    in the initial BODY axes [roll, pitch, yaw] (valid at pitch 90 deg, unlike Euler)."""
    R0 = pin.Quaternion(run.q[0, 6], *run.q[0, 3:6]).toRotationMatrix()
    out = np.empty((run.t.size, 3))
    for i, qi in enumerate(run.q):
        R = pin.Quaternion(qi[6], *qi[3:6]).toRotationMatrix()
        out[i] = pin.log3(R0.T @ R)
    return out


def displacement_body0(run: Trace) -> np.ndarray:
    """(n, 3) m: head position relative to the start, in the initial BODY axes."""
    R0 = pin.Quaternion(run.q[0, 6], *run.q[0, 3:6]).toRotationMatrix()
    return (run.p_n - run.p_n[0]) @ R0


def mean_speed_along(run: Trace, axis: int) -> float:
    """m/s: mean body velocity along ``axis`` over the first command window."""
    return float(run.nu[command_window(run), axis].mean())


@dataclass(frozen=True)
class Finding:
    number: int
    title: str
    thesis: str
    measured: str
    passed: bool  # the finding holds, by the threshold stated in ``measured``
    profile: str = ""  # damping profile it was measured in
    why: str = ""  # when it does not hold: the physical reason, from the measured figures
    values: dict[str, float] = field(default_factory=dict, compare=False)  # the figures, SI or deg

    @property
    def explained(self) -> bool:
        """Holds, or does not hold for a stated physical reason."""
        return self.passed or bool(self.why)


@dataclass(frozen=True)
class ProfileRuns:
    """Every thesis case under one damping profile: our controller (keyed by Case.name), the
    thesis controller (``thesis_gain_spec``, keyed shape_axis) and the released joystick."""

    profile: str
    robot: RobotModel
    runs: dict[str, Trace]
    thesis_runs: dict[str, Trace]
    rest_runs: dict[str, Trace]  # keyed by shape, thesis controller


def run_profile(
    profile: str, spec: RobotSpec | None = None, duration_s: float = DURATION_S, progress=None
) -> ProfileRuns:
    """Run all cases (``all_cases``), the thesis controller in every shape and axis, and a
    rest run per shape, with the robot's damping ``profile`` selected."""
    spec = (spec or eely500()).with_hydrodynamics_profile(profile)
    robot = build_model(spec)
    thesis_robot = build_model(thesis_gain_spec(spec))
    say = progress or (lambda _m: None)
    runs = {}
    for case in all_cases():
        say(f"  [{profile}] case {case.name}")
        runs[case.name] = run_case(case, robot, duration_s=duration_s)
    thesis_runs = {}
    for shape in SHAPES:
        for axis in AXES:
            say(f"  [{profile}] case {shape}_{axis} with the thesis controller")
            thesis_runs[f"{shape}_{axis}"] = run_case(Case(shape, axis), thesis_robot, duration_s=duration_s)
    rest_runs = {shape: run_rest(shape, thesis_robot, duration_s) for shape in SHAPES}
    return ProfileRuns(profile, robot, runs, thesis_runs, rest_runs)


def u_shape_pitch_moment(robot: RobotModel) -> tuple[float, float]:
    """(simulated, analytic) N m: restoring moment about the BODY y axis at rest in the U-shape
    with the middle link level, and delta (W5 - W1) of thesis eq. 4.3."""
    plant = Plant.create(robot)
    q = initial_configuration(robot, "U")
    from seasnake.physics import kernel

    _, rhs, _, _ = kernel.eom_terms(
        q, np.zeros(robot.nv), np.zeros(robot.spec.n_thrusters), np.zeros(robot.n_joints), np.zeros(3), *plant._args
    )
    spec = robot.spec
    W = spec.link_masses_kg * spec.environment.gravity_m_s2
    delta = float(np.linalg.norm(np.asarray(spec.mass.cb_offset_m) - np.asarray(spec.mass.cg_offset_m)))
    return float(rhs[4]), delta * float(W[-1] - W[0])


def u_shape_rest_tilt(robot: RobotModel, duration_s: float = 1500.0) -> tuple[float, float]:
    """(simulated, equilibrium) rad: pitch of the middle link (about the BODY y axis, which
    the pitch joints keep parallel) in the U-shape at rest, no thrust, joints held by the PD.

    simulated: after ``duration_s`` of simulation (the pitch mode is overdamped, time
    constant ~ D/K ~ 10^2 s, so it needs minutes); equilibrium: the root of the restoring
    moment about the BODY y axis for the rigid U rotated about that axis (bisection)."""
    from seasnake.control.joint import JointGains, joint_pd
    from seasnake.physics import kernel

    plant = Plant.create(robot)
    q_u = initial_configuration(robot, "U")
    zeros = (np.zeros(robot.nv), np.zeros(robot.spec.n_thrusters), np.zeros(robot.n_joints), np.zeros(3))

    def moment(theta: float) -> float:
        q = pin.integrate(robot.model, q_u, np.r_[0, 0, 0, 0, theta, 0, np.zeros(robot.n_joints)])
        return float(kernel.eom_terms(q, *zeros, *plant._args)[1][4])

    lo, hi = -0.5, 0.5
    if moment(lo) * moment(hi) > 0:
        raise RuntimeError("no U-shape pitch equilibrium within +-0.5 rad")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if moment(lo) * moment(mid) > 0 else (lo, mid)
    equilibrium = 0.5 * (lo + hi)

    jg = JointGains.from_spec(robot.spec.control)
    qd = robot.u_shape()
    s = plant.initial_state(q_u)
    zero = np.zeros(robot.spec.n_thrusters)
    for _ in range(int(round(duration_s / plant.dt))):
        s = plant.step(s, zero, joint_pd(jg, s.q[7:], s.zeta[6:], qd))
    # measure the middle link: the head also turns by the joint-1 deflection under load
    data = robot.model.createData()
    f3 = robot.link_frame_ids[robot.spec.n_links // 2]
    pin.framesForwardKinematics(robot.model, data, q_u)
    R0 = data.oMf[f3].rotation.copy()
    pin.framesForwardKinematics(robot.model, data, s.q)
    return float(pin.log3(R0.T @ data.oMf[f3].rotation)[1]), equilibrium


def u_shape_pitch_stiffness(robot: RobotModel) -> float:
    """N m/rad: restoring stiffness of the rigid U about the BODY y axis, from the CB heights
    above the CGs (finite difference of the restoring moment)."""
    plant = Plant.create(robot)
    from seasnake.physics import kernel

    eps = 1e-5
    out = []
    for s in (+1, -1):
        q = pin.integrate(robot.model, initial_configuration(robot, "U"), np.r_[0, 0, 0, 0, s * eps, 0, np.zeros(robot.n_joints)])
        _, rhs, _, _ = kernel.eom_terms(
            q, np.zeros(robot.nv), np.zeros(robot.spec.n_thrusters), np.zeros(robot.n_joints), np.zeros(3), *plant._args
        )
        out.append(rhs[4])
    return -float((out[0] - out[1]) / (2 * eps))


def all_cases() -> list[Case]:
    cases = []
    for shape in SHAPES:
        for axis in AXES:
            cases.append(Case(shape, axis))
            cases.append(Case(shape, axis, (FAILED_THRUSTER,)))
    return cases


def thesis_gain_spec(spec: RobotSpec) -> RobotSpec:
    """The robot with the thesis's controller unchanged: Table B.1 gains, K_i = 0, no
    feed-forward (same rated thrusters, same damping profile)."""
    c = replace(spec.control, kp_linear=0.5, kp_angular=0.1, ki_linear=0.0, ki_angular=0.0,
                kd_linear=0.2, kd_angular=0.05, damping_feedforward=False)
    return spec.with_changes(control=c)


ROTATION_NAMES = ("roll", "pitch", "yaw")  # body_rotation_vectors' axes


def thrust_share(thrust: np.ndarray, spec: RobotSpec) -> np.ndarray:
    """(n, r): |T| as a share of the rating in its direction (the forward limit for T >= 0,
    the reverse limit for T < 0); thrust (n, r) N."""
    return np.where(thrust >= 0.0, thrust / spec.max_thrust_n, thrust / spec.min_thrust_n)


def surge_margin(robot: RobotModel, speed_m_s: float) -> tuple[float, float, float]:
    """(s, n, X) for steady surge at ``speed_m_s`` in the straight shape: the thrusters can
    produce s times its velocity-dependent wrench tau_ff (``attainable_scale``, up to 1000),
    tau_ff grows as speed^n (``drag_exponent``: 1 linear, 2 quadratic) and X N is its surge
    force. s < 1/0.9 means the joystick loop cuts the command (``attainable_command``)."""
    plant = Plant.create(robot)
    q = initial_configuration(robot, "straight")
    nu = np.array([speed_m_s, 0.0, 0.0, 0.0, 0.0, 0.0])
    _, ff, B6 = plant.control_terms(q, nu)
    _, ff_half, _ = plant.control_terms(q, 0.5 * nu)
    tb = plant.thrusters
    weights = np.asarray(robot.spec.control.allocation_weights)
    s = attainable_scale(B6, ff, tb.max_thrust_n, tb.alive, weights, s_max=1000.0, rel_tol=1e-6, u_min=tb.min_thrust_n)
    return s, drag_exponent(ff, ff_half), float(ff[0])


def drag_centre_offset(robot: RobotModel) -> float:
    """m along BODY x in the straight shape: the centre of the cross-flow drag strips (their
    lengths: l_h in profile ``physical``, l in ``thesis_eq260``) minus the centre of mass
    (rigid and added mass both go with the link length l); positive toward the head."""
    hydro = LinkHydro.from_spec(robot.spec)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, initial_configuration(robot, "straight"))
    x = np.array([data.oMf[f].translation[0] for f in robot.link_frame_ids])
    w = hydro.strip_w.sum(axis=1)
    m = robot.spec.link_masses_kg
    return float(w @ x / w.sum() - m @ x / m.sum())


def drag_depth_below_cg(robot: RobotModel, shape: str, nu: np.ndarray) -> float:
    """m: how far below the robot's centre of gravity the horizontal velocity-dependent force
    of steady motion ``nu`` (6,) BODY acts, in ``shape`` at its initial pose (the lever by
    which that force pitches or rolls the robot against its restoring stiffness)."""
    plant = Plant.create(robot)
    q = initial_configuration(robot, shape)
    _, ff, _ = plant.control_terms(q, np.asarray(nu, float))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    pos = np.array([data.oMf[f].translation for f in robot.link_frame_ids])
    m = robot.spec.link_masses_kg
    cg = m @ pos / m.sum()
    R, p_head = data.oMf[robot.link_frame_ids[0]].rotation, pos[0]
    F = R @ ff[:3]
    M = R @ ff[3:] - np.cross(cg - p_head, F)  # about the CG, NED
    # a force F at (0, 0, z) from the CG has the moment (-z F_y, z F_x, 0)
    return float((M[1] * F[0] - M[0] * F[1]) / (F[0] ** 2 + F[1] ** 2))


def findings(p: ProfileRuns, rest_tilt_s: float = REST_TILT_S) -> list[Finding]:
    """The six findings of SPEC.md as numbers, in the damping profile of ``p`` (``run_profile``,
    runs of at least FINDINGS_DURATION_S). The thresholds are the same in both profiles. A
    finding that does not hold gets its reason in ``why`` only when the measured figures show
    the known physical one; otherwise ``why`` stays empty (``explained`` is False)."""
    runs, thesis_runs, robot, prof = p.runs, p.thesis_runs, p.robot, p.profile
    spec = robot.spec
    deg = np.degrees
    k_pitch = u_shape_pitch_stiffness(robot)
    out: list[Finding] = []
    # 1. straight surge stays on a straight line
    run = runs["straight_surge"]
    d = displacement_body0(run)
    w = command_window(run)
    travelled = float(np.abs(d[w, 0]).max())
    lateral = float(np.hypot(d[w, 1], d[w, 2]).max())
    rot = float(np.abs(body_rotation_vectors(run)[w]).max())
    out.append(Finding(1, "Straight-shape surge stays on a straight line",
                       "negligible change of the other DOFs",
                       f"lateral deviation {lateral:.4f} m over {travelled:.2f} m ({100 * lateral / travelled:.3f}%, "
                       f"limit 2%); max attitude change {deg(rot):.3f} deg",
                       lateral < 0.02 * travelled, prof,
                       values={"lateral_m": lateral, "travelled_m": travelled, "attitude_deg": float(deg(rot))}))
    # 2. pure surge: top/bottom thrusters give more thrust than the side pair
    thr = np.abs(run.thrust[w]).mean(axis=0)
    tb = float(thr[[0, 1, 4, 5, 8, 9]].mean())
    side = float(thr[[2, 3, 6, 7, 10, 11]].mean())
    out.append(Finding(2, "Surge needs more top/bottom thrust than side thrust",
                       "top/bottom pair cancels the side pair's roll moment: 0.25 T vs 0.20 T lever",
                       f"mean |thrust| top/bottom {tb:.1f} N vs side {side:.1f} N (ratio {tb / side:.3f}; lever ratio "
                       f"{0.25 / 0.20:.2f})", tb > side, prof, values={"top_bottom_n": tb, "side_n": side}))
    # 3. sway couples into yaw, heave into pitch, both shapes (thesis controller, as in Gazebo)
    parts, small, masked, held, values = [], [], [], {}, {}
    unexplained = False
    for shape in SHAPES:
        heading = HEADING_AXIS[shape]
        rest_run = p.rest_runs[shape]
        rest = np.abs(body_rotation_vectors(rest_run)[command_window(rest_run)]).max(axis=0)
        values[f"{shape}_rest_deg"] = float(deg(rest.max()))
        for axis, coupled, label in (("sway", heading, "heading"), ("heave", 1, "pitch")):
            key = f"{shape}_{axis}"
            run = thesis_runs[key]
            rv = body_rotation_vectors(run)[command_window(run)]
            peak = np.abs(rv).max(axis=0)
            signed = rv[np.argmax(np.abs(rv[:, coupled])), coupled]
            others = [k for k in range(3) if k != coupled]
            other = max(others, key=lambda k: peak[k])
            ours = np.abs(body_rotation_vectors(runs[key])[command_window(runs[key])]).max()
            held[key] = bool(np.argmax(peak) == coupled and peak[coupled] > np.radians(1.0))
            values.update({f"{key}_coupled_deg": float(deg(peak[coupled])), f"{key}_other_deg": float(deg(peak[other])),
                           f"{key}_ours_deg": float(deg(ours))})
            if not held[key]:
                if peak[coupled] <= np.radians(1.0):
                    small.append(f"{shape} {axis} {label} {deg(peak[coupled]):.2f} deg")
                elif peak[other] <= rest[other]:
                    masked.append(f"in {shape} {axis} the largest rotation is {ROTATION_NAMES[other]} "
                                  f"({deg(peak[other]):.2f} deg), no more than the unforced robot's drift in the "
                                  f"same window ({deg(rest[other]):.2f} deg: the swing toward finding 5's rest tilt)")
                else:
                    unexplained = True
            parts.append(f"{shape} +{axis}: {label} {deg(signed):+.2f} deg (largest other axis "
                         f"{ROTATION_NAMES[other]} {deg(peak[other]):.2f} deg; our controller holds it to "
                         f"{deg(ours):.2f} deg): {'holds' if held[key] else 'does not hold'}")
    ok3 = all(held.values())
    why3 = ""
    if not ok3 and not unexplained:
        bits = []
        if small:
            offset = drag_centre_offset(robot)
            bits.append(
                ", ".join(small) + f" {'stays' if len(small) == 1 else 'stay'} at or below the 1 deg threshold: the thesis's coupling came largely from "
                "eq. 2.60's sway-yaw and heave-pitch couplings, which belong to the link's end but were applied at its "
                "centre (in the thesis's Gazebo model, and here before the correction: -3.66 deg heading in straight "
                "sway, +3.52 deg pitch in straight heave); with the damping centred, one link in sway feels no yaw "
                "moment, so little is left"
                + (f", mostly from the centre of cross-flow drag lying {1000 * abs(offset):.0f} mm "
                   f"{'ahead of' if offset > 0 else 'behind'} the centre of mass (the joint modules carry drag, not "
                   "mass), which the thesis controller's rate-only angular loop lets drift" if abs(offset) >= 0.005 else ""))
        bits += masked
        if held["U_heave"]:
            u_heave = thesis_runs["U_heave"]
            v = float(u_heave.nu[command_window(u_heave), 2].mean())
            depth = drag_depth_below_cg(robot, "U", np.array([0.0, 0.0, v, 0.0, 0.0, 0.0]))
            values["U_heave_drag_depth_m"] = depth
            bits.append(f"heave does pitch the U-shape ({values['U_heave_coupled_deg']:.1f} deg): it moves the U "
                        f"horizontally, the hanging head and tail links broadside, so the drag acts {depth:.2f} m below "
                        f"the centre of gravity, against a hydrostatic pitch stiffness of only {k_pitch:.0f} N m/rad "
                        "(a coupling of the shape, not of the damping)")
        why3 = "; ".join(bits)
        why3 = why3[0].upper() + why3[1:] + "."
    out.append(Finding(3, "Sway couples into yaw (heading), heave into pitch",
                       "slender-body subsystems: large heading change in sway, pitch change in heave; in U-shape "
                       "the heading is the BODY roll angle (thesis 4.3)",
                       "with the thesis controller: " + "; ".join(parts) + " (rotations in the initial BODY axes, "
                       "peak over the 20 s command; holds: the coupled axis is the largest and above 1 deg)",
                       ok3, prof, why3, values))
    # 4. thruster 7 failed: still controllable, >= 80% of nominal speed
    parts, below, values = [], [], {}
    k_js = spec.control.k_js_m_s
    for shape in SHAPES:
        for k, a in enumerate(AXES):
            nominal_run = runs[f"{shape}_{a}"]
            nominal = mean_speed_along(nominal_run, k)
            failed = mean_speed_along(runs[f"{shape}_{a}_t{FAILED_THRUSTER}_failed"], k)
            frac = failed / nominal
            cmd = float(np.abs(nominal_run.nu_cmd[command_window(nominal_run), k]).min())
            values[f"{shape}_{a}_fraction"] = frac
            if frac < 0.8:
                below.append((shape, a, frac, cmd))
            parts.append(f"{shape} {a} {100 * frac:.0f}%")
    ok4 = not below
    why4 = ""
    fracs = list(values.values())
    if below and min(fracs) > 0.0 and all(cmd < k_js * (1.0 - 1e-6) for *_, cmd in below):
        why4 = (f"The robot is thrust-limited in this profile: with all thrusters the command saturation already cuts "
                f"the joystick's {k_js} m/s to " + ", ".join(f"{cmd:.3f} m/s in {s} {a}" for s, a, _, cmd in below)
                + " (what the rated thrusters hold against this damping), so the failed thruster's share of the force "
                f"comes straight off the speed; it is still controllable, moving in every commanded direction at "
                f"{100 * min(fracs):.0f}% of nominal or more.")
    out.append(Finding(4, f"Controllable with thruster {FAILED_THRUSTER} failed",
                       "still controllable in all commanded directions",
                       "mean speed vs nominal: " + ", ".join(parts) + " (limit 80%)", ok4, prof, why4, values))
    # 5. U-shape rest moment and tilt
    m_sim, m_eq = u_shape_pitch_moment(robot)
    tilt, tilt_eq = u_shape_rest_tilt(robot, rest_tilt_s)
    predicted = m_sim / k_pitch
    ok5 = (abs(abs(m_sim) - m_eq) < 1e-6 * max(1.0, m_eq) and m_eq > 0
           and abs(tilt - tilt_eq) < 0.05 * abs(tilt_eq) and abs(tilt_eq - predicted) < 0.05 * abs(predicted))
    out.append(Finding(5, "U-shape rests tilted by the end links' moment",
                       "positive pitch moment delta (W5 - W1) > 0 (eq. 4.3): rests slightly tilted",
                       f"restoring moment about BODY y {m_sim:+.3f} N m vs delta (W5 - W1) = {m_eq:.3f} N m "
                       f"(the thesis's eq. 4.3 in its Gazebo axes; negative about our +y_BODY); the robot rests "
                       f"tilted (middle link): equilibrium {deg(tilt_eq):+.2f} deg, simulated after {rest_tilt_s:.0f} s "
                       f"{deg(tilt):+.2f} deg, linear estimate moment/stiffness {deg(predicted):+.2f} deg "
                       f"(pitch stiffness {k_pitch:.1f} N m/rad)", bool(ok5), prof,
                       values={"moment_nm": m_sim, "eq43_nm": m_eq, "tilt_deg": float(deg(tilt)),
                               "tilt_equilibrium_deg": float(deg(tilt_eq)), "pitch_stiffness_nm_rad": k_pitch}))
    # 6. tracks the 0.5 m/s joystick command with the rated thrust; the thrust margin
    run = runs["straight_surge"]
    w = command_window(run)
    steady = w & (run.t >= LEAD_S + COMMAND_S - STEADY_S)
    v_avg = mean_speed_along(run, 0)
    v_steady = float(run.nu[steady, 0].mean())
    v_cmd = float(run.nu_cmd[w, 0].min())
    share = thrust_share(run.thrust[steady], spec)
    scale, exponent, force = surge_margin(robot, k_js)
    top = k_js * scale ** (1.0 / exponent)
    v_thesis = mean_speed_along(thesis_runs["straight_surge"], 0)
    v_thesis_max = float(thesis_runs["straight_surge"].nu[:, 0].max())
    uncut = v_cmd >= k_js * (1.0 - 1e-9)
    ok6 = 0.45 <= v_avg <= 0.55 and uncut
    why6 = ""
    if not ok6 and scale < 1.0 / 0.9:
        why6 = (f"The rated thrust cannot hold the {k_js} m/s command against this profile's damping: steady surge at "
                f"{k_js} m/s needs {force:.0f} N, the thrusters give {scale:.2f} x that wrench, and the joystick loop "
                f"keeps 10% of it for feedback, so it cuts the command to {v_cmd:.3f} m/s.")
        if prof == "thesis_eq260":
            why6 += (" Eq. 2.60 as printed is pi/r, about 31x, too large (SPEC.md); the 85 N thrust limit that used to "
                     "land on the field speed had been calibrated on it, and is retired.")
    out.append(Finding(6, "Tracks the 0.5 m/s joystick command (K_js) with the rated thrust",
                       "real robot about 0.5 m/s average in straight surge, the joystick scale K_js; thesis's Gazebo "
                       "model 0.15 m/s",
                       f"{v_avg:.3f} m/s average over the {COMMAND_S:.0f} s command (holds within 0.45-0.55 with the "
                       "command not cut) "
                       f"against {k_js} m/s, {v_steady:.3f} m/s over its last {STEADY_S:.0f} s; the saturation "
                       + ("leaves the command whole" if uncut else f"cuts the command to {v_cmd:.3f} m/s")
                       + f". Thrust margin ({spec.max_thrust_n.max():.0f} N forward / {-spec.min_thrust_n.min():.0f} N "
                       f"reverse thrusters): steady surge needs {force:.1f} N; peak |thrust| {100 * share.max():.0f}%, "
                       f"mean {100 * share.mean():.0f}% of the rating; the thrusters hold {scale:.2f} x that wrench "
                       f"(about {top:.2f} m/s). Thesis gains unchanged (K_i = 0, no feed-forward): {v_thesis:.3f} m/s "
                       f"average, {v_thesis_max:.3f} m/s max",
                       ok6, prof, why6,
                       {"speed_avg_m_s": v_avg, "speed_steady_m_s": v_steady, "command_min_m_s": v_cmd,
                        "peak_share": float(share.max()), "mean_share": float(share.mean()), "attainable_scale": scale,
                        "drag_exponent": exponent, "surge_force_n": force, "top_speed_m_s": top,
                        "thesis_speed_avg_m_s": v_thesis, "thesis_speed_max_m_s": v_thesis_max}))
    return out
