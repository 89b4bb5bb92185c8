from __future__ import annotations

import math
import re
from typing import Any

from hypothesis import given, HealthCheck, settings
import numpy as np
import pytest
from stamp_jitter import jittered
from strategies import params_strategy, schedule_strategy

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import EventKind, MotorMode, Plant, PlantState
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import ENGINES, simulate, simulate_at, step_response


def _contact_or_separation_between(events: tuple, t0: float, t1: float) -> bool:
    return any(t0 <= e.time <= t1 and e.kind in (
        EventKind.CONTACT, EventKind.SEPARATION, EventKind.RESET) for e in events)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(params=params_strategy, schedule=schedule_strategy)
def test_invariants_hold_for_random_runs(
        params: PlantParams, schedule: list[tuple[float, float]]) -> None:
    times, values = zip(*schedule, strict=True)
    result = simulate(params, times, values, duration=12.0, rate=50.0)
    alpha = params.backlash_half_width
    columns = (result.motor_angle, result.motor_velocity, result.load_angle, result.input_angle)
    assert all(np.all(np.isfinite(c)) for c in columns)
    scale = 1.0 + np.abs(result.motor_angle)
    gap = np.abs(result.motor_angle - result.load_angle)
    assert np.all(gap <= alpha + 1e-12 * scale)
    # The load moves only in contact: inside the gap at two samples with no contact or
    # separation between them, it has not moved at all.
    inside = gap < alpha - 1e-9 * scale
    for k in np.flatnonzero(inside[:-1] & inside[1:]):
        if not _contact_or_separation_between(result.events, result.t[k], result.t[k + 1]):
            assert result.load_angle[k] == result.load_angle[k + 1]
    # A stuck motor has |K*θe| <= C, and stays exactly still until the next event.
    for event in result.events:
        if event.kind is EventKind.STICK:
            drive = params.velocity_constant * event.state.error
            assert abs(drive) <= params.coulomb_friction * (1 + 1e-12) + 1e-12
    final = result.final
    if final.motor_mode is MotorMode.STUCK:
        assert abs(params.velocity_constant * final.error) <= (
            params.coulomb_friction * (1 + 1e-12) + 1e-12)
    # Cutting independence: the same run advanced in 997 uneven steps.
    plant = Plant(params)
    index = 0
    for t in np.sort(np.random.default_rng(1).uniform(0.0, 12.0, 997)).tolist() + [12.0]:
        while index < len(schedule) and schedule[index][0] <= t:
            plant.advance(schedule[index][0])
            plant.set_input(schedule[index][1])
            index += 1
        plant.advance(t)
    cut = plant.state
    for name in ('motor_angle', 'motor_velocity', 'load_angle'):
        a, b = getattr(final, name), getattr(cut, name)
        assert abs(a - b) <= 1e-12 * (1.0 + abs(a))


@pytest.mark.parametrize('engine', ENGINES)
@pytest.mark.parametrize(('gain', 'friction'), [(4.0, 0.0), (4.0, 2.5), (2.0, 4.0), (10.0, 1.0)])
def test_samples_equal_the_plant_state_at_those_times(
        gain: float, friction: float, engine: str) -> None:
    params = PlantParams(gain, 1.0, friction, 1.0)
    result = step_response(params, 10.0, 20.0, 100.0, engine=engine)
    plant = Plant(params)
    plant.set_input(10.0)
    for k in range(0, result.t.size, 7):
        state = plant.advance(float(result.t[k]))
        assert abs(state.motor_angle - result.motor_angle[k]) <= 1e-12 * 20
        assert abs(state.motor_velocity - result.motor_velocity[k]) <= 1e-12 * 20
        assert abs(state.load_angle - result.load_angle[k]) <= 1e-12 * 20
        assert state.input_angle == result.input_angle[k]


@pytest.mark.parametrize('engine', ENGINES)
def test_sample_grid_and_final_state(engine: str) -> None:
    result = step_response(PlantParams(4.0, 1.0, 2.5, 1.0), 10.0, 40.0, 1000.0, engine=engine)
    assert result.t.size == 40_001
    assert result.t[0] == 0.0 and result.t[-1] == 40.0
    assert result.final.time == 40.0
    assert result.final.motor_mode is MotorMode.STUCK
    assert result.motor_angle[-1] == result.final.motor_angle
    assert [e.kind for e in result.extrema][-1] is EventKind.STICK


@pytest.mark.parametrize('engine', ENGINES)
def test_schedule_with_several_steps(engine: str) -> None:
    result = simulate(PlantParams(4.0, 1.0, 1.0, 0.5), [0.0, 5.0, 5.0, 9.0],
                      [3.0, -2.0, 1.0, 0.0], 12.0, 10.0, engine=engine)
    changes = [e for e in result.events if e.kind is EventKind.INPUT_CHANGE]
    assert [(e.time, e.state.input_angle) for e in changes] == [
        (0.0, 3.0), (5.0, -2.0), (5.0, 1.0), (9.0, 0.0)]
    assert result.input_angle[result.t < 5.0].tolist() == [3.0] * 50
    assert set(result.input_angle[(result.t >= 5.0) & (result.t < 9.0)]) == {1.0}


