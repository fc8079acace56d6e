"""Geodetic waypoints: the tangent plane against Vincenty's geodesic, GeoJSON round trips and
field-named errors, the QGroundControl plan's structure."""

import json
import math

import numpy as np
import pytest

from seasnake.errors import SeasnakeError
from seasnake.mission.geo import (
    GeoError,
    geodetic_to_ned,
    ned_to_geodetic,
    waypoints_from_geojson,
    waypoints_to_geojson,
    waypoints_to_qgc_plan,
)
from seasnake.mission.spec import GeodeticOrigin

A = 6378137.0
F = 1 / 298.257223563
B = A * (1 - F)


def vincenty_direct(lat_deg, lon_deg, azimuth_deg, s_m):
    """Point reached along the WGS-84 geodesic (Vincenty 1975, direct problem)."""
    phi1, a1 = math.radians(lat_deg), math.radians(azimuth_deg)
    tan_u1 = (1 - F) * math.tan(phi1)
    cos_u1 = 1 / math.sqrt(1 + tan_u1**2)
    sin_u1 = tan_u1 * cos_u1
    sigma1 = math.atan2(tan_u1, math.cos(a1))
    sin_alpha = cos_u1 * math.sin(a1)
    cos2_alpha = 1 - sin_alpha**2
    u2 = cos2_alpha * (A**2 - B**2) / B**2
    big_a = 1 + u2 / 16384 * (4096 + u2 * (-768 + u2 * (320 - 175 * u2)))
    big_b = u2 / 1024 * (256 + u2 * (-128 + u2 * (74 - 47 * u2)))
    sigma = s_m / (B * big_a)
    for _ in range(200):
        cos_2sm = math.cos(2 * sigma1 + sigma)
        d_sigma = big_b * math.sin(sigma) * (
            cos_2sm
            + big_b / 4 * (math.cos(sigma) * (-1 + 2 * cos_2sm**2) - big_b / 6 * cos_2sm * (-3 + 4 * math.sin(sigma) ** 2) * (-3 + 4 * cos_2sm**2))
        )
        new = s_m / (B * big_a) + d_sigma
        if abs(new - sigma) < 1e-14:
            sigma = new
            break
        sigma = new
    cos_2sm = math.cos(2 * sigma1 + sigma)
    phi2 = math.atan2(
        sin_u1 * math.cos(sigma) + cos_u1 * math.sin(sigma) * math.cos(a1),
        (1 - F) * math.sqrt(sin_alpha**2 + (sin_u1 * math.sin(sigma) - cos_u1 * math.cos(sigma) * math.cos(a1)) ** 2),
    )
    lam = math.atan2(math.sin(sigma) * math.sin(a1), cos_u1 * math.cos(sigma) - sin_u1 * math.sin(sigma) * math.cos(a1))
    c = F / 16 * cos2_alpha * (4 + F * (4 - 3 * cos2_alpha))
    big_l = lam - (1 - c) * F * sin_alpha * (sigma + c * math.sin(sigma) * (cos_2sm + c * math.cos(sigma) * (-1 + 2 * cos_2sm**2)))
    return math.degrees(phi2), lon_deg + math.degrees(big_l)


def separation_m(lat1, lon1, lat2, lon2):
    """Small distances on a sphere of the mean Earth radius (enough for sub-metre gaps)."""
    r = 6371008.8
    dphi = math.radians(lat2 - lat1)
    dlam = math.radians(lon2 - lon1) * math.cos(math.radians(0.5 * (lat1 + lat2)))
    return r * math.hypot(dphi, dlam)


def tangent_plane_error_m(lat0, n, e):
    o = GeodeticOrigin(latitude_deg=lat0, longitude_deg=10.0, altitude_m=0.0)
    lat, lon, _ = ned_to_geodetic([n, e, 0.0], o)[0]
    vlat, vlon = vincenty_direct(lat0, 10.0, math.degrees(math.atan2(e, n)), math.hypot(n, e))
    return separation_m(lat, lon, vlat, vlon)


ORIGIN = GeodeticOrigin(latitude_deg=63.43, longitude_deg=10.39, altitude_m=0.0)
POINTS = np.array([[0.0, 0.0, 5.0], [120.0, 35.0, 12.5], [180.0, -40.0, 30.0], [-25.5, -60.25, 2.0]])


