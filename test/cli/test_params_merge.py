"""``identify --joint NAME --params-out FILE``: a joint's block, new or merged into a plant's
params file (config/arm.yaml), and the files it refuses to change.

Judged by reading the files back with PyYAML: the merged file holds the identified values for
the joint and every other parameter as before; outside the joint's values its text is the
original's byte for byte.
"""

from __future__ import annotations

import json
from pathlib import Path
import shutil

import pytest
from test_analyze_trajectory import JOINTS, write
import yaml

from servo_backlash.cli.main import CliError, main
from servo_backlash.cli.params_file import merge_joint

ARM = Path(__file__).resolve().parents[2] / 'config' / 'arm.yaml'
NEW = [('velocity_constant', 6.5), ('coulomb_friction', 0.25), ('initial_motor_angle', 1e-05)]


def parameters(text: str) -> dict[str, object]:
    loaded = yaml.safe_load(text)['/**/servo_plant']['ros__parameters']
    assert isinstance(loaded, dict)
    return loaded


def test_identify_merges_the_joints_block_into_the_arm_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write(tmp_path / 'arm.mcap')  # joints shoulder and elbow
    target = tmp_path / 'arm.yaml'
    shutil.copy(ARM, target)
    before = target.read_text()
    capsys.readouterr()
    code = main(['identify', str(tmp_path / 'arm.mcap'), '--joint', 'elbow', '--json',
                 '--params-out', str(target)])
    out, err = capsys.readouterr()
    assert code == 0, err
    fitted = {name: item['value'] for name, item in json.loads(out)['parameters'].items()}
    # The trajectory's applied samples are the input identify fits with: the elbow's model.
    assert fitted == pytest.approx(JOINTS['elbow'].as_dict(), abs=1e-6)
    after = target.read_text()
    old, new = parameters(before), parameters(after)
    elbow = new['elbow']
    assert isinstance(elbow, dict)
    for name in ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
                 'backlash_half_width'):
        assert elbow[name] == fitted[name]
    assert {'input_offset', 'initial_motor_angle', 'initial_load_angle',
            'initial_input_angle'} <= set(elbow)
    assert {k: v for k, v in new.items() if k != 'elbow'} == {
        k: v for k, v in old.items() if k != 'elbow'}
    # Only the elbow line changed: the comments, the other joints, the layout stay.
    changed = [(a, b) for a, b in zip(before.splitlines(), after.splitlines(), strict=True)
               if a != b]
    assert len(changed) == 1 and changed[0][0].startswith('    elbow: {')
    # A new file: that joint alone, listed in joints.
    fresh = tmp_path / 'elbow.yaml'
    assert main(['identify', str(tmp_path / 'arm.mcap'), '--joint', 'elbow', '--quiet',
                 '--params-out', str(fresh)]) == 0
    assert parameters(fresh.read_text())['joints'] == ['elbow']
    assert parameters(fresh.read_text())['elbow'] == elbow


@pytest.mark.parametrize('layout', ['block', 'flow', 'dotted', 'absent'])
def test_merge_changes_the_values_where_the_file_states_them(layout: str) -> None:
    joint = {'block': '    wrist:  # the hand\n      velocity_constant: 8.0  # K\n'
                      '      coulomb_friction: 0.5\n',
             'flow': '    wrist: {velocity_constant: 8.0, coulomb_friction: 0.5}\n',
             'dotted': '    wrist.velocity_constant: 8.0\n',
             'absent': ''}[layout]
    text = ('# arm\n/**/servo_plant:\n  ros__parameters:\n    joints: [wrist]\n'
            f'    coulomb_friction: 1.0   # default\n{joint}    publish_rate: 100.0\n'
            '    record_topics:\n    - a\n    - b\n# end\n/**/servo_analysis:\n'
            '  ros__parameters: {source: auto}\n')
    merged = merge_joint(text, 'wrist', NEW, 'arm.yaml')
    loaded = yaml.load(merged, Loader=yaml.SafeLoader)  # noqa: S506 (SafeLoader)
    params = loaded['/**/servo_plant']['ros__parameters']
    values = {k.split('.', 1)[1]: v for k, v in params.items() if k.startswith('wrist.')}
    values.update(params.get('wrist', {}))
    assert values['velocity_constant'] == 6.5 and values['coulomb_friction'] == 0.25
    assert float(values['initial_motor_angle']) == 1e-05
    assert params['coulomb_friction'] == 1.0 and params['record_topics'] == ['a', 'b']
    assert loaded['/**/servo_analysis'] == {'ros__parameters': {'source': 'auto'}}
    for kept in ('# arm', '# default', '# end', '# the hand' if layout == 'block' else ''):
        assert kept in merged


@pytest.mark.parametrize(('text', 'message'), [
    ('- 1\n- 2\n', 'not a ROS 2 params file'),
    ('/**/servo_plant:\n  ros__parameters:\n    velocity_constant: 4.0\n', 'has no joints'),
    ('/**/other:\n  ros__parameters:\n    joints: [wrist]\n', 'no ros__parameters of'),
    ('/**/servo_plant:\n  ros__parameters:\n    joints: [elbow]\n', "without 'wrist'"),
    ('/**/servo_plant:\n  ros__parameters:\n    joints: [wrist]\n    wrist: 3\n',
     'not a map'),
    ('a: [\n', 'not a YAML file'),
])
def test_merge_refuses_a_file_that_is_not_the_plants(text: str, message: str) -> None:
    with pytest.raises(CliError, match=message):
        merge_joint(text, 'wrist', NEW, 'arm.yaml')


def test_identify_refuses_before_fitting_and_leaves_the_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write(tmp_path / 'arm.mcap')
    target = tmp_path / 'servo.yaml'
    target.write_text('/**/servo_plant:\n  ros__parameters:\n    velocity_constant: 4.0\n')
    capsys.readouterr()
    assert main(['identify', str(tmp_path / 'arm.mcap'), '--joint', 'elbow', '--quiet',
                 '--params-out', str(target)]) == 2
    assert 'has no joints' in capsys.readouterr().err
    assert target.read_text().endswith('velocity_constant: 4.0\n')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['arm.mcap', 'servo.yaml']


def test_identify_of_a_joint_read_by_the_encoder_model(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The two-joint trajectory recording with joint_states as the project's 12-bit encoders
    give them (σ = 0.3 mrad): ``identify --joint elbow`` recovers the elbow's K, T_m, α to
    1e-3 and C to 2e-3 of max(C, α) (the step records' targets)."""
    from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT

    write(tmp_path / 'arm.mcap', Encoder(TWELVE_BIT, 3e-4, 11))
    capsys.readouterr()
    assert main(['identify', str(tmp_path / 'arm.mcap'), '--joint', 'elbow', '--json',
                 '--fix', 'input_offset=0']) == 0, capsys.readouterr().err
    fitted = {name: item['value']
              for name, item in json.loads(capsys.readouterr().out)['parameters'].items()}
    truth = JOINTS['elbow']
    for name in ('velocity_constant', 'motor_time_constant', 'backlash_half_width'):
        assert abs(fitted[name] / getattr(truth, name) - 1.0) < 1e-3, (name, fitted)
    scale = max(truth.coulomb_friction, truth.backlash_half_width)
    assert abs(fitted['coulomb_friction'] - truth.coulomb_friction) / scale < 2e-3, fitted
