"""PNG plots of a Recording: valid images of a sensible size, the plotted data are the recorded
columns, NaN stretches and all-NaN columns do not break anything."""

import math

import numpy as np
import trimesh
from matplotlib.image import imread

from seasnake.mission.plots import (
    MAX_POLY_FACES,
    PLOT_NAMES,
    clearance_figure,
    errors_figure,
    thrust_figure,
    track_figure,
    write_plots,
)
from seasnake.mission.recording import COLUMNS, Recording

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def recording(n=120, *, all_nan=()):
    t = np.arange(n) * 0.2
    data = {}
    for k, c in enumerate(COLUMNS):
        shape = (n, c.width) if c.components else (n,)
        data[c.name] = np.sin(0.05 * (k + 1) * np.arange(np.prod(shape), dtype=float)).reshape(shape)
    data["t"] = t
    data["segment"] = (t > t[n // 2]).astype(float)
    data["p_n"] = np.column_stack([0.4 * t, 5.0 * np.sin(0.1 * t), 8.0 + 0.05 * t])
    data["quat_nb"] = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    data["coverage"] = np.clip(t / max(t[-1], 1.0), 0, 1)
    data["clearance"] = 2.0 + np.cos(0.2 * t)
    data["standoff_error"][: n // 2] = np.nan  # does not apply in the first segment
    for name in all_nan:
        data[name] = np.full_like(data[name], np.nan)
    return Recording(data, meta={"mission": "plot test"})


def seabed(n_side):
    """A sloping seabed grid (NED, depth 10..20 m) with 2 (n_side - 1)^2 faces."""
    x = np.linspace(-5.0, 60.0, n_side)
    N, E = np.meshgrid(x, x, indexing="ij")
    v = np.column_stack([N.ravel(), E.ravel(), 10.0 + (N.ravel() + 5) / 6.5])
    idx = np.arange(n_side * n_side).reshape(n_side, n_side)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return trimesh.Trimesh(v, np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])]), process=False)


def check_pngs(paths, out_dir):
    assert [p.name for p in paths] == list(PLOT_NAMES)
    for p in paths:
        assert p.parent == out_dir and p.read_bytes()[:8] == PNG_MAGIC
        img = imread(p)
        h, w = img.shape[:2]
        assert 300 <= h <= 2000 and 600 <= w <= 2000, (p.name, img.shape)
        assert img[..., :3].std() > 0.02  # not a blank canvas


def test_write_plots_with_terrain(tmp_path):
    out = tmp_path / "plots"
    paths = write_plots(recording(), out, terrain_mesh=seabed(12))
    check_pngs(paths, out)
    assert not list(out.glob(".*tmp"))  # atomic writes leave no temp files


def test_terrain_raster_for_a_large_mesh_and_changes_the_map(tmp_path):
    big = seabed(110)
    assert len(big.faces) > MAX_POLY_FACES
    bare = write_plots(recording(), tmp_path / "bare")[0]
    with_terrain = write_plots(recording(), tmp_path / "big", terrain_mesh=big)[0]
    a, b = imread(bare), imread(with_terrain)
    assert a.shape == b.shape and np.abs(a - b).mean() > 0.01


def test_all_nan_columns_do_not_crash(tmp_path):
    rec = recording(all_nan=("p_n", "cross_track", "vertical_track", "standoff_error", "coverage", "clearance", "thrust", "thrust_cmd"))
    check_pngs(write_plots(rec, tmp_path), tmp_path)


def test_single_row_recording(tmp_path):
    check_pngs(write_plots(recording(n=1), tmp_path, terrain_mesh=seabed(3)), tmp_path)


def test_plots_show_the_recorded_columns():
    rec = recording()
    fig = errors_figure(rec)
    ax_track, ax_standoff = fig.axes[:2]
    np.testing.assert_array_equal(ax_track.lines[0].get_ydata(), rec["cross_track"])
    np.testing.assert_array_equal(ax_standoff.lines[0].get_ydata(), rec["standoff_error"])  # NaN kept: a gap
    assert ax_track.get_ylabel() == "track error [m]" and ax_standoff.get_xlabel() == "time [s]"
    # one dotted line per segment change (one change in this recording)
    assert sum(ln.get_linestyle() == ":" for ln in ax_track.lines) == 1

    fig = thrust_figure(rec)
    axes = fig.axes
    assert len(axes) == 3  # 12 thrusters, four per panel
    np.testing.assert_array_equal(axes[2].lines[2].get_ydata(), rec["thrust"][:, 9])
    np.testing.assert_array_equal(axes[2].lines[3].get_ydata(), rec["thrust_cmd"][:, 9])
    assert axes[0].get_ylabel() == "thrust [N]"

    fig = track_figure(rec)
    ax_map, ax_depth = fig.axes[:2]
    np.testing.assert_array_equal(ax_map.lines[0].get_xdata(), rec["p_n"][:, 1])  # east right
    np.testing.assert_array_equal(ax_map.lines[0].get_ydata(), rec["p_n"][:, 0])  # north up
    assert ax_map.get_xlabel() == "east [m]" and ax_map.get_ylabel() == "north [m]"
    lo, hi = ax_depth.get_ylim()
    assert lo > hi  # depth grows downward

    fig = clearance_figure(rec)
    (ax,) = fig.axes
    i = int(np.argmin(rec["clearance"]))
    minimum = [ln for ln in ax.lines if ln.get_marker() == "v"][0]
    assert minimum.get_ydata()[0] == rec["clearance"][i] and ax.get_ylabel() == "clearance [m]"


def test_infinite_values_are_not_drawn():
    rec = recording()
    rec["clearance"][5] = math.inf
    (ax,) = clearance_figure(rec).axes
    assert np.isnan(ax.lines[0].get_ydata()[5]) and np.isfinite(ax.get_ylim()).all()
