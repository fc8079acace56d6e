"""The bundled robots and their flight envelopes, for the API (a service owned by the app,
injected into the routers with ``Depends``).

Envelopes are computed once per (robot, shape, failed thrusters, damping profile, margin,
direction step) and kept in memory (``control.envelope.EnvelopeCache``), with their polar
PNG; one envelope takes about 0.05 s for 36 directions once the compiled kernel is loaded
(the first call in a process about 1 s more).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from seasnake.control.envelope import EnvelopeCache, FlightEnvelope
from seasnake.robot import build_model, eely500
from seasnake.robot.model import RobotModel
from seasnake.robot.spec import RobotSpec


class UnknownRobotError(LookupError):
    """No bundled robot has that name."""


@dataclass(frozen=True)
class EnvelopeResult:
    envelope: FlightEnvelope
    compute_time_s: float  # of the computation that filled the cache entry
    cached: bool  # this request found it in the cache


class RobotService:
    """Bundled robot specs by lower-case name, models per damping profile, envelopes cached."""

    def __init__(self, specs: tuple[RobotSpec, ...] | None = None):
        self._specs = {s.name.lower(): s for s in (specs if specs is not None else (eely500(),))}
        self._models: dict[tuple[str, str], RobotModel] = {}
        self._envelopes = EnvelopeCache()
        self._times: dict[tuple, float] = {}
        self._png: dict[tuple, bytes] = {}
        self._lock = threading.Lock()

    @property
    def names(self) -> list[str]:
        return [s.name for s in self._specs.values()]

    def spec(self, name: str) -> RobotSpec:
        s = self._specs.get(name.lower())
        if s is None:
            raise UnknownRobotError(f"robot {name!r} not found; the bundled robots are {self.names}")
        return s

    def model(self, name: str, profile: str | None = None) -> RobotModel:
        spec = self.spec(name).with_hydrodynamics_profile(profile)
        key = (spec.name.lower(), spec.hydrodynamics.profile)
        with self._lock:
            m = self._models.get(key)
        if m is None:
            m = build_model(spec)
            with self._lock:
                self._models.setdefault(key, m)
        return m

    def envelope(self, name: str, shape, failed, profile: str | None, margin: float, step_deg: float) -> EnvelopeResult:
        robot = self.model(name, profile)
        key = (robot.spec.name.lower(), robot.spec.hydrodynamics.profile, shape, tuple(sorted(set(failed))), margin, step_deg)
        with self._lock:
            cached = key in self._times
        t0 = time.perf_counter()
        env = self._envelopes.get(robot, shape, failed, margin, step_deg)
        dt = time.perf_counter() - t0
        with self._lock:
            self._times.setdefault(key, dt)
            return EnvelopeResult(env, self._times[key], cached)

    def envelope_png(self, name: str, shape, failed, profile: str | None, margin: float, step_deg: float) -> bytes:
        from seasnake.mission.envelope_plot import envelope_png

        res = self.envelope(name, shape, failed, profile, margin, step_deg)
        env = res.envelope
        key = (env.robot.lower(), env.profile, env.shape, env.failed, env.margin, step_deg)
        with self._lock:
            png = self._png.get(key)
        if png is None:
            png = envelope_png(env)
            with self._lock:
                self._png.setdefault(key, png)
        return png
