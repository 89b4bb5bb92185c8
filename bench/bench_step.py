"""Wall time of ``servo-backlash step`` processes against a running plant and recording node.

Starts ``plant_node`` and ``analysis_node`` under ``/servo`` (``config/servo.yaml``, the quick
start's setup; the analysis node records into a temporary folder), runs one ``step`` to see
both up (not counted), then ``--steps`` default ``servo-backlash step VALUE --ns /servo``
processes one after the other, each with a new value (1, -2, 3, -4, ...: each one a change
the plant applies). Per process: its wall time from start to exit and its exit status. Then
the analysis node is stopped (SIGINT: it finishes the MCAP file) and the recording is read:
how many of the commanded values its ``input_angle`` topic holds, in order.

Prints the median, min and max wall time and "the recording held N of M"; the exit status is
0 either way (a report, not a test). The nodes run in a private ROS_DOMAIN_ID (leased
machine-wide, see ``servo_backlash.launching.domains``) on localhost discovery.

Run: ``.venv/bin/python -m bench.bench_step [--steps 10]``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from servo_backlash.launching.domains import run_in_domain  # noqa: E402
from servo_backlash.launching.processes import NodeProcess, ros_environment  # noqa: E402
from servo_backlash.recording import read_series  # noqa: E402

PARAMS_FILE = REPO / 'config' / 'servo.yaml'
NAMESPACE = '/servo'
FILE_NAME = 'bench_step.mcap'


def step_command() -> list[str]:
    """``servo-backlash step`` as a user runs it: the venv's console script if there is one."""
    script = Path(sys.executable).parent / 'servo-backlash'
    if script.exists():
        return [str(script), 'step']
    return [sys.executable, '-c', 'from servo_backlash.cli.main import entry_point; '
            'entry_point()', 'step']


def run_step(value: float, env: dict[str, str], timeout: float) -> tuple[float, int, str]:
    """(wall time [s], exit status, stderr) of one ``step VALUE --ns /servo`` process."""
    start = time.perf_counter()
    done = subprocess.run([*step_command(), repr(value), '--ns', NAMESPACE], env=env,
                          capture_output=True, text=True, timeout=timeout, check=False)
    return time.perf_counter() - start, done.returncode, done.stderr.strip()


def held_in_order(commanded: Sequence[float], recorded: Sequence[float]) -> int:
    """How many of ``commanded`` appear in ``recorded`` in the same order."""
    found, position = 0, 0
    for value in commanded:
        try:
            position = list(recorded).index(value, position) + 1
        except ValueError:
            continue
        found += 1
    return found


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--steps', type=int, default=10, help='step processes timed')
    parser.add_argument('--timeout', type=float, default=60.0,
                        help='longest wait for one step process [s]')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: one leased machine-wide, see '
                        'servo_backlash.launching.domains)')
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error('--steps must be at least 1')
    return run_in_domain(lambda domain: run(args, domain), args.domain_id, 'bench_step')


def run(args: argparse.Namespace, domain: int) -> int:
    env = ros_environment(domain)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO), env.get('PYTHONPATH')]))
    with tempfile.TemporaryDirectory(prefix='bench_step_') as folder:
        env['ROS_LOG_DIR'] = folder
        common = ['--params-file', str(PARAMS_FILE), '-r', f'__ns:={NAMESPACE}']
        print(f'step bench: ROS_DOMAIN_ID {domain}, {os.cpu_count()} CPUs, load '
              f'{os.getloadavg()[0]:.2f}')
        values = [float((k + 1) * (-1) ** k) for k in range(args.steps)]
        with NodeProcess('plant', common, env, log_path=Path(folder) / 'plant.log',
                         cwd=REPO) as _, NodeProcess(
                'analysis', [*common, '-p', f'output_dir:={folder}', '-p',
                             f'file_name:={FILE_NAME}'], env,
                log_path=Path(folder) / 'analysis.log', cwd=REPO) as analysis:
            seconds, code, err = run_step(0.5, env, args.timeout)
            print(f'warm-up step (nodes starting, not counted): {seconds:.2f} s, exit {code}')
            if code != 0:
                print(f'bench_step: the warm-up step failed: {err}', file=sys.stderr)
                return 0
            walls: list[float] = []
            failed = 0
            for value in values:
                seconds, code, err = run_step(value, env, args.timeout)
                walls.append(seconds)
                failed += code != 0
                print(f'step {value:g}: {seconds:.2f} s, exit {code}'
                      + (f' ({err})' if code else ''))
            analysis.stop()
        recording = Path(folder) / FILE_NAME
        held = held_in_order(values, read_series(recording).input_value.tolist())
    print(f'{args.steps} steps: wall median {statistics.median(walls):.2f} s (min '
          f'{min(walls):.2f}, max {max(walls):.2f}); {failed} failed; the recording held '
          f'{held} of {args.steps} commands in order')
    return 0


if __name__ == '__main__':
    sys.exit(main())
