"""``servo-backlash trajectory``'s points, as a user writes them: the text form and the YAML
file, and the one-line errors it refuses malformed points with (before ROS starts)."""

from __future__ import annotations

from pathlib import Path

import pytest

from servo_backlash.cli.main import CliError, main
from servo_backlash.cli.trajectory import load_trajectory, parse_points


def test_text_points_are_times_and_one_angle_per_joint() -> None:
    assert parse_points('0.5: [1, 2, 0.3]; 2.0: [0, 0, 0]') == [
        (0.5, [1.0, 2.0, 0.3]), (2.0, [0.0, 0.0, 0.0])]
    # Blanks, a trailing ';' and exponents are fine; 0 is a valid first time.
    assert parse_points(' 0 : [ -1e-1 ,2 ] ;1:[3,4]; ') == [(0.0, [-0.1, 2.0]), (1.0, [3.0, 4.0])]


@pytest.mark.parametrize(('text', 'message'), [
    ('', 'no points; give "TIME: [θi, ...]; ..."'),
    (' ; ', 'no points'),
    ('0.5 [1, 2]', "point '0.5 [1, 2]' is not TIME: [θi, ...]"),
    ('0.5: 1, 2', "point '0.5: 1, 2' is not TIME: [θi, ...]"),
    ('a: [1]', "point 'a: [1]': not a number: 'a'"),
    ('1: [1, x]', "point '1: [1, x]': not a number: 'x'"),
    ('1: [nan]', "point '1: [nan]': not finite: 'nan'"),
    ('inf: [1]', "point 'inf: [1]': not finite: 'inf'"),
    ('-1: [1]', 'point 0: time_from_start -1.0 s is negative'),
    ('1: [1]; 1: [2]', "point 1: time_from_start 1.0 s is not after the previous point's "
     '(1.0 s): times must increase'),
    ('1: []', 'point 0: no positions'),
    ('1: [1, 2]; 2: [1]', 'point 1 has 1 positions, point 0 has 2'),
])
def test_malformed_text_points_are_refused_with_their_reason(text: str, message: str) -> None:
    with pytest.raises(CliError) as error:
        parse_points(text)
    assert message in str(error.value)


def test_a_yaml_file_gives_joint_names_and_points(tmp_path: Path) -> None:
    path = tmp_path / 'wave.yaml'
    path.write_text('joint_names: [elbow, shoulder]\npoints:\n'
                    '  - {time_from_start: 0.5, positions: [1, 2]}\n'
                    '  - {time_from_start: 2, positions: [0.0, -0.5]}\n')
    assert load_trajectory(path) == (['elbow', 'shoulder'],
                                     [(0.5, [1.0, 2.0]), (2.0, [0.0, -0.5])])
    path.write_text('points:\n  - time_from_start: 1\n    positions: [3]\n')
    assert load_trajectory(path) == (None, [(1.0, [3.0])])


@pytest.mark.parametrize(('text', 'message'), [
    ('points: [', 'not YAML: '),
    ('- 1\n- 2\n', 'needs points: a list of {time_from_start, positions}'),
    ('points: 3\n', 'needs points: a list of {time_from_start, positions}'),
    ('joint_names: elbow\npoints: [{time_from_start: 1, positions: [1]}]\n',
     'joint_names must be a list of names'),
    ('joint_names: [1]\npoints: [{time_from_start: 1, positions: [1]}]\n',
     'joint_names must be a list of names'),
    ('points: [{time_from_start: 1, positions: 1}]\n',
     'points[0]: needs time_from_start and positions (a list)'),
    ('points: [{time_from_start: 1, positions: [1]}, 4]\n',
     'points[1]: needs time_from_start and positions (a list)'),
    ('points: [{positions: [1]}]\n', 'points[0].time_from_start: not a number: None'),
    ('points: [{time_from_start: true, positions: [1]}]\n',
     'points[0].time_from_start: not a number: True'),
    ('points: [{time_from_start: 1, positions: [a]}]\n',
     "points[0].positions: not a number: 'a'"),
    ('points: [{time_from_start: 2, positions: [1]}, {time_from_start: 1, positions: [1]}]\n',
     'point 1: time_from_start 1.0 s is not after'),
    ('points: []\n', 'no points'),
])
def test_malformed_yaml_files_are_refused_with_their_reason(
        tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(CliError) as error:
        load_trajectory(path)
    assert message in str(error.value)


def test_a_missing_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / 'none.yaml'
    with pytest.raises(CliError, match='No such file'):
        load_trajectory(path)


@pytest.mark.parametrize(('arguments', 'message'), [
    (['1: [1, 2]; 0.5: [2, 3]'], 'point 1: time_from_start 0.5 s is not after'),
    (['1: [1, 2]', '--joints', 'elbow'], '2 positions per point for 1 joints (elbow)'),
    (['{missing}'], 'No such file'),
])
def test_the_command_refuses_bad_points_before_ros_starts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], arguments: list[str],
        message: str) -> None:
    arguments = [a.replace('{missing}', str(tmp_path / 'none.yaml')) for a in arguments]
    assert main(['trajectory', *arguments]) == 2
    captured = capsys.readouterr()
    assert message in captured.err and not captured.out


def test_joints_must_be_distinct_names(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(['trajectory', '1: [1, 2]', '--joints', 'elbow,elbow'])
    assert exit_.value.code == 2
    assert "argument --joints: not a list of distinct joint names: 'elbow,elbow'" in (
        capsys.readouterr().err)
