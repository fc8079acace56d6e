"""``seasnake validate``: run the thesis cases in both damping profiles, write
docs/validation.md (the findings side by side) with figures."""

from __future__ import annotations

import platform
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from seasnake.physics.hydro import LinkHydro  # noqa: E402
from seasnake.physics.simulator import DEFAULT_CONTROL_DT_S, DEFAULT_INTEGRATION_DT_S  # noqa: E402
from seasnake.robot.spec import eely500  # noqa: E402
from seasnake.sim.joystick import JoystickRun  # noqa: E402
from seasnake.validation.cases import (  # noqa: E402
    COMMAND_S,
    PROFILES,
    REST_S,
    REST_TILT_S,
    STEADY_S,
    Finding,
    body_rotation_vectors,
    findings,
    run_profile,
)


def plot_case(run: JoystickRun, title: str, path: Path) -> None:
    """North/east/depth, attitude, velocities and thrust per thruster of one run."""
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    t = run.t
    p = run.p_n - run.p_n[0]
    for k, lab in enumerate(("north", "east", "depth")):
        ax[0, 0].plot(t, p[:, k], label=lab)
    ax[0, 0].set_ylabel("head position from start [m]")
    rv = np.degrees(body_rotation_vectors(run))
    for k, lab in enumerate(("roll", "pitch", "yaw")):
        ax[0, 1].plot(t, rv[:, k], label=lab)
    ax[0, 1].set_ylabel("attitude from start, BODY axes [deg]")
    nu = run.nu
    for k, lab in enumerate(("u", "v", "w")):
        ax[1, 0].plot(t, nu[:, k], label=lab)
        ax[1, 0].plot(t, run.nu_cmd[:, k], "--", lw=0.8, color=ax[1, 0].lines[-1].get_color())
    ax[1, 0].set_ylabel("body velocity (dashed: command) [m/s]")
    for j in range(run.thrust.shape[1]):
        ax[1, 1].plot(t, run.thrust[:, j], lw=0.8, label=f"T{j}")
    ax[1, 1].set_ylabel("thrust [N]")
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, ncol=2 if a is not ax[1, 1] else 4)
    for a in ax[1]:
        a.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


PROFILE_LABELS = {"physical": "physical (default)", "thesis_eq260": "thesis_eq260"}


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def findings_table(results: dict[str, list[Finding]]) -> str:
    """Markdown table of the findings, the profiles side by side."""
    profiles = list(results)
    head = "| # | finding | thesis | " + " | ".join(f"{PROFILE_LABELS.get(p, p)}: measured | holds" for p in profiles) + " |"
    out = [head, "| --- | --- | --- | " + " | ".join("--- | ---" for _ in profiles) + " |"]
    for row in zip(*results.values()):
        f0 = row[0]
        cells = " | ".join(f"{_cell(f.measured)} | {'yes' if f.passed else '**no**'}" for f in row)
        out.append(f"| {f0.number} | {f0.title} | {_cell(f0.thesis)} | {cells} |")
    return "\n".join(out)


def _number(rows: list[Finding], number: int) -> Finding:
    return next(f for f in rows if f.number == number)


def not_holding_reasons(results: dict[str, list[Finding]]) -> list[str]:
    lines = []
    for profile, rows in results.items():
        for f in rows:
            if not f.passed:
                reason = f.why or "**no known physical reason: a regression to investigate.**"
                lines.append(f"- Finding {f.number} in `{profile}`: {reason}")
    return lines or ["- Every finding holds in both profiles."]


