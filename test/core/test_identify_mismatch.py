"""identify on servos that are not the model (``identify_mismatch.py``: compliance, breakaway
above C, a loop delay): the generator's rigid limit is the exact plant; the fit reports how
well it explains a record, against the noise the record shows, and warns when it does not."""

from __future__ import annotations

import math
from typing import Any

from identify_mismatch import Mismatch, mismatch_run
import numpy as np
import pytest

from servo_backlash.core.identify.identification import identify, IdentifyOptions
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

TRUTH = PlantParams(10.0, 0.5, 1.0, 0.05)
STEPS = [(0.5, 1.0), (3.0, 0.4)]


@pytest.mark.parametrize(('params', 'steps'), [
    (PlantParams(4.0, 1.0, 2.5, 1.0), [(0.5, 4.0)]),
    (TRUTH, STEPS),
    (PlantParams(10.0, 1.0, 0.0, 1.0), [(0.5, 4.0), (4.0, -1.0)]),
])
def test_the_rigid_limit_is_the_exact_plant(params: PlantParams,
                                            steps: list[tuple[float, float]]) -> None:
    times = np.arange(6000) / 1000.0
    exact = simulate_at(params, [t for t, _ in steps], [v for _, v in steps], times)
    motor, load = mismatch_run(params, Mismatch(), steps, times)
    assert np.max(np.abs(motor - exact.motor_angle)) < 1e-8
    assert np.max(np.abs(load - exact.load_angle)) < 1e-8


def test_a_stiffer_spring_a_smaller_breakaway_and_delay_approach_the_exact_plant() -> None:
    times = np.arange(2500) / 1000.0
    exact = simulate_at(TRUTH, [0.5], [1.0], times)
    gaps = []
    for mismatch in (Mismatch(300.0, 1.2, 1e-3), Mismatch(3000.0, 1.02, 1e-4)):
        motor, load = mismatch_run(TRUTH, mismatch, [(0.5, 1.0)], times)
        gaps.append(max(np.max(np.abs(motor - exact.motor_angle)),
                        np.max(np.abs(load - exact.load_angle))))
    assert gaps[1] < 0.2 * gaps[0]
    assert gaps[0] > 1e-3  # the mismatch of the bench is visible beside a 12-bit count


def _mismatched(mismatch: Mismatch, seed: int = 1) -> tuple[Any, Any, Any]:
    times = np.arange(6000) / 1000.0
    motor, load = mismatch_run(TRUTH, mismatch, STEPS, times,
                               encoder=Encoder(TWELVE_BIT, 3e-4, seed))
    return times, motor, load


def _fit(times: Any, motor: Any, load: Any) -> Any:
    return identify(times, motor, load, [t for t, _ in STEPS], [v for _, v in STEPS],
                    options=IdentifyOptions(fit_time_shift=False))


def _fit_percent(measured: Any, fitted: Any) -> float:
    return 100.0 * (1.0 - math.sqrt(float(np.sum((measured - fitted) ** 2)) / float(
        np.sum((measured - np.mean(measured)) ** 2))))


def test_a_record_the_model_explains_gets_no_misfit_warning() -> None:
    times, motor, load = _mismatched(Mismatch())  # the rigid limit: the model's own servo
    result = _fit(times, motor, load)
    assert not any('does not explain' in line for line in result.warnings), result.warnings
    assert result.noise_level == pytest.approx(3e-4, rel=0.3)  # from the readings
    floor = math.sqrt(3e-4 ** 2 + TWELVE_BIT ** 2 / 12.0)
    fitted = result.simulate(times)
    for fit, measured, model in zip(result.fits, (motor, load), fitted, strict=True):
        assert fit.noise_floor == pytest.approx(floor, rel=0.2)
        assert fit.residual_rms < 1.5 * floor
        assert fit.fit_percent == pytest.approx(_fit_percent(measured, model), abs=1e-6)
        assert fit.fit_percent > 99.0
    doc = result.as_dict()
    assert set(doc['fit']) == {'motor', 'load'}
    assert doc['fit']['load']['fit_percent'] == result.fits[1].fit_percent


def test_a_record_the_model_cannot_explain_gets_the_warning_naming_where() -> None:
    times, motor, load = _mismatched(Mismatch(50.0, 1.2, 1e-3))
    result = _fit(times, motor, load)
    lines = [line for line in result.warnings if 'does not explain' in line]
    assert len(lines) == 1, result.warnings
    # σ from the record, not from the residuals: still the sensor's
    assert result.noise_level == pytest.approx(3e-4, rel=0.5)
    worst = max(result.fits, key=lambda fit: fit.ratio)
    assert worst.ratio > 3.0 and worst.angle in lines[0]
    # where the misfit lies: the phases beyond 3 noise floors, the largest first
    above = sorted((item for item in result.misfit if item.ratio > 3.0),
                   key=lambda item: -item.ratio)
    assert above
    named = sorted((phase for phase in ('contacts', 'reversals', 'rests', 'motion')
                    if phase in lines[0]), key=lines[0].index)
    assert named == [item.phase for item in above]
