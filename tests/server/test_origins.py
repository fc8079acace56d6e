"""The Host and Origin rules (server.origins) and the start-up lines of serve, without a server."""

from __future__ import annotations

from pathlib import Path

import pytest

from seasnake.server.origins import OriginPolicy, OriginValueError, normalize_origin, parse_host, parse_origin
from seasnake.server.serve import banner, exposure_warning
from seasnake.server.viewer import upload_problem

P = OriginPolicy("127.0.0.1", 8000, 8080, ("https://lab.example",))


def check(**kw):
    args = {"port": 8000, "method": "POST", "path": "/api/missions", "host": "127.0.0.1:8000", "origin": None,
            "fetch_site": None} | kw
    r = P.check(**args)
    return None if r is None else (r.status, r.header)


def test_origins_parse_to_scheme_host_and_port():
    assert parse_origin("http://LocalHost:8000") == ("http", "localhost", 8000)
    assert parse_origin("https://lab.example") == ("https", "lab.example", 443)
    assert parse_origin("http://[::1]:8080") == ("http", "::1", 8080)
    for bad in ("null", "", "file://", "http://a.example/path", "http://u@a.example", "ftp://a.example", "http://a:99999"):
        assert parse_origin(bad) is None, bad
    assert parse_host("[::1]:8000") == ("::1", 8000) and parse_host("Localhost") == ("localhost", None)
    assert parse_host("127.0.0.1:8000@evil.example") is None and parse_host("a b") is None


def test_allow_origin_values_are_normalized_or_refused():
    assert normalize_origin("HTTPS://Lab.Example:443/") == "https://lab.example"
    assert normalize_origin("http://[::1]:9000") == "http://[::1]:9000"
    for bad in ("*", "null", "lab.example", "https://lab.example/x"):
        with pytest.raises(OriginValueError, match="--allow-origin"):
            normalize_origin(bad)


def test_the_rules_of_the_module_docstring():
    assert check() is None  # curl / the CLI
    assert check(origin="http://localhost:8000") is None and check(origin="http://127.0.0.1:8080") is None
    assert check(origin="https://lab.example") is None and check(host="lab.example") is None
    assert check(origin="http://[::1]:8000", host="[::1]:8000") is None
    assert check(origin="https://evil.example") == (403, "Origin")
    assert check(origin="https://evil.example", method="GET") == (403, "Origin")
    assert check(origin="http://127.0.0.1:8001") == (403, "Origin")
    assert check(origin="https://127.0.0.1:8000") == (403, "Origin")
    assert check(fetch_site="cross-site") == (403, "Sec-Fetch-Site")
    assert check(fetch_site="same-site") == (403, "Sec-Fetch-Site")
    assert check(fetch_site="same-site", method="GET") is None
    assert check(fetch_site="cross-site", method="GET") == (403, "Sec-Fetch-Site")
    assert check(fetch_site="cross-site", method="GET", path="/") is None  # a link to the dashboard
    assert check(fetch_site="same-origin") is None and check(fetch_site="none") is None
    assert check(host="evil.example:8000") == (421, "Host")
    assert check(host="127.0.0.1:8080") == (421, "Host")  # the viewer's port on the API
    assert check(host=None) == (421, "Host")
    assert check(port=8080, host="127.0.0.1:8080", method="GET", path="/") is None


def test_a_wildcard_host_accepts_this_machines_addresses_only():
    p = OriginPolicy("0.0.0.0", 8000, 8080)
    assert p.host_ok("127.0.0.2:8000", 8000) and p.origin_ok("http://127.0.0.2:8080")
    assert not p.host_ok("0.0.0.0:8000", 8000) and not p.host_ok("192.0.2.1:8000", 8000)
    assert not p.host_ok("evil.example:8000", 8000)
    specific = OriginPolicy("127.0.0.1", 8000, 8080)
    assert not specific.host_ok("127.0.0.2:8000", 8000)


def test_the_banner_names_the_bound_address_and_other_hosts_warn():
    d = Path("/data")
    assert banner("127.0.0.1", 8000, 8080, d).startswith(
        "seasnake: dashboard http://127.0.0.1:8000/ (API docs http://127.0.0.1:8000/docs, 3D viewer http://127.0.0.1:8080/)")
    assert "dashboard and API 0.0.0.0:8000, 3D viewer 0.0.0.0:8080" in banner("0.0.0.0", 8000, 8080, d)
    assert "dashboard and API [::]:8000" in banner("::", 8000, None, d)
    assert exposure_warning("127.0.0.1", "127.0.0.1", 8000, 8080) is None
    assert exposure_warning("localhost", "127.0.0.1", 8000, 8080) is None
    w = exposure_warning("0.0.0.0", "0.0.0.0", 8000, 8080)
    assert "no authentication" in w and "ports 8000 and 8080" in w and "every interface" in w
    assert "listens on 192.0.2.7" in exposure_warning("192.0.2.7", "192.0.2.7", 8000, None)


def test_viewer_uploads_over_the_cap_or_in_dust_are_refused():
    assert upload_problem("a.stl", 100, 1, 1000) is None
    assert upload_problem("a.stl", 0, 0, 1000) is None
    assert "over the terrain upload cap of 1000 bytes" in upload_problem("a.stl", 1001, 1, 1000)
    assert "another upload" in upload_problem("a.stl", 600, 1, 1000, in_flight=600)
    assert "3 parts for 100 bytes" in upload_problem("a.stl", 100, 3, 1000)
    assert "no valid size" in upload_problem("a.stl", -1, 1, 1000)
    assert "no valid size" in upload_problem("a.stl", "9", 1, 1000)
