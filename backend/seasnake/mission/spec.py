"""MissionSpec: the mission file (YAML or JSON) a user writes by hand, validated with pydantic.

Versioned (``version: 1``); every field has a unit in its name or its description and a
default; unknown keys are errors. ``load_mission`` turns any problem into a ``MissionError``
whose message names the field path and the bad value (``segments.1.standoff_m: ...``).
Frames: positions in NED metres relative to the terrain's local origin; angles in degrees at
this edge (converted to radians inside the core).

Reading cannot blow up (issue 11): YAML is read by one loader (``safe_yaml``, used by the CLI
and the server alike) that counts composed nodes with aliases counted as expanded and refuses a
document past ``MAX_NODES``; documents (YAML and JSON) nest at most ``MAX_DEPTH`` deep; integer
literals have at most ``MAX_INT_DIGITS`` characters; a ``MissionError`` shows at most
``MAX_PROBLEMS`` problems with their values cut short, so its message stays a few KB whatever
the input.
"""

from __future__ import annotations

import json
import math
import reprlib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from seasnake.errors import SeasnakeError
from seasnake.mission import bounds as B

MISSION_VERSION = 1

MAX_NODES = 100_000
"""Nodes (mappings, sequences, scalars) a mission document may hold, YAML aliases counted as
expanded: a few KB of nested aliases (a "billion laughs") would otherwise expand to millions."""
MAX_DEPTH = 32
"""Nesting depth of a mission document (a mission needs 6: segments, a segment, its points, a
point); deeper ones are refused before a parser or validator recurses that far."""
MAX_INT_DIGITS = 32
"""Characters of an integer literal (sign, digits, underscores); Python refuses to convert
decimal strings past 4300 digits, and no mission field needs more than a 64-bit seed."""
MAX_PROBLEMS = 10
"""Problems a MissionError keeps and shows; the rest are counted."""

Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Vec2 = Annotated[list[float], Field(min_length=2, max_length=2)]


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxtuple, _SHORT.maxdict = 2, 6, 6, 6
_SHORT.maxstring, _SHORT.maxother, _SHORT.maxlong = 80, 80, 40


def short_repr(value: Any) -> str:
    """``repr`` cut to about 80 characters, nested containers elided (a bad value echoed in an
    error message never makes the message large)."""
    try:
        return _SHORT.repr(value)
    except Exception:  # e.g. an int past Python's int-to-str digit limit
        return f"<{type(value).__name__}>"


def cut(text: str, n: int) -> str:
    """``text`` of at most ``n`` characters (an ellipsis marks a cut)."""
    return text if len(text) <= n else text[: n - 3] + "..."


class MissionError(SeasnakeError, ValueError):
    """A mission file is invalid; ``problems`` lists (field path, message, bad value), at most
    MAX_PROBLEMS of them; ``n_problems`` counts them all."""

    def __init__(self, source: str, problems: list[tuple[str, str, Any]], n_problems: int | None = None):
        self.source = source
        self.n_problems = max(len(problems), n_problems or 0)
        self.problems = [(cut(str(path), 200), cut(str(msg), 300), value) for path, msg, value in problems[:MAX_PROBLEMS]]
        lines = [cut(f"{path or '<root>'}: {msg} (got {short_repr(value)})", 200) for path, msg, value in self.problems]
        if self.n_problems > MAX_PROBLEMS:
            lines.append(f"... and {self.n_problems - MAX_PROBLEMS} more problems")
        super().__init__(f"{source}: invalid mission\n  " + "\n  ".join(lines))


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# Bounds a mission must keep (issue 11; ``mission.bounds``): coordinates, lengths, durations,
# list sizes as Field limits (in the JSON Schema), the estimated time of a segment and of the
# mission and the memory estimate of a run as validators, each naming the field.
Coordinate = Annotated[float, Field(ge=-B.MAX_COORDINATE_M, le=B.MAX_COORDINATE_M)]
PointNED = Annotated[list[Coordinate], Field(min_length=3, max_length=3)]
PointNE = Annotated[list[Coordinate], Field(min_length=2, max_length=2)]
Length = Annotated[float, Field(le=B.MAX_LENGTH_M)]
SegmentTime = Annotated[float, Field(le=B.MAX_SEGMENT_DURATION_S)]
_BOUND = (f"at most {B.MAX_COORDINATE_M:g} m from the origin on each axis")


