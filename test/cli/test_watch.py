"""``servo-backlash watch`` against a real plant and analysis node (child processes).

Two watchers run at once, ``--json`` and text, as child processes of their own (so that Ctrl-C
reaches them as it would from a terminal). The judge of the half cycles is the offline core
(``simulate`` + ``half_cycles_from_events`` of the same model and step), not the node.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
import json
import math
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Any, IO

import pytest

from servo_backlash.cli.main import build_parser, main
from servo_backlash.cli.watch import half_cycle_line, state_line
from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import simulate
from servo_backlash.launching.domains import held_fds
from servo_backlash.launching.processes import NodeProcess, ros_environment

pytestmark = pytest.mark.ros

TIMEOUT_S = 40.0
PARAMS = PlantParams(4.0, 1.0, 0.0, 1.0)  # K, T_m, C, α: a sustained oscillation
STEP = 10.0
WATCH = 'from servo_backlash.cli.main import main; import sys; sys.exit(main())'


class Lines:
    """The lines a stream gives, read by a thread, with a wait for a condition on them."""

    def __init__(self, stream: IO[str]) -> None:
        self.lines: list[str] = []
        self._condition = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            with self._condition:
                self.lines.append(line.rstrip('\n'))
                self._condition.notify_all()

    def wait_for(self, predicate: Any, what: str, timeout: float = TIMEOUT_S) -> None:
        with self._condition:
            if not self._condition.wait_for(lambda: predicate(list(self.lines)), timeout):
                pytest.fail(f'timed out after {timeout:g} s waiting for {what}: {self.lines}')

    def join(self) -> list[str]:
        self._thread.join(10.0)
        return list(self.lines)


@contextmanager
def watch(env: dict[str, str], *args: str) -> Iterator[tuple[subprocess.Popen[str], Lines,
                                                             Lines]]:
    process = subprocess.Popen(
        [sys.executable, '-c', WATCH, 'watch', '--ns', '/servo', *args], env=env, text=True,
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        pass_fds=held_fds())
    assert process.stdout is not None and process.stderr is not None
    try:
        yield process, Lines(process.stdout), Lines(process.stderr)
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(10.0)


def matched(lines: list[str]) -> bool:
    return 'publishers: /servo/joint_states 1, /servo/half_cycle 1' in lines


def reference_half_cycles() -> list[dict[str, float]]:
    result = simulate(PARAMS, [0.0], [STEP], 30.0, 10.0)
    return [{'amplitude': c.amplitude, 'decrement': c.decrement, 'half_period': c.half_period}
            for c in half_cycles_from_events(result.events, PARAMS.backlash_half_width)]


def test_watch_follows_the_plant_and_each_half_cycle(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int, tmp_path: Path) -> None:
    env = ros_environment(ros_domain_id)
    env['ROS_LOG_DIR'] = str(tmp_path / 'ros_log')
    model = ['-p', f'velocity_constant:={PARAMS.velocity_constant}',
             '-p', f'motor_time_constant:={PARAMS.motor_time_constant}',
             '-p', f'coulomb_friction:={PARAMS.coulomb_friction}',
             '-p', f'backlash_half_width:={PARAMS.backlash_half_width}']
    with NodeProcess('plant', ['-r', '__ns:=/servo', *model], env,
                     str(tmp_path / 'plant.log')) as plant, \
            NodeProcess('analysis', ['-r', '__ns:=/servo', '-p', 'record:=false'], env,
                        str(tmp_path / 'analysis.log')) as analysis, \
            watch(env, '--json', '--rate', '10') as (as_json, json_out, json_err), \
            watch(env) as (as_text, text_out, text_err):
        json_err.wait_for(matched, 'the JSON watcher to match both publishers')
        text_err.wait_for(matched, 'the text watcher to match both publishers')
        code = main(['step', repr(STEP), '--ns', '/servo', '--wait-for', 'servo_analysis',
                     '--timeout', str(TIMEOUT_S)])
        assert code == 0, capsys.readouterr().err
        json_out.wait_for(
            lambda lines: sum('"half_cycle"' in line for line in lines) >= 3,
            'three half cycles', 60.0)
        text_out.wait_for(lambda lines: sum(line.startswith('half cycle') for line in lines)
                          >= 3, 'three half cycle lines', 20.0)
        started = time.monotonic()
        for process in (as_json, as_text):
            process.send_signal(signal.SIGINT)  # Ctrl-C
        codes = [process.wait(15.0) for process in (as_json, as_text)]
        assert time.monotonic() - started < 5.0
        assert plant.running() and analysis.running()
    assert codes == [0, 0], (json_err.join(), text_err.join())
    for err in (json_err.join(), text_err.join()):
        assert err[0] == 'watching /servo/joint_states, /servo/half_cycle (Ctrl-C to stop)'
        assert not any('Traceback' in line for line in err), err
    records = [json.loads(line) for line in json_out.join()]  # every line one JSON object
    states = [r for r in records if r['kind'] == 'state']
    cycles = [r for r in records if r['kind'] == 'half_cycle']
    assert len(states) >= 5 and len(cycles) >= 3
    assert set(states[-1]) == {'kind', 'stamp', 'time', 'motor_angle', 'load_angle',
                               'motor_velocity', 'load_velocity'}
    assert all(math.isfinite(s['motor_angle']) and math.isfinite(s['load_angle'])
               for s in states)
    assert all(abs(s['motor_angle'] - s['load_angle']) <= PARAMS.backlash_half_width + 1e-9
               for s in states)  # eq. (3): the load stays within the gap
    # The first watched half cycle is some half cycle of the exact response: find it, then
    # the next ones follow in order.
    reference = reference_half_cycles()
    first = min(range(len(reference)),
                key=lambda k: abs(reference[k]['amplitude'] - cycles[0]['amplitude']))
    for watched, expected in zip(cycles, reference[first:], strict=False):
        for name, value in expected.items():
            assert watched[name] == pytest.approx(value, rel=1e-9, abs=1e-9), name
        assert watched['input_angle'] == STEP
        assert watched['t_end'] - watched['t_start'] == pytest.approx(
            watched['half_period'], abs=1e-9)
    text = text_out.join()
    assert any(line.startswith('t = ') for line in text)
    assert all(line.startswith(('t = ', 'stamp ', 'half cycle ')) for line in text), text


@pytest.mark.parametrize(('argv', 'message'), [
    (['watch', '--duration', '0'], "argument --duration: must be > 0, got '0'"),
    (['watch', '--rate', '-1'], "argument --rate: must be > 0, got '-1'"),
])
def test_bad_watch_arguments_are_one_line(
        capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    with pytest.raises(SystemExit) as raised:
        main(argv)
    assert raised.value.code == 2
    assert capsys.readouterr().err == f'servo-backlash watch: error: {message}\n'


def test_a_bad_namespace_is_one_line(capsys: pytest.CaptureFixture[str],
                                     ros_domain_id: int) -> None:
    del ros_domain_id
    assert main(['watch', '--ns', '/a//b', '--duration', '1']) == 2
    out, err = capsys.readouterr()
    assert out == '' and err.startswith("servo-backlash: error: --ns '/a//b': ")
    assert err.count('\n') == 1


def test_watch_ends_after_its_duration(capsys: pytest.CaptureFixture[str],
                                       ros_domain_id: int) -> None:
    """No nodes: nothing to print; it ends after --duration with 0."""
    del ros_domain_id
    started = time.monotonic()
    assert main(['watch', '--duration', '1.5', '--json']) == 0
    assert 1.5 <= time.monotonic() - started < 10.0
    out, err = capsys.readouterr()
    assert out == ''
    assert err.splitlines()[0] == 'watching /joint_states, /half_cycle (Ctrl-C to stop)'


@pytest.mark.parametrize(('values', 'line'), [
    ({'t_start': 1.5, 't_end': 3.25, 'amplitude': 4.5, 'decrement': 0.25,
      'predicted_decrement': 0.25, 'half_period': 1.75, 'predicted_half_period': 1.75,
      'input_angle': 10.0},
     'half cycle 1.500000 -> 3.250000 s: phi 4.5, decrement 0.25 (eq. 28: 0.25), T/2 1.750000 s '
     '(predicted 1.750000 s), theta_i 10 rad'),
    ({'amplitude': 2.0}, 'half cycle ? -> ? s: phi 2, decrement ? (eq. 28: ?), T/2 ? s '
     '(predicted ? s), theta_i ? rad'),
])
def test_half_cycle_line(values: dict[str, float], line: str) -> None:
    from servo_backlash.nodes.watcher import HalfCycleRecord

    assert half_cycle_line(HalfCycleRecord(0.0, values)) == line


@pytest.mark.parametrize(('time_s', 'start'), [(2.5, 't = 2.500 s: '), (None, 'stamp 7.000 s: ')])
def test_state_line(time_s: float | None, start: str) -> None:
    from servo_backlash.nodes.watcher import PlantState

    line = state_line(PlantState(7.0, time_s, 1.25, 0.5, -2.0, 0.0))
    assert line == f'{start}motor 1.250000 rad, load 0.500000 rad, motor velocity -2.000000 rad/s'


def test_a_state_without_velocity_leaves_it_out() -> None:
    from servo_backlash.nodes.watcher import PlantState

    line = state_line(PlantState(7.0, 2.5, 1.25, 0.5, math.nan, math.nan))
    assert line == 't = 2.500 s: motor 1.250000 rad, load 0.500000 rad'


def test_watch_of_a_positions_only_plant_prints_no_velocity(
        ros_domain_id: int, tmp_path: Path) -> None:
    """``publish_velocity:=false``: joint_states without velocities; the state lines give
    the angles alone (no "nan")."""
    env = ros_environment(ros_domain_id)
    env['ROS_LOG_DIR'] = str(tmp_path / 'ros_log')
    with NodeProcess('plant', ['-r', '__ns:=/servo', '-p', 'publish_velocity:=false'], env,
                     str(tmp_path / 'plant.log')) as plant, \
            watch(env, '--rate', '10') as (process, out, err):
        out.wait_for(lambda lines: sum(line.startswith('t = ') for line in lines) >= 3,
                     'three state lines')
        process.send_signal(signal.SIGINT)
        assert process.wait(15.0) == 0, err.join()
        assert plant.running()
    states = [line for line in out.join() if line.startswith('t = ')]
    assert len(states) >= 3
    for line in states:
        assert line.endswith(' s: motor 0.000000 rad, load 0.000000 rad'), line


def test_watch_is_registered() -> None:
    assert build_parser('watch').parse_args(['watch', '--json']).json is True


def test_a_closed_stdout_ends_the_watch_quietly(ros_domain_id: int, tmp_path: Path) -> None:
    """``watch --json | head -3``: the reader closes the pipe after three lines; the watch
    ends with 141 (128 + SIGPIPE) and no traceback, and its first state already has the
    plant's time (it waits for the plant_description)."""
    import select

    from servo_backlash.cli.watch import CLOSED_STDOUT_STATUS

    env = ros_environment(ros_domain_id)
    env['ROS_LOG_DIR'] = str(tmp_path / 'ros_log')
    # A process of its own (not ``watch``, whose reader threads own the pipe): a pipe that
    # this test closes.
    with NodeProcess('plant', ['-r', '__ns:=/servo'], env, str(tmp_path / 'plant.log')):
        process = subprocess.Popen(
            [sys.executable, '-c', WATCH, 'watch', '--ns', '/servo', '--json', '--rate', '20'],
            env=env, text=True, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, pass_fds=held_fds())
        assert process.stdout is not None and process.stderr is not None
        try:
            lines: list[str] = []
            deadline = time.monotonic() + TIMEOUT_S
            while len(lines) < 3:
                left = deadline - time.monotonic()
                assert left > 0, f'no three lines within {TIMEOUT_S} s: {lines}'
                if select.select([process.stdout], [], [], left)[0]:
                    line = process.stdout.readline()
                    assert line, process.stderr.read()
                    lines.append(line)
            process.stdout.close()  # what ``head -3`` does after its three lines
            code = process.wait(TIMEOUT_S)
            err = process.stderr.read()
        finally:
            if process.poll() is None:
                process.kill()
                process.wait(10.0)
    assert code == CLOSED_STDOUT_STATUS == 141, err
    assert 'Traceback' not in err and 'BrokenPipeError' not in err, err
    first = json.loads(lines[0])
    assert first['kind'] == 'state' and first['time'] is not None


@pytest.mark.parametrize('number', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_the_watch_with_0(number: signal.Signals, ros_domain_id: int,
                                         tmp_path: Path) -> None:
    """Ctrl-C or SIGTERM only asks the watch loop to stop (nodes/runner.stop_on_signals): it
    leaves at its next step, closes its node and exits 0 without a traceback."""
    env = ros_environment(ros_domain_id)
    env['ROS_LOG_DIR'] = str(tmp_path / 'ros_log')
    with watch(env) as (process, out, err):
        err.wait_for(lambda lines: any(line.startswith('watching ') for line in lines),
                     'the watching line')
        started = time.monotonic()
        process.send_signal(number)
        code = process.wait(15.0)
        assert time.monotonic() - started < 5.0
    assert code == 0, err.join()
    assert not any('Traceback' in line for line in err.join()), err.join()
    assert out.join() == []
