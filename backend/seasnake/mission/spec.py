"""MissionSpec: the mission file (YAML or JSON) a user writes by hand, validated with pydantic.

Versioned (``version: 1``); every field has a unit in its name or its description and a
default; unknown keys are errors. ``load_mission`` turns any problem into a ``MissionError``
whose message names the field path and the bad value (``segments.1.standoff_m: ...``).
Frames: positions in NED metres relative to the terrain's local origin; angles in degrees at
this edge (converted to radians inside the core).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from seasnake.errors import SeasnakeError

MISSION_VERSION = 1

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Vec2 = Annotated[list[float], Field(min_length=2, max_length=2)]


class MissionError(SeasnakeError, ValueError):
    """A mission file is invalid; ``problems`` lists (field path, message, bad value)."""

    def __init__(self, source: str, problems: list[tuple[str, str, Any]]):
        self.source = source
        self.problems = problems
        lines = [f"{path or '<root>'}: {msg} (got {value!r})" for path, msg, value in problems]
        super().__init__(f"{source}: invalid mission\n  " + "\n  ".join(lines))


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Pose(_Model):
    position_ned_m: Vec3 = Field(default_factory=lambda: [0.0, 0.0, 10.0], description="head position, NED, m")
    yaw_deg: float = Field(0.0, description="heading of the head, deg (0 = north, 90 = east)")
    pitch_deg: float = Field(0.0, ge=-90.0, le=90.0, description="head pitch, deg (positive nose up)")
    roll_deg: float = Field(0.0, ge=-180.0, le=180.0, description="head roll, deg")


Shape = Union[Literal["straight", "U"], Annotated[list[float], Field(min_length=8, max_length=8)]]


class JointChange(_Model):
    time_s: float = Field(..., ge=0.0, description="mission time of the change, s")
    shape: Shape = Field(..., description="'straight', 'U' or 8 joint angles in deg [pitch1, yaw1, ...]")


class GeodeticOrigin(_Model):
    latitude_deg: float = Field(..., ge=-90.0, le=90.0)
    longitude_deg: float = Field(..., ge=-180.0, le=180.0)
    altitude_m: float = Field(0.0, description="of the local origin, m (up)")


class Current(_Model):
    speed_m_s: float = Field(0.0, ge=0.0, le=3.0, description="mean current speed, m/s (eq. 2.72)")
    std_m_s: float = Field(0.0, ge=0.0, description="Gauss-Markov standard deviation, m/s (eq. 2.73)")
    time_constant_s: float = Field(300.0, gt=0.0, description="Gauss-Markov time constant 1/mu, s")
    direction_horizontal_deg: float = Field(0.0, description="direction the current flows to, deg (0 = north)")
    direction_vertical_deg: float = Field(0.0, ge=-90.0, le=90.0, description="downward inclination, deg")


class TransitSegment(_Model):
    type: Literal["transit"]
    goal: Pose = Field(..., description="head pose to reach in straight shape")
    margin_m: float = Field(1.0, gt=0.0, description="clearance kept by the OMPL plan, m")
    time_limit_s: float = Field(5.0, gt=0.0, description="planning time budget, s")
    speed_m_s: float = Field(0.3, gt=0.0, le=1.0, description="cruise speed, m/s")


class WaypointsSegment(_Model):
    type: Literal["waypoints"]
    points_ned_m: Annotated[list[Vec3], Field(min_length=2)] = Field(..., description="waypoints, NED, m")
    speed_m_s: float = Field(0.5, gt=0.0, le=1.0, description="cruise speed, m/s")
    lookahead_m: float = Field(3.0, gt=0.0, description="LOS lookahead distance, m")
    ilos_gain_per_s: float = Field(0.08, ge=0.0, description="integral LOS gain sigma, 1/s (0 = plain LOS)")
    acceptance_radius_m: float = Field(3.0, gt=0.0, description="waypoint acceptance radius, m")

    @field_validator("points_ned_m")
    @classmethod
    def _distinct(cls, v):
        for i in range(1, len(v)):
            if math.dist(v[i], v[i - 1]) < 1e-6:
                raise ValueError(f"waypoints {i - 1} and {i} coincide")
        return v


class LawnmowerSegment(_Model):
    type: Literal["lawnmower"]
    polygon_ne_m: Annotated[list[Vec2], Field(min_length=3)] = Field(..., description="convex area, north-east, m")
    altitude_m: float = Field(3.0, gt=0.0, description="height above the seabed, m")
    overlap: float = Field(0.2, ge=0.0, lt=1.0, description="image overlap between lines, fraction")
    heading_deg: float | None = Field(None, description="line direction, deg; default along the longest edge")
    speed_m_s: float = Field(0.3, gt=0.0, le=1.0, description="survey speed, m/s")


class WallMappingSegment(_Model):
    type: Literal["wall_mapping"]
    standoff_m: float = Field(2.5, gt=0.0, description="camera stand-off to the wall, m")
    overlap: float = Field(0.2, ge=0.0, lt=1.0, description="image overlap between lines, fraction")
    margin_top_m: float = Field(2.0, ge=0.0, description="region starts this far below the top, m")
    margin_bottom_m: float = Field(2.0, ge=0.0, description="region ends this far above the seabed, m")
    width_m: float = Field(30.0, gt=0.0, description="width of the region along the wall (middle), m")
    direction: Literal["descending", "ascending"] = "descending"
    speed_m_s: float = Field(0.25, gt=0.0, le=1.0, description="speed along the lines, m/s")


class PipelineSegment(_Model):
    type: Literal["pipeline"]
    height_above_top_m: float = Field(2.62, gt=0.0, description="middle link above the pipe top, m")
    speed_m_s: float = Field(0.1, gt=0.0, le=1.0, description="speed along the pipe, m/s")
    two_passes: bool = Field(True, description="return with the head on the other side")


class JoystickCommand(_Model):
    t_start_s: float = Field(..., ge=0.0, description="segment-relative start, s")
    t_end_s: float = Field(..., gt=0.0, description="segment-relative end, s")
    surge: float = Field(0.0, ge=-1.0, le=1.0, description="normalised joystick, [-1, 1]")
    sway: float = Field(0.0, ge=-1.0, le=1.0)
    heave: float = Field(0.0, ge=-1.0, le=1.0)
    yaw: float = Field(0.0, ge=-1.0, le=1.0)

    @model_validator(mode="after")
    def _ordered(self):
        if self.t_end_s <= self.t_start_s:
            raise ValueError(f"t_end_s ({self.t_end_s}) must be after t_start_s ({self.t_start_s})")
        return self


class JoystickSegment(_Model):
    type: Literal["joystick"]
    duration_s: float = Field(..., gt=0.0, description="segment length, s")
    schedule: list[JoystickCommand] = Field(default_factory=list, description="commands; zero outside them")


Segment = Annotated[
    Union[TransitSegment, WaypointsSegment, LawnmowerSegment, WallMappingSegment, PipelineSegment, JoystickSegment],
    Field(discriminator="type"),
]


class MissionSpec(_Model):
    version: Literal[1] = Field(..., description="mission file format version")
    name: str = Field("mission", min_length=1, description="shown in the viewer and the store")
    robot: str | None = Field(None, description="robot TOML file; default the bundled EELY500")
    hydrodynamics_profile: Literal["physical", "thesis_eq260"] | None = Field(
        None,
        description="damping profile of the robot's links; default the robot file's ('physical' for the "
        "EELY500). 'thesis_eq260' reproduces the thesis's dimensionally inconsistent eq. 2.60 only",
    )
    terrain: str | None = Field(None, description="terrain mesh file (STL/PLY/OBJ/GLB) or stored terrain id")
    terrain_up: Literal["z_up", "ned", "y_up"] = Field("ned", description="axis convention of the terrain file")
    geodetic_origin: GeodeticOrigin | None = None
    start: Pose = Field(default_factory=Pose)
    body_shape: Shape = Field("straight", description="'straight', 'U' or 8 joint angles, deg")
    joint_schedule: list[JointChange] = Field(default_factory=list, description="shape changes over the mission")
    current: Current = Field(default_factory=Current)
    failed_thrusters: list[Annotated[int, Field(ge=0)]] = Field(default_factory=list, description="indices 0..11")
    sensor_noise: bool = True
    seed: int = Field(0, ge=0, description="seeds current, sensors and planners: same seed, same run")
    segments: Annotated[list[Segment], Field(min_length=1)]

    @field_validator("body_shape")
    @classmethod
    def _limits(cls, v):
        if isinstance(v, list) and any(abs(a) > 80.0 for a in v):
            raise ValueError(f"joint angles must be within +-80 deg, got {v}")
        return v

    @field_validator("failed_thrusters")
    @classmethod
    def _unique(cls, v):
        if len(set(v)) != len(v):
            raise ValueError("a thruster is listed twice")
        return v


def _problems(exc: ValidationError) -> list[tuple[str, str, Any]]:
    out = []
    for e in exc.errors():
        path = ".".join(str(p) for p in e["loc"])
        out.append((path, e["msg"], e.get("input")))
    return out


def parse_mission(data: Any, source: str = "<memory>") -> MissionSpec:
    """Validate an already-parsed document (dict) into a MissionSpec."""
    if not isinstance(data, dict):
        raise MissionError(source, [("", "a mission must be a mapping (YAML/JSON object)", type(data).__name__)])
    version = data.get("version")
    if version != MISSION_VERSION:
        raise MissionError(source, [("version", f"this seasnake reads mission version {MISSION_VERSION}", version)])
    try:
        return MissionSpec.model_validate(data)
    except ValidationError as exc:
        raise MissionError(source, _problems(exc)) from None


def load_mission(path_or_text: str | Path, *, text: bool = False) -> MissionSpec:
    """Read a YAML or JSON mission (JSON is YAML); ``text=True`` takes the content itself."""
    if text:
        content, source = str(path_or_text), "<text>"
    else:
        p = Path(path_or_text)
        try:
            content = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise MissionError(str(p), [("<file>", f"cannot read: {exc.strerror}", str(p))]) from exc
        source = str(p)
    try:
        data = yaml.safe_load(content)
    except yaml.YAMLError as exc:
        raise MissionError(source, [("<yaml>", f"not valid YAML/JSON: {exc}", None)]) from None
    return parse_mission(data, source)


def dump_mission(spec: MissionSpec, fmt: Literal["yaml", "json"] = "yaml") -> str:
    data = spec.model_dump(mode="json", exclude_none=True)
    if fmt == "json":
        return json.dumps(data, indent=2)
    return yaml.safe_dump(data, sort_keys=False)


def json_schema() -> dict:
    """The JSON Schema of the mission file, for editors."""
    schema = MissionSpec.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "seasnake mission (version 1)"
    return schema
