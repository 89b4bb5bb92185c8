"""Gap and outlier screening of position readings (``core/halfcycles/samples/guard.py``, issue 14).

The judge is what the test itself did to the readings: the glitches it added (their indexes),
the readings it removed (the gaps' ends), the motion it drew (rising, turning or resting across
a gap)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
from stamp_jitter import jittered

from servo_backlash.core.halfcycles.halfcycle import Restart
from servo_backlash.core.halfcycles.samples.guard import Gap, Passed, SampleGuard
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

RATE = 1000.0
JITTER = 2e-4
SIGMA = 3e-4
FloatArray = npt.NDArray[np.float64]


def stamps(duration: float, seed: int, rate: float = RATE) -> FloatArray:
    rng = np.random.default_rng(100 + seed)
    count = int(duration * rate)
    times = jittered(rng, count, rate, JITTER)
    times[0] = 0.0
    return np.sort(times)


def plant(gain: float, ratio: float, alpha: float, seed: int,
          duration: float = 12.0) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Times and the encoder's motor and load readings of a step of 10α from rest."""
    times = stamps(duration, seed)
    run = simulate_at(PlantParams(gain, 1.0, ratio * alpha, alpha), [0.0], [10.0 * alpha],
                      times, encoder=Encoder(TWELVE_BIT, SIGMA, seed))
    return times, run.motor_angle, run.load_angle


def screen(times: FloatArray, angles: FloatArray,
           guard: SampleGuard[int] | None = None) -> tuple[list[Passed[int] | Gap | Restart],
                                                           SampleGuard[int]]:
    guard = SampleGuard() if guard is None else guard
    out: list[Passed[int] | Gap | Restart] = []
    for k in range(times.size):
        out += guard.feed(float(times[k]), float(angles[k]), k)
    return out + guard.flush(), guard


def passed(items: list[Passed[int] | Gap | Restart]) -> list[int]:
    return [item.payload for item in items if isinstance(item, Passed)]


CASES = [(gain, ratio, alpha) for gain in (2.0, 10.0) for ratio in (0.0, 2.5)
         for alpha in (1.0, 0.05)]


@pytest.mark.parametrize('signal', ['motor', 'load'])
@pytest.mark.parametrize(('gain', 'ratio', 'alpha'), CASES)
def test_clean_readings_all_pass_in_order(gain: float, ratio: float, alpha: float,
                                          signal: str) -> None:
    times, motor, load = plant(gain, ratio, alpha, 1)
    items, guard = screen(times, motor if signal == 'motor' else load)
    assert passed(items) == list(range(times.size))
    assert (guard.rejected, guard.gaps, guard.dropped) == (0, 0, 0)


@pytest.mark.parametrize('counts', [10, 20, -40, 400])
@pytest.mark.parametrize('signal', ['motor', 'load'])
@pytest.mark.parametrize(('gain', 'ratio', 'alpha'), CASES)
def test_glitches_are_rejected_and_only_they(gain: float, ratio: float, alpha: float,
                                            signal: str, counts: int) -> None:
    times, motor, load = plant(gain, ratio, alpha, 2)
    angles = (motor if signal == 'motor' else load).copy()
    rng = np.random.default_rng(counts + 1000)
    glitches = rng.choice(np.arange(2, times.size), 8, replace=False)
    angles[glitches] += rng.choice([-1.0, 1.0], glitches.size) * counts * TWELVE_BIT
    items, guard = screen(times, angles)
    assert sorted(set(range(times.size)) - set(passed(items))) == sorted(glitches.tolist())
    assert guard.rejected == glitches.size and guard.gaps == 0


@pytest.mark.parametrize('first', [500, 3000, 7000])
def test_two_glitches_in_a_row_are_both_rejected(first: int) -> None:
    times, motor, _ = plant(4.0, 2.5, 1.0, 3)
    motor = motor.copy()
    motor[first:first + 2] += 40 * TWELVE_BIT
    items, guard = screen(times, motor)
    assert sorted(set(range(times.size)) - set(passed(items))) == [first, first + 1]
    assert guard.rejected == 2


@pytest.mark.parametrize('counts', [40, -400])
def test_a_jump_the_readings_keep_is_motion(counts: int) -> None:
    times = stamps(2.0, 4)
    angles = Encoder(TWELVE_BIT, SIGMA, 4).reader().read(
        np.where(times > 1.0, counts * TWELVE_BIT, 0.0) + 0.3 * times, np.zeros(times.size))[0]
    items, guard = screen(times, angles)
    assert passed(items) == list(range(times.size)) and guard.rejected == 0


@pytest.mark.parametrize('rate', [100.0, 1000.0])
def test_exact_readings_are_never_rejected(rate: float) -> None:
    times = stamps(8.0, 5, rate)
    run = simulate_at(PlantParams(10.0, 1.0, 0.0, 1.0), [0.0], [10.0], times)
    for angles in (run.motor_angle, run.load_angle):
        items, guard = screen(times, angles)
        assert passed(items) == list(range(times.size)) and guard.rejected == 0
        assert guard.noise is not None and guard.hysteresis < 1e-5


