"""A schema-driven client against the real ``seasnake serve`` (issue 11, item 6): schemathesis
reads the live ``/openapi.json`` and sends, for every operation, MAX_EXAMPLES requests that fit
the schema and MAX_EXAMPLES that do not (deterministic: hypothesis derandomized, no example
database). Every answer must be no 5xx and a status the operation documents. Run creation is
included: generated mission ids name no mission (404), so no simulation starts; the test checks
that no run and no mission was created and that the server still answers."""

from __future__ import annotations

import time
from collections import Counter

import pytest

schemathesis = pytest.importorskip("schemathesis", minversion="4.32")

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402
from hypothesis.errors import Unsatisfiable  # noqa: E402
from schemathesis import GenerationMode  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402
from schemathesis.specs.openapi.checks import status_code_conformance  # noqa: E402

MAX_EXAMPLES = 20
"""Per operation and generation mode (positive, negative)."""
BUDGET_S = 60.0
"""Each of the two runs at most (a guard against a stall): on the idle 2-core machine they take
about 10 s each; beside the other pytest-xdist worker, up to 3x that."""

# under pytest-xdist (--dist loadgroup): the module's server runs in one worker
pytestmark = pytest.mark.xdist_group("reliability_schemathesis")


_LABELS = {"title", "description", "default", "examples"}


def _plain_string(schema: dict) -> bool:
    """A schema any string fits (nothing schema-breaking to send but another type)."""
    if "anyOf" in schema:
        return all(_plain_string(s) or s == {"type": "null"} for s in schema["anyOf"])
    return schema.get("type") == "string" and set(schema) <= {"type"} | _LABELS


def breakable(op) -> bool:
    """Schema-breaking requests exist for ``op``: it has a body or a parameter with a type or
    bounds (a path or query string takes any string: hypothesis would search in vain)."""
    if list(op.body):
        return True
    return any(not _plain_string(p.definition.get("schema", {})) for p in op.iter_parameters())


def test_schemathesis_finds_no_server_error_and_no_undocumented_status(server):
    missions_before = server.request("GET", "/api/missions").json()
    schema = schemathesis.openapi.from_url(f"{server.base}/openapi.json", timeout=30)
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= 20, [op.label for op in operations]
    examples: Counter[str] = Counter()
    statuses: Counter[int] = Counter()
    failures: list[str] = []
    no_negative: list[str] = []
    t0 = time.monotonic()
    for op in operations:
        modes = (GenerationMode.POSITIVE, GenerationMode.NEGATIVE) if breakable(op) else (GenerationMode.POSITIVE,)
        if not breakable(op):
            no_negative.append(op.label)
        for mode in modes:

            @settings(max_examples=MAX_EXAMPLES, deadline=None, database=None, derandomize=True,
                      phases=[Phase.explicit, Phase.generate], suppress_health_check=list(HealthCheck),
                      print_blob=False)
            @given(case=op.as_strategy(generation_mode=mode))
            def send(case):
                resp = case.call(base_url=server.base, timeout=30)
                examples[op.label] += 1
                statuses[resp.status_code] += 1
                try:
                    case.validate_response(resp, checks=[not_a_server_error, status_code_conformance])
                except Exception:  # schemathesis' FailureGroup: recorded, not shrunk
                    failures.append(f"{op.label} ({mode.value}): {resp.status_code} {resp.text[:300]}")

            try:
                send()
            except Unsatisfiable:  # negative mode: nothing found to get wrong after all
                assert mode is GenerationMode.NEGATIVE, op.label
                no_negative.append(op.label)
    elapsed = time.monotonic() - t0
    print(f"\nschemathesis: {len(operations)} operations, {sum(examples.values())} requests in {elapsed:.1f} s; "
          f"statuses {dict(sorted(statuses.items()))}; {len(failures)} failures; no negative data for {no_negative}")
    assert failures == [], "\n".join(failures[:20])
    assert not any(s >= 500 for s in statuses), statuses
    assert all(examples[op.label] > 0 for op in operations), examples
    assert elapsed < BUDGET_S, elapsed
    assert server.alive()
    assert server.request("GET", "/api/runs").json() == []
    assert server.request("GET", "/api/missions").json() == missions_before


def test_schemathesis_cli_phases_find_nothing(server, tmp_path):
    """The ``schemathesis run`` CLI over the same schema for what the test above does not do:
    its coverage phase (boundary and wrong-type values of every parameter) and stateful phase
    (ids from responses fed into the next operation), the same two checks, a fixed seed. Run
    creation is left out here: the stateful phase would feed it the seeded missions' ids and
    start simulations."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "schemathesis.cli", "run", f"{server.base}/openapi.json",
           "--checks", "not_a_server_error,status_code_conformance", "--max-examples", str(MAX_EXAMPLES),
           "--seed", "11", "--phases", "coverage,stateful", "--request-timeout", "30", "--no-color",
           "--exclude-operation-id", "start_run_api_runs_post"]
    t0 = time.monotonic()
    p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    elapsed = time.monotonic() - t0
    summary = p.stdout[p.stdout.rfind("SUMMARY"):]
    print(f"\nschemathesis run: exit {p.returncode} in {elapsed:.1f} s\n{summary}")
    assert p.returncode == 0, p.stdout[-6000:] + p.stderr[-2000:]
    assert "generated" in summary and " failed" not in summary.split("Test cases:")[-1], summary
    assert elapsed < BUDGET_S, elapsed
    assert server.alive()
    assert server.request("GET", "/api/runs").json() == []
