"""The numba backend's thread choice: its logic, with step times given to it instead of measured."""

import pickle

import numba
import numpy as np
import pytest

from segway_gym import SegwayVectorEnv
from segway_gym.envs.core.threads import ThreadChooser


def drive(chooser, cost, steps):
    """Run ``steps`` steps whose compiled passes take ``cost(threads)`` seconds; the counts used."""
    used = []
    for _ in range(steps):
        chooser.begin()
        used.append(chooser._count)
        chooser._spent = cost(chooser._count)
        chooser.end()
    return used


def two_counts(**kwargs):
    chooser = ThreadChooser(**kwargs)
    chooser.counts, chooser.current, chooser._count = (1, 2), 2, 2  # as on a 2-core machine
    return chooser


def test_it_takes_the_faster_count_and_backs_off_from_the_slower():
    chooser = two_counts(window=4, first_wait=8, max_wait=256)
    used = drive(chooser, lambda threads: 1e-4 / threads, 3000)  # two threads twice as fast
    assert chooser.current == 2
    assert chooser._wait == 256  # the one-thread trials keep failing, so they come ever more rarely
    assert used[1000:].count(1) <= 4 * 8  # at most one 4-step trial per 256 steps


def test_a_busy_core_moves_it_to_one_thread_and_a_quiet_one_back():
    chooser = two_counts(window=4, first_wait=8, max_wait=64)
    drive(chooser, lambda threads: 1e-4 / threads, 500)
    assert chooser.current == 2
    busy = drive(chooser, lambda threads: 2e-3 if threads == 2 else 1.2e-4, 300)  # a neighbour took a core
    assert chooser.current == 1 and busy[-200:].count(2) < 20
    drive(chooser, lambda threads: 1e-4 / threads, 500)  # the neighbour has gone
    assert chooser.current == 2


def test_one_slow_step_ends_a_trial_at_once():
    chooser = two_counts(window=16, first_wait=4, max_wait=1024)
    chooser.current, chooser._count = 1, 1
    drive(chooser, lambda threads: 1e-4, 3)
    chooser._countdown = 1  # the next step starts a trial of two threads
    before = chooser._wait
    # The trial's first step hits a scheduler slice (50 ms, more than twice 16 steps at 0.1 ms): it ends there.
    used = drive(chooser, lambda threads: 5e-2 if threads == 2 else 1e-4, 5)
    assert used.count(2) == 1 and chooser.current == 1 and chooser._wait == 2 * before


def test_a_fixed_count_never_changes_and_the_env_validates_it():
    chooser = ThreadChooser(1)
    assert not chooser.adaptive and set(drive(chooser, lambda threads: 1.0, 50)) == {1}
    with pytest.raises(ValueError, match="num_threads"):
        SegwayVectorEnv(300, num_threads=0)
    with pytest.raises(ValueError, match="num_threads"):
        SegwayVectorEnv(300, num_threads="two")


def test_the_env_restores_numba_threads_and_pickles_its_choice():
    env = SegwayVectorEnv(512, backend="numba", num_threads="auto")
    before = numba.get_num_threads()
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.zeros((512, 1)))
    assert numba.get_num_threads() == before
    clone = pickle.loads(pickle.dumps(env))
    assert clone._threads.counts == env._threads.counts and clone._threads.current == env._threads.current
    clone.step(np.zeros((512, 1)))