class Pose(_Model):
    position_ned_m: PointNED = Field(default_factory=lambda: [0.0, 0.0, 10.0], description=f"head position, NED, m; {_BOUND}")
    yaw_deg: float = Field(0.0, description="heading of the head, deg (0 = north, 90 = east)")
    pitch_deg: float = Field(0.0, ge=-90.0, le=90.0, description="head pitch, deg (positive nose up)")
    roll_deg: float = Field(0.0, ge=-180.0, le=180.0, description="head roll, deg")


Shape = Union[Literal["straight", "U"], Annotated[list[float], Field(min_length=8, max_length=8)]]


class JointChange(_Model):
    time_s: float = Field(..., ge=0.0, le=B.MAX_MISSION_DURATION_S, description="mission time of the change, s")
    shape: Shape = Field(..., description="'straight', 'U' or 8 joint angles in deg [pitch1, yaw1, ...]")


class GeodeticOrigin(_Model):
    latitude_deg: float = Field(..., ge=-90.0, le=90.0)
    longitude_deg: float = Field(..., ge=-180.0, le=180.0)
    altitude_m: float = Field(0.0, description="of the local origin, m (up)")


class Current(_Model):
    speed_m_s: float = Field(0.0, ge=0.0, le=3.0, description="mean current speed, m/s (eq. 2.72)")
    std_m_s: float = Field(0.0, ge=0.0, le=3.0, description="Gauss-Markov standard deviation, m/s (eq. 2.73)")
    time_constant_s: float = Field(300.0, gt=0.0, description="Gauss-Markov time constant 1/mu, s")
    direction_horizontal_deg: float = Field(0.0, description="direction the current flows to, deg (0 = north)")
    direction_vertical_deg: float = Field(0.0, ge=-90.0, le=90.0, description="downward inclination, deg")


class TransitSegment(_Model):
    type: Literal["transit"]
    goal: Pose = Field(..., description="head pose to reach in straight shape")
    margin_m: Length = Field(1.0, gt=0.0, description="clearance kept by the OMPL plan, m")
    time_limit_s: float = Field(5.0, gt=0.0, le=B.MAX_PLANNING_TIME_S, description="planning time budget, s")
    speed_m_s: float = Field(0.3, gt=0.0, le=1.0, description="cruise speed, m/s")


class WaypointsSegment(_Model):
    type: Literal["waypoints"]
    points_ned_m: Annotated[list[PointNED], Field(min_length=2, max_length=B.MAX_WAYPOINTS)] = Field(
        ..., description=f"waypoints, NED, m; at most {B.MAX_WAYPOINTS}, {_BOUND}; the leg lengths over the speed "
        f"count toward the mission's simulated time (at most {B.MAX_SEGMENT_DURATION_S:g} s per segment)")
    speed_m_s: float = Field(0.5, gt=0.0, le=1.0, description="cruise speed, m/s")
    lookahead_m: Length = Field(3.0, gt=0.0, description="LOS lookahead distance, m")
    ilos_gain_per_s: float = Field(0.08, ge=0.0, description="integral LOS gain sigma, 1/s (0 = plain LOS)")
    acceptance_radius_m: Length = Field(3.0, gt=0.0, description="waypoint acceptance radius, m")

    @field_validator("points_ned_m")
    @classmethod
    def _distinct(cls, v):
        for i in range(1, len(v)):
            if math.dist(v[i], v[i - 1]) < 1e-6:
                raise ValueError(f"waypoints {i - 1} and {i} coincide")
        return v

    @model_validator(mode="after")
    def _time(self):
        return B.check_segment_time(self)


