"""The runner's settings: recording and monitor rates, time budgets, event thresholds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RunnerSettings:
    """record_period_s: spacing of the Recording's rows, s (a multiple of the 0.02 s control
    period). monitor_period_s: clearance and coverage sampling, s. (The power model's figures,
    propeller diameter, efficiency, hotel load and battery, come from the robot file's [power].)
    waypoint_time_factor: a waypoints segment is given factor x length / speed + 60 s.
    saturation_share: a saturation event starts when this share of the live thrusters is at
    its limit and ends when it drops below; episodes less than saturation_merge_s apart merge."""

    record_period_s: float = 0.2
    monitor_period_s: float = 0.5
    waypoint_time_factor: float = 3.0
    saturation_share: float = 0.25
    saturation_merge_s: float = 10.0  # saturation episodes closer than this are one event
    divergence_speed_m_s: float = 20.0  # a head speed beyond this ends the run as diverged

    def record_every(self, control_dt_s: float) -> int:
        """Control steps between two recorded rows."""
        return max(1, int(round(self.record_period_s / control_dt_s)))

    def record_rows(self, n: int, control_dt_s: float) -> np.ndarray:
        """Indices of the control steps a segment of n steps keeps in the Recording: every
        record_period_s, and the segment's last state."""
        if n == 0:
            return np.zeros(0, int)
        idx = np.arange(0, n, self.record_every(control_dt_s))
        return idx if idx[-1] == n - 1 else np.append(idx, n - 1)
