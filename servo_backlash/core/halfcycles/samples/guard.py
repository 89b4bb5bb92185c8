"""Screening of position readings before the turning detector: gaps and outliers.

``SampleGuard`` is fed one reading (time, angle, payload) at a time and gives them back in
order, without the outliers and with each gap in between; the rules, and what they were
measured to do: docs/verification.md, "Outliers and gaps in the samples". A reading within
``OUTLIER_HYSTERESES``·h of the line through the last two accepted readings passes at once;
any other (and every reading while the noise is unknown, or after a gap) waits for the
``LOOKAHEAD`` readings after it to be judged, and the readings after it wait with it.

* h is that of the accepted readings' ``noise.NoiseEstimate``, or the one given by
  ``use_noise``; the first readings are held until it is known (``noise.warmed_up``), and
  screened first with the noise of ``noise.rough_noise``, which an outlier cannot spoil;
* a gap (over ``GAP_INTERVALS`` running median intervals) is let through as a ``Gap`` just
  before the first accepted reading after it (gaps with only rejected readings between them
  make one). What a gap means for the turns is the analyser's to decide.

Readings that are not finite, or not later than the one before, are dropped (``dropped``).
The outlier test and its constants are in ``outliers``, the gaps' median interval in ``gaps``;
this class holds the readings waiting for their verdict and the noise.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import cast, Generic, NamedTuple, TypeVar

from servo_backlash.core.halfcycles.halfcycle import Restart
from servo_backlash.core.halfcycles.samples.gaps import Gap, Intervals
from servo_backlash.core.halfcycles.samples.noise import (
    NoiseEstimate,
    NoiseRenewal,
    NoiseTracker,
    rough_noise,
    WARM_UP,
    warmed_up,
)
from servo_backlash.core.halfcycles.samples.outliers import fast_limit, LINE_POINTS, passes

__all__ = ['Gap', 'Item', 'Passed', 'SampleGuard']

P = TypeVar('P')

LOOKAHEAD = 3  # readings held after the one being screened


class Passed(NamedTuple, Generic[P]):
    """An accepted reading: time [s], angle [rad] and the payload it was fed with."""

    time: float
    angle: float
    payload: P


Item = Passed[P] | Gap | Restart


@dataclass(slots=True)
class _Held(Generic[P]):
    time: float
    angle: float
    payload: P
    segment: int
    verdict: bool | None = None  # True: accepted, False: rejected, None: not yet screened


class SampleGuard(Generic[P]):
    """Gap and outlier screening of one signal (see the module docstring).

    Args:
        noise_level: σ of the white noise [rad] (None: estimated from the data).

    Attributes:
        gaps: gaps found so far; ``longest_gap`` the longest [s] (0 if none).
        rejected: readings rejected as outliers; ``dropped``: not finite or out of order.
    """

    def __init__(self, noise_level: float | None = None) -> None:
        self.noise_level = noise_level
        self.gaps = 0
        self.longest_gap = 0.0
        self.rejected = 0
        self.dropped = 0
        self._warm = NoiseTracker()  # every reading until the first estimate
        self._renewal = NoiseRenewal(noise_level)
        self._tracker = self._renewal.tracker  # the accepted readings
        self._noise: NoiseEstimate | None = None
        self._fast_limit = 0.0  # accepted at once within this of the last two's line [rad]
        self._estimating = True  # the noise from the guard's own tracker (no use_noise yet)
        self._queue: deque[_Held[P] | Gap | Restart] = deque()  # readings not yet screened
        self._others = 0  # gaps and markers in the queue
        self._segment = 0
        self._last_time = -math.inf
        self._intervals = Intervals()
        self._left: deque[tuple[float, float]] = deque(maxlen=LINE_POINTS)  # last accepted
        self._left_segment = 0  # ... in this segment

    @property
    def noise(self) -> NoiseEstimate | None:
        """The noise in use (None while the first readings are held back)."""
        return self._noise

    @property
    def median_interval(self) -> float:
        """The running median interval between readings [s] (NaN until ``MIN_INTERVALS``)."""
        return self._intervals.median

    @property
    def hysteresis(self) -> float:
        """h [rad] (0 while unknown)."""
        return 0.0 if self._noise is None else self._noise.hysteresis

    def use_noise(self, estimate: NoiseEstimate) -> None:
        """Take the noise from elsewhere from now on (the turning detector's, made from the
        accepted readings): the guard's own estimate stops."""
        self._noise = estimate
        self._fast_limit = fast_limit(self.hysteresis)
        self._renewal.due_at = math.inf
        self._estimating = False

    def feed(self, time: float, angle: float, payload: P) -> list[Item[P]]:
        """Add a reading [s], [rad]; returns the items it lets through (readings, gaps,
        markers, in order)."""
        if self.take(time, angle):
            return [Passed(time, angle, payload)]
        return self.hold(time, angle, payload)

    def take(self, time: float, angle: float) -> bool:
        """The usual case, without a payload: True if the reading passes at once (nothing
        held, no gap, near the line through the last two accepted readings); else nothing is
        changed and the reading goes to ``hold``."""
        left = self._left
        if self._queue or len(left) < 2 or self._segment != self._left_segment or not (
                self._tracker.count < self._renewal.due_at and time > self._last_time):
            return False
        interval = time - self._last_time
        if not interval <= self._intervals.gap_after:
            return False  # a gap, or a time that is not finite
        if not self._near_line(time, angle):
            return False  # also an angle that is not finite
        self._intervals.note(interval)
        self._last_time = time
        self._keep(time, angle)
        return True

    def _near_line(self, time: float, angle: float) -> bool:
        """Within the fast limit of the line through the last two accepted readings."""
        (t0, x0), (t1, x1) = self._left[-2], self._left[-1]
        return abs(angle - x1 - (x1 - x0) * (time - t1) / (t1 - t0)) <= self._fast_limit

    def _keep(self, time: float, angle: float) -> None:
        """An accepted reading of the current line's segment."""
        if self._estimating:
            self._tracker.feed(time, angle)
        self._left.append((time, angle))

    def hold(self, time: float, angle: float, payload: P) -> list[Item[P]]:
        """A reading that ``take`` did not pass: screened with the readings after it;
        returns the items let through."""
        if not (math.isfinite(time) and math.isfinite(angle)) or time <= self._last_time:
            self.dropped += 1
            return []
        if self._last_time > -math.inf:
            interval = time - self._last_time
            if interval > self._intervals.gap_after:
                self._segment += 1
                self._queue.append(Gap(self._last_time, time))
                self._others += 1
                self.gaps += 1
                self.longest_gap = max(self.longest_gap, interval)
            else:
                self._intervals.note(interval)
        self._last_time = time
        queue = self._queue
        queue.append(_Held(time, angle, payload, self._segment))
        if not self._others and len(queue) == LOOKAHEAD + 1 and self._noise is not None and (
                self._tracker.count < self._renewal.due_at):
            # the usual case: readings only, one to screen; those after it that lie near the
            # line through the last two accepted pass too, so the queue empties
            held = queue.popleft()
            assert isinstance(held, _Held)
            out: list[Item[P]] = []
            if self._accept(held, cast(list[_Held[P]], list(queue))):
                out.append(Passed(held.time, held.angle, held.payload))
            left = self._left
            while queue and len(left) >= 2:
                held = cast(_Held[P], queue[0])
                if held.segment != self._left_segment or not self._near_line(
                        held.time, held.angle):
                    break
                queue.popleft()
                self._keep(held.time, held.angle)
                out.append(Passed(held.time, held.angle, held.payload))
            return out
        if self._noise is None:
            warm = self._warm
            warm.feed(time, angle)
            if not warmed_up(warm.count, warm.steps):
                return []
            self._first_noise()
        elif self._renewal.due():
            self._noise = self._renewal.renew()
            self._fast_limit = fast_limit(self.hysteresis)
        return self._drain(final=False)

    def mark(self, input_angle: float) -> list[Item[P]]:
        """A restart of the chain (an input change to θi [rad]) after the readings fed so far;
        returns what it lets through."""
        self._queue.append(Restart(input_angle))
        self._others += 1
        return self._drain(final=False) if self._noise is not None else []

    def flush(self) -> list[Item[P]]:
        """End of data: everything held (the last readings screened on one side only)."""
        if self._noise is None:
            self._first_noise()
        return self._drain(final=True)

    # -- internals ---------------------------------------------------------------------------

    def _first_noise(self) -> None:
        """The noise of the held readings without their outliers (which inflate σ and may
        hide the count): those found with ``rough_noise`` are left out of the estimate."""
        held = [(item.time, item.angle) for item in self._queue if isinstance(item, _Held)]
        probe: SampleGuard[None] = SampleGuard(self.noise_level)
        probe._noise = self._renewal.given(
            rough_noise([time for time, _ in held], [angle for _, angle in held]))
        probe._renewal.due_at = math.inf
        for time, angle in held:
            probe.feed(time, angle, None)
        probe.flush()
        self._noise = self._renewal.given(probe._tracker.estimate())
        self._fast_limit = fast_limit(self.hysteresis)
        self._renewal.due_at = WARM_UP

    def _drain(self, final: bool) -> list[Item[P]]:
        """Screen what can be screened, then let through everything up to the first reading
        not yet screened."""
        queue = self._queue
        readings = [i for i, item in enumerate(queue) if isinstance(item, _Held)]
        for position, i in enumerate(readings):
            held = queue[i]
            assert isinstance(held, _Held)
            if held.verdict is not None:
                continue
            after = [queue[j] for j in readings[position + 1:position + 1 + LOOKAHEAD]]
            right = [r for r in after if isinstance(r, _Held) and r.segment == held.segment]
            if len(right) < LOOKAHEAD and not final and len(after) < LOOKAHEAD:
                break  # wait for the readings after it
            held.verdict = self._accept(held, right)
        out: list[Item[P]] = []
        pending_gap: Gap | None = None
        while queue:
            item = queue[0]
            if isinstance(item, _Held):
                if item.verdict is None:
                    break
                queue.popleft()
                if not item.verdict:
                    continue
                if pending_gap is not None:
                    out.append(pending_gap)
                    pending_gap = None
                out.append(Passed(item.time, item.angle, item.payload))
            elif isinstance(item, Gap):
                queue.popleft()
                self._others -= 1
                # consecutive gaps (every reading between them rejected) make one
                pending_gap = item if pending_gap is None else Gap(pending_gap.start, item.end)
            else:
                queue.popleft()
                self._others -= 1
                out.append(item)
        if pending_gap is not None:
            queue.appendleft(pending_gap)  # let through with the first reading after it
            self._others += 1
        return out

    def _accept(self, held: _Held[P], right: list[_Held[P]]) -> bool:
        """Screen a reading and note the verdict."""
        left = list(self._left) if held.segment == self._left_segment else []
        if passes(held.time, held.angle, left, [(r.time, r.angle) for r in right],
                  self.hysteresis):
            if held.segment != self._left_segment:
                self._left.clear()
                self._left_segment = held.segment
            self._keep(held.time, held.angle)
            return True
        self.rejected += 1
        return False
