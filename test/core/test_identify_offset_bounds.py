"""identify() and the drive offset θ_d, and parameters fitted to their bound (C = 0, α = 0).

Records as in test_identify: ``simulate_at`` at 1 kHz stamps jittered by ±0.2 ms, read through
the project's encoder model (12 bit, σ = 0.3 mrad); judged against the parameters that made
them, with the accuracy targets of test_identify (K, T_m, α to 1e-3, C to 2e-3 of max(C, α)).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from stamp_jitter import jittered

from servo_backlash.core.identify.identification import (
    IdentificationResult,
    identify,
    IdentifyOptions,
)
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

STEPS = ((0.5, 4.0), (6.0, -1.0))
NAMES = ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
         'backlash_half_width')


def record(params: PlantParams, steps: tuple[tuple[float, float], ...], duration: float,
           seed: int) -> tuple[Any, Any, Any]:
    rng = np.random.default_rng(seed)
    count = int(duration * 1000.0)
    times = np.sort(np.clip(jittered(rng, count), 0.0, None))
    run = simulate_at(params, [t for t, _ in steps], [v for _, v in steps], times,
                      encoder=Encoder(TWELVE_BIT, 3e-4, seed))
    return times, run.motor_angle, run.load_angle


def fit(truth: PlantParams, observe: str, seed: int, **options: Any) -> IdentificationResult:
    times, motor, load = record(truth, STEPS, 10.0, seed=seed)
    return identify(times, motor if observe != 'load' else None,
                    load if observe != 'motor' else None,
                    [t for t, _ in STEPS], [v for _, v in STEPS],
                    options=IdentifyOptions(fit_time_shift=False, **options))


def relative_errors(result: IdentificationResult, truth: PlantParams) -> dict[str, float]:
    size = max(truth.coulomb_friction, truth.backlash_half_width)
    return {name: abs(result.estimate(name).value - getattr(truth, name)) / (
        size if name in ('coulomb_friction', 'backlash_half_width') else getattr(truth, name))
        for name in NAMES}


def assert_within_targets(result: IdentificationResult, truth: PlantParams) -> None:
    error = relative_errors(result, truth)
    assert error['velocity_constant'] < 1e-3
    assert error['motor_time_constant'] < 1e-3
    assert error['backlash_half_width'] < 1e-3
    assert error['coulomb_friction'] < 2e-3


def test_a_drive_offset_is_identified() -> None:
    # K*θ_d = 0.8 < C: the motor rests at the start, as identify needs.
    truth = PlantParams(4.0, 1.0, 1.0, 1.0, input_offset=0.2)
    result = fit(truth, 'both', seed=3)
    assert_within_targets(result, truth)
    offset = result.estimate('input_offset')
    assert not offset.fixed
    assert offset.spread is not None and offset.spread < 1e-3
    assert abs(offset.value - 0.2) <= 1.5 * offset.spread
    assert result.params.input_offset == offset.value
    assert result.as_dict()['parameters']['input_offset']['value'] == offset.value


def test_fixing_the_offset_at_zero_is_the_paper_model_fit() -> None:
    truth = PlantParams(4.0, 1.0, 1.0, 1.0)
    result = fit(truth, 'both', seed=3, fixed={'input_offset': 0.0})
    assert result.estimate('input_offset').fixed
    assert result.params.input_offset == 0.0
    assert_within_targets(result, truth)


def test_an_offset_left_out_of_the_model_biases_the_fit() -> None:
    # The same offset record fitted with θ_d held at 0 misses C (the model lacks the drive).
    truth = PlantParams(4.0, 1.0, 1.0, 1.0, input_offset=0.2)
    result = fit(truth, 'both', seed=3, fixed={'input_offset': 0.0})
    assert relative_errors(result, truth)['coulomb_friction'] > 1e-2


def assert_at_bound(result: IdentificationResult, name: str) -> None:
    item = result.estimate(name)
    assert item.at_bound and item.value == 0.0
    assert getattr(result.params, name) == 0.0
    assert result.as_dict()['parameters'][name]['at_bound'] is True
    assert not any(name in line for line in result.warnings), result.warnings


def test_backlash_fitted_to_zero_is_at_the_bound() -> None:
    # The motor encoder alone: with α free and unbounded in the linearisation, C and α would
    # trade (+1.000) and C's spread be of its own size. With α held at 0, C is known well.
    truth = PlantParams(4.0, 1.0, 0.25, 0.0)
    result = fit(truth, 'motor', seed=6)
    assert_at_bound(result, 'backlash_half_width')
    friction = result.estimate('coulomb_friction')
    assert friction.spread is not None and friction.spread < 1e-3
    assert abs(friction.value - 0.25) <= 1.5 * friction.spread
    assert not any('not identifiable' in line or 'correlated' in line
                   for line in result.warnings), result.warnings
    for name in ('velocity_constant', 'motor_time_constant'):
        assert relative_errors(result, truth)[name] < 1e-3


# Records (noise seeds) on which the fit of C ends at 0 (on others it ends a little above,
# e.g. 6e-5 with a spread of 1.2e-4, and is reported as such).
@pytest.mark.parametrize(('observe', 'seed'), [('both', 3), ('motor', 5)])
def test_friction_fitted_to_zero_is_at_the_bound(observe: str, seed: int) -> None:
    truth = PlantParams(4.0, 1.0, 0.0, 0.5)
    result = fit(truth, observe, seed=seed)
    assert_at_bound(result, 'coulomb_friction')
    assert_within_targets(result, truth)
    for name in ('velocity_constant', 'motor_time_constant', 'backlash_half_width'):
        item = result.estimate(name)
        assert item.spread is not None
        assert abs(item.value - getattr(truth, name)) <= 1.5 * item.spread
