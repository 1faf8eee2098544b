"""Ctrl-C and SIGTERM as a flag that a run checks, from the first moment of start-up to the last step.

Python's default turns SIGINT into a KeyboardInterrupt wherever the main thread
happens to be, and a library's bare ``except:`` (around an optional import, say)
can swallow it: the Ctrl-C is lost, and the run trains on to the end. A handler
that only records the signal cannot be swallowed. train.py installs one before
its slow imports and checks it when start-up ends; the training loop checks it
at every step.
"""

from __future__ import annotations

import signal

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopOnSignal:
    """Within the ``with`` block, SIGINT and SIGTERM set ``received`` (the signal number) instead of raising.

    Nested blocks share what was received: an inner one starts with the outer one's signal, and hands its own
    back to the outer one when it ends, so a signal received during start-up stops the run at its first step.
    """

    _active: list[StopOnSignal] = []

    def __init__(self):
        self.received: int | None = None
        self._previous: dict = {}

    def __enter__(self) -> StopOnSignal:
        if StopOnSignal._active:
            self.received = StopOnSignal._active[-1].received
        for sig in SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        StopOnSignal._active.append(self)
        return self

    def _handle(self, signum, frame) -> None:
        self.received = signum

    def __exit__(self, *exc) -> None:
        StopOnSignal._active.remove(self)
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        if StopOnSignal._active and self.received is not None and StopOnSignal._active[-1].received is None:
            StopOnSignal._active[-1].received = self.received
