"""``core.identify.validation.validate``: the exact simulation of a model on a record's input."""

from __future__ import annotations

import numpy as np
import pytest

from servo_backlash.core.identify.validation import fit_percent, validate, ValidationError
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import PlantState
from servo_backlash.core.model.simulate import simulate_at

PARAMS = PlantParams(4.0, 1.0, 1.0, 1.0)
TIMES = np.linspace(0.0, 6.0, 3001)
INPUTS = ([0.4, 3.0], [3.0, -1.0])


def test_the_true_model_reproduces_an_exact_record_from_its_rest_place() -> None:
    """A servo at rest at θo = 2 with the motor at the far side of the gap (θm = θo + α):
    the true model, with that place fitted from the rest, reproduces the record to rounding
    when both angles are observed. With one angle the place in the gap is fitted from the
    motion alone, where it matters little near contact (a place 2e-4 α off moves the angles
    by about 1e-6 rad): to 1e-5 rad."""
    start = PlantState(0.0, 3.0, 0.0, 2.0, 2.0)
    run = simulate_at(PARAMS, *INPUTS, TIMES, initial=start)
    for motor, load, tolerance in ((run.motor_angle, run.load_angle, 1e-9),
                                   (run.motor_angle, None, 1e-5),
                                   (None, run.load_angle, 1e-5)):
        result = validate(PARAMS, TIMES, motor, load, *INPUTS, initial_input=2.0)
        assert len(result.scores) == (motor is not None) + (load is not None)
        for score in result.scores:
            assert score.rms < tolerance, score
            assert score.fit_percent is not None and score.fit_percent > 99.99
        assert result.initial.load_angle == pytest.approx(2.0, abs=1e-3)
        assert result.initial.motor_angle == pytest.approx(3.0, abs=1e-3)
        assert result.initial.input_angle == 2.0


def test_the_time_shift_applies_to_the_schedule() -> None:
    """A schedule logged 30 ms before the plant applied it: with δ = 30 ms the model is exact,
    without it, it is not."""
    run = simulate_at(PARAMS, [t + 0.03 for t in INPUTS[0]], INPUTS[1], TIMES)
    late = validate(PARAMS, TIMES, run.motor_angle, run.load_angle, *INPUTS)
    shifted = validate(PARAMS, TIMES, run.motor_angle, run.load_angle, *INPUTS,
                       time_shift=0.03)
    assert max(score.rms for score in shifted.scores) < 1e-9
    assert min(score.rms for score in late.scores) > 1e-3


def test_fit_percent() -> None:
    y = np.array([0.0, 1.0, 2.0, 3.0])
    assert fit_percent(y, y) == 100.0
    assert fit_percent(y, np.full(4, 1.5)) == 0.0
    assert fit_percent(np.ones(3), np.zeros(3)) is None


@pytest.mark.parametrize(('motor', 'load', 'message'), [
    (None, None, 'no angle to compare'),
    (np.zeros(3), None, '3001 sample times but 3 motor angles'),
])
def test_bad_input_is_one_line(motor: np.ndarray | None, load: np.ndarray | None,
                               message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        validate(PARAMS, TIMES, motor, load, *INPUTS)
