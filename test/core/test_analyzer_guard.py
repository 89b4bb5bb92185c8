"""The sample path of ``HalfCycleAnalyzer`` on readings with encoder glitches and gaps
(``core/halfcycles/samples/guard.py`` in front of the turning detector, issue 14 review items 1-3).

Recordings from our sensor model (12-bit, σ = 0.3 mrad, 1 kHz, ±0.2 ms jitter); the judge is
the exact event log of the same run (``half_cycles_from_events``) and what the test did to the
readings (the glitches it added, the readings it removed)."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import numpy.typing as npt
import pytest
from stamp_jitter import jittered

from servo_backlash.core.halfcycles.analyzer import HalfCycleAnalyzer, RESOLVED_READINGS
from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events, HalfCycle
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

RATE = 1000.0
JITTER = 2e-4
SIGMA = 3e-4
FloatArray = npt.NDArray[np.float64]
# α -> (t_start [s], Δ, T/2 [s]): the targets for the motor
TARGET = {1.0: (2e-3, 5e-4, 2e-3), 0.05: (10e-3, 5e-3, 10e-3)}


class Run:
    """A step of 10α from rest, read by the noisy encoder at jittered stamps."""

    def __init__(self, gain: float, ratio: float, alpha: float, seed: int,
                 duration: float = 10.0) -> None:
        self.params = PlantParams(gain, 1.0, ratio * alpha, alpha)
        rng = np.random.default_rng(500 + seed)
        count = int(duration * RATE)
        times = jittered(rng, count, RATE, JITTER)
        times[0] = 0.0
        self.time = np.sort(times)
        run = simulate_at(self.params, [0.0], [10.0 * alpha], self.time,
                          encoder=Encoder(TWELVE_BIT, SIGMA, seed))
        self.motor = run.motor_angle.copy()
        self.load = run.load_angle.copy()
        self.truth = half_cycles_from_events(run.events, alpha)
        self.alpha = alpha

    def analyze(self, keep: npt.NDArray[np.bool_] | None = None,
                observe: str = 'motor') -> tuple[list[HalfCycle], HalfCycleAnalyzer]:
        analyzer = HalfCycleAnalyzer(self.params, 10.0 * self.alpha, observe=observe)
        motor = self.motor if observe == 'motor' else np.full(self.time.size, math.nan)
        found = []
        for k in (range(self.time.size) if keep is None else np.flatnonzero(keep)):
            item = analyzer.on_sample(float(self.time[k]), float(motor[k]), float(self.load[k]))
            if item is not None:
                found.append(item.measured)
        return found + [item.measured for item in analyzer.flush()], analyzer


def in_order(found: list[HalfCycle]) -> bool:
    return all(c.t_end > c.t_start for c in found) and all(
        b.t_start >= a.t_start for a, b in zip(found, found[1:], strict=False))


def matches(found: HalfCycle, truth: list[HalfCycle], alpha: float) -> bool:
    """The found half cycle is one of the true ones, within the issue's targets."""
    t_start, decrement, half_period = TARGET[alpha]
    return any(abs(c.t_start - found.t_start) <= t_start
               and abs(c.half_period - found.half_period) <= half_period
               and abs(c.decrement - found.decrement) <= decrement and c.final == found.final
               for c in truth)


def glitch(run: Run, indexes: list[int], counts: list[int]) -> None:
    for index, size in zip(indexes, counts, strict=True):
        run.motor[index] += size * TWELVE_BIT


# the reviewer's cases: one glitch of 40 counts, five of them (K = 4, C/α = 2.5, α = 1)
@pytest.mark.parametrize(('glitches', 'seed'), [(1, 1), (5, 2), (5, 3), (20, 4)])
def test_glitches_make_no_half_cycle_and_spoil_none(glitches: int, seed: int) -> None:
    run = Run(4.0, 2.5, 1.0, seed)
    rng = np.random.default_rng(seed)
    indexes = sorted(rng.choice(np.arange(1, run.time.size - 1), glitches, replace=False))
    glitch(run, indexes, list(rng.choice([-40, 40], glitches)))
    found, analyzer = run.analyze()
    assert len(found) == len(run.truth) == 2 and in_order(found)
    assert all(matches(c, run.truth, 1.0) for c in found)
    assert analyzer.rejected_samples == glitches and analyzer.gaps == 0


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.integers(300, 5990), st.integers(10, 400), st.booleans(),
                          st.integers(1, 2)), min_size=1, max_size=12))
