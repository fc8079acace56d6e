"""Geodetic waypoints: NED <-> WGS-84 about a geodetic origin, GeoJSON import/export and a
QGroundControl ``.plan`` export of a waypoint list.

Local tangent plane. A point (n, e, d) m in the mission's NED frame, whose origin sits at the
``GeodeticOrigin`` (latitude phi0, longitude lambda0, altitude h0), maps to

    phi    = phi0    + n / (R_M + h0)
    lambda = lambda0 + e / ((R_N + h0) cos phi0)
    h      = h0 - d

with the WGS-84 meridian radius R_M = a (1 - e^2) / W^3 and prime-vertical radius
R_N = a / W, W = sqrt(1 - e^2 sin^2 phi0), both taken at the origin latitude (a flat-earth,
equirectangular projection). The inverse is the exact algebraic inverse, so NED -> geodetic ->
NED returns the input to rounding (~1e-9 m). Against the true ellipsoid (the geodesic of length
s and azimuth atan2(e, n) from the origin) the error grows as s^2 / R: measured at 60 deg N it is
about 1 mm for 1 km north, 0.14 m for 1 km east (a parallel is not a geodesic), 3.4 m for 5 km
east and 14 m for 10 km east; at the equator it stays below 1 cm at 1 km. Missions span a few
hundred metres, so it is well below a USBL fix; do not use it beyond ~5 km from the origin.

Altitude, not depth, is exported: altitude = origin altitude - d (m, up, in the datum of the
origin's altitude). With the origin on the sea surface at altitude 0 m (the usual choice) the
third coordinate is minus the depth, which is also ArduSub's convention for "altitude relative
to home". RFC 7946 calls the third GeoJSON coordinate the height above the WGS-84 ellipsoid;
ours is above the origin's datum, and the document says so in its properties.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from seasnake.errors import SeasnakeError
from seasnake.mission.spec import GeodeticOrigin

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

GEOJSON_UNITS = {
    "coordinates": "[longitude deg, latitude deg, altitude m]",
    "altitude": "m, up: origin.altitude_m - depth (NED d) of the waypoint",
    "ned_m": "north, east, down, m, relative to the origin",
}

# MAVLink numbers used in the .plan (MAV_CMD, MAV_FRAME, MAV_AUTOPILOT, MAV_TYPE).
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude relative to the home (= origin) altitude
MAV_FRAME_MISSION = 2
MAV_AUTOPILOT_ARDUPILOTMEGA = 3  # ArduSub is the common firmware of ROVs/AUVs in QGC
MAV_TYPE_SUBMARINE = 12
QGC_ALTITUDE_MODE_RELATIVE = 0


class GeoError(SeasnakeError, ValueError):
    """A geodetic document or conversion input is malformed; the message names the field
    (a JSON path such as ``features[0].geometry.coordinates[2][1]``) and the bad value."""


# --------------------------------------------------------------------------------------------
# local tangent plane


def _radii(origin: GeodeticOrigin) -> tuple[float, float]:
    """(R_M + h0, (R_N + h0) cos phi0), m: metres per radian of latitude and of longitude."""
    phi0 = math.radians(origin.latitude_deg)
    w = math.sqrt(1.0 - WGS84_E2 * math.sin(phi0) ** 2)
    r_m = WGS84_A_M * (1.0 - WGS84_E2) / w**3
    r_n = WGS84_A_M / w
    per_rad_lon = (r_n + origin.altitude_m) * math.cos(phi0)
    if per_rad_lon < 1.0:  # within ~1e-5 deg of a pole longitude is meaningless
        raise GeoError(f"origin.latitude_deg = {origin.latitude_deg}: too close to a pole for a local tangent plane")
    return r_m + origin.altitude_m, per_rad_lon


def _points(name: str, points, width: int) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != width:
        raise GeoError(f"{name}: expected shape (K, {width}), got {np.shape(points)}")
    bad = np.flatnonzero(~np.all(np.isfinite(p), axis=1))
    if bad.size:
        raise GeoError(f"{name}[{int(bad[0])}]: not finite ({p[bad[0]].tolist()})")
    return p


def ned_to_geodetic(points_ned, origin: GeodeticOrigin) -> np.ndarray:
    """(K, 3) [latitude deg, longitude deg, altitude m up] of (K, 3) or (3,) NED points (m)
    about ``origin``. Longitudes are wrapped to [-180, 180)."""
    p = _points("points_ned", points_ned, 3)
    per_lat, per_lon = _radii(origin)
    lat = origin.latitude_deg + np.degrees(p[:, 0] / per_lat)
    lon = origin.longitude_deg + np.degrees(p[:, 1] / per_lon)
    lon = (lon + 180.0) % 360.0 - 180.0
    if np.any(np.abs(lat) > 90.0):
        raise GeoError(f"points_ned: latitude beyond +-90 deg (north up to {np.max(np.abs(p[:, 0])):.0f} m from the origin)")
    return np.column_stack([lat, lon, origin.altitude_m - p[:, 2]])


def geodetic_to_ned(points_lla, origin: GeodeticOrigin) -> np.ndarray:
    """(K, 3) NED (m) about ``origin`` of (K, 3) [latitude deg, longitude deg, altitude m up];
    the exact inverse of ``ned_to_geodetic`` (longitude differences taken the short way)."""
    g = _points("points_lla", points_lla, 3)
    per_lat, per_lon = _radii(origin)
    dlon = (g[:, 1] - origin.longitude_deg + 180.0) % 360.0 - 180.0
    n = np.radians(g[:, 0] - origin.latitude_deg) * per_lat
    e = np.radians(dlon) * per_lon
    return np.column_stack([n, e, origin.altitude_m - g[:, 2]])


# --------------------------------------------------------------------------------------------
# GeoJSON


def _origin_dict(origin: GeodeticOrigin) -> dict:
    return {"latitude_deg": origin.latitude_deg, "longitude_deg": origin.longitude_deg, "altitude_m": origin.altitude_m}


def waypoints_to_geojson(points_ned, origin: GeodeticOrigin, *, name: str = "waypoints") -> dict:
    """A GeoJSON FeatureCollection (RFC 7946) of a (K, 3) NED waypoint list (m): one LineString
    through the waypoints in order, whose properties carry ``name``, the ``origin`` and the
    ``units``, then one Point per waypoint with its ``index``, ``depth_m`` and ``ned_m``.
    Coordinates are [longitude deg, latitude deg, altitude m up] (module docstring)."""
    p = _points("points_ned", points_ned, 3)
    lla = ned_to_geodetic(p, origin)
    coords = [[float(lon), float(lat), float(alt)] for lat, lon, alt in lla]
    line = {
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": coords},
        "properties": {
            "name": name,
            "kind": "seasnake.waypoints",
            "origin": _origin_dict(origin),
            "units": dict(GEOJSON_UNITS),
            "count": len(coords),
        },
    }
    points = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": c},
            "properties": {"name": f"{name} {i}", "index": i, "depth_m": float(p[i, 2]), "ned_m": [float(x) for x in p[i]]},
        }
        for i, c in enumerate(coords)
    ]
    return {"type": "FeatureCollection", "features": [line, *points]}


def _position(where: str, c: Any) -> list[float]:
    """One GeoJSON position [lon, lat, alt] checked: three finite numbers, lon/lat in range."""
    if not isinstance(c, (list, tuple)):
        raise GeoError(f"{where}: a position must be a list [longitude, latitude, altitude], got {c!r}")
    if len(c) == 2:
        raise GeoError(f"{where}: {list(c)} has no altitude; a waypoint needs [longitude deg, latitude deg, altitude m up]")
    if len(c) != 3:
        raise GeoError(f"{where}: a position has 3 values [longitude, latitude, altitude], got {len(c)}")
    out = []
    for j, v in enumerate(c):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise GeoError(f"{where}[{j}]: not a number: {v!r}")
        if not math.isfinite(v):
            raise GeoError(f"{where}[{j}]: {v!r} is not finite")
        out.append(float(v))
    if not -180.0 <= out[0] <= 180.0:
        raise GeoError(f"{where}[0]: longitude {out[0]} deg is outside [-180, 180]")
    if not -90.0 <= out[1] <= 90.0:
        raise GeoError(f"{where}[1]: latitude {out[1]} deg is outside [-90, 90]")
    return out


def _origin_from(where: str, value: Any) -> GeodeticOrigin:
    if not isinstance(value, Mapping):
        raise GeoError(f"{where}: expected an object with latitude_deg, longitude_deg, altitude_m, got {value!r}")
    try:
        return GeodeticOrigin(**value)
    except (TypeError, ValueError) as exc:  # pydantic's ValidationError is a ValueError
        raise GeoError(f"{where}: not a geodetic origin ({exc})".replace("\n", "; ")) from None


def waypoints_from_geojson(doc: Mapping, origin: GeodeticOrigin | None = None) -> tuple[np.ndarray, GeodeticOrigin]:
    """(points_ned (K, 3) m, origin) from a GeoJSON FeatureCollection, Feature or geometry.

    The waypoints are the LineString's vertices when there is one (the Points of our export are
    then only labels); without a LineString, the Point features in document order (or in the
    order of their ``properties.index`` when every Point has one). ``origin`` defaults to the
    LineString's (or the collection's) ``properties.origin``; an explicit ``origin`` wins and
    re-expresses the same geodetic points about it. Raises GeoError naming the field."""
    if not isinstance(doc, Mapping):
        raise GeoError(f"document: expected a GeoJSON object, got {type(doc).__name__}")
    kind = doc.get("type")
    if kind == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list):
            raise GeoError(f"features: expected a list of Features, got {feats!r}")
        features = [(f"features[{i}]", f) for i, f in enumerate(feats)]
    elif kind == "Feature":
        features = [("feature", doc)]
    elif kind in ("LineString", "Point", "MultiPoint", "Polygon", "MultiLineString", "MultiPolygon", "GeometryCollection"):
        features = [("document", {"type": "Feature", "geometry": doc, "properties": {}})]
    else:
        raise GeoError(f"type: {kind!r} is not a GeoJSON FeatureCollection, Feature or geometry")

    lines, points = [], []
    for where, f in features:
        if not isinstance(f, Mapping) or f.get("type") != "Feature":
            raise GeoError(f"{where}.type: expected 'Feature', got {f.get('type') if isinstance(f, Mapping) else f!r}")
        geom = f.get("geometry")
        gwhere = f"{where}.geometry" if where != "document" else "document"
        if not isinstance(geom, Mapping):
            raise GeoError(f"{gwhere}: missing or not an object ({geom!r})")
        gtype = geom.get("type")
        if "coordinates" not in geom:
            raise GeoError(f"{gwhere}.coordinates: missing")
        coords = geom["coordinates"]
        props = f.get("properties") or {}
        if not isinstance(props, Mapping):
            raise GeoError(f"{where}.properties: expected an object or null, got {props!r}")
        if gtype == "LineString":
            if not isinstance(coords, list):
                raise GeoError(f"{gwhere}.coordinates: expected a list of positions, got {coords!r}")
            lines.append((where, [_position(f"{gwhere}.coordinates[{k}]", c) for k, c in enumerate(coords)], props))
        elif gtype == "Point":
            points.append((where, _position(f"{gwhere}.coordinates", coords), props))
        else:
            raise GeoError(f"{gwhere}.type: {gtype!r}; waypoints are a LineString or Point features")

    if len(lines) > 1:
        raise GeoError(f"{lines[1][0]}: a second LineString; a waypoint document holds one ({lines[0][0]} is the first)")
    if lines:
        where, lla_lonlat, props = lines[0]
    elif points:
        idx = [p[2].get("index") for p in points]
        if all(isinstance(i, int) and not isinstance(i, bool) for i in idx):
            if len(set(idx)) != len(idx):
                raise GeoError(f"properties.index: repeated waypoint indices {sorted(idx)}")
            points = [p for _, p in sorted(zip(idx, points), key=lambda t: t[0])]
        where, lla_lonlat, props = "features", [p[1] for p in points], {}
    else:
        raise GeoError("features: no LineString and no Point; nothing to import")
    if len(lla_lonlat) < 2:
        raise GeoError(f"{where}: {len(lla_lonlat)} waypoint(s); a waypoint list needs at least 2")

    if origin is None:
        top = doc.get("properties") if isinstance(doc.get("properties"), Mapping) else {}
        if "origin" in props:
            origin = _origin_from(f"{where}.properties.origin", props["origin"])
        elif "origin" in top:
            origin = _origin_from("properties.origin", top["origin"])
        else:
            raise GeoError(f"{where}.properties.origin: missing, and no origin was given; the NED frame needs a geodetic origin")
    lla = np.array([[lat, lon, alt] for lon, lat, alt in lla_lonlat])
    return geodetic_to_ned(lla, origin), origin


# --------------------------------------------------------------------------------------------
# QGroundControl .plan


def waypoints_to_qgc_plan(
    points_ned,
    origin: GeodeticOrigin,
    *,
    speed_m_s: float | None = None,
    acceptance_radius_m: float = 0.0,
) -> dict:
    """A QGroundControl plan (``.plan`` JSON: fileType "Plan", version 1, mission version 2)
    of a (K, 3) NED waypoint list (m).

    Each waypoint is a SimpleItem MAV_CMD_NAV_WAYPOINT (16) in MAV_FRAME_GLOBAL_RELATIVE_ALT (3):
    params [hold 0 s, acceptance radius m, pass radius 0, yaw NaN -> null (keep heading), latitude,
    longitude, altitude], the altitude relative to home = -d (m, up; negative below the surface:
    ArduSub's depth convention), with the home (``plannedHomePosition``) at the origin. The
    vehicle is a submarine (MAV_TYPE 12) on ArduPilot (MAV_AUTOPILOT 3). With ``speed_m_s`` a
    MAV_CMD_DO_CHANGE_SPEED (178) item comes first and sets the cruise speed; QGC's
    ``cruiseSpeed``/``hoverSpeed`` (only used for its time estimates) are set to it as well.
    Items get ``doJumpId`` 1, 2, ... in order."""
    p = _points("points_ned", points_ned, 3)
    if p.shape[0] < 1:
        raise GeoError("points_ned: empty; a plan needs at least one waypoint")
    if speed_m_s is not None and not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
        raise GeoError(f"speed_m_s: {speed_m_s!r}; must be a positive number of m/s")
    if not (math.isfinite(acceptance_radius_m) and acceptance_radius_m >= 0.0):
        raise GeoError(f"acceptance_radius_m: {acceptance_radius_m!r}; must be >= 0 m")
    lla = ned_to_geodetic(p, origin)
    items: list[dict] = []

    def item(command: int, frame: int, params: list, **extra) -> dict:
        return {"type": "SimpleItem", "autoContinue": True, "command": command, "doJumpId": len(items) + 1, "frame": frame, "params": params, **extra}

    if speed_m_s is not None:
        # param1 speed type 1 = ground speed, param2 speed m/s, param3 throttle -1 = no change
        items.append(item(MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, [1, float(speed_m_s), -1, 0, 0, 0, 0]))
    for (lat, lon, _), d in zip(lla, p[:, 2]):
        alt_rel = float(-d)
        items.append(
            item(
                MAV_CMD_NAV_WAYPOINT,
                MAV_FRAME_GLOBAL_RELATIVE_ALT,
                [0, float(acceptance_radius_m), 0, None, float(lat), float(lon), alt_rel],
                AMSLAltAboveTerrain=None,
                Altitude=alt_rel,
                AltitudeMode=QGC_ALTITUDE_MODE_RELATIVE,
            )
        )
    cruise = float(speed_m_s) if speed_m_s is not None else 0.5
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "seasnake",
        "mission": {
            "version": 2,
            "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
            "vehicleType": MAV_TYPE_SUBMARINE,
            "cruiseSpeed": cruise,
            "hoverSpeed": cruise,
            "globalPlanAltitudeMode": QGC_ALTITUDE_MODE_RELATIVE,
            "plannedHomePosition": [origin.latitude_deg, origin.longitude_deg, origin.altitude_m],
            "items": items,
        },
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }
