"""Per-link hydrodynamics of slender cylinders (thesis 2.5), vectorised over links.

Every wrench here is expressed in the link's own frame (origin at the link centre, x forward,
y starboard, z down), ordered [force (3); moment (3)] as in Fossen and Pinocchio. Links are
hydrodynamically decoupled (thesis 2.5): the matrices below do not depend on the shape.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seasnake.robot.spec import HYDRO_PROFILES, RobotSpec


def added_mass_matrix(rho: float, radius: float, length: float, mass: float, surge_ratio: float) -> np.ndarray:
    """(6, 6) kg, kg m, kg m^2: M_A of a cylinder about its centre (thesis eq. 2.50-2.51).

    diag(-X_udot, -Y_vdot, -Z_wdot, -K_pdot, -M_qdot, -N_rdot) with X_udot = -ratio m,
    Y_vdot = Z_wdot = -rho pi r^2 l, K_pdot = 0, M_qdot = N_rdot = -rho pi r^2 l^3 / 12.
    """
    cross = rho * np.pi * radius**2 * length
    rot = rho * np.pi * radius**2 * length**3 / 12.0
    return np.diag([surge_ratio * mass, cross, cross, 0.0, rot, rot])


def thesis_eq260_end_frame(
    rho: float, radius: float, length: float, cd: float, vref: float, beta: float, gamma: float
) -> np.ndarray:
    """(6, 6): D_L = rho pi l C_d v_ref [...] of thesis eq. 2.60 (Schmidt-Didlaukies) as
    printed, in the frame at the link's rear END (the cylinder spans x in [0, l]): hence the
    l/2 sway-yaw and heave-pitch couplings and the l^2/3 terms. Symmetric positive definite.

    Dimensionally one length short (kg/(m s) where N s/m is due): its source simulator uses
    rho r l, so these values are pi/r too large. Kept only to reproduce the thesis
    (profile ``thesis_eq260``); apply it through ``move_to_centre``."""
    l = length
    D = np.zeros((6, 6))
    D[0, 0] = beta
    D[1, 1] = D[2, 2] = 1.0
    D[3, 3] = gamma * radius**2
    D[4, 4] = D[5, 5] = l**2 / 3.0
    D[1, 5] = D[5, 1] = l / 2.0
    D[2, 4] = D[4, 2] = -l / 2.0
    return rho * np.pi * l * cd * vref * D


def twist_transform(p: np.ndarray) -> np.ndarray:
    """(6, 6) Ad: the twist [v; w] of a frame at the origin, seen at the parallel frame at
    point p (3,) m: [v + w x p; w]. Wrenches move back with Ad^T (power is preserved)."""
    Ad = np.eye(6)
    Ad[:3, 3:] = -skew(p)
    return Ad


def move_to_centre(D_end: np.ndarray, length: float) -> np.ndarray:
    """(6, 6): a damping matrix defined at the rear end of a link (x = -l/2 in the centre
    frame) expressed at the centre, Ad^T D_end Ad. For eq. 2.60 the couplings vanish and
    l^2/3 becomes l^2/12 (the parallel-axis shift)."""
    Ad = twist_transform(np.array([-0.5 * length, 0.0, 0.0]))
    return Ad.T @ D_end @ Ad


def physical_linear_damping(
    rho: float, radius: float, length_h: float, cd: float, v_lin: float, K_p: float
) -> np.ndarray:
    """(6, 6) N s/m, N m s: the centred linear damping of profile ``physical``: no surge
    term (axial drag is quadratic), roll K_p, and a low-speed term Y_v = Z_w = 1/2 rho C_D D
    l_h v_lin, M_q = N_r = Y_v l_h^2 / 12 (uniform strips about the centre: no couplings)."""
    Y_v = 0.5 * rho * cd * 2.0 * radius * length_h * v_lin
    return np.diag([0.0, Y_v, Y_v, K_p, Y_v * length_h**2 / 12.0, Y_v * length_h**2 / 12.0])


def axial_drag_coefficient(
    rho: float, radius: float, length_h: float, cf: float, end_cd: float, appendage_area: float
) -> float:
    """X_uu (kg/m) of X = -X_uu |u| u: rho/2 (C_f 2 pi r l_h + C_end pi r^2 + A_app)
    (skin friction on the wetted surface, an end cap's pressure drag, a thruster module)."""
    return 0.5 * rho * (cf * 2.0 * np.pi * radius * length_h + end_cd * np.pi * radius**2 + appendage_area)


def roll_damping(W: float, BG: float, I_x: float, zeta: float) -> float:
    """K_p (N m s): 2 zeta sqrt(W BG I_x), damping ratio zeta of the roll pendulum with
    restoring stiffness W BG and inertia I_x."""
    return 2.0 * zeta * float(np.sqrt(W * BG * I_x))


def hydrodynamic_lengths(link_lengths: np.ndarray, joint_module_length: float) -> np.ndarray:
    """(N,) m: l_h = link + half of each neighbouring joint module (the modules are hull)."""
    l = np.asarray(link_lengths, float)
    neighbours = np.full(len(l), 2.0)
    neighbours[[0, -1]] = 1.0
    if len(l) == 1:
        neighbours[:] = 0.0
    return l + 0.5 * joint_module_length * neighbours


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3): a x b, written out (np.cross costs ~15 us of overhead on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def skew(r: np.ndarray) -> np.ndarray:
    """(3, 3): S(r) with S(r) b = r x b (Fossen eq. 2.10); S(r)^T = -S(r)."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def cross_force(nu: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """(..., 6): the spatial cross product nu x* mu for twists nu = [v, w] and momenta
    mu = [mu_v, mu_w]: [w x mu_v, w x mu_w + v x mu_v]. This is C(nu) nu of Fossen's
    eq. 6.43 for mu = M nu; its power nu . (nu x* mu) is zero for every nu and mu."""
    v, w = nu[..., :3], nu[..., 3:]
    mv, mw = mu[..., :3], mu[..., 3:]
    return np.concatenate([cross3(w, mv), cross3(w, mw) + cross3(v, mv)], axis=-1)


def axial_drag(nu_r: np.ndarray, coeff: np.ndarray) -> np.ndarray:
    """(N, 6) N: axial drag -X_uu |u| u along each link's x at its centre; nu_r (N, 6)
    relative velocities, coeff (N,) X_uu kg/m. No moment about the centre."""
    out = np.zeros((nu_r.shape[0], 6))
    u = nu_r[:, 0]
    out[:, 0] = -coeff * np.abs(u) * u
    return out


def crossflow_drag(nu_r: np.ndarray, strip_x: np.ndarray, strip_w: np.ndarray, coeff: np.ndarray) -> np.ndarray:
    """(N, 6) N, N m: quadratic cross-flow drag by strip integration (thesis eq. 2.58-2.59).

    nu_r: (N, 6) link velocities relative to the water, link frame.
    strip_x, strip_w: (N, K) Gauss-Legendre nodes along link x (m) and weights (m).
    coeff: (N,) rho C_D r per link (kg / m^3 * m).
    The velocity of a disc at x normal to the axis is [0, v + r x, w - q x]; its drag is
    -coeff |v_n| v_n dx and its moment (x e_x) x f.
    """
    vy = nu_r[:, 1:2] + nu_r[:, 5:6] * strip_x  # (N, K)
    vz = nu_r[:, 2:3] - nu_r[:, 4:5] * strip_x
    speed = np.sqrt(vy * vy + vz * vz)
    fy = -coeff[:, None] * speed * vy * strip_w
    fz = -coeff[:, None] * speed * vz * strip_w
    out = np.zeros((nu_r.shape[0], 6))
    out[:, 1] = fy.sum(axis=1)
    out[:, 2] = fz.sum(axis=1)
    out[:, 4] = -(strip_x * fz).sum(axis=1)
    out[:, 5] = (strip_x * fy).sum(axis=1)
    return out


def restoring_matrix(W: float, B: float, r_g: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """(6, 3): maps the NED down unit vector, expressed in a link frame (R_i^T e_z), to the
    gravity + buoyancy wrench on that link (thesis eq. 2.66-2.71): weight W at the CG along
    +down, buoyancy B at the CB along -down. G d equals -g_i(eta) of eq. 2.70; summed through
    J_i^T it gives eq. 2.47."""
    return np.vstack([(W - B) * np.eye(3), W * skew(r_g) - B * skew(r_b)])


def restoring_wrench(down_L: np.ndarray, W: np.ndarray, B: np.ndarray, r_g: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """(N, 6): restoring wrench of every link, link frame; down_L (N, 3), W, B (N,) N."""
    return np.stack([restoring_matrix(w, b, r_g, r_b) @ d for w, b, d in zip(W, B, down_L)])


def gauss_legendre_strips(lengths: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, K) nodes (m, link x, centred) and weights (m) for integrating over each link."""
    x, w = np.polynomial.legendre.leggauss(k)
    half = np.asarray(lengths)[:, None] / 2.0
    return x[None, :] * half, w[None, :] * half


@dataclass(frozen=True)
class LinkHydro:
    """Hydrodynamic and hydrostatic constants of all links, stacked (N links, K strips),
    for the damping profile the spec selects (SPEC.md, hydrodynamics per link)."""

    M_A: np.ndarray  # (N, 6, 6) added mass, link frame
    D_L: np.ndarray  # (N, 6, 6) linear damping, link frame (centre)
    strip_x: np.ndarray  # (N, K) m, cross-flow strip nodes along link x (centred)
    strip_w: np.ndarray  # (N, K) m
    drag_coeff: np.ndarray  # (N,) rho C_D r, cross-flow strips
    axial_coeff: np.ndarray  # (N,) kg/m, X_uu of the axial drag -X_uu |u| u at the centre
    W: np.ndarray  # (N,) N, weight
    B: np.ndarray  # (N,) N, buoyancy
    r_g: np.ndarray  # (3,) m
    r_b: np.ndarray  # (3,) m
    profile: str = "physical"

    @staticmethod
    def from_spec(spec: RobotSpec, profile: str | None = None) -> "LinkHydro":
        """The spec's links under ``profile`` (default: the one the robot file selects)."""
        g, h, env = spec.geometry, spec.hydrodynamics, spec.environment
        if profile is None:
            profile = h.profile
        elif profile not in HYDRO_PROFILES:
            raise ValueError(f"hydrodynamics profile must be one of {list(HYDRO_PROFILES)}, got {profile!r}")
        rho, r = env.water_density_kg_m3, g.radius_m
        lengths = np.asarray(g.link_lengths_m)
        n = len(lengths)
        masses = spec.link_masses_kg
        W = masses * env.gravity_m_s2
        r_g = np.asarray(spec.mass.cg_offset_m, float)
        r_b = np.asarray(spec.mass.cb_offset_m, float)
        M_A = np.stack([added_mass_matrix(rho, r, l, m, h.surge_added_mass_ratio) for l, m in zip(lengths, masses)])
        if profile == "physical":
            p = h.physical
            l_h = hydrodynamic_lengths(lengths, g.joint_module_length_m)
            BG = float(np.linalg.norm(r_b - r_g))
            I_x = 0.5 * masses * r**2
            D_L = np.stack(
                [
                    physical_linear_damping(rho, r, lh, p.crossflow_cd, p.linear_speed_m_s, roll_damping(w, BG, ix, p.roll_damping_ratio))
                    for lh, w, ix in zip(l_h, W, I_x)
                ]
            )
            has_thrusters = np.zeros(n, bool)
            for t in spec.thrusters:
                has_thrusters[t.link - 1] = True
            ends = np.zeros(n, bool)
            ends[[0, -1]] = True
            axial = np.array(
                [
                    axial_drag_coefficient(rho, r, lh, p.skin_friction_cf, p.end_cap_cd * e, p.appendage_area_m2 * a)
                    for lh, e, a in zip(l_h, ends, has_thrusters)
                ]
            )
            strip_len, cd = l_h, p.crossflow_cd
        else:
            t = h.thesis_eq260
            D_L = np.stack(
                [
                    move_to_centre(
                        thesis_eq260_end_frame(
                            rho, r, l, t.linear_drag_cd, t.linear_drag_vref_m_s, t.linear_drag_beta, t.linear_drag_gamma
                        ),
                        l,
                    )
                    for l in lengths
                ]
            )
            axial = np.zeros(n)
            strip_len, cd = lengths, t.crossflow_drag_cd
        sx, sw = gauss_legendre_strips(strip_len, h.strip_points_per_link)
        return LinkHydro(
            M_A=M_A,
            D_L=D_L,
            strip_x=sx,
            strip_w=sw,
            drag_coeff=np.full(n, rho * cd * r),
            axial_coeff=axial,
            W=W,
            B=W * spec.mass.buoyancy_ratio,
            r_g=r_g,
            r_b=r_b,
            profile=profile,
        )

    def without_damping(self) -> "LinkHydro":
        """The same links in an ideal fluid (no viscous damping): for energy checks."""
        from dataclasses import replace

        return replace(
            self,
            D_L=np.zeros_like(self.D_L),
            drag_coeff=np.zeros_like(self.drag_coeff),
            axial_coeff=np.zeros_like(self.axial_coeff),
        )
