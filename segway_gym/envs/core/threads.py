"""How many threads the numba backend uses: a count chosen from the cores that are actually free.

Two threads make the batched step faster on a quiet 2-core machine, and ruin it
as soon as anything else runs: a parallel pass waits for its slowest thread, and
a thread that shares its core with a busy neighbour gets that core only in
scheduler slices (measured: 0.13x CartPoleVectorEnv with two threads beside one
spinning process, 0.77x with one). No setting is right for both, so
:class:`ThreadChooser` measures: it times each step's compiled passes under the
count it uses, keeps a moving average per count, and now and then tries the
best other count once. When that one is faster it switches; when it is slower
it waits twice as long before trying again (up to ``max_wait`` steps), so a
machine whose cores stay busy pays for a trial about once a thousand steps.
"""

from __future__ import annotations

import os
import time


def available_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


class ThreadChooser:
    """Chooses numba's thread count step by step from measured times (see the module docstring).

    ``num_threads``: ``"auto"`` (choose among 1, 2, 4, ... up to the usable cores) or a fixed
    positive count. Per step: :meth:`begin` picks the count, each compiled pass runs inside
    ``with chooser.timed():``, and :meth:`end` learns from the time they took.

    A trial runs the other count for ``window`` steps and compares their mean with the current
    count's moving average: beside a busy core, two threads are often as fast as one and now and
    then a scheduler slice (milliseconds) slower, so one step says little.
    """

    def __init__(self, num_threads="auto", window: int = 16, first_wait: int = 32, max_wait: int = 2048,
                 smoothing: float = 0.05, alarm: float = 1.5):
        import numba

        limit = numba.config.NUMBA_NUM_THREADS
        if num_threads == "auto":
            usable = max(1, min(available_cores(), limit))
            counts, count = [], 1
            while count < usable:
                counts.append(count)
                count *= 2
            self.counts = tuple(counts + [usable])
        else:
            self.counts = (min(int(num_threads), limit),)
        self.current = self.counts[-1]  # start with every core; the first trial comes soon
        self.window, self.first_wait, self.max_wait = window, first_wait, max_wait
        self.smoothing, self.alarm = smoothing, alarm
        self.average: dict[int, float] = {}
        self._wait = self._countdown = first_wait
        self._trial: int | None = None
        self._trial_times: list[float] = []
        self._baseline: float | None = None
        self._spent = 0.0
        self._count = self.current

    @property
    def adaptive(self) -> bool:
        return len(self.counts) > 1

    def begin(self) -> None:
        """The count for this step: the current one, or, during a trial, the best other one."""
        if self.adaptive and self._trial is None:
            self._countdown -= 1
            if self._countdown <= 0:
                others = [c for c in self.counts if c != self.current]
                # Untried counts first (average 0), then the fastest so far.
                self._trial = min(others, key=lambda c: self.average.get(c, 0.0))
                self._trial_times = []
        self._count, self._spent = (self._trial or self.current), 0.0

    def timed(self) -> _Timed:
        """A context for one compiled pass: it runs with this step's count, and its time is counted."""
        return _Timed(self)

    def end(self) -> None:
        """Learn from this step's time; at the end of a trial, keep the faster count."""
        if not self.adaptive:
            return
        if self._trial is not None:
            self._trial_times.append(self._spent)
            total, current = sum(self._trial_times), self.average.get(self.current, float("inf"))
            # Done after the window, or at once when it has already cost twice the window at the current
            # count's speed: beside a busy core one scheduler slice would otherwise make every trial dear.
            if len(self._trial_times) < self.window and total <= 2 * self.window * current:
                return
            mean = total / len(self._trial_times)
            self.average[self._trial] = mean
            if len(self._trial_times) == self.window and mean < current:
                self.current, self._wait = self._trial, self.first_wait  # better: take it, stay alert
            else:
                self._wait = min(2 * self._wait, self.max_wait)  # worse: try it again later and later
            self._trial, self._countdown, self._baseline = None, self._wait, None
            return
        old = self.average.get(self.current)
        average = self._spent if old is None else old + self.smoothing * (self._spent - old)
        self.average[self.current] = average
        if self._baseline is None:
            self._baseline = average
        elif average > self.alarm * self._baseline:
            self._countdown, self._baseline = 1, None  # this count has slowed down for good: look around now


class _Timed:
    __slots__ = ("chooser", "previous", "started")

    def __init__(self, chooser: ThreadChooser):
        self.chooser = chooser

    def __enter__(self) -> None:
        import numba

        # Set (and restore) only a count that differs: each call costs about 1 µs.
        self.previous = numba.get_num_threads()
        if self.previous != self.chooser._count:
            numba.set_num_threads(self.chooser._count)
        self.started = time.perf_counter()

    def __exit__(self, *exc) -> None:
        import numba

        self.chooser._spent += time.perf_counter() - self.started
        if self.previous != self.chooser._count:
            numba.set_num_threads(self.previous)
