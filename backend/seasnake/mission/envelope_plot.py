"""Polar PNG of a flight envelope (matplotlib, Agg canvas; pyplot's global state is never
touched, so this is safe in a server thread).

The plot is drawn as a compass of the robot's own horizontal frame: 0 deg (forward along the
level middle link 3) at the top, 90 deg (starboard) to the right. Two curves: the highest
speed through the water toward each direction, and the highest current flowing toward each
direction that the robot holds station in; the cap of the search is drawn dotted when a
curve reaches it (a value there means "at least").
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from seasnake.control.envelope import FlightEnvelope
from seasnake.mission.recording import write_atomic

DPI = 100


def _closed(env: FlightEnvelope, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    th = np.radians(np.append(env.directions_deg, env.directions_deg[0] + 360.0))
    return th, np.append(values, values[0])


def envelope_title(env: FlightEnvelope) -> str:
    shape = env.shape if isinstance(env.shape, str) else "[" + ", ".join(f"{a:g}" for a in env.shape) + "] deg"
    failed = ", ".join(f"T{k}" for k in env.failed) or "none"
    return f"{env.robot} flight envelope: shape {shape}, failed {failed}, {env.profile} profile, {env.margin:.0%} thrust margin"


def envelope_png(env: FlightEnvelope) -> bytes:
    """The polar plot as PNG bytes."""
    fig = Figure(figsize=(7.0, 7.4), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(111, projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)  # clockwise: starboard to the right
    th, s = _closed(env, env.speed_m_s)
    ax.plot(th, s, color="tab:blue", linewidth=2.0, label="speed through the water, toward the direction")
    th, c = _closed(env, env.current_m_s)
    ax.plot(th, c, color="tab:red", linewidth=2.0, linestyle="--", label="current held, flowing toward the direction")
    top = float(max(np.max(env.speed_m_s), np.max(env.current_m_s), 1e-3))
    if top >= env.cap_m_s - 1e-9:
        circle = np.linspace(0.0, 2 * np.pi, 181)
        ax.plot(circle, np.full_like(circle, env.cap_m_s), color="0.5", linestyle=":", linewidth=1.0,
                label=f"search cap {env.cap_m_s:g} m/s (at least)")
    ax.set_rmax(1.1 * top)
    ax.set_rlabel_position(135)
    names = {0: "0°\nforward (link 3)", 90: "90°\nstarboard", 180: "180°\naft", 270: "270°\nport"}
    ax.set_thetagrids(range(0, 360, 30), [names.get(a, f"{a}°") for a in range(0, 360, 30)], fontsize=8)
    ax.set_title(envelope_title(env) + "\nspeeds in m/s; current held from every direction: "
                 f"{env.min_current_m_s:.2f} m/s", fontsize=9, pad=30)
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, -0.16), fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.16, top=0.86)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def write_envelope_png(env: FlightEnvelope, path: str | Path) -> Path:
    """Write the polar plot to ``path`` (atomically); returns the path."""
    return write_atomic(Path(path), envelope_png(env))
