"""identify on records that are not the model's own: what a real servo's records bring (angles
stored as floats of no encoder's count, a rest that dithers, a likelihood that cannot start).
The records are ``simulate_at`` runs at 1 kHz stamps, changed as each test says."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from servo_backlash.core.identify import problem
from servo_backlash.core.identify.identification import identify, IdentifyOptions
from servo_backlash.core.identify.start import quantum_of
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import PlantState
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

TRUTH = PlantParams(4.0, 1.0, 1.0, 1.0)
STEP = 4.0


def _record(offset: float, duration: float = 6.0, seed: int = 3,
            encoder: bool = True) -> tuple[Any, Any, Any]:
    times = np.arange(int(duration * 1000.0)) / 1000.0
    run = simulate_at(TRUTH, [0.5], [offset + STEP], times,
                      initial=PlantState(0.0, offset, 0.0, offset, offset),
                      encoder=Encoder(TWELVE_BIT, 3e-4, seed) if encoder else None)
    return times, run.motor_angle, run.load_angle


def test_angles_stored_as_floats_are_not_taken_for_a_count_of_their_rounding() -> None:
    """Angles in [1, 2) rad with noise, two readings one float apart: every float64 there is
    a whole number of 2^-52, which is no encoder's count; the fit is plain least squares."""
    times, motor, load = _record(0.25, encoder=False)
    motor, load = motor / 4.0 + 1.0, load / 4.0 + 1.0  # within [1, 2) rad
    rng = np.random.default_rng(5)
    motor = motor + rng.normal(0.0, 3e-3, motor.size)
    load = load + rng.normal(0.0, 3e-3, load.size)
    motor[1] = np.nextafter(motor[0], 2.0)
    assert quantum_of(motor) == 0.0
    result = identify(times, motor, load, [0.5], [1.0 + (0.25 + STEP) / 4.0], 1.0625,
                      IdentifyOptions(fit_time_shift=False))
    assert result.quantum == 0.0
    assert result.params.velocity_constant == pytest.approx(4.0, rel=0.05)


def test_the_fit_goes_on_when_the_likelihood_residuals_are_not_finite(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The likelihood stage fed readings its count model calls impossible (non-finite
    deviance residuals at the start): the least-squares fit is kept, with a warning."""

    def impossible(self: Any, z: Any, count: int, tables: Any) -> Any:
        return np.full(count * 2, np.nan)

    monkeypatch.setattr(problem.Problem, 'likelihood_residuals', impossible)
    times, motor, load = _record(0.0)
    result = identify(times, motor, load, [0.5], [STEP], 0.0,
                      IdentifyOptions(fit_time_shift=False))
    assert result.params.velocity_constant == pytest.approx(4.0, rel=0.01)
    assert any('likelihood fit of the counts could not run' in w for w in result.warnings)
    assert all(item.spread is not None and np.isfinite(item.spread)
               for item in result.estimates)


@pytest.mark.parametrize('amplitude', [1e-6, 1e-4])
def test_a_rest_that_dithers_before_the_step_is_a_rest(amplitude: float) -> None:
    """A position-controlled axis holding still dithers (here a slow wobble of the given
    amplitude on both angles before the step, beside 1e-6 rad of white noise): the fit runs
    from rest at the median, with a warning when the wobble is above the record's noise."""
    times, motor, load = _record(0.0, encoder=False)
    rng = np.random.default_rng(8)
    before = times < 0.5
    wobble = amplitude * np.sin(2.0 * np.pi * 3.0 * times[before] + 0.4)
    motor = motor + rng.normal(0.0, 1e-6, motor.size)
    load = load + rng.normal(0.0, 1e-6, load.size)
    motor[before] += wobble
    load[before] += 0.7 * wobble
    result = identify(times, motor, load, [0.5], [STEP], 0.0,
                      IdentifyOptions(fit_time_shift=False))
    for name, true in (('velocity_constant', 4.0), ('motor_time_constant', 1.0),
                       ('coulomb_friction', 1.0), ('backlash_half_width', 1.0)):
        assert result.estimate(name).value == pytest.approx(true, rel=1e-3), name
    noted = [line for line in result.warnings if 'not still before the first input step' in line]
    assert len(noted) == (2 if amplitude > 1e-5 else 0), result.warnings
