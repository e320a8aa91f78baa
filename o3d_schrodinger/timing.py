"""Wall-clock time per pipeline stage."""

from __future__ import annotations

import time

__all__ = ["StageClock"]


class StageClock:
    """``clock.lap("eigen")`` adds the time since the previous lap to ``timings["eigen"]``.

    ``timings`` may be an existing dict (stages of one shape timed by several functions).

    Parameters
    ----------
    timings : dict of str to float, optional
        Seconds per stage, updated in place (a new dict when omitted); the clock starts at
        construction.
    """

    def __init__(self, timings: dict | None = None):
        self.timings = {} if timings is None else timings
        self._last = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.timings[name] = self.timings.get(name, 0.0) + now - self._last
        self._last = now
