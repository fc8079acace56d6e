"""The six thesis findings of SPEC.md, as numbers, in both damping profiles (issue core,
checks 5 and 6; issue 10).

The runs stop after the first command window, the only one the findings read (the runs are
deterministic: same numbers as ``seasnake validate``), and finding 5's rest is 600 s instead
of 1500 s (converged to 0.5% in both profiles, measured); the full report, with the reversed
commands and the figures, stays in ``seasnake validate``. One profile costs about 12 s here.
"""

import numpy as np
import pytest

from seasnake.validation.cases import (
    FINDINGS_DURATION_S,
    PROFILES,
    command_window,
    displacement_body0,
    drag_centre_offset,
    drag_depth_below_cg,
    findings,
    run_profile,
    u_shape_pitch_moment,
)
from seasnake.validation.report import findings_table, not_holding_reasons, plot_case, thesis_speed_estimate

# Which findings hold in each profile, as measured (docs/validation.md). Finding 3 does not
# hold in either: centring eq. 2.60's couplings removed most of the thesis's coupling. In
# thesis_eq260 findings 4 and 6 do not hold: its damping is too large for the rated thrust.
HOLDS = {
    "physical": {1: True, 2: True, 3: False, 4: True, 5: True, 6: True},
    "thesis_eq260": {1: True, 2: True, 3: False, 4: False, 5: True, 6: False},
}
# Straight-shape sway -> heading and heave -> pitch with the thesis controller, upper bounds
# on what is measured (physical 1.02 / 0.77 deg, thesis_eq260 0.18 / 0.14 deg); before the
# couplings were centred the thesis_eq260 model gave -3.66 / +3.52 deg.
STRAIGHT_COUPLING_BELOW_DEG = {"physical": 1.5, "thesis_eq260": 0.5}


# one pytest-xdist worker per profile under --dist loadgroup (default load: each worker
# computes the profiles its tests need)
@pytest.fixture(scope="module", params=[pytest.param(p, marks=pytest.mark.xdist_group(f"findings_{p}")) for p in PROFILES])
def measured(request):
    p = run_profile(request.param, duration_s=FINDINGS_DURATION_S)
    return p, {f.number: f for f in findings(p, rest_tilt_s=600.0)}


@pytest.mark.parametrize("number", [1, 2, 3, 4, 5, 6])
def test_finding_holds_as_measured_or_says_why(measured, number):
    p, result = measured
    f = result[number]
    assert f.profile == p.profile
    assert f.passed == HOLDS[p.profile][number], f"finding {number} ({f.title}, {p.profile}): {f.measured}"
    # a finding that does not hold must do so for its known reason, shown by the figures
    assert f.explained, f"finding {number} ({p.profile}) does not hold for no known reason: {f.measured}"


def test_straight_surge_lateral_deviation_below_two_percent(measured):
    run = measured[0].runs["straight_surge"]
    d = displacement_body0(run)[command_window(run)]
    assert np.hypot(d[:, 1], d[:, 2]).max() < 0.02 * np.abs(d[:, 0]).max()


def test_straight_shape_couplings_are_small_once_centred(measured):
    """Finding 3 in the straight shape: with eq. 2.60's couplings at the link centre (or the
    physical damping) sway barely turns the heading and heave barely pitches the robot."""
    p, result = measured
    v = result[3].values
    limit = STRAIGHT_COUPLING_BELOW_DEG[p.profile]
    assert v["straight_sway_coupled_deg"] < limit
    assert v["straight_heave_coupled_deg"] < limit


def test_drag_centre_offset_from_the_mass_centre(measured):
    """What is left of the straight coupling in ``physical``: the joint modules carry drag and
    no mass, and the tail link is longer than the head, so the centre of cross-flow drag lies
    ahead of the centre of mass; in thesis_eq260 strips and mass both go with l: no offset."""
    p, _ = measured
    offset = drag_centre_offset(p.robot)
    if p.profile == "physical":
        assert 0.01 < offset < 0.05
    else:
        assert abs(offset) < 1e-9


def test_u_heave_pitches_the_u_shape(measured):
    """Heave moves the U horizontally with the head and tail links broadside: the drag acts
    well below the centre of gravity and pitches the soft U (about 30 N m/rad) in both profiles."""
    p, result = measured
    v = result[3].values
    assert v["U_heave_coupled_deg"] > 10.0
    assert v["U_heave_other_deg"] < 0.1 * v["U_heave_coupled_deg"]
    assert drag_depth_below_cg(p.robot, "U", np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0])) > 0.5


def test_thruster_7_failed(measured):
    p, result = measured
    fractions = result[4].values
    assert np.all(p.runs["straight_surge_t7_failed"].thrust[:, 7] == 0.0)
    if p.profile == "physical":
        assert min(fractions.values()) >= 0.8
    else:  # thrust-limited: every direction still moves, the heaviest-loaded ones slower
        assert 0.6 < min(fractions.values()) < 0.8


def test_tracks_the_joystick_command_with_a_thrust_margin(measured):
    """Finding 6 as SPEC.md restates it: the 0.5 m/s command (K_js) with the rated thrust."""
    p, result = measured
    v = result[6].values
    k_js = p.robot.spec.control.k_js_m_s
    if p.profile == "physical":
        assert abs(v["surge_force_n"] - 13.7) < 1.5  # the axial drag at 0.5 m/s
        assert v["command_min_m_s"] == pytest.approx(k_js)
        assert v["speed_steady_m_s"] == pytest.approx(k_js, rel=0.01)
        assert v["attainable_scale"] > 4.0 and v["peak_share"] < 0.25
    else:
        assert v["attainable_scale"] < 1.0
        # the saturation cuts the command to the speed whose drag is 90% of what the thrusters hold
        assert v["command_min_m_s"] == pytest.approx(k_js * (0.9 * v["attainable_scale"]) ** (1 / v["drag_exponent"]), rel=1e-3)


def test_thesis_gain_speed_is_the_p_only_steady_state(measured):
    """The thesis controller (K_i = 0, no feed-forward) settles where K_p m (u_cmd - u) equals
    the surge damping: far below the command with eq. 2.60, near it with physical drag."""
    p, result = measured
    v = result[6].values
    assert v["thesis_speed_max_m_s"] == pytest.approx(thesis_speed_estimate(p.robot.spec), rel=0.02)


def test_u_shape_moment_equals_eq_4_3(robot):
    simulated, analytic = u_shape_pitch_moment(robot)
    W = robot.spec.link_masses_kg * 9.81
    assert np.isclose(analytic, 0.025 * (W[4] - W[0]), rtol=1e-12)
    assert np.isclose(abs(simulated), analytic, rtol=1e-9)


def test_report_renders_the_measured_findings(measured, tmp_path):
    """The report's table and reasons from these findings, and one case figure."""
    p, result = measured
    rows = [result[n] for n in sorted(result)]
    table = findings_table({p.profile: rows})
    assert "| 6 | Tracks the 0.5 m/s joystick command" in table
    assert table.count("**no**") == sum(not f.passed for f in rows)
    reasons = "\n".join(not_holding_reasons({p.profile: rows}))
    for f in rows:
        if not f.passed:
            assert f"Finding {f.number} in `{p.profile}`: {f.why}" in reasons
    path = tmp_path / "straight_surge.png"
    plot_case(p.runs["straight_surge"], "straight surge", path)
    assert path.stat().st_size > 10_000
