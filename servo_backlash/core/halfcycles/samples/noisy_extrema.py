"""Turning points and stops of a noisy, quantised position signal, online.

``TurningDetector`` is fed one reading (time, angle) at a time and reports each extremum and
each stop of the signal, a bounded time late; the rules and their accuracy:
docs/verification.md, "Half cycles from noisy samples". Where each rule lives:

* the hysteresis h: ``noise.NoiseEstimate`` (σ given or estimated, q from the data); the first
  readings are held back until then (``noise.warmed_up``), and the estimate is renewed as the
  data grows (``noise.NoiseRenewal``);
* a stop: ``STOP_FACTOR`` climb times within h of the running extreme (at least
  ``STOP_MIN_SAMPLES`` readings), and ``stop_test.turns_back`` false (if true, asked again
  after as long again: a slow reversal, with friction, lingers sqrt(a_L/a_R) times longer
  than it came);
* each one refined by ``peakfit.fit_peak`` over the readings within ``FIT_HYSTERESES``·h of it
  (and within 0.9 of the contact travel before it, α after it), the window and the fit in
  ``turn_fit``; a stop's level from its rest readings (``noise.rest_level``);
* ``frozen_after`` (the load): the onset of each rest is fitted, and a rest counts as a stop
  only after 1.5 gap-crossing times t2 (eq. 21, ``stop_test.gap_wait``).

A reversal waits for its right-hand readings until the signal has left the fit band, at most
``FIT_SECONDS``, or until the hysteresis turned it if that took longer; a stop is reported
when it is declared. ``flush`` settles what the end of the data allows. This class holds the
hysteresis state and the readings.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from servo_backlash.core.halfcycles.halfcycle import Restart
from servo_backlash.core.halfcycles.samples.noise import NoiseEstimate, NoiseRenewal, warmed_up
from servo_backlash.core.halfcycles.samples.peakfit import CONTACT, GAP, STUCK
from servo_backlash.core.halfcycles.samples.stop_test import (
    climb,
    gap_wait,
    STOP_FACTOR,
    STOP_MIN_SAMPLES,
    turns_back,
)
from servo_backlash.core.halfcycles.samples.turn_fit import (
    FIT_MIN_SAMPLES,
    FIT_SECONDS,
    fit_turn,
    left_limit,
    left_start,
    right_end,
    right_limit,
    Turn,
)
from servo_backlash.core.model.params import PlantParams

__all__ = ['FIT_SECONDS', 'Found', 'Turn', 'TurningDetector']

FIT_HYSTERESES = 24.0
_KEEP = 1 << 14


Found = list[Turn | Restart]


@dataclass
class _Pending:
    index: int  # absolute index of the running extreme
    angle: float
    sign: int
    previous_angle: float | None
    first: int  # absolute index of the turning point before it (or of the restart)


class TurningDetector:
    """Online turning points and stops of one signal (see the module docstring).

    Args:
        params: the model: T_m and K give the shapes of the fit, α where the gap ends.
        noise_level: σ of the white noise [rad] (None: estimated from the data); the count q is
            always found from the data.
        frozen_after: True for the load, which does not move after the motor turns.
        input_angle: θi [rad] (with params.input_offset it sets how long the load may rest
            in the gap).
        fit_hystereses: the fit band in hystereses h (``FIT_HYSTERESES``; narrower when the
            shapes are only approximate).
    """

    def __init__(self, params: PlantParams, noise_level: float | None = None,
                 frozen_after: bool = False, input_angle: float = 0.0,
                 fit_hystereses: float = FIT_HYSTERESES) -> None:
        self.params = params
        self.fit_hystereses = fit_hystereses
        self.input_angle = input_angle
        self.noise_level = noise_level
        self.frozen_after = frozen_after
        self._renewal = NoiseRenewal(noise_level)
        self._noise: NoiseEstimate | None = None
        self._held: list[tuple[float, float, float] | Restart] = []
        self._t: list[float] = []
        self._x: list[float] = []
        self._a: list[float] = []
        self._base = 0
        self._resume = -math.inf  # the first reading after the latest gap [s]
        self._restart_state()

    @property
    def moving(self) -> bool:
        """True while the signal moves (a direction is set: no stop since the last motion)."""
        return self._direction != 0

    @property
    def noise(self) -> NoiseEstimate | None:
        """The noise in use (None while the first readings are held back)."""
        return self._noise

    def _restart_state(self) -> None:
        self._direction = 0
        self._start = self._base + len(self._t)  # the last turning point, or the restart
        self._lo_i = self._hi_i = -1
        self._ext_i = -1
        self._ext_x = 0.0
        self._pending: _Pending | None = None
        self._previous_angle: float | None = None
        self._rest: tuple[int, int, float] | None = None  # (ext index, onset index, wait)
        self._gap = 0.0  # the longest rest of the load while the motor crosses the gap [s]
        self._recheck = -math.inf  # no stop test before this time [s]

    def restart(self, input_angle: float) -> Found:
        """Forget the motion (an input change to θi [rad]): returns the reversal waiting for
        its fit, then the ``Restart`` (both later, among the results of ``feed``, while the first
        readings are held back)."""
        if self._noise is None:
            self._held.append(Restart(input_angle))
            return []
        return self._restart(Restart(input_angle))

    def resume(self, time: float) -> None:
        """The readings resume at ``time`` [s] after a gap: a rest counts from then on (a gap
        is never taken for a stop; readings before ``time`` are judged as before)."""
        self._resume = max(self._resume, time)

    def _restart(self, mark: Restart) -> Found:
        found = self._finish_pending()
        self._restart_state()
        self.input_angle = mark.input_angle
        found.append(mark)
        return found

    def feed(self, time: float, angle: float, other: float = math.nan) -> Found:
        """Add a reading [s], [rad] and its companion value (returned with the turn nearest to
        it); returns the turning points it settles (usually none). A reading that is not
        finite, or not later than the one before, is ignored."""
        if not (math.isfinite(time) and math.isfinite(angle)) or (
                self._t and time <= self._t[-1] or self._held_after(time)):
            return []  # a missing, duplicate or out-of-order reading
        self._renewal.tracker.feed(time, angle)
        if self._noise is None:
            self._held.append((time, angle, other))
            # the restarts held count as readings held
            if not warmed_up(len(self._held), self._renewal.tracker.steps):
                return []
            return self._release()
        if self._renewal.due():
            self._update_noise()
        return self._step(time, angle, other)

    def _held_after(self, time: float) -> bool:
        for item in reversed(self._held):
            if not isinstance(item, Restart):
                return time <= item[0]
        return False

    def flush(self) -> Found:
        """End of data: the reversal waiting for its fit, and a stop if the signal rests."""
        found = self._release() if self._noise is None else []
        found += self._finish_pending()
        if self._direction != 0 and self._ext_i >= 0:
            k = self._base + len(self._t) - 1
            if self._resting(k, self._t[-1]):
                found.append(self._fit_stop(k))
                self._direction = 0
            elif self.frozen_after and self._resting(k, self._t[-1], gap=False):
                # the load rests, not yet for as long as the motor may take to cross the gap:
                # the motor turned there, whether it stays is not known
                left, centre, end = self._stop_window(k)
                found.append(self._fit(left, centre, end, (CONTACT, STUCK), self._direction,
                                       stop=False, angle=self._ext_x))
                self._direction = 0
        return found

    def _release(self) -> Found:
        self._update_noise()
        found: Found = []
        held, self._held = self._held, []
        for item in held:
            if isinstance(item, Restart):
                found += self._restart(item)
            else:
                found += self._step(*item)
        return found

    def _update_noise(self) -> None:
        self._noise = self._renewal.renew()
        self._h = self._noise.hysteresis

    # -- the state machine -------------------------------------------------------------------

    def _step(self, time: float, angle: float, other: float) -> Found:
        t, x = self._t, self._x
        t.append(time)
        x.append(angle)
        self._a.append(other)
        k = self._base + len(t) - 1
        found: Found = []
        pending = self._pending
        if pending is not None and self._pending_ready(pending, k, time, angle):
            found += self._finish_pending(before=k)
        h = self._h
        d = self._direction
        if d == 0:
            self._track_start(k, angle, h)
        elif (angle - self._ext_x) * d > 0.0:
            self._ext_i, self._ext_x = k, angle
        elif (self._ext_x - angle) * d > h:
            if self._pending is not None:
                found += self._finish_pending(before=k)
            if self.frozen_after:
                found.append(self._fit_frozen(self._ext_i, k, d))
            else:
                self._pending = _Pending(
                    self._ext_i, self._ext_x, d, self._previous_angle, self._start)
            self._previous_angle = self._ext_x
            self._start = self._ext_i
            self._direction = -d
            self._ext_i, self._ext_x = k, angle
            self._recheck = -math.inf
        elif self._resting(k, time) and self._still(k):
            if self._pending is not None:
                found += self._finish_pending(before=self._ext_i + 1)
            found.append(self._fit_stop(k))
            self._direction = 0
            self._start = self._ext_i
            self._lo_i = self._hi_i = -1
            self._previous_angle = None
        if len(t) > 2 * _KEEP:
            self._trim()
        return found

    def _track_start(self, k: int, angle: float, h: float) -> None:
        """No direction yet: the first excursion beyond h from the lowest or highest reading
        sets it (the start itself is no turning point)."""
        if self._lo_i < 0:
            self._lo_i = self._hi_i = k
            return
        x = self._x
        if angle < self._at(self._lo_i):
            self._lo_i = k
        if angle > self._at(self._hi_i):
            self._hi_i = k
        if angle - self._at(self._lo_i) > h:
            self._direction = 1
            self._ext_i = max(range(self._lo_i, k + 1), key=lambda i: x[i - self._base])
        elif self._at(self._hi_i) - angle > h:
            self._direction = -1
            self._ext_i = min(range(self._hi_i, k + 1), key=lambda i: x[i - self._base])
        else:
            return
        self._ext_x = self._at(self._ext_i)

    def _at(self, index: int) -> float:
        return self._x[index - self._base]

    def _resting(self, k: int, time: float, gap: bool = True) -> bool:
        """Whether the signal has stayed within h of its running extreme long enough to be
        tested for a stop: ``STOP_FACTOR`` times the time it took to climb from 2h to h below
        the extreme (from the last reading more than 2h below to the first within h, so never
        less than one reading interval), counted from that first reading within h, or from
        the first reading after a gap (``resume``) if later (and at least STOP_MIN_SAMPLES
        readings)."""
        if self._rest is None or self._rest[0] != self._ext_i:
            base = self._base
            onset, wait = climb(self._t, self._x, max(self._start - base, 0),
                                self._ext_i - base, self._ext_x, self._direction, self._h)
            self._rest = (self._ext_i, onset + base, wait)
            self._gap = gap_wait(self.params, self.input_angle, self._ext_x,
                                 self._direction) if self.frozen_after else 0.0
        _, onset, wait = self._rest
        if gap:
            wait += self._gap
        since = self._t[onset - self._base]
        if self._resume <= time:
            since = max(since, self._resume)  # no reading in a gap: the rest counts after it
        return (k - onset >= STOP_MIN_SAMPLES and time - since >= wait
                and time >= self._recheck)

    def _still(self, k: int) -> bool:
        """Whether the readings since the running extreme show no motion beyond the noise:
        a fit that lets the signal turn back (a_R free) must not beat the stop fit by more
        than 25 reading variances (the residual variance of that fit, at least σ² + q²/12);
        if it does, the question is put again after as long again.
        """
        if self._h == 0.0 or self.frozen_after:
            return True
        left, j, end = self._stop_window(k)
        latest = self._latest_onset()
        moving = self._fit(left, j, end, (CONTACT, self._after_piece()), self._direction,
                           stop=False, angle=self._ext_x, latest=latest)
        resting = self._fit(left, j, end, (CONTACT, STUCK), self._direction, stop=True,
                            angle=self._ext_x, latest=latest, debias=False)
        if turns_back(moving, resting, self.noise, end - left, self._direction):
            assert self._rest is not None
            self._recheck = 2.0 * self._t[-1] - self._t[self._rest[1] - self._base]
            return False
        return True

    def _after_piece(self) -> str:
        return GAP if self.params.backlash_half_width > 0.0 else CONTACT

    def _trim(self) -> None:
        """Drop readings no window needs any more (keeping _KEEP/2 before the oldest that
        may). At rest (no direction), the lowest and highest readings are looked for among the
        last _KEEP/2 once they are older than _KEEP, so a long rest keeps the lists bounded."""
        k = self._base + len(self._t) - 1
        if self._direction != 0:
            anchor = min(self._ext_i, self._start)
        elif self._lo_i < 0:
            anchor = k
        else:
            if k - min(self._lo_i, self._hi_i) > _KEEP:
                recent = range(k - _KEEP // 2, k + 1)
                self._lo_i = min(recent, key=self._at)
                self._hi_i = max(recent, key=self._at)
                self._start = max(self._start, min(self._lo_i, self._hi_i))
            anchor = min(self._lo_i, self._hi_i)
        keep_from = anchor - self._base
        if self._pending is not None:
            keep_from = min(keep_from, self._pending.index - self._base)
        keep_from = max(0, min(keep_from - _KEEP // 2, len(self._t) - _KEEP))
        if keep_from > 0:
            del self._t[:keep_from]
            del self._x[:keep_from]
            del self._a[:keep_from]
            self._base += keep_from

    # -- the fits ----------------------------------------------------------------------------

    def _band(self) -> float:
        return max(self.fit_hystereses * self._h, 0.0)

    def _pending_ready(self, pending: _Pending, k: int, time: float, angle: float) -> bool:
        if k - pending.index <= FIT_MIN_SAMPLES:
            return False
        return (abs(angle - pending.angle) > self._right_limit()
                or time - self._t[pending.index - self._base] > FIT_SECONDS)

    def _right_limit(self) -> float:
        return right_limit(self._band(), self.params.backlash_half_width)

    def _left_limit(self, angle: float, previous: float | None) -> float:
        return left_limit(self._band(), self._h, self.params.backlash_half_width, angle,
                          previous)

    def _left_start(self, index: int, angle: float, limit: float,
                    first_index: int | None = None) -> int:
        """List position where the fit window of an extreme at ``index`` begins: readings within
        ``limit`` of its angle, back to the turning point before (``first_index``, default the
        last one) and at most FIT_SECONDS."""
        first = max((self._start if first_index is None else first_index) - self._base, 0)
        return left_start(self._t, self._x, index - self._base, angle, limit, first)

    def _finish_pending(self, before: int | None = None) -> Found:
        pending = self._pending
        if pending is None:
            return []
        self._pending = None
        end = self._base + len(self._t) if before is None else before
        j = pending.index - self._base
        right = right_end(self._x, j, end - self._base, pending.angle, self._right_limit())
        left = self._left_start(
            pending.index, pending.angle,
            self._left_limit(pending.angle, pending.previous_angle), pending.first)
        pieces = (CONTACT, self._after_piece())
        return [self._fit(left, j, right, pieces, pending.sign, stop=False)]

    def _stop_window(self, k: int) -> tuple[int, int, int]:
        """List positions (left, centre, end) of the readings fitted for a stop at reading k:
        from the approach (``_left_start`` from the rest onset) to k."""
        assert self._rest is not None
        base = self._base
        onset = self._rest[1]
        left = self._left_start(
            onset, self._ext_x, self._left_limit(self._ext_x, self._previous_angle))
        return left, onset - base, k - base + 1

    def _fit_stop(self, k: int) -> Turn:
        """The signal rests since the rest onset: fit its onset."""
        left, centre, end = self._stop_window(k)
        return self._fit(left, centre, end, (CONTACT, STUCK), self._direction, stop=True,
                         angle=self._ext_x, latest=self._latest_onset())

    def _latest_onset(self) -> float:
        """The latest time a stop's onset is sought at [s]: three climb times (from 2h to h
        below the extreme) after the first reading within h."""
        assert self._rest is not None
        _, onset, wait = self._rest
        i = onset - self._base
        return self._t[min(i + FIT_MIN_SAMPLES, len(self._t) - 1)] + 3.0 * wait / STOP_FACTOR

    def _fit_frozen(self, index: int, k: int, sign: int) -> Turn:
        """The load: still from the rest onset (its first reading within h of the running
        extreme) until it left the band h. In a long rest the running extreme is a late
        reading (noise, a flicker of the count): the fit window reaches back from the onset."""
        x, base = self._x, self._base
        j = index - base
        right = j + 1
        while right < k - base and abs(x[right] - x[j]) <= self._h:
            right += 1
        right = max(j + 1, right - 2)
        onset = j
        first = max(self._start - base, 0)
        while onset > first and abs(x[onset - 1] - x[j]) <= self._h:
            onset -= 1
        i = onset
        while i > first and abs(x[i - 1] - x[j]) <= 2.0 * self._h:
            i -= 1
        # t* no later than three climb times (2h to h below) after the onset, as for a stop
        t = self._t
        latest = math.inf if i <= first else (
            t[min(onset + FIT_MIN_SAMPLES, right - 1)] + 3.0 * (t[onset] - t[i - 1]))
        left = self._left_start(
            onset + base, x[j], self._left_limit(x[j], self._previous_angle))
        return self._fit(left, onset, right, (CONTACT, STUCK), sign, stop=False, angle=x[j],
                         latest=latest)

    def _fit(self, left: int, centre: int, right: int, pieces: tuple[str, str], sign: int,
             stop: bool, angle: float | None = None, latest: float = math.inf,
             debias: bool = True) -> Turn:
        """``turn_fit.fit_turn`` over readings [left, right) (list positions)."""
        return fit_turn(self.params, self._h, self.noise, (self._t, self._x, self._a), left,
                        centre, right, pieces, sign, stop, angle, latest, debias)
