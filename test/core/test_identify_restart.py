"""identify's other starts (``identify/restart.py``): a record whose data-derived start misleads
the fit (one swing and a stop that holds, C/α = 20) fits at least as well as its true
parameters do; the grid keeps what is fixed; a fit that explains its record is not
restarted."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from identify_mismatch import Mismatch, mismatch_run
import numpy as np
from stamp_jitter import jittered

from servo_backlash.core.identify.identification import identify, IdentifyOptions
from servo_backlash.core.identify.problem import Data, Problem
from servo_backlash.core.identify.restart import grid, response_time, restart
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

TRUTH = PlantParams(2.0, 1.0, 1.0, 0.05)


def _record() -> tuple[Any, Any, Any]:
    """The record of bench_identify --mismatch (λ = 1000 1/s, no delay, breakaway C, seed
    0): 8 s at 1 kHz, stamps jittered by ±0.2 ms, both encoders 12 bit, σ = 0.3 mrad."""
    rng = np.random.default_rng(2000)
    times = np.sort(np.clip(jittered(rng, 8000), 0.0, None))
    motor, load = mismatch_run(TRUTH, Mismatch(1000.0, 1.0, 0.0), [(0.5, 1.0)], times,
                               encoder=Encoder(TWELVE_BIT, 3e-4, 0))
    return times, motor, load


def _rms(times: Any, motor: Any, load: Any, model: tuple[Any, Any]) -> float:
    return float(np.sqrt(np.mean(np.concatenate([model[0] - motor, model[1] - load]) ** 2)))


def test_a_record_whose_start_misleads_fits_at_least_as_well_as_the_truth() -> None:
    times, motor, load = _record()
    result = identify(times, motor, load, [0.5], [1.0],
                      options=IdentifyOptions(fit_time_shift=False, replicas=32))
    exact = simulate_at(TRUTH, [0.5], [1.0], times)
    truth = _rms(times, motor, load, (exact.motor_angle, exact.load_angle))
    assert _rms(times, motor, load, result.simulate(times)) <= truth
    assert abs(result.params.velocity_constant - 2.0) < 0.1
    assert abs(result.params.motor_time_constant - 1.0) < 0.1


def _data() -> Data:
    times = np.arange(3000) / 1000.0
    run = simulate_at(PlantParams(10.0, 0.5, 0.5, 0.05), [0.5], [1.0], times)
    return Data(times, run.motor_angle, run.load_angle, np.array([0.5]), np.array([1.0]), 0.0)


def test_the_grid_spans_the_response_time_and_keeps_what_is_fixed() -> None:
    data = _data()
    scale = response_time(data, 0.5)
    assert 0.05 < scale < 1.0
    values = {'velocity_constant': 3.0, 'motor_time_constant': 0.2, 'coulomb_friction': 0.0,
              'backlash_half_width': 0.05, 'input_offset': 0.0, 'time_shift': 0.0,
              'initial_angle': 0.0, 'initial_offset': 0.0}
    starts = grid(values, data, 0.5, {})
    gains = sorted({s['velocity_constant'] for s in starts})
    assert gains[0] < 1.0 / scale < gains[-1]
    assert all(s['backlash_half_width'] == 0.05 for s in starts)
    held = grid(values, data, 0.5, {'velocity_constant': 3.0, 'coulomb_friction': 0.0})
    assert {s['velocity_constant'] for s in held} == {3.0}
    assert {s['coulomb_friction'] for s in held} == {0.0}
    assert len({s['motor_time_constant'] for s in held}) == len(held) > 1


def test_a_fit_that_explains_its_record_is_not_restarted() -> None:
    data = _data()
    problem = Problem(data, ('velocity_constant',), {}, {})
    noise = np.full(2 * data.times.size, 1e-4)
    fit = SimpleNamespace(fun=noise, cost=0.5 * float(np.sum(noise ** 2)))
    assert restart(problem, fit, [], (np.array([-5.0]), np.array([5.0])), [1e-4, 1e-4], 0.5,
                   1000) is None
    assert problem.evaluations == 0
