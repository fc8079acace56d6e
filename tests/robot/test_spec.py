"""Robot file format: the bundled EELY500 against SPEC.md, and validation of bad files.

Expected values are typed from ../shared/SPEC.md (Table 4.1, Table B.1, thruster table),
never read back from the toml under test.
"""

from __future__ import annotations

import copy
import math
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from seasnake.errors import RobotFileError, SeasnakeError
from seasnake.robot import build_model, eely500, load_robot
from seasnake.robot.spec import parse_robot

# --- SPEC.md facts -----------------------------------------------------------------------
SPEC_LENGTHS = (0.494, 1.185, 1.435, 1.185, 0.740)  # m, head to tail
SPEC_JOINT_MODULE = 0.286  # m
SPEC_TOTAL_LENGTH = 6.182  # m (SPEC rounds; the sum is 6.183)
SPEC_RADIUS = 0.10
SPEC_MASS = 199.0
SPEC_JOINT_LIMIT_DEG = 80.0
SPEC_CB_ABOVE_CO = 0.025  # m, above = -z in the z-down link frame
S = 1.0 / math.sqrt(2.0)
# (link 1-based, position (x, y, z) m in the link frame, unit axis)
SPEC_THRUSTERS = (
    (2, (-0.12, 0.0, -0.10), (0.0, 1.0, 0.0)),
    (2, (-0.12, 0.0, 0.10), (0.0, -1.0, 0.0)),
    (2, (-0.02, 0.18, 0.0), (S, 0.0, S)),
    (2, (-0.02, -0.18, 0.0), (S, 0.0, -S)),
    (3, (-0.20, 0.0, -0.10), (0.0, 1.0, 0.0)),
    (3, (-0.20, 0.0, 0.10), (0.0, -1.0, 0.0)),
    (3, (-0.30, 0.18, 0.0), (S, 0.0, S)),
    (3, (-0.30, -0.18, 0.0), (S, 0.0, -S)),
    (4, (-0.37, 0.0, -0.10), (0.0, 1.0, 0.0)),
    (4, (-0.37, 0.0, 0.10), (0.0, -1.0, 0.0)),
    (4, (-0.47, 0.18, 0.0), (S, 0.0, S)),
    (4, (-0.47, -0.18, 0.0), (S, 0.0, -S)),
)


# --- the bundled robot -------------------------------------------------------------------
def test_eely500_geometry_matches_spec():
    g = eely500().geometry
    assert g.n_links == 5
    np.testing.assert_allclose(g.link_lengths_m, SPEC_LENGTHS, atol=1e-12)
    assert g.joint_module_length_m == pytest.approx(SPEC_JOINT_MODULE, abs=1e-12)
    expected_total = sum(SPEC_LENGTHS) + 4 * SPEC_JOINT_MODULE
    assert expected_total == pytest.approx(6.183, abs=1e-9)
    assert g.total_length_m == pytest.approx(expected_total, abs=1e-9)
    assert abs(g.total_length_m - SPEC_TOTAL_LENGTH) < 2e-3
    assert g.radius_m == pytest.approx(SPEC_RADIUS, abs=1e-12)
    assert math.degrees(g.joint_limit_rad) == pytest.approx(SPEC_JOINT_LIMIT_DEG, abs=1e-9)


def test_eely500_masses_proportional_to_length():
    spec = eely500()
    m = spec.link_masses_kg
    assert m.shape == (5,)
    assert m.sum() == pytest.approx(SPEC_MASS, rel=1e-12)
    expected = SPEC_MASS * np.array(SPEC_LENGTHS) / sum(SPEC_LENGTHS)
    np.testing.assert_allclose(m, expected, rtol=1e-12)
    # proportionality itself: mass per metre is the same on every link
    per_metre = m / np.array(SPEC_LENGTHS)
    np.testing.assert_allclose(per_metre, per_metre[0], rtol=1e-12)
    assert per_metre[0] == pytest.approx(199.0 / 5.039, rel=1e-12)


