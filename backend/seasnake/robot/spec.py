"""RobotSpec: the frozen description of a snake robot, loaded from a TOML robot file.

Every field is validated on load; an error names the dotted path of the bad entry
(``thrusters[7].axis``) and the file it came from. Units are SI unless a key says otherwise.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

from seasnake.errors import RobotFileError

FORMAT_VERSION = 2  # 2: damping profiles, asymmetric thrust limits, [power]


@dataclass(frozen=True)
class Geometry:
    link_lengths_m: tuple[float, ...]  # (N,) head (link 1) to tail (link N)
    radius_m: float
    joint_module_length_m: float
    joint_limit_rad: float  # symmetric limit of every pitch and yaw joint
    joint_armature_kg_m2: float  # reflected rotor inertia of each joint motor
    camera_position_m: tuple[float, float, float]  # in link 1, camera looks along +x

    @property
    def n_links(self) -> int:
        return len(self.link_lengths_m)

    @property
    def total_length_m(self) -> float:
        return sum(self.link_lengths_m) + (self.n_links - 1) * self.joint_module_length_m


@dataclass(frozen=True)
class MassProperties:
    total_dry_mass_kg: float
    buoyancy_ratio: float  # B_i / W_i
    cb_offset_m: tuple[float, float, float]  # r_bb in the link frame
    cg_offset_m: tuple[float, float, float]  # r_bg in the link frame


@dataclass(frozen=True)
class Environment:
    water_density_kg_m3: float
    gravity_m_s2: float


HYDRO_PROFILES = ("physical", "thesis_eq260")
"""The named damping profiles a robot file may carry (SPEC.md, hydrodynamics per link)."""


@dataclass(frozen=True)
class PhysicalDamping:
    """Profile ``physical``: quadratic drag of a slender cylinder over its hydrodynamic length
    (link plus half of each neighbouring joint module), with a small centred linear term."""

    crossflow_cd: float  # C_D of the cross-flow strips (eq. 2.58-2.59)
    skin_friction_cf: float  # C_f of the wetted surface (axial drag)
    end_cap_cd: float  # pressure drag coefficient of the two end links' caps, on pi r^2
    appendage_area_m2: float  # drag area C_D A of each thruster module (links with thrusters)
    roll_damping_ratio: float  # zeta of K_p = 2 zeta sqrt(W BG I_x)
    linear_speed_m_s: float  # Y_v = 1/2 rho C_D D l_h * this speed (low-speed linear term)


@dataclass(frozen=True)
class ThesisDamping:
    """Profile ``thesis_eq260``: thesis eq. 2.60 as printed (link-end frame) plus strip drag."""

    linear_drag_cd: float
    linear_drag_vref_m_s: float
    linear_drag_beta: float
    linear_drag_gamma: float
    crossflow_drag_cd: float


@dataclass(frozen=True)
class Hydrodynamics:
    profile: str  # one of HYDRO_PROFILES: the damping model in use
    surge_added_mass_ratio: float
    strip_points_per_link: int
    physical: PhysicalDamping
    thesis_eq260: ThesisDamping

    def with_profile(self, profile: str) -> "Hydrodynamics":
        """The same coefficients with another damping profile selected."""
        from dataclasses import replace

        if profile not in HYDRO_PROFILES:
            raise ValueError(f"hydrodynamics profile must be one of {list(HYDRO_PROFILES)}, got {profile!r}")
        return replace(self, profile=profile)


@dataclass(frozen=True)
class Power:
    """Planning power model: electrical power = sum_j P_disk,j / efficiency + hotel load."""

    propeller_diameter_m: float  # for the actuator-disk power P = |T|^1.5 / sqrt(2 rho A)
    thruster_efficiency: float  # ideal disk power / electrical power (motor, prop, losses)
    hotel_load_w: float  # electronics, camera, lights
    battery_wh: float | None  # usable battery energy, Wh; None when unknown


@dataclass(frozen=True)
class ThrusterDynamics:
    model: str  # "first_order" or "yoerger"
    time_constant_s: float
    yoerger_alpha: float
    yoerger_beta: float
    yoerger_ct: float


@dataclass(frozen=True)
class Thruster:
    name: str
    link: int  # 1-based link index, as in the thesis
    position_m: tuple[float, float, float]  # in the link frame
    axis: tuple[float, float, float]  # unit thrust direction in the link frame
    max_thrust_n: float  # largest forward thrust (along +axis), N
    max_reverse_thrust_n: float  # largest reverse thrust (along -axis), N, given positive


@dataclass(frozen=True)
class ControlGains:
    k_js_m_s: float
    k_js_yaw_rad_s: float
    kp_linear: float
    kp_angular: float
    ki_linear: float
    ki_angular: float
    kd_linear: float
    kd_angular: float
    damping_feedforward: bool
    pose_kp_linear: float
    pose_kp_angular: float
    pose_ki_linear: float
    pose_ki_angular: float
    pose_kd_linear: float
    pose_kd_angular: float
    path_kv_lateral: float
    joint_kp_nm_rad: float
    joint_kd_nms_rad: float
    joint_max_torque_nm: float
    allocation_weights: tuple[float, ...]  # (6,) weights of the wrench error per DOF


@dataclass(frozen=True)
class RobotSpec:
    name: str
    geometry: Geometry
    mass: MassProperties
    environment: Environment
    hydrodynamics: Hydrodynamics
    thruster_dynamics: ThrusterDynamics
    thrusters: tuple[Thruster, ...]
    control: ControlGains
    power: Power
    source: str = field(default="<memory>", compare=False)

    @property
    def n_links(self) -> int:
        return self.geometry.n_links

    @property
    def n_joints(self) -> int:
        """Number of joint DOF: a pitch and a yaw per joint module."""
        return 2 * (self.n_links - 1)

    @property
    def n_thrusters(self) -> int:
        return len(self.thrusters)

    @property
    def link_masses_kg(self) -> np.ndarray:
        """(N,) kg: the dry mass split over links in proportion to length (SPEC.md)."""
        lengths = np.asarray(self.geometry.link_lengths_m)
        return self.mass.total_dry_mass_kg * lengths / lengths.sum()

    @property
    def max_thrust_n(self) -> np.ndarray:
        """(r,) N: forward limits, the upper bounds of the allocation."""
        return np.array([t.max_thrust_n for t in self.thrusters])

    @property
    def min_thrust_n(self) -> np.ndarray:
        """(r,) N, negative: reverse limits, the lower bounds of the allocation."""
        return -np.array([t.max_reverse_thrust_n for t in self.thrusters])

    def with_hydrodynamics_profile(self, profile: str | None) -> "RobotSpec":
        """This robot with another damping profile selected (None keeps the file's)."""
        if profile is None or profile == self.hydrodynamics.profile:
            return self
        return self.with_changes(hydrodynamics=self.hydrodynamics.with_profile(profile))

    def with_changes(self, **sections: Any) -> "RobotSpec":
        """A copy with whole sections replaced, e.g. ``spec.with_changes(control=gains)``."""
        from dataclasses import replace

        return replace(self, **sections)


# ---------------------------------------------------------------------------------------
# Loading and validation

_Check = Callable[[Any], str | None]


def _positive(v: float) -> str | None:
    return None if v > 0 else "must be > 0"


def _nonneg(v: float) -> str | None:
    return None if v >= 0 else "must be >= 0"


class _Reader:
    """Takes typed values out of a TOML table, naming the dotted path in every error."""

    def __init__(self, table: dict, path: str, source: str):
        if not isinstance(table, dict):
            raise RobotFileError(path, "must be a table", source)
        self.table, self.path, self.source = table, path, source
        self.used: set[str] = set()

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def fail(self, key: str, message: str) -> RobotFileError:
        return RobotFileError(self._name(key), message, self.source)

    def raw(self, key: str) -> Any:
        self.used.add(key)
        if key not in self.table:
            raise self.fail(key, "missing")
        return self.table[key]

    def number(self, key: str, check: _Check | None = None) -> float:
        v = self.raw(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(key, f"must be a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise self.fail(key, f"must be finite, got {v!r}")
        if check and (msg := check(v)):
            raise self.fail(key, f"{msg}, got {v!r}")
        return v

    def integer(self, key: str, lo: int, hi: int) -> int:
        v = self.raw(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(key, f"must be an integer, got {v!r}")
        if not lo <= v <= hi:
            raise self.fail(key, f"must be in [{lo}, {hi}], got {v}")
        return v

    def boolean(self, key: str) -> bool:
        v = self.raw(key)
        if not isinstance(v, bool):
            raise self.fail(key, f"must be true or false, got {v!r}")
        return v

    def string(self, key: str, choices: tuple[str, ...] | None = None) -> str:
        v = self.raw(key)
        if not isinstance(v, str) or not v:
            raise self.fail(key, f"must be a non-empty string, got {v!r}")
        if choices and v not in choices:
            raise self.fail(key, f"must be one of {list(choices)}, got {v!r}")
        return v

    def vector(self, key: str, length: int | None = None, check: _Check | None = None) -> tuple[float, ...]:
        v = self.raw(key)
        if not isinstance(v, list) or not v:
            raise self.fail(key, f"must be a list of numbers, got {v!r}")
        if length is not None and len(v) != length:
            raise self.fail(key, f"must have {length} entries, got {len(v)}")
        out = []
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise RobotFileError(f"{self._name(key)}[{i}]", f"must be a finite number, got {x!r}", self.source)
            if check and (msg := check(float(x))):
                raise RobotFileError(f"{self._name(key)}[{i}]", f"{msg}, got {x!r}", self.source)
            out.append(float(x))
        return tuple(out)

    def sub(self, key: str) -> "_Reader":
        return _Reader(self.raw(key), self._name(key), self.source)

    def done(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise self.fail(unknown[0], "unknown key (check the spelling)")


def _geometry(r: _Reader) -> Geometry:
    lengths = r.vector("link_lengths_m", check=_positive)
    if len(lengths) > 32:
        raise r.fail("link_lengths_m", f"at most 32 links are supported, got {len(lengths)}")
    limit = r.number("joint_limit_deg", lambda v: None if 0 < v < 180 else "must be in (0, 180)")
    g = Geometry(
        link_lengths_m=lengths,
        radius_m=r.number("radius_m", _positive),
        joint_module_length_m=r.number("joint_module_length_m", _nonneg),
        joint_limit_rad=math.radians(limit),
        joint_armature_kg_m2=r.number("joint_armature_kg_m2", _nonneg),
        camera_position_m=r.vector("camera_position_m", 3),
    )
    r.done()
    return g


def _mass(r: _Reader) -> MassProperties:
    m = MassProperties(
        total_dry_mass_kg=r.number("total_dry_mass_kg", _positive),
        buoyancy_ratio=r.number("buoyancy_ratio", _positive),
        cb_offset_m=r.vector("cb_offset_m", 3),
        cg_offset_m=r.vector("cg_offset_m", 3),
    )
    r.done()
    return m


def _environment(r: _Reader) -> Environment:
    e = Environment(
        water_density_kg_m3=r.number("water_density_kg_m3", _positive),
        gravity_m_s2=r.number("gravity_m_s2", _positive),
    )
    r.done()
    return e


def _nonneg_table(r: _Reader, cls):
    """A frozen dataclass whose fields are all non-negative numbers, one key per field."""
    values = {name: r.number(name, _nonneg) for name in cls.__dataclass_fields__}
    r.done()
    return cls(**values)


def _hydro(r: _Reader) -> Hydrodynamics:
    h = Hydrodynamics(
        profile=r.string("profile", HYDRO_PROFILES),
        surge_added_mass_ratio=r.number("surge_added_mass_ratio", _nonneg),
        strip_points_per_link=r.integer("strip_points_per_link", 1, 64),
        physical=_nonneg_table(r.sub("physical"), PhysicalDamping),
        thesis_eq260=_nonneg_table(r.sub("thesis_eq260"), ThesisDamping),
    )
    r.done()
    return h


def _power(r: _Reader) -> Power:
    battery = None
    if "battery_wh" in r.table:
        battery = r.number("battery_wh", _positive)
    else:
        r.used.add("battery_wh")
    p = Power(
        propeller_diameter_m=r.number("propeller_diameter_m", _positive),
        thruster_efficiency=r.number("thruster_efficiency", lambda v: None if 0 < v <= 1 else "must be in (0, 1]"),
        hotel_load_w=r.number("hotel_load_w", _nonneg),
        battery_wh=battery,
    )
    r.done()
    return p


def _thruster_dynamics(r: _Reader) -> ThrusterDynamics:
    t = ThrusterDynamics(
        model=r.string("model", ("first_order", "yoerger")),
        time_constant_s=r.number("time_constant_s", _positive),
        yoerger_alpha=r.number("yoerger_alpha", _positive),
        yoerger_beta=r.number("yoerger_beta", _positive),
        yoerger_ct=r.number("yoerger_ct", _positive),
    )
    r.done()
    return t


def _thruster(r: _Reader, n_links: int) -> Thruster:
    axis = r.vector("axis", 3)
    norm = math.sqrt(sum(a * a for a in axis))
    if abs(norm - 1.0) > 1e-6:
        raise r.fail("axis", f"must be a unit vector, has norm {norm:.6g}")
    t = Thruster(
        name=r.string("name"),
        link=r.integer("link", 1, n_links),
        position_m=r.vector("position_m", 3),
        axis=axis,
        max_thrust_n=r.number("max_thrust_n", _positive),
        max_reverse_thrust_n=r.number("max_reverse_thrust_n", _positive),
    )
    r.done()
    return t


def _control(r: _Reader) -> ControlGains:
    special = ("damping_feedforward", "allocation_weights")
    names = [f for f in ControlGains.__dataclass_fields__ if f not in special]
    values: dict[str, Any] = {n: r.number(n, _nonneg) for n in names}
    values["damping_feedforward"] = r.boolean("damping_feedforward")
    values["allocation_weights"] = r.vector("allocation_weights", 6, _positive)
    r.done()
    return ControlGains(**values)


def parse_robot(data: dict, source: str = "<memory>") -> RobotSpec:
    """Build a RobotSpec from a parsed TOML document; raises RobotFileError naming the field."""
    top = _Reader(data, "", source)
    version = top.integer("format_version", 1, 10_000)
    if version != FORMAT_VERSION:
        raise top.fail("format_version", f"this seasnake reads version {FORMAT_VERSION}, got {version}")
    name = top.string("name")
    geometry = _geometry(top.sub("geometry"))
    raw_thrusters = top.raw("thrusters")
    if not isinstance(raw_thrusters, list) or not raw_thrusters:
        raise top.fail("thrusters", "must be a non-empty array of tables ([[thrusters]])")
    thrusters = tuple(
        _thruster(_Reader(t, f"thrusters[{i}]", source), geometry.n_links) for i, t in enumerate(raw_thrusters)
    )
    spec = RobotSpec(
        name=name,
        geometry=geometry,
        mass=_mass(top.sub("mass")),
        environment=_environment(top.sub("environment")),
        hydrodynamics=_hydro(top.sub("hydrodynamics")),
        thruster_dynamics=_thruster_dynamics(top.sub("thruster_dynamics")),
        thrusters=thrusters,
        control=_control(top.sub("control")),
        power=_power(top.sub("power")),
        source=source,
    )
    top.done()
    return spec


def load_robot(path: str | Path | None = None) -> RobotSpec:
    """Load a robot file; ``None`` loads the bundled EELY500 (``robots/eely500.toml``)."""
    if path is None:
        ref = resources.files("seasnake.robot") / "robots" / "eely500.toml"
        text, source = ref.read_text(encoding="utf-8"), "eely500.toml"
    else:
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise RobotFileError("<file>", f"cannot read: {exc.strerror}", str(p)) from exc
        source = str(p)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError("<toml>", f"not valid TOML: {exc}", source) from exc
    return parse_robot(data, source)


_DEFAULT: RobotSpec | None = None


def eely500() -> RobotSpec:
    """The bundled EELY500 spec (parsed once)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load_robot(None)
    return _DEFAULT
