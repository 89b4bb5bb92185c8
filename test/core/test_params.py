from __future__ import annotations

import math

import pytest

from servo_backlash.core.model.params import LIMITS, PlantParams


@pytest.mark.parametrize(('name', 'value', 'match'), [
    ('velocity_constant', 0.0, r'velocity_constant \(K\) must be > 0, got 0\.0'),
    ('velocity_constant', -1.0, r'velocity_constant \(K\) must be > 0'),
    ('motor_time_constant', 0.0, r'motor_time_constant \(T_m\) must be > 0'),
    ('coulomb_friction', -0.1, r'coulomb_friction \(C\) must be >= 0, got -0\.1'),
    ('backlash_half_width', -1e-9, r'backlash_half_width \(alpha\) must be >= 0'),
    ('velocity_constant', math.nan, r'velocity_constant must be finite, got nan'),
    ('coulomb_friction', math.inf, r'coulomb_friction must be finite, got inf'),
    ('backlash_half_width', -math.inf, r'backlash_half_width must be finite'),
    ('motor_time_constant', 'abc', r"motor_time_constant must be a real number, got 'abc'"),
    ('velocity_constant', 1e20, r'velocity_constant \(K\) must be in \[1e-06, 1e\+06\], '
     r'got 1e\+20'),
    ('velocity_constant', 1e-7, r'velocity_constant \(K\) must be in \[1e-06, 1e\+06\]'),
    ('motor_time_constant', 1e-300, r'motor_time_constant \(T_m\) must be in \[1e-06'),
    ('coulomb_friction', 1e308, r'coulomb_friction \(C\) must be in \[0, 1e\+06\]'),
    ('backlash_half_width', 2e6, r'backlash_half_width \(alpha\) must be in \[0, 1e\+06\]'),
])
def test_invalid_parameter_is_named(name: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PlantParams(**{name: value})  # type: ignore[arg-type]


def test_the_limits_themselves_are_valid() -> None:
    low = PlantParams(**{name: bounds[0] for name, bounds in LIMITS.items()})
    high = PlantParams(**{name: bounds[1] for name, bounds in LIMITS.items()})
    assert low.as_dict() == {name: bounds[0] for name, bounds in LIMITS.items()}
    assert high.as_dict() == {name: bounds[1] for name, bounds in LIMITS.items()}


@pytest.mark.parametrize(('friction', 'backlash'), [(0.0, 0.0), (0.0, 1.0), (1.0, 0.0)])
def test_zero_limits_are_valid(friction: float, backlash: float) -> None:
    params = PlantParams(4.0, 1.0, friction, backlash)
    assert params.coulomb_friction == friction
    assert params.backlash_half_width == backlash


def test_derived_quantities() -> None:
    params = PlantParams(4.0, 1.0, 2.5, 2.0)
    assert params.dead_band == 2.5 / 4.0
    assert params.friction_ratio == 1.25
    assert PlantParams(4.0, 1.0, 1.0, 0.0).friction_ratio == math.inf
    assert params.as_dict() == {
        'velocity_constant': 4.0, 'motor_time_constant': 1.0,
        'coulomb_friction': 2.5, 'backlash_half_width': 2.0, 'input_offset': 0.0}


def test_integers_become_floats() -> None:
    params = PlantParams(10, 1, 0, 1)
    assert isinstance(params.velocity_constant, float)