@pytest.mark.parametrize(('kwargs', 'match'), [
    ({'duration': -1.0}, 'duration must be >= 0'),
    ({'duration': math.nan}, 'duration must be finite'),
    ({'rate': 0.0}, 'rate must be > 0'),
    ({'input_times': [1.0, 0.5], 'input_values': [1.0, 2.0]}, 'input times must not decrease'),
    ({'input_times': [0.0], 'input_values': [math.inf]}, 'input value must be finite'),
    ({'input_times': [0.0, 1.0], 'input_values': [1.0]}, '2 times but 1 values'),
    ({'input_times': [-1.0], 'input_values': [1.0]}, 'before the start'),
    ({'engine': 'numba'}, "engine must be one of .'python', 'compiled'., got 'numba'"),
])
@pytest.mark.parametrize('engine', ENGINES)
def test_bad_simulation_requests(kwargs: dict[str, Any], match: str, engine: str) -> None:
    call: dict[str, Any] = {'input_times': [0.0], 'input_values': [1.0], 'duration': 1.0,
                            'rate': 10.0, 'engine': engine}
    call.update(kwargs)
    with pytest.raises(ValueError, match=match):
        simulate(PlantParams(), **call)


@pytest.mark.parametrize('engine', ENGINES)
def test_the_event_budget_is_exact(engine: str) -> None:
    """A sustained oscillation (K = 10, C = 0): a budget of exactly its event count runs, one
    fewer stops with the time reached; both engines count alike."""
    params = PlantParams(10.0, 1.0, 0.0, 1.0)
    count = len(step_response(params, 10.0, 40.0, 10.0, engine=engine).events)
    assert count > 50
    whole = step_response(params, 10.0, 40.0, 10.0, engine=engine, max_events=count)
    assert len(whole.events) == count
    last = whole.events[-1].time
    expected = (f'more than {count - 1} events by t = {last:.6g} s (contact oscillates at up '
                'to sqrt(K/T_m) = 3.16 rad/s): shorten the duration or raise max_events')
    with pytest.raises(RuntimeError, match=f'^{re.escape(expected)}$'):
        step_response(params, 10.0, 40.0, 10.0, engine=engine, max_events=count - 1)


@pytest.mark.parametrize('max_events', [0, -1, 2.5, '10'])
def test_a_bad_event_budget_is_refused(max_events: Any) -> None:
    with pytest.raises(ValueError, match='max_events must be an integer >= 1'):
        simulate(PlantParams(), [0.0], [1.0], 1.0, 10.0, max_events=max_events)


@pytest.mark.parametrize(('duration', 'rate', 'samples', 'gib'), [
    (1e12, 1e3, '1e+15', '3.73e+07'),  # refused before allocating: over 2**48 samples
    (1e300, 1e300, 'inf', 'inf'),  # (no int of that)
    # Under that limit: 5.6 PB, beyond the 128 TiB of a 47-bit address space, so numpy's
    # allocation fails whatever the kernel's overcommit policy.
    (1.4e11, 1e3, '1.4e+14', '5.22e+06'),
])
@pytest.mark.parametrize('engine', ENGINES)
def test_a_grid_too_large_for_memory_is_a_clear_error(
        duration: float, rate: float, samples: str, gib: str, engine: str) -> None:
    # 40 bytes a sample: 5 float64 columns.
    expected = f'{samples} samples ({gib} GiB for the five columns) do not fit in memory: '
    with pytest.raises(MemoryError, match=f'^{re.escape(expected)}lower the duration'):
        simulate(PlantParams(), [0.0], [1.0], duration, rate, engine=engine)


@pytest.mark.parametrize('engine', ENGINES)
def test_initial_state_with_velocity(engine: str) -> None:
    start = PlantState(motor_angle=0.0, motor_velocity=3.0, load_angle=-1.0)
    result = simulate(PlantParams(4.0, 1.0, 0.0, 1.0), [], [], 5.0, 10.0, start, engine=engine)
    assert result.motor_velocity[0] == 3.0
    assert result.events == () or result.events[0].kind is not EventKind.BREAKAWAY


# --- simulate_at: exact samples at given instants; the encoder option ---------------------

_AT_PARAMS = PlantParams(velocity_constant=4.0, motor_time_constant=1.0,
                         coulomb_friction=2.5, backlash_half_width=1.0)


