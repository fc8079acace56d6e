"""The allocation-free kernel (issue 12 item 2) against the kernel it replaced, kept frozen in
reference_kernel.py: same M(q), right-hand side, accelerations, control terms and RK4 steps to
1e-10 relative; the workspace cache and in-place stepping change nothing."""

import numpy as np
import pinocchio as pin
import pytest

import reference_kernel as ref
from seasnake.physics import kernel
from seasnake.physics.simulator import Plant, State
from seasnake.robot import build_model

RTOL = 1e-10


def random_state(robot, rng, speed=0.5):
    q = robot.configuration(
        p_n=rng.normal(size=3) * 5,
        quat_wxyz=(lambda v: v / np.linalg.norm(v))(rng.normal(size=4)),
        q_joints=rng.uniform(-1, 1, robot.n_joints) * robot.joint_limit_rad,
    )
    return q, rng.normal(size=robot.nv) * speed


def close(a, b, rtol=RTOL):
    """|a - b| <= rtol max|b| (relative to the array's scale: entries of M span 1e-3..1e2)."""
    np.testing.assert_allclose(a, b, rtol=0, atol=rtol * max(np.abs(b).max(), 1e-300))


@pytest.fixture(scope="module", params=["physical", "thesis_eq260"])
def setup(request, robot):
    robot = build_model(robot.spec.with_hydrodynamics_profile(request.param))
    plant = Plant.create(robot)
    chain = kernel.ChainArrays.from_model(robot)
    return robot, plant, chain.as_tuple(), chain.kernel()


def test_fast_kernel_equals_the_reference_kernel(setup):
    robot, plant, args, ch = setup
    w = kernel.make_work(ch)
    rng = np.random.default_rng(12)
    nr = robot.spec.n_thrusters
    zd = np.empty(robot.nv)
    rhs = np.empty(robot.nv)
    M6, tau_ff, B6 = np.empty((6, 6)), np.empty(6), np.empty((6, nr))
    for _ in range(30):
        q, zeta = random_state(robot, rng)
        T = rng.uniform(-60, 60, nr)
        tau = rng.normal(size=robot.n_joints) * 20
        vc = rng.normal(size=3) * 0.3
        for restoring in (True, False):
            M0, r0, J0, R0 = ref.eom_terms(q, zeta, T, tau, vc, *args, restoring)
            M1, r1, J1, R1 = kernel.eom_terms(q, zeta, T, tau, vc, *args, restoring)
            close(M1, M0)
            close(r1, r0)
            np.testing.assert_array_equal(J1, J0)
            np.testing.assert_array_equal(R1, R0)
            kernel.rhs_into(q, zeta, T, tau, vc, restoring, ch, w, rhs)
            close(rhs, r0)
        a0 = ref.acceleration(q, zeta, T, tau, vc, *args)
        close(kernel.acceleration(q, zeta, T, tau, vc, *args), a0)
        kernel.acceleration_into(q, zeta, T, tau, vc, ch, w, zd)
        close(zd, a0)
        close(w.M, M0)
        for got, want in zip(kernel.control_terms(q, zeta[:6], *args), ref.control_terms(q, zeta[:6], *args)):
            close(got, want)
        kernel.control_terms_into(q, zeta[:6], ch, w, M6, tau_ff, B6)
        for got, want in zip((M6, tau_ff, B6), ref.control_terms(q, zeta[:6], *args)):
            close(got, want)
        Omega = rng.normal(size=nr) * 20
        for got, want in zip(
            kernel.rk4_step(q, zeta, Omega, T, tau, vc, 0.01, *plant._thr_args, *args),
            ref.rk4_step(q, zeta, Omega, T, tau, vc, 0.01, *plant._thr_args, *args),
        ):
            close(got, want)


def test_plant_step_equals_reference_substeps(setup):
    robot, plant, args, _ = setup
    rng = np.random.default_rng(3)
    nr = robot.spec.n_thrusters
    for _ in range(5):
        q, zeta = random_state(robot, rng)
        Omega = rng.normal(size=nr) * 20
        T, tau, vc = rng.uniform(-60, 60, nr), rng.normal(size=robot.n_joints) * 20, rng.normal(size=3) * 0.3
        s = plant.step(State(0.0, q, zeta, Omega), T, tau, vc)
        want = (q, zeta, Omega)
        h = plant.dt / plant.substeps
        for _ in range(plant.substeps):
            want = ref.rk4_step(*want, T, tau, vc, h, *plant._thr_args, *args)
        for got, w in zip((s.q, s.zeta, s.Omega), want):
            close(got, w)