def test_eely500_buoyancy_and_cb_offset():
    mp = eely500().mass
    assert mp.buoyancy_ratio == pytest.approx(1.0)  # neutrally buoyant links
    np.testing.assert_allclose(mp.cb_offset_m, (0.0, 0.0, -SPEC_CB_ABOVE_CO), atol=1e-12)
    np.testing.assert_allclose(mp.cg_offset_m, (0.0, 0.0, 0.0), atol=1e-12)
    env = eely500().environment
    assert env.water_density_kg_m3 == pytest.approx(1025.0)
    assert env.gravity_m_s2 == pytest.approx(9.81)


def test_eely500_thrusters_match_spec_table():
    th = eely500().thrusters
    assert len(th) == 12
    for k, (link, pos, axis) in enumerate(SPEC_THRUSTERS):
        assert th[k].link == link, f"thruster {k}"
        np.testing.assert_allclose(th[k].position_m, pos, atol=1e-12, err_msg=f"thruster {k} position")
        np.testing.assert_allclose(th[k].axis, axis, atol=1e-12, err_msg=f"thruster {k} axis")
        assert th[k].max_thrust_n > 0
    # four per carrying link, none on the head and tail links
    assert [sum(t.link == i for t in th) for i in range(1, 6)] == [0, 4, 4, 4, 0]


def test_eely500_is_cached_and_equals_a_fresh_load():
    assert eely500() is eely500()
    assert load_robot(None) == eely500()