def write_report(out_dir: Path = Path("docs"), progress=print) -> list[Finding]:
    """Run every case in both damping profiles, write ``out_dir/validation.md`` and
    ``out_dir/figures/<profile>/*.png``; returns the findings, profile by profile (PROFILES)."""
    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    spec = eely500()
    results: dict[str, list[Finding]] = {}
    figures: dict[str, list[tuple[str, Path]]] = {}
    for profile in PROFILES:
        fig_dir = out_dir / "figures" / profile
        fig_dir.mkdir(parents=True, exist_ok=True)
        measured = run_profile(profile, spec, progress=progress)
        progress(f"  [{profile}] findings (including a {REST_TILT_S:.0f} s U-shape rest)")
        results[profile] = findings(measured)
        figures[profile] = []
        for name, run in measured.runs.items():
            path = fig_dir / f"{name}.png"
            plot_case(run, f"{name.replace('_', ' ')} ({profile})", path)
            figures[profile].append((name, path))
        for name in ("straight_sway", "U_heave"):
            path = fig_dir / f"{name}_thesis_controller.png"
            plot_case(measured.thesis_runs[name], f"{name.replace('_', ' ')} (thesis controller, {profile})", path)
            figures[profile].append((f"{name} (thesis controller)", path))
    elapsed = time.perf_counter() - t0

    c = spec.control
    f6 = _number(results[PROFILES[0]], 6).values
    surge_capacity = f6["attainable_scale"] * f6["surge_force_n"]
    lines = [
        "# seasnake validation against the thesis cases",
        "",
        "Generated by `seasnake validate` (do not edit by hand). The thesis's case studies (chapter 4)"
        " and field experiments (chapter 5), as decided in SPEC.md: straight shape and U-shape (all"
        f" pitch joints 45 deg); full joystick for {COMMAND_S:.0f} s, {REST_S:.0f} s rest, full joystick"
        " the other way; surge, sway and heave in the BODY frame (head link); all thrusters, and thruster 7"
        " failed; and the thesis's controller unchanged. No current, perfect measurements, as in the thesis.",
        "",
        "Every case runs in both damping profiles of the robot file (SPEC.md, hydrodynamics per link):"
        " `physical`, the default (quadratic cross-flow drag with C_D"
        f" {spec.hydrodynamics.physical.crossflow_cd} over the hydrodynamic length, axial drag X_uu |u| u, roll"
        " damping, a small centred linear term), and `thesis_eq260` (thesis eq. 2.60 as printed, moved from the"
        " link-end frame to the link centre, plus strips with C_D"
        f" {spec.hydrodynamics.thesis_eq260.crossflow_drag_cd}), kept only to reproduce the thesis. The"
        " thresholds are the same in both; a finding that does not hold is reported as measured, with its"
        " reason below.",
        "",
        "## Findings in both damping profiles",
        "",
        findings_table(results),
        "",
        "## Where a finding does not hold",
        "",
        *not_holding_reasons(results),
        "",
        "## Thrust margin (finding 6)",
        "",
        f"- Thrusters rated {spec.max_thrust_n.max():.0f} N forward, {-spec.min_thrust_n.min():.0f} N reverse"
        " (`robots/eely500.toml`: a hardware assumption, a small electric ROV thruster class, never calibrated on"
        f" a measured speed). The field speed of about 0.5 m/s is the joystick scale K_js = {c.k_js_m_s} m/s, so"
        " finding 6 asks whether the robot tracks that command with the rated thrust, and with what margin. The"
        " side thrusters' roll moment must be cancelled by the top/bottom ones, which limits the useful surge"
        f" force to {surge_capacity:.0f} N, {surge_capacity / spec.max_thrust_n.max():.2f} times the forward rating"
        " of one thruster (the attainable scale times the surge force below).",
    ]
    for profile, rows in results.items():
        f6 = _number(rows, 6).values
        pspec = spec.with_hydrodynamics_profile(profile)
        lines.append(
            f"- `{profile}`: steady surge at {c.k_js_m_s} m/s needs {surge_drag(pspec, c.k_js_m_s):.1f} N of axial"
            f" force, {surge_drag_law(pspec)}; the thrusters can hold {f6['attainable_scale']:.2f} times that wrench"
            f" (about {f6['top_speed_m_s']:.2f} m/s); in the last {STEADY_S:.0f} s of the command the thrusters run at"
            f" {100 * f6['mean_share']:.0f}% of their rating on average, {100 * f6['peak_share']:.0f}% at most."
        )
    lines += [
        f"- Our speed controller: acceleration form with K_p = {c.kp_linear}/{c.kp_angular},"
        f" K_d = {c.kd_linear}/{c.kd_angular}, K_i = {c.ki_linear}/{c.ki_angular}, K_js = {c.k_js_m_s} m/s"
        f" (`[control]` of the robot file), plus"
        + (" a model feed-forward of the velocity-dependent forces at the commanded velocity," if c.damping_feedforward else "")
        + " the command saturated to 90% of what the thrusters can hold in the current shape (scaled by the"
        " measured drag exponent: the square root of the attainable scale where drag is quadratic;"
        " `control.speed.attainable_command`), and direction-preserving bounded allocation.",
        "- The thesis's controller unchanged (Table B.1: K_p = 0.5/0.1, K_d = 0.2/0.05, K_i = 0, no feed-forward,"
        " same thrusters): a proportional-only acceleration command a_c = K_p (nu_cmd - nu) with tau = M a_c"
        " balances the surge damping where K_p m (u_cmd - u) = d u + X_uu u^2, with m ="
        f" {robot_surge_mass(spec):.0f} kg (rigid + added mass): "
        + "; ".join(
            f"`{profile}` {thesis_speed_estimate(spec.with_hydrodynamics_profile(profile)):.3f} m/s (simulated:"
            f" {_number(rows, 6).values['thesis_speed_max_m_s']:.3f} m/s max,"
            f" {_number(rows, 6).values['thesis_speed_avg_m_s']:.3f} m/s average over the command)"
            for profile, rows in results.items()
        )
        + ". The thesis's Gazebo model reached 0.15 m/s; it also blamed the lagged added-mass filter, which this"
        " model does not have (added mass is in M(q)).",
        "",
        "## Model and numerics",
        "",
        "- Equations of motion eq. 2.76 with M(q) = M_RB(q) + sum J_i^T M_A,i J_i; rigid-body Coriolis"
        " from the recursive Newton-Euler bias, added-mass Coriolis as nu_r x* (M_A nu_r) per link"
        " (Kirchhoff), both verified by energy conservation and momentum conservation tests.",
        f"- Integration: RKMK4 on R^3 x SO(3) x R^8 at {DEFAULT_INTEGRATION_DT_S} s; controllers at"
        f" {1 / DEFAULT_CONTROL_DT_S:.0f} Hz, commands held over the control period.",
        f"- Run on {platform.machine()} ({platform.processor() or 'unknown cpu'}), Python"
        f" {platform.python_version()}; this report took {elapsed:.0f} s.",
        "",
        "## Figures",
        "",
    ]
    for profile, figs in figures.items():
        lines.append(f"### Profile `{profile}`")
        lines.append("")
        for name, path in figs:
            lines.append(f"#### {name.replace('_', ' ')} ({profile})")
            lines.append("")
            lines.append(f"![{name} ({profile})](figures/{profile}/{path.name})")
            lines.append("")
    (out_dir / "validation.md").write_text("\n".join(lines), encoding="utf-8")
    return [f for rows in results.values() for f in rows]