def test_vincenty_reproduces_the_meridian_degree():
    # the test's reference itself: one degree of latitude at 60 deg N is 111.412 km (WGS-84)
    lat, _ = vincenty_direct(59.5, 0.0, 0.0, 111_412.0)
    assert lat == pytest.approx(60.5, abs=2e-5)


def test_one_km_north_of_60n_matches_the_geodesic():
    err = tangent_plane_error_m(60.0, 1000.0, 0.0)
    assert err < 0.01  # meridian radius at the origin: mm-level over 1 km


@pytest.mark.parametrize("lat0", [0.0, 45.0, 60.0, -70.0])
@pytest.mark.parametrize("az", [0.0, 45.0, 90.0, 200.0])
def test_one_km_in_any_direction_is_within_a_metre(lat0, az):
    n, e = 1000.0 * math.cos(math.radians(az)), 1000.0 * math.sin(math.radians(az))
    assert tangent_plane_error_m(lat0, n, e) < 1.0


def test_the_error_grows_as_documented():
    # east along a parallel drifts from the geodesic by ~ s^2 tan(phi) / (2 R)
    e1, e5 = tangent_plane_error_m(60.0, 0.0, 1000.0), tangent_plane_error_m(60.0, 0.0, 5000.0)
    assert e1 == pytest.approx(1000.0**2 * math.tan(math.radians(60)) / (2 * 6.39e6), rel=0.1)
    assert e5 / e1 == pytest.approx(25.0, rel=0.1)


def test_ned_geodetic_round_trip_and_altitude():
    o = GeodeticOrigin(latitude_deg=-33.9, longitude_deg=179.999, altitude_m=4.0)
    p = np.array([[10.0, 250.0, 7.0], [-300.0, -80.0, 0.0]])  # the first crosses the antimeridian
    lla = ned_to_geodetic(p, o)
    assert -180.0 <= lla[0, 1] < -179.99
    np.testing.assert_allclose(lla[:, 2], [4.0 - 7.0, 4.0])
    np.testing.assert_allclose(geodetic_to_ned(lla, o), p, atol=1e-8)


def test_geojson_round_trip_to_a_micrometre():
    doc = waypoints_to_geojson(POINTS, ORIGIN, name="survey")
    doc = json.loads(json.dumps(doc))  # what a file holds
    back, origin = waypoints_from_geojson(doc)
    assert origin == ORIGIN
    np.testing.assert_allclose(back, POINTS, atol=1e-6, rtol=0)


def test_geojson_structure():
    doc = waypoints_to_geojson(POINTS, ORIGIN, name="survey")
    assert doc["type"] == "FeatureCollection"
    line, *pts = doc["features"]
    assert line["geometry"]["type"] == "LineString" and len(line["geometry"]["coordinates"]) == len(POINTS)
    assert line["properties"]["origin"] == {"latitude_deg": 63.43, "longitude_deg": 10.39, "altitude_m": 0.0}
    assert "altitude" in line["properties"]["units"] and line["properties"]["name"] == "survey"
    assert [p["geometry"]["type"] for p in pts] == ["Point"] * len(POINTS)
    lon, lat, alt = pts[1]["geometry"]["coordinates"]
    assert alt == -12.5  # altitude = origin altitude - depth
    assert lat > ORIGIN.latitude_deg and lon > ORIGIN.longitude_deg  # 120 m north, 35 m east
    assert pts[1]["properties"]["depth_m"] == 12.5 and pts[1]["properties"]["index"] == 1


def test_points_only_import_uses_their_index_order_and_a_given_origin():
    doc = waypoints_to_geojson(POINTS, ORIGIN)
    pts = doc["features"][1:][::-1]  # reversed, no LineString, no origin in the document
    other = GeodeticOrigin(latitude_deg=63.43, longitude_deg=10.39, altitude_m=-2.0)
    back, origin = waypoints_from_geojson({"type": "FeatureCollection", "features": pts}, other)
    assert origin is other
    want = POINTS.copy()
    want[:, 2] -= 2.0  # the same altitudes below an origin 2 m lower are 2 m less deep
    np.testing.assert_allclose(back[:, 2], want[:, 2], atol=1e-9)
    # horizontally only the radii R + h0 change, by 2 m in 6400 km
    np.testing.assert_allclose(back[:, :2], want[:, :2], atol=1e-4)