def test_random_glitches_never_put_turns_out_of_order(
        pattern: list[tuple[int, int, bool, int]]) -> None:
    run = Run(10.0, 2.5, 1.0, 7, duration=6.0)
    taken: set[int] = set()
    indexes, counts = [], []
    for index, size, negative, length in pattern:
        span = set(range(index - 4, index + length + 4))
        if span & taken:
            continue  # runs of glitches 4 readings apart at least: each one a glitch
        taken |= span
        for j in range(length):
            indexes.append(index + j)
            counts.append(-size if negative else size)
    glitch(run, indexes, counts)
    found, analyzer = run.analyze()
    assert in_order(found)
    assert len(found) == len(run.truth) and all(matches(c, run.truth, 1.0) for c in found)
    assert analyzer.rejected_samples == len(indexes)


def periodic(run: Run, start: float, every: float, length: float) -> npt.NDArray[np.bool_]:
    keep = np.ones(run.time.size, dtype=bool)
    for begin in np.arange(start, run.time[-1], every):
        keep &= ~((run.time >= begin) & (run.time < begin + length))
    return keep


# (K, C/α, α, seed, first gap [s], every [s], length [s]): the reviewer's three patterns and
# the long gaps of a busy machine
GAPS = [(4.0, 2.5, 1.0, 1, 0.5, 0.15, 0.08), (4.0, 2.5, 1.0, 1, 0.5, 0.1, 0.02),
        (4.0, 2.5, 1.0, 1, 1.0, 0.5, 0.05), (10.0, 2.5, 1.0, 2, 0.3, 1.3, 0.4),
        (10.0, 0.0, 0.05, 3, 0.7, 0.9, 0.3), (2.0, 2.5, 0.05, 4, 0.2, 1.5, 0.76)]


@pytest.mark.parametrize('observe', ['motor', 'load'])
@pytest.mark.parametrize(('gain', 'ratio', 'alpha', 'seed', 'start', 'every', 'length'), GAPS)
def test_gaps_are_never_turns_or_stops(gain: float, ratio: float, alpha: float, seed: int,
                                       start: float, every: float, length: float,
                                       observe: str) -> None:
    run = Run(gain, ratio, alpha, seed)
    keep = periodic(run, start, every, length)
    found, analyzer = run.analyze(keep, observe)
    assert in_order(found)
    if observe == 'motor':
        assert all(matches(c, run.truth, alpha) for c in found), (found, run.truth)
    else:  # the load's targets are looser (test_sample_accuracy.LOAD_TARGET): the same ones
        assert all(any(abs(c.t_start - t.t_start) <= 0.1 * t.half_period
                       and c.final == t.final for t in run.truth) for c in found)
    # none ends or starts next to a gap
    kept = run.time[keep]
    reach = RESOLVED_READINGS / RATE
    starts = kept[1:][np.diff(kept) > 5.0 / RATE]
    ends = kept[:-1][np.diff(kept) > 5.0 / RATE]
    for c in found:
        for t in (c.t_start, c.t_end):
            assert not np.any((ends < t + reach) & (starts > t - reach))
    assert analyzer.gaps == starts.size and analyzer.longest_gap == pytest.approx(
        float(np.max(starts - ends)), abs=1e-12)


@pytest.mark.parametrize(('gain', 'ratio', 'alpha', 'seed'), [(4.0, 2.5, 1.0, 1),
                                                                (10.0, 2.5, 1.0, 2)])
def test_a_gap_in_a_monotone_stretch_keeps_the_half_cycle(gain: float, ratio: float,
                                                          alpha: float, seed: int) -> None:
    run = Run(gain, ratio, alpha, seed)
    first, second = run.truth[0], run.truth[1]
    middle = 0.5 * (first.t_end + second.t_end)  # between two turns, far from both
    keep = (run.time < middle - 0.1) | (run.time >= middle + 0.1)
    found, analyzer = run.analyze(keep)
    assert analyzer.gaps == 1 and len(found) == len(run.truth)
    assert all(matches(c, run.truth, alpha) for c in found)
