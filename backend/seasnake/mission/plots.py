"""PNG plots of a Recording (matplotlib, Agg canvas; pyplot's global state is never touched, so
this is safe in a server thread).

``write_plots`` writes, in this order:

- ``track.png``: the head's north-east track (east right, north up, equal scale) over the
  terrain seen from above, coloured by depth (the faces themselves for meshes up to
  ``MAX_POLY_FACES`` faces, else the shallowest depth per map cell of the face centres and
  vertices, a cell about one mesh edge or 1/``RASTER_CELLS`` of the extent), with start and
  end marked; beside it the head depth against time (down is down).
- ``errors.png``: horizontal cross-track and vertical track error, and the stand-off error.
- ``thrust.png``: produced (solid) and allocated (dashed) thrust per thruster, four per panel.
- ``coverage.png``: the coverage of the segment's target surface, %.
- ``clearance.png``: the smallest robot-terrain distance, with contact (0 m) and its minimum.

Time panels mark segment changes with dotted lines. NaN (and infinite) values are not drawn, so a
segment where a quantity does not apply leaves a gap; a column with no finite value at all gives
an empty panel saying so.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from seasnake.mission.recording import COLUMN_BY_NAME, Recording, write_atomic

MAX_POLY_FACES = 20_000  # above this the terrain is drawn as a depth raster (drawing speed)
RASTER_CELLS = 400  # map cells along the longer side of the raster
DPI = 100
PLOT_NAMES = ("track.png", "errors.png", "thrust.png", "coverage.png", "clearance.png")


def _finite(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a[~np.isfinite(a)] = np.nan
    return a


def _label(recording: Recording, name: str, text: str | None = None) -> str:
    col = next((c for c in recording.columns if c.name == name), COLUMN_BY_NAME.get(name))
    unit = col.unit if col is not None else "?"
    return f"{text or name} [{'-' if unit == '1' else unit}]"


def _segment_lines(ax, recording: Recording) -> None:
    seg, t = np.asarray(recording["segment"], dtype=float), recording.t
    if len(t) < 2:
        return
    ok = np.isfinite(seg)
    idx = np.flatnonzero(ok[1:] & ok[:-1] & (np.diff(seg) != 0)) + 1
    for i in idx:
        ax.axvline(t[i], color="0.6", linestyle=":", linewidth=0.8, zorder=0)


def _no_data(ax, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} recorded", transform=ax.transAxes, ha="center", va="center", color="0.4", bbox={"facecolor": "white", "edgecolor": "none"}, zorder=5)


def _time_plot(ax, recording: Recording, series: list[tuple[np.ndarray, str, dict]], ylabel: str, what: str) -> None:
    """Plot (y, label, style) against time; 'no data' text when nothing is finite."""
    t = recording.t
    drawn = False
    for y, label, style in series:
        y = _finite(y)
        ax.plot(t, y, label=label, **style)
        drawn |= bool(np.any(np.isfinite(y)))
    if not drawn:
        _no_data(ax, what)
    _segment_lines(ax, recording)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if drawn and any(lbl for _, lbl, _ in series):
        ax.legend(loc="best", fontsize="small")


def _figure(w_in: float, h_in: float) -> Figure:
    fig = Figure(figsize=(w_in, h_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _title(fig: Figure, recording: Recording, what: str) -> None:
    name = recording.meta.get("mission") or recording.meta.get("name")
    fig.suptitle(f"{name}: {what}" if name else what)


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


# --------------------------------------------------------------------------------------------
# figures


def _terrain_on_map(ax, fig: Figure, terrain_mesh) -> None:
    mesh = getattr(terrain_mesh, "mesh", terrain_mesh)
    v = np.asarray(mesh.vertices, dtype=float)
    f = np.asarray(mesh.faces, dtype=np.int64)
    if len(f) == 0:
        return
    if len(f) <= MAX_POLY_FACES:
        tri = v[f]  # (F, 3, 3) NED
        depth = tri[:, :, 2].mean(axis=1)
        order = np.argsort(-depth)  # deepest first, so the shallow faces (seen from above) end on top
        polys = tri[order][:, :, [1, 0]]  # (east, north)
        pc = PolyCollection(polys, array=depth[order], cmap="viridis_r", edgecolors="face", linewidths=0.3, alpha=0.8)
        ax.add_collection(pc)
        mappable = pc
    else:
        pts = np.concatenate([v, v[f].mean(axis=1)])
        e, n, d = pts[:, 1], pts[:, 0], pts[:, 2]
        span = max(np.ptp(e), np.ptp(n), 1e-9)
        # cells no finer than the mesh (a sampled median edge), so the raster has no holes
        s = f[:: max(1, len(f) // 20_000)]
        edge = float(np.median(np.linalg.norm(v[s[:, 0]] - v[s[:, 1]], axis=1)))
        cell = max(span / RASTER_CELLS, 0.75 * edge)
        ie = ((e - e.min()) / cell).astype(int)
        iN = ((n - n.min()) / cell).astype(int)
        grid = np.full((iN.max() + 1, ie.max() + 1), np.inf)
        np.minimum.at(grid, (iN, ie), d)
        grid[np.isinf(grid)] = np.nan
        extent = (e.min(), e.min() + grid.shape[1] * cell, n.min(), n.min() + grid.shape[0] * cell)
        mappable = ax.imshow(grid, origin="lower", extent=extent, cmap="viridis_r", alpha=0.8, interpolation="nearest")
    fig.colorbar(mappable, ax=ax, label="terrain depth [m]", shrink=0.8)
    ax.update_datalim(v[:, [1, 0]])


def track_figure(recording: Recording, *, terrain_mesh=None) -> Figure:
    """North-east track over the terrain, and depth against time."""
    fig = _figure(13.0, 5.5)
    ax_map, ax_d = fig.subplots(1, 2, width_ratios=[1.2, 1.0])
    p = _finite(recording["p_n"])
    if terrain_mesh is not None:
        _terrain_on_map(ax_map, fig, terrain_mesh)
    ax_map.plot(p[:, 1], p[:, 0], color="C3", linewidth=1.5, label="head track")
    ok = np.flatnonzero(np.all(np.isfinite(p), axis=1))
    if ok.size:
        ax_map.plot(p[ok[0], 1], p[ok[0], 0], "o", color="tab:green", label="start")
        ax_map.plot(p[ok[-1], 1], p[ok[-1], 0], "s", color="k", label="end")
        ax_map.legend(loc="best", fontsize="small")
    else:
        _no_data(ax_map, "position")
    ax_map.set_xlabel("east [m]")
    ax_map.set_ylabel("north [m]")
    ax_map.set_aspect("equal", adjustable="datalim")
    ax_map.autoscale_view()
    ax_map.grid(True, alpha=0.3)
    ax_map.set_title("north-east track")
    _time_plot(ax_d, recording, [(p[:, 2], "", {"color": "C0"})], "depth [m]", "depth")
    ax_d.invert_yaxis()
    ax_d.set_xlabel("time [s]")
    ax_d.set_title("head depth")
    _title(fig, recording, "track")
    return fig


def errors_figure(recording: Recording) -> Figure:
    """Cross-track and vertical track error (top), stand-off error (bottom), against time."""
    fig = _figure(10.0, 6.0)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    _time_plot(
        ax1,
        recording,
        [(recording["cross_track"], "cross-track (> 0 right of the leg)", {"color": "C0"}), (recording["vertical_track"], "vertical track (> 0 below)", {"color": "C1"})],
        _label(recording, "cross_track", "track error"),
        "track error",
    )
    _time_plot(ax2, recording, [(recording["standoff_error"], "", {"color": "C2"})], _label(recording, "standoff_error", "stand-off error"), "stand-off error")
    for ax in (ax1, ax2):
        ax.axhline(0.0, color="k", linewidth=0.6)
    ax2.set_xlabel("time [s]")
    _title(fig, recording, "path and stand-off errors")
    return fig


def thrust_figure(recording: Recording, per_panel: int = 4) -> Figure:
    """Produced (solid) and allocated (dashed) thrust per thruster, ``per_panel`` per panel."""
    thrust, cmd = np.asarray(recording["thrust"]), np.asarray(recording["thrust_cmd"])
    comps = next(c for c in recording.columns if c.name == "thrust").components
    k = thrust.shape[1]
    n_panels = max(1, -(-k // per_panel))
    fig = _figure(10.0, 2.4 * n_panels + 0.8)
    axes = np.atleast_1d(fig.subplots(n_panels, 1, sharex=True, squeeze=False)[:, 0])
    for p, ax in enumerate(axes):
        series = []
        for j in range(p * per_panel, min(k, (p + 1) * per_panel)):
            color = f"C{j - p * per_panel}"
            series.append((thrust[:, j], comps[j], {"color": color, "linewidth": 1.2}))
            series.append((cmd[:, j], "", {"color": color, "linewidth": 0.8, "linestyle": "--"}))
        _time_plot(ax, recording, series, _label(recording, "thrust", "thrust"), "thrust")
    axes[-1].set_xlabel("time [s]")
    _title(fig, recording, "thrust per thruster (solid: produced, dashed: allocated)")
    return fig


def coverage_figure(recording: Recording) -> Figure:
    """Coverage of the segment's target surface so far, %, against time."""
    fig = _figure(10.0, 4.0)
    ax = fig.subplots()
    _time_plot(ax, recording, [(100.0 * _finite(recording["coverage"]), "", {"color": "C2"})], "coverage [%]", "coverage")
    ax.set_ylim(-2.0, 102.0)
    ax.set_xlabel("time [s]")
    _title(fig, recording, "coverage of the target surface")
    return fig