def test_workspace_cache_and_in_place_steps_change_nothing(setup):
    """Control terms at q, then a step from q (the first stage reuses M(q) from the cache),
    gives bit for bit the step of a fresh workspace; a step in place gives the same too; an
    evaluation at another q in between is not confused with q."""
    robot, plant, args, ch = setup
    th = plant._kernel_thrusters
    rng = np.random.default_rng(5)
    nr = robot.spec.n_thrusters
    q, zeta = random_state(robot, rng)
    q_other, _ = random_state(robot, rng)
    Omega = rng.normal(size=nr) * 20
    T, tau, vc = rng.uniform(-60, 60, nr), rng.normal(size=robot.n_joints) * 20, rng.normal(size=3) * 0.3

    def step(w, warm):
        if warm == "control":
            kernel.control_terms_into(q, zeta[:6], ch, w, np.empty((6, 6)), np.empty(6), np.empty((6, nr)))
        elif warm == "other":
            kernel.acceleration_into(q_other, zeta, T, tau, vc, ch, w, np.empty(robot.nv))
        out = np.empty_like(q), np.empty_like(zeta), np.empty_like(Omega)
        kernel.rk4_step_into(q, zeta, Omega, T, tau, vc, 0.01, th, ch, w, *out)
        return out

    fresh = step(kernel.make_work(ch), None)
    w = kernel.make_work(ch)
    for warm in ("control", "other", "control", None):
        for got, want in zip(step(w, warm), fresh):
            np.testing.assert_array_equal(got, want)
    qi, zi, Oi = q.copy(), zeta.copy(), Omega.copy()
    kernel.rk4_step_into(qi, zi, Oi, T, tau, vc, 0.01, th, ch, w, qi, zi, Oi)
    for got, want in zip((qi, zi, Oi), fresh):
        np.testing.assert_array_equal(got, want)
    # plant.control_terms then plant.step share the plant's workspace
    s0 = State(0.0, q, zeta, Omega)
    a = plant.step(s0, T, tau, vc)
    plant.control_terms(q, zeta[:6])
    b = plant.step(s0, T, tau, vc)
    for x, y in zip((a.q, a.zeta, a.Omega), (b.q, b.zeta, b.Omega)):
        np.testing.assert_array_equal(x, y)


def test_general_paths_equal_the_serial_chain_paths(setup):
    """The tree path of the mass pass (composites per body) and the general joint rotation
    (Rodrigues, any E) give what the serial-chain and coordinate-axis paths give."""
    robot, _, _, ch = setup
    general = ch._replace(serial=np.zeros(1, np.int64), axis_id=np.full_like(ch.axis_id, -1))
    w, wg = kernel.make_work(ch), kernel.make_work(general)
    rng = np.random.default_rng(8)
    a, b = np.empty(robot.nv), np.empty(robot.nv)
    for _ in range(10):
        q, zeta = random_state(robot, rng)
        T, tau, vc = rng.uniform(-60, 60, robot.spec.n_thrusters), rng.normal(size=robot.n_joints), rng.normal(size=3)
        kernel.acceleration_into(q, zeta, T, tau, vc, ch, w, a)
        kernel.acceleration_into(q, zeta, T, tau, vc, general, wg, b)
        close(wg.M, w.M, 1e-13)
        close(b, a, 1e-12)
        for x, y in zip((wg.R0b, wg.p0b, wg.S0), (w.R0b, w.p0b, w.S0)):
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-14)


def test_inertia_carried_to_the_base_frame(robot):
    """The 3x3-block congruence of the mass pass equals X^T I X with Pinocchio's action matrix."""
    rng = np.random.default_rng(1)
    w = kernel.make_work(kernel.ChainArrays.from_model(robot).kernel())
    for _ in range(10):
        A = rng.normal(size=(6, 6))
        I = A @ A.T
        X = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))  # body pose in the base frame
        out = np.zeros((6, 6))
        kernel._inertia_to_base_add(I, X.rotation, X.translation, out, w.s33)
        Xm = X.inverse().action  # base twist -> body twist
        np.testing.assert_allclose(out, Xm.T @ I @ Xm, rtol=0, atol=1e-12 * np.abs(I).max() * 10)


def test_fast_entry_points_cannot_allocate():
    """Compiled without numba's runtime (no reference counts, no allocation possible)."""
    for fn in (kernel.eval_into, kernel.rhs_into, kernel.acceleration_into, kernel.control_terms_into,
               kernel.rk4_step_into, kernel.plant_step_into, kernel.ensure_configuration):
        assert fn.targetoptions.get("_nrt") is False, fn.__name__