class LawnmowerSegment(_Model):
    type: Literal["lawnmower"]
    polygon_ne_m: Annotated[list[PointNE], Field(min_length=3, max_length=B.MAX_POLYGON_VERTICES)] = Field(
        ..., description=f"convex area, north-east, m; at most {B.MAX_POLYGON_VERTICES} corners, {_BOUND}, "
        f"at most {B.MAX_SURVEY_AREA_M2:g} m^2; its line length (area / line spacing) over the speed counts toward "
        f"the mission's simulated time (at most {B.MAX_SEGMENT_DURATION_S:g} s per segment)")
    altitude_m: Length = Field(3.0, gt=0.0, description="height above the seabed, m")
    overlap: float = Field(0.2, ge=0.0, lt=1.0, description="image overlap between lines, fraction")
    heading_deg: float | None = Field(None, description="line direction, deg; default along the longest edge")
    speed_m_s: float = Field(0.3, gt=0.0, le=1.0, description="survey speed, m/s")

    @field_validator("polygon_ne_m")
    @classmethod
    def _area(cls, v):
        area = B.polygon_area_m2(v)
        if area > B.MAX_SURVEY_AREA_M2:
            raise ValueError(f"the polygon's area is {area:.4g} m^2, over the limit of {B.MAX_SURVEY_AREA_M2:g} m^2")
        return v

    @model_validator(mode="after")
    def _time(self):
        return B.check_segment_time(self)


class WallMappingSegment(_Model):
    type: Literal["wall_mapping"]
    standoff_m: Length = Field(2.5, gt=0.0, description="camera stand-off to the wall, m")
    overlap: float = Field(0.2, ge=0.0, lt=1.0, description="image overlap between lines, fraction")
    margin_top_m: Length = Field(2.0, ge=0.0, description="region starts this far below the top, m")
    margin_bottom_m: Length = Field(2.0, ge=0.0, description="region ends this far above the seabed, m")
    width_m: float = Field(30.0, gt=0.0, le=B.MAX_WALL_WIDTH_M, description="width of the region along the wall (middle), m; "
                           "the region's height comes from the terrain, its planned time is checked when planned")
    direction: Literal["descending", "ascending"] = "descending"
    speed_m_s: float = Field(0.25, gt=0.0, le=1.0, description="speed along the lines, m/s")

    @model_validator(mode="after")
    def _time(self):
        return B.check_segment_time(self)


class PipelineSegment(_Model):
    type: Literal["pipeline"]
    height_above_top_m: Length = Field(2.62, gt=0.0, description="middle link above the pipe top, m")
    speed_m_s: float = Field(0.1, gt=0.0, le=1.0, description="speed along the pipe, m/s")
    two_passes: bool = Field(True, description="return with the head on the other side")


class JoystickCommand(_Model):
    t_start_s: SegmentTime = Field(..., ge=0.0, description="segment-relative start, s")
    t_end_s: SegmentTime = Field(..., gt=0.0, description="segment-relative end, s")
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
    duration_s: SegmentTime = Field(..., gt=0.0, description=f"segment length, s (at most {B.MAX_SEGMENT_DURATION_S:g})")
    schedule: list[JoystickCommand] = Field(default_factory=list, max_length=B.MAX_SCHEDULE_ENTRIES,
                                            description=f"commands; zero outside them; at most {B.MAX_SCHEDULE_ENTRIES}")


Segment = Annotated[
    Union[TransitSegment, WaypointsSegment, LawnmowerSegment, WallMappingSegment, PipelineSegment, JoystickSegment],
    Field(discriminator="type"),
]


class MissionSpec(_Model):
    version: Literal[1] = Field(..., description="mission file format version")
    name: str = Field("mission", min_length=1, max_length=B.MAX_NAME_LENGTH, description="shown in the viewer and the store")
    robot: str | None = Field(
        None, max_length=B.MAX_REFERENCE_LENGTH,
        description="a bundled robot's name ('eely500'), or (from the CLI only) a robot TOML file relative to the "
        "mission file; default the bundled EELY500",
    )
    hydrodynamics_profile: Literal["physical", "thesis_eq260"] | None = Field(
        None,
        description="damping profile of the robot's links; default the robot file's ('physical' for the "
        "EELY500). 'thesis_eq260' reproduces the thesis's dimensionally inconsistent eq. 2.60 only",
    )
    terrain: str | None = Field(
        None, max_length=B.MAX_REFERENCE_LENGTH,
        description="the server: a stored terrain's id (or its name or file name, e.g. the seeded "
        "'terrain/steep_wall.ply'); the CLI: a terrain mesh file (STL/PLY/OBJ/GLB) relative to the mission file",
    )
    terrain_up: Literal["z_up", "ned", "y_up"] = Field("ned", description="axis convention of the terrain file")
    geodetic_origin: GeodeticOrigin | None = None
    start: Pose = Field(default_factory=Pose)
    body_shape: Shape = Field("straight", description="'straight', 'U' or 8 joint angles, deg")
    joint_schedule: list[JointChange] = Field(default_factory=list, max_length=B.MAX_SCHEDULE_ENTRIES,
                                              description=f"shape changes over the mission; at most {B.MAX_SCHEDULE_ENTRIES}")
    current: Current = Field(default_factory=Current)
    failed_thrusters: list[Annotated[int, Field(ge=0, le=255)]] = Field(default_factory=list, max_length=64,
                                                                     description="indices 0..11")
    sensor_noise: bool = True
    seed: int = Field(0, ge=0, description="seeds current, sensors and planners: same seed, same run")
    segments: Annotated[list[Segment], Field(min_length=1, max_length=B.MAX_SEGMENTS)] = Field(
        ..., description=f"at most {B.MAX_SEGMENTS}; their estimated simulated time (mission.bounds) at most "
        f"{B.MAX_MISSION_DURATION_S:g} s in all, and the run's memory estimate at most "
        f"{B.MAX_RUN_MEMORY_BYTES / 2**30:g} GiB")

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

    @field_validator("segments")
    @classmethod
    def _total_time(cls, v):
        return B.check_segments(v)


