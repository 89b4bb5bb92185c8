"""Throttled warnings that cost nothing while throttled.

rclpy's ``logger.warning(..., throttle_duration_sec=...)`` inspects the caller's frame on every
call, throttled or not, so a burst of bad commands logged that way would stall the node.
``Throttled`` checks the clock first and says how many messages it held back (the two costs:
docs/performance.md, the plant command intake).
"""

from __future__ import annotations

import time
from typing import Any

__all__ = ['Throttled']


class Throttled:
    """At most one warning per ``period_s`` [s of wall time] through ``logger``."""

    def __init__(self, logger: Any, period_s: float = 1.0) -> None:
        self._logger = logger
        self._period = period_s
        self._next = 0.0
        self._held = 0

    def warning(self, text: str) -> None:
        now = time.monotonic()
        if now < self._next:
            self._held += 1
            return
        if self._held:
            text = f'{text} (and {self._held} more like it in the last {self._period:g} s)'
        self._held = 0
        self._next = now + self._period
        self._logger.warning(text)
