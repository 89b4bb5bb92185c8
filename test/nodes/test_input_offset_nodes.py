"""input_offset (θ_d) at the nodes' edges, without DDS: the physics parameters make the model
with it, a bad one is refused by name, and plant_description carries it to the analysis."""

from __future__ import annotations

import math

from servo_backlash.core.model.params import PlantParams
from servo_backlash.nodes import messages
from servo_backlash.nodes.node_parameters import physics_from, physics_reason
from servo_backlash.nodes.parameters import PLANT_PHYSICS

DEFAULTS = {spec.name: spec.default for spec in PLANT_PHYSICS}


def test_physics_parameters_include_the_offset() -> None:
    assert [spec.name for spec in PLANT_PHYSICS][-1] == 'input_offset'
    assert physics_from(DEFAULTS).input_offset == 0.0
    assert physics_from({**DEFAULTS, 'input_offset': -0.25}).input_offset == -0.25


def test_bad_offset_is_one_line_naming_it() -> None:
    reason = physics_reason({**DEFAULTS, 'input_offset': math.nan})
    assert reason == 'input_offset must be finite, got nan'
    spec = next(spec for spec in PLANT_PHYSICS if spec.name == 'input_offset')
    assert spec.check(1e10) == 'input_offset must be <= 1e+09, got 10000000000.0'


def test_plant_description_carries_the_offset() -> None:
    params = PlantParams(4.0, 1.0, 2.5, 1.0, input_offset=0.125)
    status = messages.description_status(params, 17, 3)
    assert messages.plant_description(status).params == params
    # A description without the key (a plant before θ_d) reads as θ_d = 0.
    status.values = [item for item in status.values if item.key != 'input_offset']
    assert messages.plant_description(status).params == PlantParams(4.0, 1.0, 2.5, 1.0)
