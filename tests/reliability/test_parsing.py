"""Parsing that cannot blow up (issue 11, items 3 and 6), against the real ``seasnake serve``:
alias bombs, deep nesting, huge integers, error-echo amplifiers, oversized and streaming
bodies, wrong content types, bad bytes. Every case asserts the status, the named field or
problem, a short error body without traceback or server path, the server still answering, and
no mission created or changed. The same reader serves the CLI (``seasnake mission check``,
``seasnake run``), tested at the end.

Cases (P1..P45; the closing note of issue 11 lists their results):
P1  alias bomb (billion laughs), YAML body to POST /api/missions: 400 <yaml> "aliases", health < 100 ms
P2  the same bomb as {"text": ...} to POST /api/missions/validate: 400, health < 100 ms
P3  the bomb to PUT /api/missions/{id}: 400, the mission unchanged
P4  the bomb as YAML to /api/missions/validate: 400
P5  100000 '[' as JSON: 400 <json> "nests"
P6  100000 nested JSON objects: 400 <json> "nests"
P7  100000 '[' as YAML: 400 <yaml> "nests"
P8  200 levels of block-style YAML mappings: 400 <yaml> "nests"
P9  40 levels of JSON arrays (parses, over the depth limit): 400 "nests"
P10 5000-digit integer (seed) in JSON: 400 <json> "integer"
P11 5000-digit integer in YAML: 400 <yaml> "integer"
P12 5000-digit hex integer in YAML: 400 <yaml> "integer"
P13 a 5000-digit integer inside {"text": ...}: 400 <yaml>
P14 a sub-KB document whose 63 errors echo 1111 aliased values each: 400, body < 8 KB, more_problems 53
P15 10000 extra keys: 400, 10 problems shown, more_problems 9990, body < 8 KB
P16 40 extra keys of 10 KB with 10 KB values: 400, body < 8 KB
P17 chunked mission body (no content-length) streaming 32 MiB: 413 "body" before the stream is used up
P18 the same stream to /api/missions/validate: 413
P19 the same stream to POST /api/runs: 413
P20 content-length 10 MiB, no body sent (raw socket): 413 at once
P21 a 1.5 MiB YAML body with content-length: 413 "body"
P22 content-type image/png: 415 "content-type"
P23 content-type multipart/form-data: 415
P24 content-type application/x-www-form-urlencoded: 415
P25 invalid UTF-8 in a YAML body: 400 "UTF-8"
P26 invalid UTF-8 in a JSON body: 400 "UTF-8"
P27 empty JSON body: 400 "empty"
P28 empty YAML body (blank lines only): 400 "empty"
P29 YAML list as the document: 400 "mapping"
P30 YAML scalar as the document: 400 "mapping"
P31 JSON list as the document: 400 "mapping"
P32 binary garbage as YAML: 400 <yaml>
P33 binary garbage as JSON: 400 <json>
P34 recursive YAML alias (&a [*a]): 400 "recursive"
P35 YAML timestamp 2001-13-45: 400 <yaml> "month"
P36 YAML python tag (!!python/object/apply:os.system): 400 <yaml>, refused by the safe loader
P37 {"text": 5}: 400 "text"
P38 100000 '[' as the JSON body of POST /api/runs: 400 "body" (FastAPI's body parser), no 500
P39 a 5000-digit mission_id in POST /api/runs: 400 "body", no 500
P40 DELETE /api/missions: 405 with Allow; GET /api/nothing: 404 naming the path
P41 CLI: seasnake mission check on the alias bomb: exit 2, "aliases", within seconds
P42 CLI: seasnake run on a 5000-digit integer and on deep YAML: exit 2, the problem named, no outputs
P43 a GLB upload whose JSON chunk nests 100000 deep: 400 naming the file, no terrain stored
P44 a terrain sidecar nested 100000 deep, and one a 5000-digit integer: 400 "sidecar", no terrain
P45 a 5000-digit max_points query: 422 naming query.max_points
"""

from __future__ import annotations

import json
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

CAP = 1 * 2**20  # the mission body cap (server.app.MAX_MISSION_BYTES)
MAX_BODY = 8 * 1024
HEALTH_BUDGET_S = 0.100

# under pytest-xdist (--dist loadgroup) the module's tests share one server: one worker
pytestmark = pytest.mark.xdist_group("reliability_parsing")

JOYSTICK = ("version: 1\nname: {name}\nsensor_noise: false\nstart: {{position_ned_m: [0, 0, 20]}}\n"
            "segments:\n  - type: joystick\n    duration_s: 2.0\n")


