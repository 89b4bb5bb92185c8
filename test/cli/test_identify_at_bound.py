"""``identify``'s text table names a parameter fitted to its bound (C or α at 0): its row says
``at bound 0`` with the one-sided reading of its spread; the other rows say nothing.

Records as test_identify's (``simulate_at`` at 1 kHz jittered stamps, a 12-bit encoder with
σ = 0.3 mrad), of truths with C = 0 and with α = 0 (the motor encoder alone), on noise seeds
whose fit ends at the bound (``at_bound`` in ``--json``, as test_identify_offset_bounds).
"""

from __future__ import annotations

import json
from pathlib import Path

from analyze_samples import jittered_times, write_recording
import pytest

from servo_backlash.cli.main import main
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

STEP = ((0.5, 4.0),)
NOTE = '(at bound 0: the value lies in [0, spread])'
# name: truth, noise seed, flags, the parameter at its bound
CASES = {
    'no friction': (PlantParams(4.0, 1.0, 0.0, 0.5), 3, [], 'coulomb_friction'),
    'no backlash': (PlantParams(4.0, 1.0, 0.25, 0.0), 6, ['--observe', 'motor'],
                    'backlash_half_width'),
}


def make_recording(path: Path, params: PlantParams, seed: int) -> Path:
    times = jittered_times(8.0, 1000.0, seed=seed)
    run = simulate_at(params, [t for t, _ in STEP], [v for _, v in STEP], times,
                      encoder=Encoder(TWELVE_BIT, 3e-4, seed))
    return write_recording(path, run, inputs=STEP)


@pytest.mark.parametrize('case', list(CASES))
def test_the_row_of_a_parameter_at_its_bound_says_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str) -> None:
    truth, seed, flags, bound = CASES[case]
    path = make_recording(tmp_path / 'servo.mcap', truth, seed)
    assert main(['identify', str(path), '--json', *flags]) == 0
    parameters = json.loads(capsys.readouterr().out)['parameters']
    assert [name for name, item in parameters.items() if item['at_bound']] == [bound]
    assert parameters[bound]['value'] == 0.0
    for unit, named in (('rad', {'coulomb_friction': 'rad/s', 'backlash_half_width': 'rad'}),
                        ('m', {'coulomb_friction': 'm/s', 'backlash_half_width': 'm'})):
        assert main(['identify', str(path), *flags, '--unit', unit]) == 0
        rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()
                if line.split()[:1] and line.split()[0] in parameters}
        assert set(rows) == set(parameters)
        assert rows[bound].split()[:5] == [
            bound, {'coulomb_friction': 'C', 'backlash_half_width': 'alpha'}[bound], '0',
            f'{parameters[bound]["spread"]:.3g}', named[bound]]
        assert rows[bound].endswith(f'{named[bound]}  {NOTE}'), rows[bound]
        assert all('at bound' not in line for name, line in rows.items() if name != bound)


def test_the_summary_table_of_several_files_marks_the_value_at_its_bound(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    truth, seed, _, bound = CASES['no friction']
    paths = [make_recording(tmp_path / 'free.mcap', truth, seed),
             make_recording(tmp_path / 'rubs.mcap', PlantParams(4.0, 1.0, 0.25, 0.5), seed)]
    assert main(['identify', *map(str, paths)]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = lines[0].split()
    rows = {line.split()[0]: line.split() for line in lines[1:3]}
    column = header.index('C')
    assert rows[str(paths[0])][column] == '0*'
    assert not rows[str(paths[1])][column].endswith('*')
    assert all(not cell.endswith('*') for row in rows.values()
               for index, cell in enumerate(row) if index != column)
    assert lines[-1].endswith('; * at bound 0 (the value lies in [0, spread])')
