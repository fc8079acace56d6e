"""/api/robots/{name}/envelope with the real app (TestClient running its lifespan): the table
as JSON, the polar PNG, the in-memory cache, and errors that name the field."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from seasnake.control.envelope import flight_envelope
from seasnake.server.app import create_app


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    data: Path = tmp_path_factory.mktemp("data")
    with TestClient(create_app(data, viewer_port=None, plots=False, seed=False)) as c:
        yield c


def problem_paths(resp) -> list[str]:
    return [p["path"] for p in resp.json()["detail"]["problems"]]


def test_envelope_table_matches_the_core_and_is_cached(client, robot):
    r = client.get("/api/robots/eely500/envelope", params={"shape": "straight", "failed": "7", "profile": "physical", "step_deg": 30})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["robot"] == "EELY500" and body["shape"] == "straight" and body["failed_thrusters"] == [7]
    assert body["profile"] == "physical" and body["margin"] == pytest.approx(0.1)
    core = flight_envelope(robot, "straight", (7,), directions_deg=range(0, 360, 30))
    assert [row["direction_deg"] for row in body["rows"]] == list(core.directions_deg)
    assert [row["current_m_s"] for row in body["rows"]] == pytest.approx(list(core.current_m_s), abs=1e-9)
    assert [row["speed_m_s"] for row in body["rows"]] == pytest.approx(list(core.speed_m_s), abs=1e-9)
    assert body["min_current_m_s"] >= 0.5 and not body["cached"]
    # the same envelope again, case-insensitive name, repeated-parameter form: from the cache
    again = client.get("/api/robots/EELY500/envelope?shape=straight&failed=7&step_deg=30")
    assert again.status_code == 200 and again.json()["cached"]
    assert again.json()["rows"] == body["rows"]


def test_envelope_png_and_openapi(client):
    r = client.get("/api/robots/eely500/envelope", params={"shape": "U", "format": "png"})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "image/png"
    assert r.content[:8] == b"\x89PNG\r\n\x1a\n" and len(r.content) > 10_000
    paths = client.get("/openapi.json").json()["paths"]
    assert "/api/robots/{name}/envelope" in paths and "/api/robots" in paths
    assert client.get("/api/robots").json()[0]["name"] == "EELY500"


def test_envelope_errors_name_the_field(client):
    r = client.get("/api/robots/eely600/envelope")
    assert r.status_code == 404
    assert "eely600" in r.json()["detail"]["message"] and "EELY500" in r.json()["detail"]["message"]
    for params, field in (
        ({"shape": "banana"}, "query.shape"),
        ({"shape": "1,2,3"}, "query.shape"),
        ({"shape": "0,90,0,0,0,0,0,0"}, "query.shape"),  # beyond the +-80 deg joint limit
        ({"failed": "12"}, "query.failed"),
        ({"failed": "x"}, "query.failed"),
        ({"profile": "lumpy"}, "query.profile"),
        ({"step_deg": 7}, "query.step_deg"),
        ({"margin": 1.5}, "query.margin"),
    ):
        r = client.get("/api/robots/eely500/envelope", params=params)
        assert r.status_code == 422, (params, r.text)
        assert field in problem_paths(r), (params, r.json())
