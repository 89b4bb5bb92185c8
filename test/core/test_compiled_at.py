"""compiled_at.angles_at: simulate_at's angles by the compiled kernel, on trajectory inputs."""

from __future__ import annotations

import numpy as np
import pytest
from stamp_jitter import jittered

from servo_backlash.core.model.compiled_at import angles_at
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import PlantState
from servo_backlash.core.model.simulate import simulate_at


def _trajectory(seconds: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Jittered 1 kHz stamps; a smooth out-and-back command held for each 1 ms tick."""
    rng = np.random.default_rng(5)
    count = int(seconds * 1000.0)
    times = np.sort(np.clip(jittered(rng, count), 0.0, None))
    ticks = np.arange(100, count) / 1000.0
    values = 0.8 * np.sin(2.0 * np.pi * 0.4 * (ticks - 0.1)) ** 2 * np.sign(
        np.sin(2.0 * np.pi * 0.2 * (ticks - 0.1)))
    return times, ticks, values


@pytest.mark.parametrize('params', [
    PlantParams(2.0, 0.25, 0.0, 0.05), PlantParams(10.0, 0.4, 0.125, 0.05),
    PlantParams(150.0, 4.0 / 150.0, 0.05, 0.0), PlantParams(4.0, 1.0, 2.0, 0.3),
    PlantParams(10.0, 0.1, 0.05, 0.05, 0.02)])
def test_angles_equal_simulate_at_on_a_trajectory(params: PlantParams) -> None:
    times, ticks, values = _trajectory(4.0)
    initial = PlantState(0.0, 0.5 * params.backlash_half_width, 0.0, 0.0, 0.0)
    exact = simulate_at(params, ticks.tolist(), values.tolist(), times, initial=initial)
    motor, load = angles_at(params, ticks, values, times, initial=initial)
    assert len(exact.events) > ticks.size
    for mine, theirs in ((motor, exact.motor_angle), (load, exact.load_angle)):
        assert np.max(np.abs(mine - theirs)) <= 1e-12 * max(1.0, np.max(np.abs(theirs)))
    # A window shorter than the schedule stops at its last sample.
    motor, load = angles_at(params, ticks, values, times[:1500], initial=initial)
    assert np.max(np.abs(motor - exact.motor_angle[:1500])) <= 1e-12


def test_refusals_and_the_event_budget() -> None:
    params = PlantParams(10.0, 0.1, 0.05, 0.05)
    times, ticks, values = _trajectory(1.0)
    with pytest.raises(ValueError, match='must not decrease'):
        angles_at(params, ticks[::-1], values, times)
    with pytest.raises(ValueError, match='finite'):
        angles_at(params, ticks, np.full(ticks.size, np.nan), times)
    with pytest.raises(ValueError, match='before the start'):
        angles_at(params, ticks, values, times, initial=PlantState(time=0.5))
    with pytest.raises(RuntimeError, match='more than 100 events'):
        angles_at(params, ticks, values, times, max_events=100)


def test_a_broken_numba_leaves_the_plain_python_engine(monkeypatch: pytest.MonkeyPatch) -> None:
    from servo_backlash.core.model import compiled_at, kernel

    def broken() -> None:
        raise RuntimeError('numba fails to import')

    compiled_at.available.cache_clear()
    monkeypatch.setattr(kernel, 'compiled_simulation', broken)
    try:
        assert not compiled_at.available()
    finally:
        compiled_at.available.cache_clear()
