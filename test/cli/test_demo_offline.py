"""``servo-backlash demo`` without ROS: ``--domain-id`` takes every id the nodes take, and the
demo's closing line says only what the cases run show."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from servo_backlash.cli import demo
from servo_backlash.cli.main import main

# rmw_fastrtps refuses ROS_DOMAIN_ID 233 ("port number is too high"); 232 starts a node.
ROS_MAX = 232


@pytest.mark.parametrize('domain_id', [0, 101, 102, 153, ROS_MAX])
def test_demo_takes_every_domain_id_the_nodes_take(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path, domain_id: int) -> None:
    seen: list[int] = []

    def fake_run(args: Any, given: int) -> int:
        seen.append(given)
        return 0

    monkeypatch.setattr(demo, 'run_demo', fake_run)
    assert main(['demo', '--domain-id', str(domain_id), '--out', str(tmp_path)]) == 0
    assert seen == [domain_id]


@pytest.mark.parametrize('domain_id', ['-1', str(ROS_MAX + 1), '1000'])
def test_demo_refuses_a_domain_id_the_nodes_refuse(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, domain_id: str) -> None:
    assert main(['demo', '--domain-id', domain_id, '--out', str(tmp_path)]) == 2
    out, err = capsys.readouterr()
    assert err == (f'servo-backlash: error: --domain-id must be in 0..{ROS_MAX}, '
                   f'got {domain_id}\n')
    assert out == '' and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(('ratios', 'ring', 'friction'), [
    ([0.0, 2.5], True, 'C/alpha = 2.5'),
    ([2.5], False, 'C/alpha = 2.5'),
    ([0.0], True, None),
    ([1.0, 2.5, 1.0], False, 'C/alpha = 1, 2.5'),
])
def test_the_closing_line_says_what_the_cases_show(
        ratios: list[float], ring: bool, friction: str | None) -> None:
    line = demo.what_it_shows(ratios)
    assert line.startswith('What it shows: ') and line.endswith('.')
    assert ('backlash alone' in line) == ring
    assert ('Coulomb friction' in line) == (friction is not None)
    if friction is not None:
        assert f'Coulomb friction ({friction})' in line
