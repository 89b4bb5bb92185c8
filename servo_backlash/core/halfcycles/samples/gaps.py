"""Gaps between position readings: an interval longer than ``GAP_INTERVALS`` times the running
median of the last ``INTERVAL_WINDOW`` intervals (once ``MIN_INTERVALS`` are seen)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import statistics

__all__ = ['Gap', 'GAP_INTERVALS', 'INTERVAL_WINDOW', 'Intervals', 'MIN_INTERVALS']

GAP_INTERVALS = 5.0
INTERVAL_WINDOW = 64
MIN_INTERVALS = 8


@dataclass(frozen=True)
class Gap:
    """No reading from ``start`` to ``end`` [s] (the readings before and after it)."""

    start: float
    end: float

    @property
    def duration(self) -> float:
        """end - start [s]."""
        return self.end - self.start


class Intervals:
    """The running median of the last ``INTERVAL_WINDOW`` intervals between readings (NaN
    until ``MIN_INTERVALS``), renewed at every interval until the window is full, then at
    every half window; an interval over ``gap_after`` (``GAP_INTERVALS`` medians) is a gap."""

    def __init__(self) -> None:
        self._window: deque[float] = deque(maxlen=INTERVAL_WINDOW)
        self.median = math.nan
        self.gap_after = math.inf  # [s]
        self._since = 0
        self._every = 1

    def note(self, interval: float) -> None:
        """Add an interval that is not a gap [s]."""
        window = self._window
        window.append(interval)
        self._since += 1
        if self._since >= self._every:
            n = len(window)
            if n >= MIN_INTERVALS:
                self.median = statistics.median(window)
                self.gap_after = GAP_INTERVALS * self.median
            self._since = 0
            self._every = INTERVAL_WINDOW // 2 if n == INTERVAL_WINDOW else 1
