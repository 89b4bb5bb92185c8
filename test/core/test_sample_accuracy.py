"""Half cycles from noisy, quantised, jittered position samples against the exact events of the
same run (issue 14 §2).

Recordings from our sensor model: a 12-bit encoder (2π/4096 rad per count), white noise
σ = 0.3 mrad before the rounding, 1 kHz with ±0.2 ms uniform stamp jitter, positions only.
The judge is ``HalfCycleAnalyzer.on_event`` over the exact event log. bench/bench_samples.py
measures the same over 20 seeds."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from stamp_jitter import jittered

from servo_backlash.core.halfcycles.analyzer import HalfCycleAnalyzer
from servo_backlash.core.halfcycles.halfcycle import HalfCycle
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at, SimulationResult

RATE = 1000.0
JITTER = 2e-4
SIGMA = 3e-4
# C/α = 0 never rings out (K = 10) or shrinks below the noise (K = 2, 4: swings of a few counts
# after 20 s at α = 0.05): those runs are cut at 20 s, the others have stopped by 30 s.
DURATION = {(2.0, 0.0): 20.0, (4.0, 0.0): 20.0, (10.0, 0.0): 20.0}
# α -> (t_start [s], Δ, T/2 [s]): the targets for the motor
MOTOR_TARGET = {1.0: (2e-3, 5e-4, 2e-3), 0.05: (10e-3, 5e-3, 10e-3)}
# the load alone: its rest gives the motor's extremum; measured worst cases in docs/verification.md
LOAD_TARGET = {1.0: (10e-3, 5e-4, 15e-3), 0.05: (25e-3, 1e-2, 40e-3)}
GRID = [(gain, ratio, alpha) for alpha in (1.0, 0.05) for gain in (2.0, 4.0, 10.0)
        for ratio in (0.0, 2.5)]


def recording(gain: float, ratio: float, alpha: float, seed: int, rate: float = RATE,
              rest: float = 0.0, level: bool = False) -> SimulationResult:
    """A step of 10α from rest, sampled by the noisy encoder at jittered stamps (``rate`` [Hz]).

    ``rest`` [s] of rest come before the step, as the plant node publishes (its samples start
    before the first command): the step then falls at a drawn instant within one reading
    interval after it. ``level``: the rest level drawn within a count (the readings are those of
    an encoder whose zero is shifted by it), so a rest need not sit mid-count.
    """
    params = PlantParams(gain, 1.0, ratio * alpha, alpha)
    duration = DURATION.get((gain, ratio), 30.0) + rest
    count = int(duration * rate)
    rng = np.random.default_rng(10_000 + seed)
    times = jittered(rng, count, rate, JITTER)
    times[0] = 0.0
    times = np.sort(times)
    step_at = rest + rng.uniform(0.0, 1.0 / rate) if rest > 0.0 else 0.0
    shift = rng.uniform(0.0, TWELVE_BIT) if level else 0.0
    exact_run = simulate_at(params, [step_at], [10.0 * alpha], times)
    motor, load = Encoder(TWELVE_BIT, SIGMA, seed).reader().read(
        exact_run.motor_angle + shift, exact_run.load_angle + shift)
    return dataclasses.replace(exact_run, motor_angle=motor - shift, load_angle=load - shift)


def from_samples(result: SimulationResult, observe: str = 'motor') -> list[HalfCycle]:
    """The samples one at a time, each input change given before the first sample it shows at
    (as the analysis node gets it)."""
    params = result.params
    input_angle = float(result.input_angle[0])
    analyzer = HalfCycleAnalyzer(params, input_angle, observe=observe)
    motor = result.motor_angle if observe == 'motor' else np.full(result.t.size, math.nan)
    found = []
    for k in range(result.t.size):
        if result.input_angle[k] != input_angle:
            input_angle = float(result.input_angle[k])
            analyzer.set_input(input_angle)
        item = analyzer.on_sample(
            float(result.t[k]), float(motor[k]), float(result.load_angle[k]))
        if item is not None:
            found.append(item.measured)
    return found + [item.measured for item in analyzer.flush()]


def exact(result: SimulationResult) -> list[HalfCycle]:
    analyzer = HalfCycleAnalyzer(result.params)
    return [item.measured for item in map(analyzer.on_event, result.events) if item]


def worst(found: list[HalfCycle], truth: list[HalfCycle]) -> tuple[float, float, float]:
    assert len(found) == len(truth) >= 1
    assert [c.final for c in found] == [c.final for c in truth]
    pairs = list(zip(found, truth, strict=True))
    return (max(abs(a.t_start - b.t_start) for a, b in pairs),
            max(abs(a.decrement - b.decrement) for a, b in pairs),
            max(abs(a.half_period - b.half_period) for a, b in pairs))


@pytest.mark.parametrize('seed', [0, 1])
@pytest.mark.parametrize(('gain', 'ratio', 'alpha'), GRID)
def test_motor_samples_give_the_exact_half_cycles(
        gain: float, ratio: float, alpha: float, seed: int) -> None:
    result = recording(gain, ratio, alpha, seed)
    errors = worst(from_samples(result), exact(result))
    for error, target in zip(errors, MOTOR_TARGET[alpha], strict=True):
        assert error <= target


@pytest.mark.parametrize(('gain', 'ratio', 'alpha'), GRID)
def test_load_samples_give_the_motor_half_cycles(gain: float, ratio: float, alpha: float) -> None:
    result = recording(gain, ratio, alpha, 5)
    errors = worst(from_samples(result, 'load'), exact(result))
    for error, target in zip(errors, LOAD_TARGET[alpha], strict=True):
        assert error <= target


# as the plant node publishes: 500 Hz, a rest before the step (its samples start before the
# first command), the rest level anywhere within a count
NODE_LIKE = [(500.0, 0.5), (500.0, 3.0)]


@pytest.mark.parametrize(('rate', 'rest'), NODE_LIKE)
@pytest.mark.parametrize('observe', ['motor', 'load'])
@pytest.mark.parametrize(('gain', 'ratio', 'alpha'), GRID)
def test_a_rest_before_the_step_gives_exactly_the_half_cycles(
        gain: float, ratio: float, alpha: float, observe: str, rate: float,
        rest: float) -> None:
    result = recording(gain, ratio, alpha, 3, rate, rest, level=True)
    truth = exact(result)
    found = from_samples(result, observe)
    assert [c.final for c in found] == [c.final for c in truth] and truth, (found, truth)
    # each one the same half cycle (its start within a tenth of its half period; the accuracy
    # with the rest level anywhere within a count is measured by bench/bench_samples.py --level)
    assert all(abs(a.t_start - b.t_start) <= 0.1 * b.half_period
               for a, b in zip(found, truth, strict=True)), (found, truth)


# (K, C/α, α, observed, rate [Hz], rest [s], seed): runs whose load, resting 2-3 s in the gap
# with its level near a count's edge, had its turn put late in that rest (a late flicker of the
# count taken for its start, or the fit's t* sought over the whole rest)
FLICKER = [(2.0, 2.5, 0.05, 'load', 500.0, 3.0, 9), (2.0, 2.5, 0.05, 'load', 1000.0, 3.0, 0),
           (2.0, 2.5, 0.05, 'load', 1000.0, 3.0, 12), (10.0, 2.5, 1.0, 'load', 500.0, 3.0, 9)]


@pytest.mark.parametrize(('gain', 'ratio', 'alpha', 'observe', 'rate', 'rest', 'seed'), FLICKER)
def test_a_long_rest_of_the_load_starts_at_its_first_reading(
        gain: float, ratio: float, alpha: float, observe: str, rate: float, rest: float,
        seed: int) -> None:
    result = recording(gain, ratio, alpha, seed, rate, rest, level=True)
    t_start, _, _ = worst(from_samples(result, observe), exact(result))
    # Δ and T/2 depend on the stop's level within a count (docs/verification.md, 500 Hz table)
    assert t_start <= LOAD_TARGET[alpha][0]
