"""Equations of motion: analytic cases, invariants and a second algorithm (issue core, checks 1-4)."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from seasnake.errors import NonFiniteError
from seasnake.physics import kernel
from seasnake.physics.dynamics import Dynamics
from seasnake.physics.hydro import LinkHydro
from seasnake.physics.integrator import rkmk4_step
from seasnake.physics.kernel import CompiledDynamics
from seasnake.physics.simulator import Plant
from seasnake.robot import build_model

from conftest import cylinder_spec


def random_state(robot, rng, speed=0.3):
    q = robot.configuration(
        p_n=rng.normal(size=3) * 5,
        quat_wxyz=(lambda v: v / np.linalg.norm(v))(rng.normal(size=4)),
        q_joints=rng.uniform(-1, 1, robot.n_joints) * robot.joint_limit_rad,
    )
    return q, rng.normal(size=robot.nv) * speed


# -- check 4 and the second algorithm ------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_mass_matrix_spd_and_rigid_part_equals_crba(robot, seed):
    rng = np.random.default_rng(seed)
    q, _ = random_state(robot, rng)
    M = CompiledDynamics(robot).mass_matrix(q)
    assert np.allclose(M, M.T, atol=1e-10)
    assert np.linalg.eigvalsh(M).min() > 0
    rigid = CompiledDynamics(robot, dataclasses.replace(LinkHydro.from_spec(robot.spec), M_A=np.zeros((5, 6, 6))))
    data = robot.model.createData()
    M_crba = pin.crba(robot.model, data, q)
    M_crba = np.triu(M_crba) + np.triu(M_crba, 1).T
    np.testing.assert_allclose(rigid.mass_matrix(q), M_crba, rtol=0, atol=1e-10)


@pytest.mark.parametrize("profile", ["physical", "thesis_eq260"])
def test_compiled_kernel_equals_pinocchio_reference(robot, profile):
    """The compiled chain pass and the Pinocchio-based reference give the same zeta_dot with
    thrust, joint torques and current: two implementations of eq. 2.76, in both damping
    profiles (the physical one adds the axial drag at the link centres)."""
    robot = build_model(robot.spec.with_hydrodynamics_profile(profile))
    ref, fast = Dynamics(robot), CompiledDynamics(robot)
    rng = np.random.default_rng(4)
    for _ in range(20):
        q, zeta = random_state(robot, rng, 0.5)
        thrust = rng.uniform(-80, 80, robot.spec.n_thrusters)
        tau = rng.normal(size=robot.n_joints) * 20
        v_c = rng.normal(size=3) * 0.3
        a_ref = ref.acceleration(q, zeta, thrust, tau, v_c)
        a_fast = fast.acceleration(q, zeta, thrust, tau, v_c)
        np.testing.assert_allclose(a_fast, a_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(fast.mass_matrix(q), ref.mass_matrix(q), atol=1e-9)


# -- check 1: a single neutrally buoyant cylinder ---------------------------------------


@pytest.fixture(scope="module")
def cylinder():
    robot = build_model(cylinder_spec())
    return robot, LinkHydro.from_spec(robot.spec), CompiledDynamics(robot)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_cylinder_step_force_acceleration(cylinder, axis):
    """From rest, a force F through the centre gives a = F / (m + added mass) to 1e-6."""
    robot, h, dyn = cylinder
    F = 40.0
    thrust = np.zeros(5)
    if axis == 0:
        thrust[0] = F
    else:
        thrust[[2 * axis - 1, 2 * axis]] = F / 2  # the pair at +-a: pure force, no moment
    acc = dyn.acceleration(robot.configuration(), np.zeros(6), thrust)
    m = robot.spec.mass.total_dry_mass_kg
    expected = F / (m + h.M_A[0][axis, axis])
    assert abs(acc[axis] - expected) < 1e-6
    assert np.allclose(np.delete(acc, axis), 0.0, atol=1e-9)


@pytest.mark.parametrize("profile", ["physical", "thesis_eq260"])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_cylinder_steady_velocity_is_the_damping_balance(axis, profile):
    """Hold the wrench that balances the profile's damping at a chosen velocity v*, written
    from the closed forms (physical: axial X_uu u|u|, cross-flow 1/2 rho C_D D l v|v| plus the
    low-speed linear term; thesis: eq. 2.60 at the centre plus strips with C_D 0.3): the
    simulated velocity settles at v* to 1e-3 m/s."""
    robot = build_model(cylinder_spec().with_hydrodynamics_profile(profile))
    h = LinkHydro.from_spec(robot.spec)
    v_star = 0.4
    nu = np.zeros(6)
    nu[axis] = v_star
    l = robot.spec.geometry.link_lengths_m[0]  # a single link: l_h = l (no joint modules)
    r, rho = robot.spec.geometry.radius_m, 1025.0
    hy = robot.spec.hydrodynamics
    wrench = h.D_L[0] @ nu
    if profile == "physical":
        p = hy.physical
        if axis == 0:  # skin friction, one end cap (the cylinder is both end links), a thruster module
            area = p.skin_friction_cf * 2 * np.pi * r * l + p.end_cap_cd * np.pi * r**2 + p.appendage_area_m2
            wrench[0] += 0.5 * rho * area * v_star**2
        else:
            wrench[axis] += 0.5 * rho * p.crossflow_cd * 2 * r * l * v_star**2
    elif axis > 0:
        wrench[axis] += rho * hy.thesis_eq260.crossflow_drag_cd * r * l * v_star * abs(v_star)  # eq. 2.58
    a = 0.3
    thrust = np.zeros(5)
    if axis == 0:
        thrust[0] = wrench[0]
    elif axis == 1:  # Y = t1 + t2, N = a (t1 - t2)
        thrust[1] = wrench[1] / 2 + wrench[5] / (2 * a)
        thrust[2] = wrench[1] / 2 - wrench[5] / (2 * a)
    else:  # Z = t3 + t4, M = -a (t3 - t4)
        thrust[3] = wrench[2] / 2 - wrench[4] / (2 * a)
        thrust[4] = wrench[2] / 2 + wrench[4] / (2 * a)
    plant = Plant.create(robot)
    s = plant.initial_state(robot.configuration())
    # purely quadratic axial drag settles as tanh(t X_uu v* / m'): about 5 time constants in 40 s
    settle_s = 40.0 if (profile, axis) == ("physical", 0) else 10.0
    for _ in range(int(settle_s / plant.dt)):
        s = plant.step(s, thrust)
    assert abs(s.nu[axis] - v_star) < 1e-3
    assert np.abs(np.delete(s.nu, axis)).max() < 1e-3


# -- check 2: at rest, and righting ---------------------------------------------------------


def test_neutral_robot_at_rest_stays_at_rest(robot, plant):
    s = plant.initial_state(robot.configuration())
    zero = np.zeros(robot.spec.n_thrusters)
    worst = 0.0
    for _ in range(int(60.0 / plant.dt)):
        s = plant.step(s, zero)
        worst = max(worst, np.abs(s.zeta).max())
    assert worst < 1e-9
    assert np.allclose(s.q, robot.configuration(), atol=1e-9)


def test_rolled_robot_rights_itself(robot, plant):
    """Rolled 10 deg with the CB 0.025 m above the CG: the initial roll acceleration equals
    -B |z_b| sin(phi) / I_roll (straight shape: no coupling), and the roll decays."""
    phi = np.radians(10.0)
    q = robot.configuration(quat_wxyz=[np.cos(phi / 2), np.sin(phi / 2), 0, 0])
    dyn = CompiledDynamics(robot)
    M = dyn.mass_matrix(q)
    acc = dyn.acceleration(q, np.zeros(robot.nv))
    B_total = robot.spec.mass.total_dry_mass_kg * 9.81
    expected = -B_total * 0.025 * np.sin(phi) / M[3, 3]
    assert acc[3] < 0
    assert np.isclose(acc[3], expected, rtol=1e-9)
    s = plant.initial_state(q)
    zero = np.zeros(robot.spec.n_thrusters)
    for _ in range(int(30.0 / plant.dt)):
        s = plant.step(s, zero)
    w, x = s.q[6], s.q[3]
    assert abs(2 * np.arctan2(x, w)) < np.radians(1.0)


# -- check 3: energy in an ideal fluid, momentum ------------------------------------------------


def ideal_fluid_plant(robot, **changes):
    h = dataclasses.replace(LinkHydro.from_spec(robot.spec).without_damping(), **changes)
    return Plant.create(robot, hydro=h), Dynamics(robot, h)


def generic_motion(robot):
    rng = np.random.default_rng(7)
    q = robot.configuration(q_joints=rng.uniform(-0.6, 0.6, robot.n_joints))
    zeta = np.r_[0.5, 0.1, 0.1, 0.1, 0.05, 0.05, rng.uniform(-0.05, 0.05, robot.n_joints)]
    return q, zeta


def test_energy_is_conserved_in_an_ideal_fluid(robot):
    """No damping, no current, no thrust, free joints, default step: the mechanical energy
    1/2 zeta^T M zeta + V (V from the initial configuration) drifts < 1e-6 of the initial
    kinetic energy over 100 s. A bent, moving robot with every velocity non-zero."""
    plant, ref = ideal_fluid_plant(robot)
    q, zeta = generic_motion(robot)
    s = plant.initial_state(q, zeta)
    E = lambda st: ref.kinetic_energy(st.q, st.zeta) + ref.potential_energy(st.q)  # noqa: E731
    E0, K0 = E(s), ref.kinetic_energy(q, zeta)
    zero = np.zeros(robot.spec.n_thrusters)
    worst = 0.0
    for i in range(int(100.0 / plant.dt)):
        s = plant.step(s, zero)
        if i % 100 == 0:
            worst = max(worst, abs(E(s) - E0) / K0)
    worst = max(worst, abs(E(s) - E0) / K0)
    assert worst < 1e-6


def test_energy_test_detects_a_missing_added_mass_bias_term(robot):
    """The energy check can fail: dropping J_dot zeta from the added-mass acceleration (a
    classic error) breaks conservation by orders of magnitude within 5 s."""
    h = LinkHydro.from_spec(robot.spec).without_damping()

    class NoBias(Dynamics):
        def _terms(self, q, zeta):
            M, nle, J, a_bias, down = super()._terms(q, zeta)
            return M, nle, J, np.zeros_like(a_bias), down

    good, bad = Dynamics(robot, h), NoBias(robot, h)
    q0, zeta0 = generic_motion(robot)
    drifts = []
    for dyn in (good, bad):
        q, z, O = q0.copy(), zeta0.copy(), np.zeros(robot.spec.n_thrusters)
        f = lambda q, z, O: (dyn.acceleration(q, z), np.zeros_like(O))  # noqa: E731
        E0 = good.kinetic_energy(q, z) + good.potential_energy(q)
        for _ in range(500):
            q, z, O = rkmk4_step(robot.model, f, q, z, O, 0.01)
        drifts.append(abs(good.kinetic_energy(q, z) + good.potential_energy(q) - E0) / good.kinetic_energy(q0, zeta0))
    assert drifts[0] < 1e-7
    assert drifts[1] > 1e-3


def world_momentum(robot, hydro, q, zeta):
    """(6,) total impulse of body + fluid in the world frame: sum_i X_Wi . ((M_RB,i + M_A,i) nu_i)."""
    dyn = CompiledDynamics(robot, hydro)
    _, _, J, _ = dyn.terms(q, np.zeros(robot.nv))
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q)
    total = pin.Force.Zero()
    ch = dyn.chain
    for i, b in enumerate(ch.link_body):
        nu = J[b] @ zeta
        h = (ch.I_RB[i] + ch.M_A[i]) @ nu  # joint-frame momentum
        total += data.oMi[robot.link_joint_ids[i]].act(pin.Force(h))
    return total.vector


def test_momentum_is_conserved_without_external_forces(robot):
    """Ideal fluid, no restoring (W = B = 0): the world-frame impulse is conserved. This is what
    the nu_r x* M_A nu_r term (added-mass Coriolis) guarantees; energy alone cannot see it."""
    n = robot.spec.n_links
    plant, _ = ideal_fluid_plant(robot, W=np.zeros(n), B=np.zeros(n))
    hydro = plant.hydro
    q, zeta = generic_motion(robot)
    s = plant.initial_state(q, zeta)
    h0 = world_momentum(robot, hydro, s.q, s.zeta)
    zero = np.zeros(robot.spec.n_thrusters)
    for _ in range(int(20.0 / plant.dt)):
        s = plant.step(s, zero)
    h1 = world_momentum(robot, hydro, s.q, s.zeta)
    assert np.linalg.norm(h1 - h0) < 1e-6 * np.linalg.norm(h0)


# -- bad input ------------------------------------------------------------------------------


def test_non_finite_commands_are_named(robot, plant):
    s = plant.initial_state(robot.configuration())
    thrust = np.zeros(robot.spec.n_thrusters)
    thrust[3] = np.nan
    with pytest.raises(NonFiniteError, match="thrust command"):
        plant.step(s, thrust)
    with pytest.raises(NonFiniteError, match="joint torque"):
        plant.step(s, np.zeros(robot.spec.n_thrusters), np.full(robot.n_joints, np.inf))
    with pytest.raises(NonFiniteError, match="initial velocity"):
        plant.initial_state(robot.configuration(), np.full(robot.nv, np.nan))


def test_kernel_chain_matches_pinocchio_placements(robot):
    rng = np.random.default_rng(2)
    q, zeta = random_state(robot, rng)
    ch = kernel.ChainArrays.from_model(robot)
    R, p, v, c, J = kernel.chain_kinematics(q, zeta, ch.parent, ch.E, ch.r, ch.axis)
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q, zeta)
    for b in range(R.shape[0]):
        X = data.oMi[b + 1]
        np.testing.assert_allclose(R[b], X.rotation, atol=1e-12)
        np.testing.assert_allclose(p[b], X.translation, atol=1e-12)
        np.testing.assert_allclose(v[b], data.v[b + 1].vector, atol=1e-12)


def test_momentum_test_detects_a_missing_added_mass_coriolis_term(robot, monkeypatch):
    """Without nu_r x* M_A nu_r (reference implementation patched) the impulse is not conserved."""
    import seasnake.physics.dynamics as dynamics_module

    n = robot.spec.n_links
    h = dataclasses.replace(LinkHydro.from_spec(robot.spec).without_damping(), W=np.zeros(n), B=np.zeros(n))
    q0, zeta0 = generic_motion(robot)
    h0 = world_momentum(robot, h, q0, zeta0)
    drift = {}
    for label in ("full", "no_added_coriolis"):
        if label == "no_added_coriolis":
            real = dynamics_module.cross_force
            monkeypatch.setattr(
                dynamics_module, "cross_force", lambda nu, mu: np.zeros_like(nu) if mu is not None else real(nu, mu)
            )
        dyn = Dynamics(robot, h)
        f = lambda q, z, O: (dyn.acceleration(q, z), np.zeros_like(O))  # noqa: E731
        q, z, O = q0.copy(), zeta0.copy(), np.zeros(robot.spec.n_thrusters)
        for _ in range(300):
            q, z, O = rkmk4_step(robot.model, f, q, z, O, 0.01)
        drift[label] = np.linalg.norm(world_momentum(robot, h, q, z) - h0) / np.linalg.norm(h0)
    assert drift["full"] < 1e-7
    assert drift["no_added_coriolis"] > 1e-3
