"""The drive offset θ_d on the command line: ``simulate --input-offset`` and ``analyze`` (from
the file's model, or ``--input-offset``). The reference is the run of the paper's model with
the input shifted by θ_d (the same servo, ``half_cycles_from_events``), not the command's
output."""

from __future__ import annotations

from dataclasses import replace
import json
from pathlib import Path
from typing import Any

from analyze_samples import STEP, write_recording
import pytest

from servo_backlash.cli.main import main
from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import simulate

EXACT = 1e-12
PAPER = PlantParams(4.0, 1.0, 2.5, 1.0)
OFFSET = -1.5
MODEL = replace(PAPER, input_offset=OFFSET)


def json_of(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    capsys.readouterr()
    assert main(list(argv)) == 0
    out = capsys.readouterr().out
    doc: dict[str, Any] = json.loads(out)
    return doc


def shifted_half_cycles() -> list[Any]:
    """The half cycles of the paper's model under θi + θ_d (θi = STEP)."""
    run = simulate(PAPER, [0.0], [STEP + OFFSET], 30.0, 100.0)
    return half_cycles_from_events(run.events, PAPER.backlash_half_width)


def test_simulate_takes_the_offset(capsys: pytest.CaptureFixture[str]) -> None:
    doc = json_of(capsys, 'simulate', '--friction', '2.5', '--step', repr(STEP),
                  '--input-offset', repr(OFFSET), '--duration', '30', '--json')
    assert doc['params'] == MODEL.as_dict()
    reference = shifted_half_cycles()
    assert len(doc['half_cycles']) == len(reference) >= 2
    for mine, theirs in zip(doc['half_cycles'], reference, strict=True):
        assert mine['amplitude'] == pytest.approx(theirs.amplitude, abs=EXACT)
        assert mine['decrement'] == pytest.approx(theirs.decrement, abs=EXACT)
    # The motor settles within C/K of θi + θ_d, not of θi.
    final = doc['final']
    assert final['stuck']
    assert abs(STEP + OFFSET - final['load']) <= PAPER.dead_band
    assert abs(STEP - final['load']) > PAPER.dead_band


@pytest.mark.parametrize('value', ['nan', '2e9', 'x'])
def test_simulate_refuses_a_bad_offset(capsys: pytest.CaptureFixture[str], value: str) -> None:
    with pytest.raises(SystemExit) as error:
        main(['simulate', '--input-offset', value])
    assert error.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and '--input-offset' in err


@pytest.fixture(scope='module')
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = simulate(MODEL, [0.0], [STEP], 30.0, 200.0)
    return write_recording(tmp_path_factory.mktemp('offset') / 'offset.mcap', run)


def test_analyze_takes_the_offset_from_the_file(
        recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    doc = json_of(capsys, 'analyze', str(recording), '--json')
    assert doc['summary']['params'] == MODEL.as_dict()
    reference = shifted_half_cycles()
    rows = doc['half_cycles']
    assert len(rows) == len(reference)
    for row, theirs in zip(rows, reference, strict=True):
        assert row['input_angle'] == STEP  # as commanded
        assert row['amplitude'] == pytest.approx(theirs.amplitude, abs=EXACT)
        assert row['predicted_decrement'] == pytest.approx(row['decrement'], abs=1e-9)
    rest = doc['summary']['rest']
    assert rest['input_angle'] == STEP
    assert rest['steady_state_error'] == pytest.approx(
        STEP + OFFSET - rest['load_angle'], abs=EXACT)
    assert rest['within_dead_band'] is True
    # The table says what the error is about.
    assert main(['analyze', str(recording)]) == 0
    assert 'about θi + θ_d, θ_d = -1.5 rad' in capsys.readouterr().out


def test_analyze_flag_overrides_the_file(
        recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    doc = json_of(capsys, 'analyze', str(recording), '--input-offset', '0', '--json')
    assert doc['summary']['params']['input_offset'] == 0.0
    rest = doc['summary']['rest']
    assert rest['steady_state_error'] == pytest.approx(STEP - rest['load_angle'], abs=EXACT)
    assert rest['within_dead_band'] is False