def _problems(exc: ValidationError) -> list[tuple[str, str, Any]]:
    out = []
    for e in exc.errors(include_url=False)[:MAX_PROBLEMS]:
        path = ".".join(cut(str(p), 60) for p in e["loc"])
        out.append((path, e["msg"], e.get("input")))
    return out


class _Refused(yaml.YAMLError):
    """A document over one of the budgets (``problem``, at ``mark``)."""

    def __init__(self, problem: str, mark=None):
        self.problem, self.mark = problem, mark
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        super().__init__(problem + where)


class SafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with budgets: at most MAX_NODES composed nodes, an alias counting as
    the whole node it names (so nested aliases are charged as expanded, and a billion-laughs
    document is refused after composing a few hundred real nodes); at most MAX_DEPTH nested
    collections (the composer recurses per level); integer literals of at most MAX_INT_DIGITS
    characters; no alias of a node that contains it (a cycle no JSON document can hold)."""

    def __init__(self, stream):
        super().__init__(stream)
        self._nodes = 0
        self._depth = 0
        self._sizes: dict[int, int] = {}  # id(node) -> nodes it stands for, aliases expanded

    def _charge(self, n: int, mark) -> None:
        self._nodes += n
        if self._nodes > MAX_NODES:
            raise _Refused(f"the document expands to more than {MAX_NODES} nodes (YAML aliases counted as "
                           "expanded); refused as an alias bomb or an oversized mission", mark)

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            node = self.anchors.get(event.anchor)
            if node is not None:  # an unknown alias: the composer's own error below
                size = self._sizes.get(id(node))
                if size is None:
                    raise _Refused(f"alias *{cut(str(event.anchor), 40)} refers to a node that contains it "
                                   "(a recursive document)", event.start_mark)
                self._charge(size, event.start_mark)
            return super().compose_node(parent, index)
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _Refused(f"the document nests deeper than {MAX_DEPTH} levels", event.start_mark)
        start = self._nodes
        self._charge(1, event.start_mark)
        node = super().compose_node(parent, index)
        self._depth -= 1
        self._sizes[id(node)] = self._nodes - start
        return node

    def fetch_flow_collection_start(self, TokenClass):
        # the scanner looks ahead for a simple key at every open flow level: quadratic in the
        # depth (0.2 s of held CPU for 1000 '['), so the depth is refused here already
        if self.flow_level >= MAX_DEPTH:
            raise _Refused(f"the document nests deeper than {MAX_DEPTH} levels", self.get_mark())
        super().fetch_flow_collection_start(TokenClass)

    def construct_yaml_int(self, node):
        if len(node.value) > MAX_INT_DIGITS:
            raise _Refused(f"an integer of {len(node.value)} characters (at most {MAX_INT_DIGITS})", node.start_mark)
        return super().construct_yaml_int(node)


SafeLoader.add_constructor("tag:yaml.org,2002:int", SafeLoader.construct_yaml_int)


def safe_yaml(content: str, source: str = "<text>") -> Any:
    """The document in ``content`` (YAML, or JSON, which is YAML) read by ``SafeLoader``; any
    problem is a MissionError at path ``<yaml>`` whose message names it and where it is."""
    loader = None
    try:
        loader = SafeLoader(content)  # checks the characters at once
        return loader.get_single_data()
    except _Refused as exc:
        raise MissionError(source, [("<yaml>", str(exc), None)]) from None
    except yaml.YAMLError as exc:
        raise MissionError(source, [("<yaml>", f"not valid YAML/JSON: {exc}", None)]) from None
    except (ValueError, TypeError, OverflowError) as exc:  # e.g. a timestamp 2001-13-45
        raise MissionError(source, [("<yaml>", f"not valid YAML/JSON: {exc}", None)]) from None
    except RecursionError:
        raise MissionError(source, [("<yaml>", f"the document nests too deeply (at most {MAX_DEPTH} levels)", None)]) from None
    finally:
        if loader is not None:
            loader.dispose()


def _json_int(text: str) -> int:
    if len(text) > MAX_INT_DIGITS:
        raise _Refused(f"an integer of {len(text)} characters (at most {MAX_INT_DIGITS})")
    return int(text)


def load_json(content: bytes | str, source: str = "<body>") -> Any:
    """A JSON document (bytes: UTF-8, -16 or -32) with the YAML reader's limits on depth and
    integer size; any problem is a MissionError at path ``<json>``."""
    try:
        data = json.loads(content, parse_int=_json_int)
    except _Refused as exc:
        raise MissionError(source, [("<json>", str(exc), None)]) from None
    except RecursionError:
        raise MissionError(source, [("<json>", f"the document nests too deeply (at most {MAX_DEPTH} levels)", None)]) from None
    except UnicodeDecodeError as exc:
        raise MissionError(source, [("<json>", f"not UTF-8 text: {exc.reason} at byte {exc.start}", None)]) from None
    except json.JSONDecodeError as exc:
        raise MissionError(source, [("<json>", f"not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})", None)]) from None
    except ValueError as exc:
        raise MissionError(source, [("<json>", f"not valid JSON: {exc}", None)]) from None
    check_size(data, source)
    return data


def check_size(data: Any, source: str = "<memory>") -> None:
    """MissionError unless ``data`` holds at most MAX_NODES values nested at most MAX_DEPTH deep
    (shared values counted each time they occur, as validation visits them)."""
    containers = (dict, list, tuple)
    if not isinstance(data, containers):
        return
    stack, nodes = [(data, 1)], 1
    while stack:
        v, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise MissionError(source, [("", f"the document nests deeper than {MAX_DEPTH} levels", None)])
        children = v.values() if isinstance(v, dict) else v
        nodes += len(children)
        if nodes > MAX_NODES:
            raise MissionError(source, [("", f"the document holds more than {MAX_NODES} values", None)])
        stack.extend((x, depth + 1) for x in children if isinstance(x, containers))


def parse_mission(data: Any, source: str = "<memory>") -> MissionSpec:
    """Validate an already-parsed document (dict) into a MissionSpec."""
    if not isinstance(data, dict):
        raise MissionError(source, [("", "a mission must be a mapping (YAML/JSON object)", type(data).__name__)])
    check_size(data, source)
    version = data.get("version")
    if version != MISSION_VERSION:
        raise MissionError(source, [("version", f"this seasnake reads mission version {MISSION_VERSION}", version)])
    try:
        return MissionSpec.model_validate(data)
    except ValidationError as exc:
        raise MissionError(source, _problems(exc), exc.error_count()) from None


def load_mission(path_or_text: str | Path, *, text: bool = False) -> MissionSpec:
    """Read a YAML or JSON mission (JSON is YAML) with ``safe_yaml``; ``text=True`` takes the
    content itself."""
    if text:
        content, source = str(path_or_text), "<text>"
    else:
        p = Path(path_or_text)
        try:
            content = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise MissionError(str(p), [("<file>", f"cannot read: {exc.strerror}", str(p))]) from exc
        except UnicodeDecodeError as exc:
            raise MissionError(str(p), [("<file>", f"not UTF-8 text: {exc.reason} at byte {exc.start}", str(p))]) from None
        source = str(p)
    return parse_mission(safe_yaml(content, source), source)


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