def _jittered(rate: float, duration: float, seed: int) -> np.ndarray:
    times = jittered(np.random.default_rng(seed), int(duration * rate) + 1, rate)
    times[0] = 0.0
    return np.sort(times)


@pytest.mark.parametrize('schedule', [([0.0], [10.0]), ([0.0, 3.2, 7.1], [10.0, -4.0, 2.5])])
def test_simulate_at_samples_each_instant_exactly(
        schedule: tuple[list[float], list[float]]) -> None:
    times = _jittered(1000.0, 12.0, seed=3)
    result = simulate_at(_AT_PARAMS, *schedule, times)
    assert np.array_equal(result.t, times)
    # Judge: a Plant advanced to each sample time in turn, its state there.
    plant = Plant(_AT_PARAMS)
    index = 0
    steps = list(zip(*schedule, strict=True))
    for k in range(0, times.size, 97):
        while index < len(steps) and steps[index][0] <= times[k]:
            plant.advance(steps[index][0])
            plant.set_input(steps[index][1])
            index += 1
        state = plant.advance(float(times[k]))
        scale = 1.0 + abs(state.motor_angle)
        assert abs(result.motor_angle[k] - state.motor_angle) <= 1e-12 * scale
        assert abs(result.load_angle[k] - state.load_angle) <= 1e-12 * scale
        assert abs(result.motor_velocity[k] - state.motor_velocity) <= 1e-12 * scale
        assert result.input_angle[k] == state.input_angle
    # The same run on a grid gives the same events, to the bit.
    grid = simulate(_AT_PARAMS, *schedule, duration=float(times[-1]), rate=1000.0)
    assert [(e.kind, e.time) for e in grid.events] == [(e.kind, e.time) for e in result.events]


@pytest.mark.parametrize(('times', 'match'), [
    ([0.0, 2.0, 1.0], 'must not decrease'),
    ([0.0, math.nan], 'finite'),
    ([-1.0, 0.0], 'before the start'),
])
def test_simulate_at_refuses_bad_times(times: list[float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        simulate_at(_AT_PARAMS, [0.0], [1.0], times)


def test_encoder_readings_are_counts_near_the_exact_angle_and_events_stay_exact() -> None:
    exact = step_response(_AT_PARAMS, 10.0, duration=8.0, rate=1000.0)
    encoder = Encoder(resolution=TWELVE_BIT, noise=3e-4, seed=11)
    measured = step_response(_AT_PARAMS, 10.0, duration=8.0, rate=1000.0, encoder=encoder)
    assert measured.events == exact.events
    assert np.array_equal(measured.motor_velocity, exact.motor_velocity)
    for column in ('motor_angle', 'load_angle'):
        reading, truth = getattr(measured, column), getattr(exact, column)
        counts = reading / TWELVE_BIT
        assert np.max(np.abs(counts - np.round(counts))) <= 1e-9  # whole counts
        error = reading - truth
        # noise (σ = 0.3 mrad) then rounding (|e| <= q/2 = 0.77 mrad): never beyond 6σ + q/2
        assert np.max(np.abs(error)) <= 6 * 3e-4 + TWELVE_BIT / 2
    noisy = step_response(_AT_PARAMS, 10.0, duration=8.0, rate=1000.0,
                          encoder=Encoder(noise=3e-4, seed=11))
    error = np.concatenate([noisy.motor_angle - exact.motor_angle,
                            noisy.load_angle - exact.load_angle])
    assert np.std(error) == pytest.approx(3e-4, rel=0.05)  # 16 002 draws: ±1.1 % is 2σ
    assert abs(np.mean(error)) <= 3 * 3e-4 / math.sqrt(error.size)
    counted = step_response(_AT_PARAMS, 10.0, duration=8.0, rate=1000.0,
                            encoder=Encoder(resolution=TWELVE_BIT))
    assert np.max(np.abs(counted.motor_angle - exact.motor_angle)) <= TWELVE_BIT / 2 * (1 + 1e-9)
    again = step_response(_AT_PARAMS, 10.0, duration=8.0, rate=1000.0, encoder=encoder)
    assert np.array_equal(again.motor_angle, measured.motor_angle)
    other = step_response(_AT_PARAMS, 10.0, duration=8.0, rate=1000.0,
                          encoder=Encoder(TWELVE_BIT, 3e-4, seed=12))
    assert not np.array_equal(other.motor_angle, measured.motor_angle)


@pytest.mark.parametrize(('field', 'value', 'match'), [
    ('resolution', -1e-3, 'resolution must be finite and >= 0'),
    ('noise', math.inf, 'noise must be finite and >= 0'),
    ('noise', 'x', 'noise must be a number'),
    ('seed', -1, 'seed must be an integer >= 0'),
    ('seed', 1.5, 'seed must be an integer >= 0'),
])
def test_encoder_refuses_bad_settings(field: str, value: Any, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Encoder(**{field: value})