def _doc():
    return json.loads(json.dumps(waypoints_to_geojson(POINTS, ORIGIN)))


def _broken(edit):
    d = _doc()
    edit(d)
    return d


@pytest.mark.parametrize(
    "edit, field",
    [
        (lambda d: d["features"][0]["geometry"].pop("coordinates"), "features[0].geometry.coordinates: missing"),
        (lambda d: d["features"][0]["geometry"]["coordinates"][2].__setitem__(1, float("nan")), "features[0].geometry.coordinates[2][1]"),
        (lambda d: d["features"][0]["geometry"]["coordinates"][1].pop(), "features[0].geometry.coordinates[1]: [" ),
        (lambda d: d["features"][3]["geometry"].__setitem__("type", "Polygon"), "features[3].geometry.type: 'Polygon'"),
        (lambda d: d["features"][0]["geometry"]["coordinates"][0].__setitem__(0, "ten"), "features[0].geometry.coordinates[0][0]: not a number"),
        (lambda d: d["features"][0]["geometry"]["coordinates"][0].__setitem__(1, 95.0), "features[0].geometry.coordinates[0][1]: latitude 95.0"),
        (lambda d: d["features"][0]["properties"].pop("origin"), "features[0].properties.origin: missing"),
        (lambda d: d["features"][0]["properties"]["origin"].__setitem__("latitude_deg", 123), "features[0].properties.origin"),
        (lambda d: d.__setitem__("type", "Topology"), "type: 'Topology'"),
        (lambda d: d["features"].append(d["features"][0]), "features[5]: a second LineString"),
    ],
)
def test_bad_geojson_names_the_field(edit, field):
    with pytest.raises(GeoError) as exc:
        waypoints_from_geojson(_broken(edit))
    assert field in str(exc.value)
    assert isinstance(exc.value, SeasnakeError) and isinstance(exc.value, ValueError)


def test_ned_input_checks():
    with pytest.raises(GeoError, match=r"points_ned\[1\]: not finite"):
        waypoints_to_geojson([[0, 0, 1], [np.nan, 0, 1]], ORIGIN)
    with pytest.raises(GeoError, match=r"expected shape \(K, 3\)"):
        waypoints_to_qgc_plan([[0, 0], [1, 1]], ORIGIN)


def test_qgc_plan_structure():
    plan = json.loads(json.dumps(waypoints_to_qgc_plan(POINTS, ORIGIN, acceptance_radius_m=3.0)))
    assert plan["fileType"] == "Plan" and plan["version"] == 1
    assert set(plan) >= {"fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints"}
    m = plan["mission"]
    assert m["version"] == 2 and isinstance(m["firmwareType"], int) and m["vehicleType"] == 12
    assert isinstance(m["cruiseSpeed"], float) and isinstance(m["hoverSpeed"], float)
    assert m["plannedHomePosition"] == [63.43, 10.39, 0.0]
    items = m["items"]
    assert len(items) == len(POINTS)
    lla = ned_to_geodetic(POINTS, ORIGIN)
    for k, it in enumerate(items):
        assert set(it) >= {"type", "autoContinue", "command", "doJumpId", "frame", "params"}
        assert it["type"] == "SimpleItem" and it["command"] == 16 and it["frame"] == 3
        assert it["doJumpId"] == k + 1 and it["autoContinue"] is True
        assert len(it["params"]) == 7 and it["params"][1] == 3.0
        assert it["params"][4:6] == pytest.approx(lla[k, :2].tolist(), abs=1e-12)
        assert it["params"][6] == it["Altitude"] == -POINTS[k, 2]  # depth below home
    assert plan["geoFence"]["version"] == 2 and plan["rallyPoints"]["points"] == []


def test_qgc_plan_speed_item():
    plan = waypoints_to_qgc_plan(POINTS, ORIGIN, speed_m_s=0.4)
    items = plan["mission"]["items"]
    assert len(items) == len(POINTS) + 1
    assert items[0]["command"] == 178 and items[0]["params"][1] == 0.4
    assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
    assert plan["mission"]["cruiseSpeed"] == 0.4
    with pytest.raises(GeoError, match="speed_m_s"):
        waypoints_to_qgc_plan(POINTS, ORIGIN, speed_m_s=-1.0)