# --- bad files ----------------------------------------------------------------------------
def _bundled_dict() -> dict:
    text = (resources.files("seasnake.robot") / "robots" / "eely500.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def _bundled_text() -> str:
    return (resources.files("seasnake.robot") / "robots" / "eely500.toml").read_text(encoding="utf-8")


def _expect_field(data: dict, field: str) -> RobotFileError:
    with pytest.raises(RobotFileError) as info:
        parse_robot(data, "bad.toml")
    assert info.value.field == field, str(info.value)
    assert "bad.toml" in str(info.value) and field in str(info.value)
    return info.value


def test_bundled_dict_parses():
    # the base of every mutation below must itself be valid
    assert parse_robot(_bundled_dict(), "ok.toml") == eely500()


def test_error_types():
    assert issubclass(RobotFileError, SeasnakeError)
    assert issubclass(RobotFileError, ValueError)


def test_missing_key():
    d = _bundled_dict()
    del d["mass"]["total_dry_mass_kg"]
    err = _expect_field(d, "mass.total_dry_mass_kg")
    assert "missing" in str(err)


def test_missing_section():
    d = _bundled_dict()
    del d["hydrodynamics"]
    _expect_field(d, "hydrodynamics")


def test_missing_key_in_thruster():
    d = _bundled_dict()
    del d["thrusters"][5]["max_thrust_n"]
    _expect_field(d, "thrusters[5].max_thrust_n")


@pytest.mark.parametrize("bad", ["0.1", True, [0.1]])
def test_wrong_type_for_a_number(bad):
    d = _bundled_dict()
    d["geometry"]["radius_m"] = bad
    err = _expect_field(d, "geometry.radius_m")
    assert "number" in str(err)


def test_negative_link_length_names_the_entry():
    d = _bundled_dict()
    d["geometry"]["link_lengths_m"][2] = -1.435
    err = _expect_field(d, "geometry.link_lengths_m[2]")
    assert "-1.435" in str(err)  # the measured value


def test_negative_scalar():
    d = _bundled_dict()
    d["geometry"]["radius_m"] = -0.1
    err = _expect_field(d, "geometry.radius_m")
    assert "-0.1" in str(err)


@pytest.mark.parametrize(
    "old,new,field",
    [
        ("radius_m = 0.10", "radius_m = inf", "geometry.radius_m"),
        ("radius_m = 0.10", "radius_m = nan", "geometry.radius_m"),
        ("total_dry_mass_kg = 199.0", "total_dry_mass_kg = -inf", "mass.total_dry_mass_kg"),
        ("cb_offset_m = [0.0, 0.0, -0.025]", "cb_offset_m = [0.0, nan, -0.025]", "mass.cb_offset_m[1]"),
        ("kp_linear = 0.5", "kp_linear = inf", "control.kp_linear"),
    ],
)
def test_non_finite_toml_values(tmp_path: Path, old, new, field):
    text = _bundled_text()
    assert text.count(old) == 1, old
    p = tmp_path / "robot.toml"
    p.write_text(text.replace(old, new), encoding="utf-8")
    with pytest.raises(RobotFileError) as info:
        load_robot(p)
    assert info.value.field == field, str(info.value)
    assert str(p) in str(info.value)


def test_non_unit_thruster_axis():
    d = _bundled_dict()
    d["thrusters"][3]["axis"] = [1.0, 0.0, -1.0]
    err = _expect_field(d, "thrusters[3].axis")
    assert "1.41421" in str(err)  # the norm it measured


@pytest.mark.parametrize("link", [0, 6, -1])
def test_thruster_link_out_of_range(link):
    d = _bundled_dict()
    d["thrusters"][4]["link"] = link
    _expect_field(d, "thrusters[4].link")


def test_thruster_link_must_be_integer():
    d = _bundled_dict()
    d["thrusters"][4]["link"] = 3.0
    _expect_field(d, "thrusters[4].link")


def test_thruster_position_wrong_length():
    d = _bundled_dict()
    d["thrusters"][0]["position_m"] = [0.0, 0.0]
    _expect_field(d, "thrusters[0].position_m")


@pytest.mark.parametrize(
    "section,key,field",
    [
        ("geometry", "radus_m", "geometry.radus_m"),
        (None, "nmae", "nmae"),
        ("control", "kp_lineer", "control.kp_lineer"),
    ],
)
def test_unknown_key_is_rejected(section, key, field):
    d = _bundled_dict()
    (d if section is None else d[section])[key] = 1.0
    err = _expect_field(d, field)
    assert "unknown" in str(err)


def test_unknown_key_in_thruster():
    d = _bundled_dict()
    d["thrusters"][2]["max_thrust"] = 85.0
    _expect_field(d, "thrusters[2].max_thrust")


def test_misspelt_key_reports_the_missing_one():
    # a typo that replaces the real key: the real key is named as missing
    d = _bundled_dict()
    d["geometry"]["radus_m"] = d["geometry"].pop("radius_m")
    _expect_field(d, "geometry.radius_m")


@pytest.mark.parametrize("version", [0, 1, 3, "2"])
def test_wrong_format_version(version):
    d = _bundled_dict()
    d["format_version"] = version
    _expect_field(d, "format_version")


def test_bad_thruster_model_name():
    d = _bundled_dict()
    d["thruster_dynamics"]["model"] = "second_order"
    _expect_field(d, "thruster_dynamics.model")


def test_empty_thruster_list():
    d = _bundled_dict()
    d["thrusters"] = []
    _expect_field(d, "thrusters")


def test_joint_limit_out_of_range():
    d = _bundled_dict()
    d["geometry"]["joint_limit_deg"] = 180.0
    _expect_field(d, "geometry.joint_limit_deg")


def test_invalid_toml_text(tmp_path: Path):
    p = tmp_path / "broken.toml"
    p.write_text('name = "EELY500"\n[geometry\nradius_m = 0.1\n', encoding="utf-8")
    with pytest.raises(RobotFileError) as info:
        load_robot(p)
    assert info.value.field == "<toml>"
    assert str(p) in str(info.value)


def test_unreadable_path(tmp_path: Path):
    missing = tmp_path / "does_not_exist.toml"
    with pytest.raises(RobotFileError) as info:
        load_robot(missing)
    assert info.value.field == "<file>"
    assert str(missing) in str(info.value)
    with pytest.raises(RobotFileError) as info:
        load_robot(tmp_path)  # a directory
    assert info.value.field == "<file>"


# --- a different valid robot --------------------------------------------------------------
def _three_link_robot() -> dict:
    d = _bundled_dict()
    d["name"] = "tri"
    d["geometry"]["link_lengths_m"] = [0.6, 1.2, 0.8]
    d["mass"]["total_dry_mass_kg"] = 60.0
    keep = copy.deepcopy(d["thrusters"][4:6])  # top/bottom pair, put on link 2 of 3
    for t in keep:
        t["link"] = 2
    d["thrusters"] = keep
    return d


def test_modified_robot_loads_and_builds(tmp_path: Path):
    import pinocchio as pin

    d = _three_link_robot()
    spec = parse_robot(d, "tri")
    assert spec.n_links == 3 and spec.n_thrusters == 2 and spec.n_joints == 4
    np.testing.assert_allclose(spec.link_masses_kg, 60.0 * np.array([0.6, 1.2, 0.8]) / 2.6, rtol=1e-12)
    assert spec.geometry.total_length_m == pytest.approx(2.6 + 2 * 0.286)
    rm = build_model(spec)
    n = 3
    assert rm.nq == 7 + 2 * (n - 1) == 11
    assert rm.nv == 6 + 2 * (n - 1) == 10
    assert len(rm.link_frame_ids) == 3 and len(rm.thruster_frame_ids) == 2
    assert sum(inert.mass for inert in rm.model.inertias) == pytest.approx(60.0, rel=1e-12)
    q = rm.configuration(q_joints=rm.straight())
    data = rm.model.createData()
    pin.framesForwardKinematics(rm.model, data, q)
    # the tail link centre sits behind the head by l1/2 + l2 + l3/2 + 2 lj
    np.testing.assert_allclose(
        data.oMf[rm.link_frame_ids[2]].translation, [-(0.3 + 1.2 + 0.4 + 2 * 0.286), 0, 0], atol=1e-12
    )


def test_thruster_on_a_link_the_smaller_robot_lacks():
    d = _three_link_robot()
    d["thrusters"][1]["link"] = 4  # valid for EELY500, not for 3 links
    _expect_field(d, "thrusters[1].link")


def test_damping_profile_and_thrust_ratings_are_validated():
    d = _bundled_dict()
    d["hydrodynamics"]["profile"] = "gazebo"
    assert "physical" in str(_expect_field(d, "hydrodynamics.profile"))
    d = _bundled_dict()
    del d["hydrodynamics"]["physical"]["crossflow_cd"]
    _expect_field(d, "hydrodynamics.physical.crossflow_cd")
    d = _bundled_dict()
    d["hydrodynamics"]["thesis_eq260"]["linear_drag_beta"] = -0.1
    _expect_field(d, "hydrodynamics.thesis_eq260.linear_drag_beta")
    d = _bundled_dict()
    del d["thrusters"][3]["max_reverse_thrust_n"]
    _expect_field(d, "thrusters[3].max_reverse_thrust_n")
    d = _bundled_dict()
    d["power"]["thruster_efficiency"] = 1.5
    _expect_field(d, "power.thruster_efficiency")


def test_profile_switch_keeps_everything_else():
    spec = eely500()
    assert spec.hydrodynamics.profile == "physical"
    other = spec.with_hydrodynamics_profile("thesis_eq260")
    assert other.hydrodynamics.profile == "thesis_eq260"
    assert other.with_changes(hydrodynamics=spec.hydrodynamics) == spec
    assert spec.with_hydrodynamics_profile(None) is spec
    with pytest.raises(ValueError, match="profile"):
        spec.with_hydrodynamics_profile("gazebo")