def bomb(levels: int = 9, width: int = 9) -> str:
    """Billion laughs: each level a list of ``width`` aliases of the one before (9^9 leaves)."""
    lines = ["a0: &a0 [" + ", ".join(['"lol"'] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    lines.append(f"version: 1\nsegments: *a{levels - 1}\n")
    return "\n".join(lines)


def echo_amplifier() -> str:
    """Under 1 KB that passes the node budget (67k nodes) and fails validation 63 times (the
    extra keys a, b, c, e0..e59), each error echoing up to 1111 aliased values (the old server
    answered such a document with a body of MBs)."""
    return ("a: &a [xxxxxxxxxx, xxxxxxxxxx, xxxxxxxxxx, xxxxxxxxxx, xxxxxxxxxx, xxxxxxxxxx, xxxxxxxxxx, "
            "xxxxxxxxxx, xxxxxxxxxx, xxxxxxxxxx]\n"
            "b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
            "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]\n"
            "version: 1\nsegments: [{type: joystick, duration_s: 1}]\n" + "".join(f"e{i}: *c\n" for i in range(60)))


class HealthProbe:
    """A thread asking /api/health every 10 ms on its own connection; ``latencies`` in s."""

    def __init__(self, base: str):
        self.base, self.latencies, self.errors = base, [], []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        with httpx.Client(base_url=self.base, timeout=5.0) as c:
            c.get("/api/health")  # connect outside the measurement
            while not self._stop.is_set():
                t0 = time.perf_counter()
                try:
                    ok = c.get("/api/health").status_code == 200
                except httpx.HTTPError as exc:
                    ok = False
                    self.errors.append(repr(exc))
                self.latencies.append(time.perf_counter() - t0)
                if not ok:
                    self.errors.append("not 200")
                self._stop.wait(0.01)

    def __enter__(self):
        self._thread.start()
        time.sleep(0.1)
        return self

    def __exit__(self, *exc):
        time.sleep(0.1)
        self._stop.set()
        self._thread.join(10)


def under_attack(server, attack, min_s: float = 0.5) -> None:
    """Run ``attack()`` (which asserts its refusals) again and again for ``min_s`` while a
    HealthProbe asks /api/health; every probe must answer within HEALTH_BUDGET_S. A blocked
    event loop shows in every try; a scheduling hiccup of a busy machine (other test workers)
    does not repeat, so a try over the budget is repeated once."""
    for attempt in (1, 2):
        with HealthProbe(server.base) as probe:
            t0, n = time.monotonic(), 0
            while n == 0 or time.monotonic() - t0 < min_s:
                attack()
                n += 1
        assert not probe.errors, probe.errors[:5]
        assert len(probe.latencies) >= 3, probe.latencies
        worst = max(probe.latencies)
        print(f"health under {n} attacks (try {attempt}): {len(probe.latencies)} probes, median "
              f"{statistics.median(probe.latencies) * 1e3:.1f} ms, max {worst * 1e3:.1f} ms")
        if worst < HEALTH_BUDGET_S:
            return
    raise AssertionError(f"/api/health took {worst * 1e3:.0f} ms while bad bodies were refused")


def missions(server) -> list:
    r = server.request("GET", "/api/missions")
    assert r.status_code == 200, r.text
    return [(m["id"], m["name"], m["updated_at"]) for m in r.json()]


@pytest.fixture(scope="module")
def before(server):
    return missions(server)


def refused(server, before, resp: httpx.Response, status: int, *words: str, field: str | None = None,
            max_s: float | None = None) -> dict:
    """The refusal a bad input must get: ``status``, a message (or a problem) with each of
    ``words``, a problem at ``field``, a body under MAX_BODY with no traceback or server path,
    the server alive and the missions as they were. Returns the detail."""
    assert resp.status_code == status, (resp.status_code, resp.text[:2000])
    assert len(resp.content) < MAX_BODY, f"error body of {len(resp.content)} bytes"
    text = resp.text
    for leak in ("Traceback", 'File "', str(server.data_dir), str(Path.home()), "/tmp/", os.getcwd()):
        assert leak not in text, (leak, text[:2000])
    d = resp.json()["detail"]
    everything = d["message"] + " " + " ".join(f"{p['path']} {p['message']}" for p in d["problems"])
    for w in words:
        assert w.lower() in everything.lower(), (w, d)
    if field is not None:
        assert field in [p["path"] for p in d["problems"]], (field, d)
    if max_s is not None:
        assert resp.elapsed.total_seconds() < max_s, resp.elapsed
    assert server.alive()
    assert missions(server) == before
    return d


def post(server, path: str, content, ctype: str, method: str = "POST") -> httpx.Response:
    return server.request(method, path, content=content, headers={"content-type": ctype})


# -- P1..P4: alias bombs ----------------------------------------------------------------------


def test_p1_p2_alias_bomb_refused_while_health_answers(server, before):
    doc = bomb()
    assert 400 < len(doc) < 8192

    def attack():
        r = post(server, "/api/missions", doc, "text/yaml")
        refused(server, before, r, 400, "aliases", "100000 nodes", field="<yaml>", max_s=2.0)  # P1
        r = server.request("POST", "/api/missions/validate", json={"text": doc})
        refused(server, before, r, 400, "aliases", field="<yaml>", max_s=2.0)  # P2

    under_attack(server, attack, min_s=1.0)


def test_p3_alias_bomb_update_keeps_the_mission(server, before):
    made = post(server, "/api/missions", JOYSTICK.format(name="kept"), "text/yaml")
    assert made.status_code == 201, made.text
    m = made.json()
    try:
        now = missions(server)

        def attack():
            r = post(server, f"/api/missions/{m['id']}", bomb(), "application/x-yaml", method="PUT")
            refused(server, now, r, 400, "aliases", field="<yaml>")

        under_attack(server, attack)
        assert server.request("GET", f"/api/missions/{m['id']}").json()["spec"] == m["spec"]
    finally:
        assert server.request("DELETE", f"/api/missions/{m['id']}").status_code == 204
    assert missions(server) == before


def test_p4_alias_bomb_yaml_to_validate(server, before):
    r = post(server, "/api/missions/validate", bomb(10, 10), "application/yaml")
    refused(server, before, r, 400, "aliases", field="<yaml>", max_s=2.0)


# -- P5..P9: nesting --------------------------------------------------------------------------


def test_p5_to_p9_deep_nesting(server, before):
    def attack():
        refused(server, before, post(server, "/api/missions", b"[" * 100_000, "application/json"),
                400, "nests", field="<json>")  # P5
        refused(server, before, post(server, "/api/missions", b'{"a": ' * 100_000, "application/json"),
                400, "nests", field="<json>")  # P6
        refused(server, before, post(server, "/api/missions", "[" * 100_000, "text/yaml"),
                400, "nests", field="<yaml>")  # P7

    under_attack(server, attack)
    block = "".join(f"{'  ' * i}k{i}:\n" for i in range(200)) + "  " * 200 + "v: 1\n"
    refused(server, before, post(server, "/api/missions", block, "text/yaml"), 400, "nests", field="<yaml>")  # P8
    doc = {"version": 1, "name": json.loads("[" * 40 + "]" * 40), "segments": [{"type": "joystick", "duration_s": 1}]}
    refused(server, before, server.request("POST", "/api/missions", json=doc), 400, "nests")  # P9


# -- P10..P13: huge integers ------------------------------------------------------------------


def test_p10_to_p13_huge_integers(server, before):
    big = "9" * 5000
    refused(server, before, post(server, "/api/missions", f'{{"version": 1, "seed": {big}, "segments": []}}',
                                 "application/json"), 400, "integer of 5000 characters", field="<json>")  # P10
    refused(server, before, post(server, "/api/missions", f"version: 1\nseed: {big}\n", "text/yaml"),
            400, "integer of 5000 characters", field="<yaml>")  # P11
    refused(server, before, post(server, "/api/missions", f"version: 1\nseed: 0x{'f' * 5000}\n", "text/yaml"),
            400, "integer", field="<yaml>")  # P12
    refused(server, before, server.request("POST", "/api/missions/validate", json={"text": f"version: 1\nseed: {big}\n"}),
            400, "integer", field="<yaml>")  # P13


# -- P14..P16: error bodies that echo the input -----------------------------------------------


def test_p14_echo_amplifier_gets_a_short_body(server, before):
    doc = echo_amplifier()
    assert len(doc) < 1024
    out = []

    def attack():
        r = post(server, "/api/missions", doc, "text/yaml")
        d = refused(server, before, r, 400, "extra inputs are not permitted", "53 more problems", field="e0")
        assert len(d["problems"]) == 10 and d["more_problems"] == 53, d
        out.append(r)

    under_attack(server, attack)
    r = out[-1]
    print(f"P14: {len(doc)}-byte document, error body {len(r.content)} bytes")


def test_p15_many_errors_are_counted_not_listed(server, before):
    doc = {"version": 1, "segments": [{"type": "joystick", "duration_s": 1}]}
    doc.update({f"extra{i}": i for i in range(10_000)})
    r = server.request("POST", "/api/missions", json=doc)
    d = refused(server, before, r, 400, "extra inputs are not permitted", "9990 more problems", field="extra0")
    assert len(d["problems"]) == 10 and d["more_problems"] == 9990, d


def test_p16_long_extra_keys_are_cut(server, before):
    doc = {"version": 1, "segments": [{"type": "joystick", "duration_s": 1}]}
    doc.update({f"k{i}" + "x" * 10_000: "y" * 10_000 for i in range(40)})
    r = server.request("POST", "/api/missions", json=doc)
    d = refused(server, before, r, 400, "extra inputs are not permitted")
    assert d["more_problems"] == 30


# -- P17..P21: bodies over the cap ------------------------------------------------------------


class Stream:
    """A chunked body (no content-length) of ``total`` bytes; ``sent`` counts what httpx took."""

    def __init__(self, total: int = 32 * 2**20, chunk: int = 64 * 1024, data: bytes = b"x"):
        self.total, self.chunk, self.data, self.sent = total, chunk, data, 0

    def __iter__(self):
        while self.sent < self.total:
            self.sent += self.chunk
            yield self.data * self.chunk


def streamed(server, path: str, ctype: str) -> tuple[httpx.Response, Stream]:
    s = Stream()
    r = server.request("POST", path, content=s, headers={"content-type": ctype}, timeout=60.0)
    return r, s


@pytest.mark.parametrize("case, path, ctype", [
    ("P17", "/api/missions", "text/yaml"),
    ("P18", "/api/missions/validate", "application/json"),
    ("P19", "/api/runs", "application/json"),
])
def test_p17_to_p19_streamed_body_cut_at_the_cap(server, before, case, path, ctype):
    def attack():
        r, s = streamed(server, path, ctype)
        refused(server, before, r, 413, "over the cap of 1048576 bytes", field="body")
        print(f"{case}: 413 after the client sent {s.sent / 2**20:.1f} of {s.total / 2**20:.0f} MiB")
        assert s.sent < s.total / 2, s.sent  # the server stopped reading: the rest was never taken

    under_attack(server, attack, min_s=0.0)


def test_p20_content_length_over_the_cap_refused_before_the_body(server, before):
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as sock:
        sock.sendall(b"POST /api/missions HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nContent-Type: text/yaml\r\n"
                     b"Content-Length: %d\r\n\r\n" % (server.port, 10 * 2**20))
        t0 = time.monotonic()
        head = b""
        while b"\r\n\r\n" not in head:
            part = sock.recv(65536)
            if not part:
                break
            head += part
        took = time.monotonic() - t0
    status = int(head.split(b" ", 2)[1])
    assert status == 413 and took < 2.0, (head[:500], took)
    body = head.split(b"\r\n\r\n", 1)[1]
    assert b"10485760 bytes" in body or b"over the cap" in body or not body, body[:500]
    assert server.alive() and missions(server) == before


def test_p21_body_over_the_cap_with_content_length(server, before):
    r = post(server, "/api/missions", "version: 1\n" + "#" * (CAP + 500_000) + "\n", "text/yaml")
    refused(server, before, r, 413, "over the cap", field="body")


# -- P22..P37: types, bytes and shapes --------------------------------------------------------

BAD_BODIES = [
    ("P22", "image/png", b"\x89PNG\r\n\x1a\n", 415, ("content-type",), "content-type"),
    ("P23", "multipart/form-data; boundary=x", b"--x--", 415, ("content-type",), "content-type"),
    ("P24", "application/x-www-form-urlencoded", b"version=1", 415, ("content-type",), "content-type"),
    ("P25", "text/yaml", b"version: 1\nname: \xff\xfe\n", 400, ("UTF-8",), "<text>"),
    ("P26", "application/json", b'{"version": 1, "name": "\xff"}', 400, ("UTF-8",), "<json>"),
    ("P27", "application/json", b"", 400, ("empty",), "<body>"),
    ("P28", "text/yaml", b"\n\n   \n", 400, ("empty",), "<body>"),
    ("P29", "text/yaml", b"- version: 1\n- segments: []\n", 400, ("mapping",), ""),
    ("P30", "text/yaml", b"just a string", 400, ("mapping",), ""),
    ("P31", "application/json", b"[1, 2, 3]", 400, ("mapping",), ""),
    ("P32", "text/yaml", bytes(range(1, 32)) * 20, 400, ("YAML",), "<yaml>"),
    ("P33", "application/json", bytes(range(256)) * 4, 400, ("<json>",), "<json>"),
    ("P34", "text/yaml", b"version: 1\nsegments: &a [*a]\n", 400, ("recursive",), "<yaml>"),
    ("P35", "text/yaml", b"version: 1\nname: 2001-13-45\n", 400, ("month",), "<yaml>"),
    ("P36", "text/yaml", b"version: 1\nname: !!python/object/apply:os.system [\"echo pwned\"]\n",
     400, ("constructor",), "<yaml>"),
    ("P37", "application/json", b'{"text": 5}', 400, ("string",), "text"),
]


@pytest.mark.parametrize("case, ctype, body, status, words, field", BAD_BODIES, ids=[c[0] for c in BAD_BODIES])
def test_p22_to_p37_bad_bodies(server, before, case, ctype, body, status, words, field):
    for path in ("/api/missions", "/api/missions/validate"):
        refused(server, before, post(server, path, body, ctype), status, *words, field=field)


# -- P38..P40: other routes -------------------------------------------------------------------


def test_p38_p39_run_bodies_never_500(server, before):
    r = post(server, "/api/runs", b"[" * 100_000, "application/json")  # P38
    refused(server, before, r, 400, "JSON", field="body")
    r = post(server, "/api/runs", b'{"mission_id": ' + b"9" * 5000 + b"}", "application/json")  # P39
    refused(server, before, r, 400, "JSON", field="body")
    assert server.request("GET", "/api/runs").json() == []


def test_p40_method_not_allowed_and_unknown_route(server, before):
    r = server.request("DELETE", "/api/missions")
    d = refused(server, before, r, 405, "DELETE", field="method")
    assert set(r.headers["allow"].split(", ")) >= {"GET", "POST"}, r.headers
    r = server.request("GET", "/api/nothing/" + "x" * 5000)
    refused(server, before, r, 404, "no API route", field="path")


def terrains(server) -> list:
    r = server.request("GET", "/api/terrains")
    assert r.status_code == 200, r.text
    return [t["id"] for t in r.json()]


def test_p43_to_p45_nested_json_in_uploads_and_huge_query_numbers(server, before):
    had = terrains(server)
    deep = b"[" * 100_000
    glb = b"glTF" + (2).to_bytes(4, "little") + (20 + len(deep)).to_bytes(4, "little") + len(deep).to_bytes(4, "little") + b"JSON" + deep
    r = server.request("POST", "/api/terrains", files={"file": ("deep.glb", glb)})  # P43
    refused(server, before, r, 400, "deep.glb", "JSON chunk", field="file")
    stl = b"solid x\nendsolid x\n"
    for name, side in (("deep.json", deep), ("int.json", b"9" * 5000)):  # P44
        r = server.request("POST", "/api/terrains", files={"file": ("x.stl", stl), "sidecar": (name, side)})
        refused(server, before, r, 400, name, "not valid JSON", field="sidecar")
    r = server.request("GET", "/api/runs/000000000000/recording", params={"max_points": "9" * 5000})  # P45
    refused(server, before, r, 422, "max_points", field="query.max_points")
    assert terrains(server) == had


# -- P41, P42: the same reader in the CLI -----------------------------------------------------


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "seasnake.cli", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=120, stdin=subprocess.DEVNULL)


def test_p41_cli_check_refuses_the_alias_bomb(tmp_path):
    f = tmp_path / "bomb.yaml"
    f.write_text(bomb())
    t0 = time.monotonic()
    p = cli("mission", "check", str(f), cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "aliases" in p.stderr and "bomb.yaml" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert time.monotonic() - t0 < 60


def test_p42_cli_run_refuses_huge_integers_and_deep_yaml(tmp_path):
    for name, text, word in [("int.yaml", "version: 1\nseed: " + "9" * 5000 + "\n", "integer"),
                             ("deep.yaml", "version: 1\nname: " + "[" * 100_000 + "\n", "nests")]:
        f = tmp_path / name
        f.write_text(text)
        out = tmp_path / ("out-" + name)
        p = cli("run", str(f), "--out", str(out), cwd=tmp_path)
        assert p.returncode == 2 and word in p.stderr and "Traceback" not in p.stderr, (p.returncode, p.stderr[-2000:])
        assert len(p.stderr) < MAX_BODY
        assert not out.exists()
