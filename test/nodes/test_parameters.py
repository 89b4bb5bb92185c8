"""config/servo.yaml holds exactly the declared parameters, with their typed defaults."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from servo_backlash.nodes.parameters import ANALYSIS_PARAMETERS, ParamSpec, PLANT_PARAMETERS

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'servo.yaml'


@pytest.mark.parametrize(('node', 'specs'), [
    ('/**/servo_plant', PLANT_PARAMETERS), ('/**/servo_analysis', ANALYSIS_PARAMETERS)])
def test_config_matches_declarations(node: str, specs: tuple[ParamSpec, ...]) -> None:
    values = yaml.safe_load(CONFIG.read_text())[node]['ros__parameters']
    assert list(values) == [spec.name for spec in specs]
    for spec in specs:
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        assert values[spec.name] == default, spec.name
        assert type(values[spec.name]) is type(default), spec.name


@pytest.mark.parametrize(('spec_name', 'value', 'match'), [
    ('publish_rate', 0.5, 'publish_rate must be >= 1'),
    ('publish_rate', float('nan'), 'publish_rate must be finite'),
    ('time_scale', 5000.0, 'time_scale must be <= 1000'),
    ('joint_states_qos', 'fast', 'joint_states_qos must be one of reliable, sensor_data'),
])
def test_spec_check_gives_a_reason(spec_name: str, value: object, match: str) -> None:
    spec = {s.name: s for s in PLANT_PARAMETERS}[spec_name]
    reason = spec.check(value)
    assert reason is not None and match in reason


def test_every_spec_documents_itself() -> None:
    for spec in PLANT_PARAMETERS + ANALYSIS_PARAMETERS:
        assert spec.description.endswith('.'), spec.name
        assert spec.type_name in {'double', 'integer', 'bool', 'string', 'string_array'}
        assert spec.check(spec.default) is None, spec.name
