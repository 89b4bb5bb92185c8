"""Throttled: one warning per period, the held-back count in the next one."""

from __future__ import annotations

import pytest

from servo_backlash.nodes import throttle
from servo_backlash.nodes.throttle import Throttled


class Collect:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


def test_one_warning_per_period_with_the_count_held_back(
        monkeypatch: pytest.MonkeyPatch) -> None:
    now = [100.0]
    monkeypatch.setattr(throttle.time, 'monotonic', lambda: now[0])
    logger = Collect()
    warn = Throttled(logger, 1.0)
    for k in range(5):
        warn.warning(f'bad {k}')
    assert logger.lines == ['bad 0']
    now[0] += 0.999
    warn.warning('bad 5')
    assert len(logger.lines) == 1
    now[0] += 0.002
    warn.warning('bad 6')
    assert logger.lines == ['bad 0', 'bad 6 (and 5 more like it in the last 1 s)']
    now[0] += 5.0
    warn.warning('bad 7')
    assert logger.lines[-1] == 'bad 7'
