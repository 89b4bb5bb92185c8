"""``identify FILE FILE --joint NAME``: one joint of each of several recordings of a plant with
joints. The files are test_analyze_trajectory's two-joint recording (shoulder and elbow, a
step then a trajectory), one with the exact angles and one read by the project's 12-bit
encoder model; a third, of the single servo, has no such joint. JSON Lines: one object per
file in the order given, each naming its file and the joint; the judge is the model each
joint was recorded with."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from analyze_samples import write_recording
import pytest
from test_analyze_trajectory import JOINTS, write

from servo_backlash.cli.main import main
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate

NAMES = ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
         'backlash_half_width')


@pytest.fixture(scope='module')
def arms(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp('arms')
    write(folder / 'exact.mcap')
    write(folder / 'encoder.mcap', Encoder(TWELVE_BIT, 3e-4, 11))
    return [folder / 'exact.mcap', folder / 'encoder.mcap']


def json_lines(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, list[Any], str]:
    capsys.readouterr()
    code = main(['identify', *argv, '--json'])
    captured = capsys.readouterr()
    return code, [json.loads(line) for line in captured.out.splitlines()], captured.err


def assert_the_joints_model(doc: dict[str, Any], joint: str, exact: bool) -> None:
    truth = JOINTS[joint]
    scale = max(truth.coulomb_friction, truth.backlash_half_width)
    for name in NAMES:
        value, want = doc['parameters'][name]['value'], getattr(truth, name)
        if exact:
            assert value == pytest.approx(want, abs=1e-6), (joint, name)
        else:  # the encoder file: the targets of test_params_merge's encoder case
            size = scale if name in ('coulomb_friction', 'backlash_half_width') else want
            assert abs(value - want) / size < 2e-3, (joint, name, value)


@pytest.mark.parametrize(('joint', 'jobs'), [('elbow', '2'), ('shoulder', '1')])
def test_one_object_per_file_naming_the_file_and_the_joint(
        arms: list[Path], capsys: pytest.CaptureFixture[str], joint: str, jobs: str) -> None:
    code, docs, _ = json_lines(capsys, *map(str, arms), '--joint', joint, '--jobs', jobs,
                               '--fix', 'input_offset=0')
    assert code == 0
    assert [(doc['file'], doc['joint']) for doc in docs] == [(str(path), joint) for path in arms]
    for doc, exact in zip(docs, (True, False), strict=True):
        assert 'error' not in doc
        assert_the_joints_model(doc, joint, exact)


def test_a_file_without_the_joint_is_its_error_line_and_the_others_go_on(
        arms: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    single = write_recording(tmp_path / 'servo.mcap', simulate(
        PlantParams(4.0, 1.0, 1.0, 1.0), [0.5], [4.0], 6.0, 500.0), inputs=((0.5, 4.0),))
    files = [arms[0], single]
    code, docs, err = json_lines(capsys, *map(str, files), '--joint', 'elbow')
    assert code == 2
    assert [(doc['file'], doc['joint']) for doc in docs] == [(str(f), 'elbow') for f in files]
    assert_the_joints_model(docs[0], 'elbow', exact=True)
    assert docs[1]['parameters'] is None and "'elbow_motor'" in docs[1]['error']
    assert f'servo-backlash: error: {docs[1]["error"]}' in err.splitlines()
    # The summary table has the joint column; the one-file object names the joint too.
    assert main(['identify', *map(str, files), '--joint', 'elbow']) == 2
    rows = capsys.readouterr().out.splitlines()
    assert rows[0].split()[:3] == ['file', 'joint', 'K']
    assert [row.split()[:2] for row in rows[1:3]] == [[str(f), 'elbow'] for f in files]
    assert rows[2].split()[-1] == 'error'
    code, docs, _ = json_lines(capsys, str(arms[0]), '--joint', 'elbow')
    assert code == 0 and len(docs) == 1 and docs[0]['joint'] == 'elbow'
    code, docs, _ = json_lines(capsys, str(single))
    assert code == 0 and docs[0]['joint'] is None