def _surge_coefficients(spec) -> tuple[float, float]:
    """(d N s/m, X_uu kg/m): linear and quadratic surge damping of the straight robot, summed
    over links in the spec's damping profile (the axial force is along every link's x)."""
    hydro = LinkHydro.from_spec(spec)
    return float(hydro.D_L[:, 0, 0].sum()), float(hydro.axial_coeff.sum())


def surge_drag(spec, speed_m_s: float) -> float:
    """N: surge damping force of the straight robot at ``speed_m_s``, d u + X_uu u^2."""
    d, x_uu = _surge_coefficients(spec)
    return d * speed_m_s + x_uu * speed_m_s**2


def surge_drag_law(spec) -> str:
    """The surge damping of the spec's profile, as text with its coefficients."""
    d, x_uu = _surge_coefficients(spec)
    terms = [f"d u with d = {d:.0f} N s/m (eq. 2.60 as printed, beta = {spec.hydrodynamics.thesis_eq260.linear_drag_beta})"] if d else []
    terms += [f"X_uu u^2 with X_uu = {x_uu:.1f} kg/m (axial drag, summed over links)"] if x_uu else []
    return " plus ".join(terms) or "no surge damping"


def robot_surge_mass(spec) -> float:
    """kg: rigid + surge added mass of the straight robot."""
    return spec.mass.total_dry_mass_kg * (1.0 + spec.hydrodynamics.surge_added_mass_ratio)


def thesis_speed_estimate(spec, kp: float = 0.5) -> float:
    """m/s: steady surge of the P-only acceleration-form controller (thesis gains, K_i = 0,
    no feed-forward): the root of K_p m (u_cmd - u) = d u + X_uu u^2."""
    m, (d, x_uu) = robot_surge_mass(spec), _surge_coefficients(spec)
    a, b, c = x_uu, d + kp * m, -kp * m * spec.control.k_js_m_s
    return -c / b if a == 0.0 else (-b + np.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
