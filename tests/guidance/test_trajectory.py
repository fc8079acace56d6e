"""The camera-carrying body reference of the seabed survey (guidance.trajectory.BodyTrack)."""

import numpy as np
import pytest

from seasnake.guidance.trajectory import BodyTrack, PolylineTrajectory

LAWN = np.array([[0.0, 0.0, 17.0], [20.0, 0.0, 17.0], [20.0, 3.0, 17.0], [0.0, 3.0, 17.0]])


def test_the_camera_lands_on_its_path_at_every_time():
    cam = PolylineTrajectory(LAWN, 0.3)
    track = BodyTrack(cam, np.array([2.6, 0.0, 0.5]))
    for t in np.linspace(0.0, cam.duration_s, 97):
        p_F, _ = track.at(t)
        R = track.attitude(t)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], [0.0, 0.0, 1.0], atol=1e-12)  # level, z down
        np.testing.assert_allclose(p_F + R @ track.offset_F, cam.at(t)[0], atol=1e-12)


def test_heading_follows_the_legs_and_turns_smoothly_at_corners():
    cam = PolylineTrajectory(LAWN, 0.3)
    track = BodyTrack(cam, np.zeros(3), window_s=5.0)
    np.testing.assert_allclose(track.attitude(30.0)[:, 0], [1.0, 0.0, 0.0], atol=1e-12)  # first leg: north
    np.testing.assert_allclose(track.attitude(cam.duration_s - 20.0)[:, 0], [-1.0, 0.0, 0.0], atol=1e-12)
    # at the first corner (t = 20 m / 0.3 m/s) the heading is half way between north and east
    x = track.attitude(20.0 / 0.3)[:, 0]
    assert x[0] == pytest.approx(x[1], abs=1e-9) and x[0] > 0
    # yaw changes by at most 90 deg over the window: no step
    yaw = [np.arctan2(*track.attitude(t)[[1, 0], 0]) for t in np.linspace(50, 90, 400)]
    assert np.max(np.abs(np.diff(np.unwrap(yaw)))) < np.radians(2.0)


def test_arc_lengths_computed_once_and_read_only():
    """``at`` runs every control step: the arc lengths are computed at construction (the
    reference's cost does not grow with the waypoint count) and cannot be changed afterwards."""
    rng = np.random.default_rng(5)
    P = np.cumsum(rng.normal(size=(2000, 3)), axis=0)
    tr = PolylineTrajectory(P, 0.3)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    np.testing.assert_array_equal(tr.cumulative_m, cum)
    with pytest.raises(ValueError):
        tr.cumulative_m[1] = 0.0
    for t in rng.uniform(0, tr.duration_s, 50):
        s = 0.3 * t
        k = int(np.searchsorted(cum, s, side="right") - 1)
        p, v = tr.at(t)
        np.testing.assert_allclose(p, P[k] + (P[k + 1] - P[k]) * (s - cum[k]) / (cum[k + 1] - cum[k]), atol=1e-9)
        assert abs(np.linalg.norm(v) - 0.3) < 1e-12


class Watched(np.ndarray):
    """An array that logs what is done with it: element reads (how many values) and whole-array
    operations (ufuncs, numpy functions), so a test can tell O(1) access from O(n) work."""

    log: list = []

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        Watched.log.append(("whole", f"{ufunc.__name__}.{method}"))
        return getattr(ufunc, method)(*(np.asarray(x) if isinstance(x, Watched) else x for x in inputs), **kwargs)

    def __array_function__(self, func, types, args, kwargs):
        Watched.log.append(("whole", func.__name__))
        return func(*(np.asarray(x) if isinstance(x, Watched) else x for x in args), **kwargs)

    def __getitem__(self, key):
        out = np.asarray(self)[key]
        Watched.log.append(("read", np.size(out)))
        return out

    def copy(self, *a, **k):
        Watched.log.append(("whole", "copy"))
        return np.asarray(self).copy(*a, **k)


class WatchedList(list):
    """A list that logs element reads into Watched.log (bisect reads through __getitem__) and
    any iteration or copy as whole-list work."""

    def __getitem__(self, key):
        out = list.__getitem__(self, key)
        Watched.log.append(("read", len(out) if isinstance(key, slice) else 1))
        return out

    def __iter__(self):
        Watched.log.append(("whole", "iter"))
        return list.__iter__(self)

    def copy(self):
        Watched.log.append(("whole", "copy"))
        return list.copy(self)


def test_reference_work_per_call_is_logarithmic_in_the_waypoint_count():
    """At 200 000 waypoints, ``at`` (and BodyTrack's ``at`` / ``attitude``) reads the cached
    per-waypoint data (every array and list the trajectory holds) only through a binary search
    and a few element reads per call, at most 2 log2(n) + 8 values, and allocates nothing of the
    waypoints' size (an O(n) temporary would be 1.6 MB)."""
    import tracemalloc

    rng = np.random.default_rng(1)
    n = 200_000
    P = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    tr = PolylineTrajectory(P, 0.3)
    watched = 0
    for name, value in list(vars(tr).items()):
        if isinstance(value, np.ndarray) and len(value) >= n - 1:
            object.__setattr__(tr, name, value.view(Watched))
            watched += 1
        elif isinstance(value, list):
            object.__setattr__(tr, name, WatchedList(value))
            watched += 1
    assert watched >= 2  # at least the waypoints and the arc lengths
    budget = 2 * np.log2(n) + 8
    track = BodyTrack(tr, np.array([2.6, 0.0, 0.5]))
    times = np.concatenate([rng.uniform(0, tr.duration_s, 200), [0.0, -1.0, tr.duration_s, tr.duration_s + 5.0]])
    calls = [tr.at, track.at, track.attitude]
    tracemalloc.start()
    try:
        for fn in calls:
            for t in times:
                Watched.log.clear()
                tracemalloc.reset_peak()
                before = tracemalloc.get_traced_memory()[0]
                fn(float(t))
                peak = tracemalloc.get_traced_memory()[1] - before
                whole = [op for kind, op in Watched.log if kind == "whole"]
                reads = sum(size for kind, size in Watched.log if kind == "read")
                per_at = 1 if fn is tr.at else 3  # BodyTrack calls at up to three times
                assert set(whole) <= {"searchsorted"} and len(whole) <= per_at, (fn, t, whole)
                assert reads <= budget * per_at, (fn, t, reads)
                assert peak < 16_000, (fn, t, peak)
    finally:
        tracemalloc.stop()
    # and the watched arrays give the same answer as plain ones (the test watches real calls)
    plain = PolylineTrajectory(P, 0.3)
    for t in times[:20]:
        np.testing.assert_array_equal(tr.at(t)[0], plain.at(t)[0])
