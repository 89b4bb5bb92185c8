"""Whether one held reading is an outlier: the local line through the readings around it, and
the test against it.

An outlier (an encoder glitch) lies more than ``OUTLIER_HYSTERESES``·h from the line through
the last two accepted readings and more than that plus ``CURVATURE_ALLOWANCE`` times the local
mean second difference from the local motion (the least-squares line through the last four
accepted readings, at its own time), and the next readings do not follow it (one of the next
two is back within half that distance of the line): a run of up to two such readings is
rejected, a jump that the readings keep is motion. At the start of the data and after a gap
the line is drawn backwards through the next two readings (when a third agrees with it). With
h < ``EXACT_HYSTERESIS`` the readings count as exact (h is then the motion's own misfit, no
noise) and none is rejected.

Points are (time [s], angle [rad]); ``left`` are the last accepted readings of the reading's
segment (at most ``LINE_POINTS``), ``right`` the readings after it in the same segment."""

from __future__ import annotations

import math

from servo_backlash.core.halfcycles.samples.noise import second_difference

__all__ = ['CURVATURE_ALLOWANCE', 'EXACT_HYSTERESIS', 'fast_limit', 'LINE_POINTS',
           'OUTLIER_HYSTERESES', 'passes']

Point = tuple[float, float]

LINE_POINTS = 4  # accepted readings the local line is fitted through
OUTLIER_HYSTERESES = 1.5
CURVATURE_ALLOWANCE = 1.0
EXACT_HYSTERESIS = 1e-5  # rad: below this (finer than a 2^19-count encoder) readings are exact


def fast_limit(h: float) -> float:
    """The distance [rad] from the line through the last two accepted readings within which a
    reading passes at once (inf for exact readings)."""
    return math.inf if h < EXACT_HYSTERESIS else OUTLIER_HYSTERESES * h


def passes(time: float, angle: float, left: list[Point], right: list[Point],
           h: float) -> bool:
    """True to accept the reading at ``time``, ``angle`` with hysteresis ``h`` [rad]."""
    if h < EXACT_HYSTERESIS:
        return True
    if len(left) >= 2:
        line = _line(left)
        curvature = _curvature(left)
    elif len(right) >= 3:
        line = _line(right[:2])
        curvature = _curvature(right[:3])
        if abs(right[2][1] - _at(line, right[2][0])) > _limit(h, curvature):
            return True  # the readings after it do not agree among themselves
        return abs(angle - _at(line, time)) <= _limit(h, curvature)
    else:
        return True
    deviation = angle - _at(line, time)
    if abs(deviation) <= _limit(h, curvature):
        return True
    if not right:
        return False  # nothing after it follows it
    # rejected only if one of the next two readings is back near the line
    return not any(abs(x - _at(line, t)) < 0.5 * abs(deviation) for t, x in right[:2])


def _limit(h: float, curvature: float) -> float:
    return OUTLIER_HYSTERESES * h + CURVATURE_ALLOWANCE * abs(curvature)


def _line(points: list[Point]) -> tuple[float, float, float]:
    """Least-squares line through (time, angle) points: (mean time, mean angle, slope)."""
    n = len(points)
    tm = xm = 0.0
    for t, x in points:
        tm += t
        xm += x
    tm /= n
    xm /= n
    stt = stx = 0.0
    for t, x in points:
        stt += (t - tm) * (t - tm)
        stx += (t - tm) * (x - xm)
    return tm, xm, 0.0 if stt <= 0.0 else stx / stt


def _at(line: tuple[float, float, float], time: float) -> float:
    tm, xm, slope = line
    return xm + slope * (time - tm)


def _curvature(points: list[Point]) -> float:
    """The mean second difference of successive readings, scaled to their mean interval [rad]
    (0 with fewer than three)."""
    total = 0.0
    count = 0
    for (t0, x0), (t1, x1), (t2, x2) in zip(points, points[1:], points[2:], strict=False):
        if t1 > t0 and t2 > t1:
            total += second_difference(t0, x0, t1, x1, t2, x2)
            count += 1
    return total / count if count else 0.0
