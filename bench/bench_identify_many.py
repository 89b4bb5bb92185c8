"""``servo-backlash identify FILE ... --json --jobs N``: recordings identified per minute.

Records: ``--files`` MCAP files of our recorder's layout (``test/cli/analyze_samples.py``'s
``write_recording``), each ``simulate_at`` over ``--duration`` s of 1 kHz stamps jittered by
±0.2 ms through the project's encoder (12 bit, σ = 0.3 mrad, the file's seed); T_m = 1 s,
α = 1 rad, K cycling over {2, 4, 10} and C/α over {0, 1, 2.5}; a 4 rad step at 0.5 s. Each
``--jobs`` value runs the CLI once as a subprocess on all files (its wall time, start-up and
the worker processes included) and checks that every line of its JSON Lines is a fit.

Run: ``.venv/bin/python bench/bench_identify_many.py [--files 8] [--duration 15]
[--jobs 1 2]``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'test' / 'cli'))
sys.path.insert(0, str(ROOT / 'test' / 'core'))

from analyze_samples import jittered_times, write_recording  # noqa: E402

from servo_backlash.core.model.params import PlantParams  # noqa: E402
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT  # noqa: E402
from servo_backlash.core.model.simulate import simulate_at  # noqa: E402

GAINS = (2.0, 4.0, 10.0)
RATIOS = (0.0, 1.0, 2.5)


def write_files(folder: Path, count: int, duration: float) -> list[Path]:
    paths = []
    for index in range(count):
        params = PlantParams(GAINS[index % 3], 1.0, RATIOS[(index // 3) % 3], 1.0)
        times = jittered_times(duration, 1000.0, seed=index)
        run = simulate_at(params, [0.5], [4.0], times,
                          encoder=Encoder(TWELVE_BIT, 3e-4, index))
        paths.append(write_recording(folder / f'servo_{index:02d}.mcap', run,
                                     inputs=((0.5, 4.0),)))
    return paths


def run_cli(paths: list[Path], jobs: int) -> tuple[float, int]:
    """Wall time [s] of one CLI run and the number of files it identified."""
    command = [str(Path(sys.executable).with_name('servo-backlash')), 'identify',
               *map(str, paths), '--json', '--jobs', str(jobs)]
    began = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - began
    lines = [json.loads(line) for line in done.stdout.splitlines()]
    fitted = sum(1 for line in lines if line.get('parameters') is not None)
    if done.returncode != 0 or fitted != len(paths):
        print(done.stderr, file=sys.stderr)
    return wall, fitted


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--files', type=int, default=8)
    parser.add_argument('--duration', type=float, default=15.0)
    parser.add_argument('--jobs', type=int, nargs='+', default=[1, 2])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        paths = write_files(Path(folder), args.files, args.duration)
        print(f'{args.files} files of {args.duration:g} s at 1 kHz; {os.cpu_count()} CPUs; '
              f'load average {os.getloadavg()[0]:.2f}')
        print(f"{'jobs':>4} {'wall [s]':>9} {'files/min':>10} {'identified':>11}")
        for jobs in args.jobs:
            wall, fitted = run_cli(paths, jobs)
            print(f'{jobs:>4} {wall:9.2f} {60.0 * args.files / wall:10.1f} '
                  f'{fitted:>5}/{args.files:<5} (load average {os.getloadavg()[0]:.2f})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