def peak(times: FloatArray, seed: int) -> FloatArray:
    """Readings of 2·sin(πt/4) (rising until 2 s, falling after), from the encoder."""
    return Encoder(TWELVE_BIT, SIGMA, seed).reader().read(
        2.0 * np.sin(np.pi * times / 4.0), np.zeros(times.size))[0]


def rest(times: FloatArray, seed: int) -> FloatArray:
    """Readings of a signal rising to 1 rad at 1 s, resting there."""
    exact = np.where(times < 1.0, 1.0 - (1.0 - times) ** 2, 1.0)
    return Encoder(TWELVE_BIT, SIGMA, seed).reader().read(exact, np.zeros(times.size))[0]


def ramp(times: FloatArray, seed: int) -> FloatArray:
    """Readings of a signal rising at 1 rad/s to 1 rad at 1 s, resting there."""
    return Encoder(TWELVE_BIT, SIGMA, seed).reader().read(
        np.minimum(times, 1.0), np.zeros(times.size))[0]


# (signal, gap start [s], gap length [s]): rising through it, a turn inside it, near a slow
# turn, resting across it, the rest reached inside it
GAPS = [('peak', 1.0, 0.05), ('peak', 1.0, 0.4), ('peak', 1.6, 0.9), ('peak', 1.98, 0.04),
        ('rest', 2.0, 0.4), ('ramp', 0.997, 0.25)]


@pytest.mark.parametrize('seed', [0, 1, 2])
@pytest.mark.parametrize(('shape', 'start', 'length'), GAPS)
def test_a_gap_comes_between_the_readings_around_it(shape: str, start: float, length: float,
                                                   seed: int) -> None:
    times = stamps(4.0, seed)
    angles = {'peak': peak, 'rest': rest, 'ramp': ramp}[shape](times, seed)
    keep = (times < start) | (times >= start + length)
    items, guard = screen(times[keep], angles[keep])
    kept = times[keep]
    before, after = int(np.flatnonzero(kept < start)[-1]), int(np.flatnonzero(kept >= start)[0])
    position = next(i for i, item in enumerate(items) if isinstance(item, Gap))
    assert [item for item in items if isinstance(item, Gap)] == [
        Gap(float(kept[before]), float(kept[after]))]
    assert items[position - 1] == Passed(float(kept[before]), float(angles[keep][before]), before)
    following = items[position + 1]
    assert isinstance(following, Passed) and following.payload == after
    assert guard.gaps == 1 and guard.longest_gap == kept[after] - kept[before]
    assert guard.rejected == 0 and passed(items) == list(range(keep.sum()))
    assert guard.median_interval == pytest.approx(1.0 / RATE, rel=0.1)


def test_an_interval_under_five_medians_is_no_gap() -> None:
    times = stamps(3.0, 6)
    keep = np.ones(times.size, dtype=bool)
    keep[1000:1003] = False  # 4 ms without a reading at 1 kHz
    items, guard = screen(times[keep], peak(times, 6)[keep])
    assert guard.gaps == 0 and not any(isinstance(item, Gap) for item in items)


def test_a_glitch_after_a_gap_is_rejected() -> None:
    times = stamps(4.0, 7)
    angles = peak(times, 7)
    keep = (times < 1.0) | (times >= 1.2)
    first_after = int(np.flatnonzero(times[keep] >= 1.2)[0])  # its index among those kept
    angles[np.flatnonzero(keep)[first_after]] += 40 * TWELVE_BIT
    items, guard = screen(times[keep], angles[keep])
    assert guard.rejected == 1 and first_after not in passed(items)
    assert sum(isinstance(item, Gap) for item in items) == 1


def test_markers_keep_their_place() -> None:
    times = stamps(1.0, 8)
    angles = peak(times, 8)
    guard: SampleGuard[int] = SampleGuard()
    out: list[Passed[int] | Gap | Restart] = []
    for k in range(times.size):
        if k in (10, 600):
            out += guard.mark(float(k))
        out += guard.feed(float(times[k]), float(angles[k]), k)
    out += guard.flush()
    order = [item.input_angle if isinstance(item, Restart) else item.payload
             for item in out if not isinstance(item, Gap)]
    assert order == [*range(10), 10.0, *range(10, 600), 600.0, *range(600, times.size)]


@pytest.mark.parametrize(('time', 'angle'), [(math.nan, 0.0), (0.5, math.inf), (0.2, 0.0),
                                             (0.3, math.nan)])
def test_readings_not_finite_or_out_of_order_are_dropped(time: float, angle: float) -> None:
    times = stamps(1.0, 9)
    angles = peak(times, 9)
    guard: SampleGuard[int] = SampleGuard()
    out: list[Passed[int] | Gap | Restart] = []
    for k in range(times.size):
        out += guard.feed(float(times[k]), float(angles[k]), k)
        if k == 400:
            out += guard.feed(time, angle, -1)
    out += guard.flush()
    assert passed(out) == list(range(times.size)) and guard.dropped == 1


@pytest.mark.parametrize('level', [1e-4, 1e-3])
def test_a_given_noise_level_sets_the_hysteresis(level: float) -> None:
    times = stamps(1.0, 10)
    _, guard = screen(times, peak(times, 10), SampleGuard(level))
    assert guard.noise is not None and guard.noise.sigma == level
    assert guard.noise.quantum == pytest.approx(TWELVE_BIT, rel=1e-9)
