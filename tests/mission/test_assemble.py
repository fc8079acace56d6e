"""Assembly helpers: events start where a condition starts (once per episode)."""

import numpy as np

from seasnake.mission.assemble import episodes, rising_edges


def test_rising_edges_are_the_starts_of_the_runs_of_true():
    flag = np.array([True, True, False, False, True, False, True, True, True])
    assert rising_edges(flag).tolist() == [0, 4, 6]  # never the ends (a contact is one collision)
    assert rising_edges(np.zeros(4, bool)).tolist() == []
    assert rising_edges(np.zeros(0, bool)).tolist() == []


def test_episodes_merge_runs_closer_than_the_merge_time():
    t = np.arange(10.0)
    flag = np.array([0, 1, 1, 0, 1, 0, 0, 0, 0, 1], bool)
    value = np.linspace(0.0, 0.9, 10)
    assert episodes(t, flag, value, merge_s=2.5) == [(1.0, 4.0, value[4]), (9.0, 9.0, value[9])]
    assert episodes(t, flag, value, merge_s=0.5) == [(1.0, 2.0, value[2]), (4.0, 4.0, value[4]), (9.0, 9.0, value[9])]
