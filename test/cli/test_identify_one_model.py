"""``identify`` of a record the plant was reset in, or whose model changed, inside the window:
refused in one line that names the instant and the window to take; each part on its own is
identified (the core plant's run, recorded as the analysis node records it)."""

from __future__ import annotations

import json
from pathlib import Path

from cli_run import run_cli
from plant_runs import FRICTION, LATENCY_S, NO_FRICTION, run_plant, write
import pytest

# name: the schedule (core time [s]), what the error says; the break at core time 8 s
CASES = {
    'a reset': (((0.5, 'input', 10.0), (8.0, 'reset', None), (9.0, 'input', 5.0)),
                'the plant was reset'),
    'a parameter change': (((0.5, 'input', 10.0), (8.0, 'params', NO_FRICTION),
                            (9.0, 'input', 0.0)),
                           "the plant's model changed (a parameter_change)"),
}
BREAK = 8.0 - LATENCY_S  # on the file's time axis (its samples are logged LATENCY_S late)


@pytest.mark.parametrize('case', list(CASES))
def test_a_break_inside_the_window_is_refused_with_the_window_to_take(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, case: str) -> None:
    schedule, what = CASES[case]
    at = BREAK
    path = write(tmp_path / 'run.mcap', run_plant(schedule, 16.0))
    code, out, err = run_cli(capsys, ['identify', path])
    assert (code, out) == (2, '')
    assert err.count('\n') == 1 and what in err, err
    assert f'at t = {at:.6g} s' in err and f'(--end {at:.6g} or --start {at:.6g})' in err, err
    code, out, _ = run_cli(capsys, ['identify', path, '--json'])
    assert code == 2 and what in json.loads(out)['error']
    # The part before the break is the first model's servo alone.
    code, out, err = run_cli(capsys, ['identify', path, '--end', f'{at - 0.1:g}', '--json'])
    assert code == 0, err
    fitted = {name: item['value'] for name, item in json.loads(out)['parameters'].items()}
    for name in ('velocity_constant', 'motor_time_constant', 'backlash_half_width'):
        assert fitted[name] == pytest.approx(getattr(FRICTION, name), rel=1e-6), name


def test_a_parameter_set_to_the_value_it_had_is_no_break(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    schedule = ((0.5, 'input', 10.0), (8.0, 'params', FRICTION), (9.0, 'input', 0.0))
    path = write(tmp_path / 'run.mcap', run_plant(schedule, 16.0))
    code, _, err = run_cli(capsys, ['identify', path, '--quiet'])
    assert code == 0 and 'parameter_change' not in err, err