def clearance_figure(recording: Recording) -> Figure:
    """Smallest robot-terrain distance against time, with contact (0 m) and the minimum."""
    fig = _figure(10.0, 4.0)
    ax = fig.subplots()
    c = _finite(recording["clearance"])
    _time_plot(ax, recording, [(c, "clearance", {"color": "C0"})], _label(recording, "clearance"), "clearance")
    ax.axhline(0.0, color="tab:red", linewidth=1.0, label="contact")
    if np.any(np.isfinite(c)):
        i = int(np.nanargmin(c))
        ax.plot(recording.t[i], c[i], "v", color="tab:red", label=f"minimum {c[i]:.2f} m at {recording.t[i]:.1f} s")
        ax.legend(loc="best", fontsize="small")
    ax.set_xlabel("time [s]")
    _title(fig, recording, "clearance to the terrain")
    return fig


def figures(recording: Recording, *, terrain_mesh=None) -> dict[str, Figure]:
    """{file name: Figure} for the plots of the module docstring."""
    return {
        "track.png": track_figure(recording, terrain_mesh=terrain_mesh),
        "errors.png": errors_figure(recording),
        "thrust.png": thrust_figure(recording),
        "coverage.png": coverage_figure(recording),
        "clearance.png": clearance_figure(recording),
    }


def write_plots(recording: Recording, out_dir: str | Path, *, terrain_mesh=None) -> list[Path]:
    """Write the PNG plots into ``out_dir`` (created if needed), each atomically; returns their
    paths in ``PLOT_NAMES`` order. ``terrain_mesh``: a Terrain or trimesh in the recording's
    NED frame, drawn under the track."""
    out = Path(out_dir)
    paths = []
    for name, fig in figures(recording, terrain_mesh=terrain_mesh).items():
        paths.append(write_atomic(out / name, _png(fig)))
    return paths
