"""``servo-backlash demo``: the paper's point on your screen in under a minute.

For each friction level (default C/α = 0, then 2.5; K = 4, T_m = 1, α = 1: the paper's
Fig. 12a cases) the demo starts the plant and the analysis node as two child processes (as
``ros2 run`` would; two processes also use both cores and exercise real DDS discovery), waits
until the analysis receives the plant, commands a step of θi, lets the run go on for
``--duration`` simulated seconds (by default in the plant-owns-time mode, ``time_scale``× faster
than real time), waits until the analysis node has caught up with that time (its /diagnostics
stamps), stops the analysis with SIGINT (it finishes its MCAP file), analyzes the
recording with ``analyze`` and prints its half-cycle table (measured vs eq. 28), and writes a
plot per case plus a comparison plot. Every file goes into a new run directory.

The ROS_DOMAIN_ID: ``--domain-id``, else an exported one (leased too when our runs lease it),
else a private id leased machine-wide (``domains``; docs/cli.md#demo).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
import math
import os
from pathlib import Path
import sys
import time
from typing import Any, TYPE_CHECKING

from servo_backlash.cli.common import (
    add_model_flag,
    bounded_float,
    nonnegative_float,
    positive_float,
    range_float,
    step_float,
)
from servo_backlash.cli.main import CliError
from servo_backlash.core.model.params import LIMITS, PlantParams
from servo_backlash.launching.domains import (
    DOMAIN_ID_MAX,
    DOMAIN_ID_MIN,
    from_this_process,
    lease_domain_id,
    ROS_DOMAIN_ID_MAX,
)
from servo_backlash.nodes.parameters import PLANT_PARAMETERS

if TYPE_CHECKING:
    from servo_backlash.recording.analyze import RecordingAnalysis

__all__ = ['register', 'command', 'DemoCase']


_PLANT_SPEC = {spec.name: spec for spec in PLANT_PARAMETERS}


def _plant_range(name: str) -> Callable[[str], float]:
    """argparse type: within the plant parameter ``name``'s range (parameters.py)."""
    low, high = _PLANT_SPEC[name].minimum, _PLANT_SPEC[name].maximum
    assert low is not None and high is not None
    return range_float(low, high)


# α > 0: the cases are given as C/α.
_BACKLASH = bounded_float(lambda v: 0.0 < v <= LIMITS['backlash_half_width'][1],
                          f"in (0, {LIMITS['backlash_half_width'][1]:g}]")


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'demo', help='run plant + analysis, step, record, analyze, plot',
        description=__doc__.split('\n\n')[1] if __doc__ else None)
    add_model_flag(parser, 'velocity_constant', ' (default 4)', default=4.0)
    add_model_flag(parser, 'motor_time_constant', ' (default 1)', default=1.0)
    add_model_flag(parser, 'backlash_half_width', ' (default 1)', default=1.0, type=_BACKLASH)
    parser.add_argument('--friction-ratios', type=nonnegative_float, nargs='+',
                        default=[0.0, 2.5], metavar='C_OVER_ALPHA',
                        help='C/alpha of each case (default 0 2.5)')
    parser.add_argument('--step', type=step_float, default=10.0,
                        help='input step θi [rad] (default 10 = 10 alpha)')
    parser.add_argument('--duration', type=positive_float, default=25.0,
                        help='simulated seconds after the step (default 25)')
    parser.add_argument('--time-scale', type=_plant_range('time_scale'), default=10.0,
                        help='simulated seconds per wall second (default 10)')
    parser.add_argument('--real-time', action='store_true',
                        help='run in real time on the system clock (no /clock)')
    parser.add_argument('--publish-rate', type=_plant_range('publish_rate'), default=100.0,
                        help='joint_states samples per simulated second (default 100)')
    parser.add_argument('--out', type=Path, default=Path('demo_output'),
                        help='parent directory of the run directory (default demo_output)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help=f'ROS_DOMAIN_ID, 0..{ROS_DOMAIN_ID_MAX} (default: the exported '
                        'ROS_DOMAIN_ID, else one no other run of ours holds, leased '
                        'machine-wide while the demo runs)')
    parser.add_argument('--timeout', type=positive_float, default=60.0,
                        help='seconds to wait for the nodes (default 60)')
    parser.set_defaults(handler=command)


@dataclass(frozen=True)
class DemoCase:
    """One run of the demo: its model, files and analysis of the recording."""

    params: PlantParams
    recording: Path
    plot: Path
    analysis: RecordingAnalysis


def _node_args(args: argparse.Namespace, params: PlantParams) -> tuple[list[str], list[str]]:
    plant = [f'{name}:={value!r}' for name, value in params.as_dict().items()]
    plant.append(f'publish_rate:={args.publish_rate!r}')
    default = _PLANT_SPEC['input_limit'].default
    assert isinstance(default, float)
    limit = max(default, abs(args.step))
    plant.append(f'input_limit:={limit!r}')  # the plant takes any --step
    analysis = []
    if not args.real_time:
        plant += ['publish_clock:=true', f'time_scale:={args.time_scale!r}']
        analysis.append('use_sim_time:=true')
    return plant, analysis


def _with_p(values: list[str]) -> list[str]:
    return [item for value in values for item in ('-p', value)]


class _AnalysisWatch:
    """What the analysis node reports on /diagnostics: whether it has the plant's model and
    records (``ready``), and how far its clock got (``clock`` [s], the reports' header stamp:
    sim time with use_sim_time). Messages are handled in arrival order, so once its clock has
    passed a time it has recorded what the plant published before that time."""

    def __init__(self, commander: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.commander = commander
        self.ready = False
        self.clock = -math.inf
        self._subscription = commander.node.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:  # named '<node name>: half cycles' (fully qualified)
            if status.hardware_id != 'servo_analysis' and 'servo_analysis' not in status.name:
                continue
            stamp = msg.header.stamp
            self.clock = max(self.clock, stamp.sec + stamp.nanosec * 1e-9)
            values = {item.key: item.value for item in status.values}
            level = int.from_bytes(status.level) if isinstance(status.level, bytes) else int(
                status.level)
            if level == 0 and int(values.get('messages_recorded', '0')) > 0:
                self.ready = True

    def wait(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``condition()``; False after ``timeout`` s of wall time."""
        end = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > end:
                return False
            self.commander.spin_for(0.05)
        return True

    def close(self) -> None:
        self.commander.node.destroy_subscription(self._subscription)


def case_params(args: argparse.Namespace, ratio: float) -> PlantParams:
    """The model of the case C/α = ``ratio`` (ValueError if out of range)."""
    return PlantParams(args.gain, args.time_constant, ratio * args.backlash, args.backlash)


def starting_line(args: argparse.Namespace, ratio: float, domain_id: int) -> str:
    """The line a case starts with: its model and the ROS_DOMAIN_ID, and where that came from
    (``args.domain_origin``, set by ``command``)."""
    origin = getattr(args, 'domain_origin', '')
    return (f'--- K = {args.gain:g}, C/alpha = {ratio:g}: starting plant and analysis '
            f'(ROS_DOMAIN_ID {domain_id}{", " + origin if origin else ""})')


def run_case(args: argparse.Namespace, ratio: float, run_dir: Path, domain_id: int) -> DemoCase:
    from servo_backlash.cli.analyze import analyze_or_fail, plot_analysis
    from servo_backlash.launching.processes import NodeProcess, ros_environment
    from servo_backlash.nodes.commander import Commander, NoSubscriber

    params = case_params(args, ratio)
    name = f'K{args.gain:g}_C{ratio:g}'
    recording = run_dir / f'{name}.mcap'
    plant_args, analysis_args = _node_args(args, params)
    analysis_args += [f'output_dir:={run_dir}', f'file_name:={recording.name}']
    env = ros_environment(domain_id)
    print(starting_line(args, ratio, domain_id), flush=True)
    with NodeProcess('plant', _with_p(plant_args), env, str(run_dir / f'{name}_plant.log')) \
            as plant, NodeProcess('analysis', _with_p(analysis_args), env,
                                  str(run_dir / f'{name}_analysis.log')) as analysis, \
            Commander(use_sim_time=not args.real_time, domain_id=domain_id) as commander:
        try:
            commander.wait_for_plant(args.timeout, also=('servo_analysis',),
                                     alive=lambda: plant.running() and analysis.running())
        except NoSubscriber as error:
            for node, process in (('plant', plant), ('analysis', analysis)):
                if not process.running():
                    raise CliError(f'the {node} node exited at start-up; see '
                                   f'{run_dir / f"{name}_{node}.log"}') from None
            raise CliError(str(error)) from None
        watch = _AnalysisWatch(commander)
        try:
            _run_step(args, commander, watch, plant, analysis, run_dir)
        finally:
            watch.close()
        if analysis.stop() != 0:
            raise CliError(f'the analysis node failed; see {run_dir / (name + "_analysis.log")}')
    from servo_backlash.recording.analyze import AnalyzeOptions

    analyzed = analyze_or_fail(recording, AnalyzeOptions())
    plot = run_dir / f'{name}.png'
    plot_analysis(analyzed, plot)
    return DemoCase(params, recording, plot, analyzed)


def _run_step(args: argparse.Namespace, commander: Any, watch: _AnalysisWatch, plant: Any,
              analysis: Any, run_dir: Path) -> None:
    """Once the analysis is ready: step θi, run ``--duration`` s, and wait until the analysis
    node has caught up with the end (a loaded machine can leave it seconds behind the plant;
    stopping it then would cut that backlog off its recording)."""
    if not watch.wait(lambda: watch.ready, args.timeout):
        raise CliError(f'the analysis node did not get ready within {args.timeout:g} s')
    if not (plant.running() and analysis.running()):
        raise CliError(f'a node exited early; see the logs in {run_dir}')
    start = commander.now()
    commander.send(args.step)
    print(f'step theta_i = {args.step:g} rad at t = {start:.3f} s; running '
          f'{args.duration:g} s', flush=True)
    run_wall = args.duration / (1.0 if args.real_time else args.time_scale)
    end = start + args.duration
    try:
        commander.wait_until(end, run_wall * 3 + 30)
    except TimeoutError as error:
        raise CliError(str(error)) from None
    if not watch.wait(lambda: watch.clock >= end, run_wall + 10.0):
        print(f'warning: the analysis node is {end - watch.clock:.2f} s behind the plant; its '
              'recording ends early (a lower --time-scale gives it time)', file=sys.stderr,
              flush=True)


def command(args: argparse.Namespace) -> int:
    if args.domain_id is not None and not 0 <= args.domain_id <= ROS_DOMAIN_ID_MAX:
        raise CliError(f'--domain-id must be in 0..{ROS_DOMAIN_ID_MAX}, got {args.domain_id}')
    for ratio in args.friction_ratios:  # every case's model, before anything starts
        try:
            case_params(args, ratio)
        except ValueError as error:
            raise CliError(f'--friction-ratios {ratio:g}: {error}') from None
    if args.out.exists() and not args.out.is_dir():
        raise CliError(f'--out {args.out} exists and is not a directory')
    if args.domain_id is not None:
        args.domain_origin = 'from --domain-id'
        return run_demo(args, args.domain_id)
    exported = exported_domain_id()
    if exported is not None:
        args.domain_origin = 'the exported one'
        if not DOMAIN_ID_MIN <= exported <= DOMAIN_ID_MAX:  # (ids our runs never lease)
            return run_demo(args, exported)
    else:
        args.domain_origin = 'a private one leased for the demo'
    candidates = [exported] if exported is not None else from_this_process()
    try:  # held while the demo runs: no other demo, test run or benchmark gets it
        lease = lease_domain_id(candidates)
    except RuntimeError as error:
        if exported is not None:
            raise CliError(f'the exported ROS_DOMAIN_ID {exported} is held by another demo, '
                           'test run or benchmark of ours; unset ROS_DOMAIN_ID for a free one, '
                           'or pass --domain-id') from None
        raise CliError(f'{error}; pass --domain-id') from None
    with lease:
        return run_demo(args, lease.domain_id)


def exported_domain_id() -> int | None:
    """The ROS_DOMAIN_ID of the environment (None: unset or empty, as for ROS); CliError for
    one the nodes cannot take."""
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return None
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= ROS_DOMAIN_ID_MAX:
        raise CliError(f'the exported ROS_DOMAIN_ID {text!r} is not an id in '
                       f'0..{ROS_DOMAIN_ID_MAX}; unset it, or pass --domain-id')
    return value


def what_it_shows(friction_ratios: Sequence[float]) -> str:
    """The demo's closing line for the cases run (C/α of each): a sentence for backlash alone
    only if a case had C = 0, one for Coulomb friction only if a case had C > 0."""
    parts = []
    if any(ratio == 0.0 for ratio in friction_ratios):
        parts.append('backlash alone (C/alpha = 0) lets the servo ring (each half cycle keeps '
                     'most of its amplitude)')
    friction = sorted({ratio for ratio in friction_ratios if ratio > 0.0})
    if friction:
        parts.append(f'Coulomb friction (C/alpha = {", ".join(f"{r:g}" for r in friction)}) '
                     'damps it and stops it inside the dead band C/K')
    return 'What it shows: ' + '; '.join(parts) + '.'


def run_demo(args: argparse.Namespace, domain_id: int) -> int:
    """The demo's cases in ROS_DOMAIN_ID ``domain_id``; the exit status."""
    from servo_backlash.cli.analyze import print_table

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    run_dir = args.out / datetime.now().strftime('run_%Y%m%d_%H%M%S')
    suffix = 1
    while run_dir.exists():
        run_dir = run_dir.with_name(f'{run_dir.name.split("-")[0]}-{suffix}')
        suffix += 1
    try:
        run_dir.mkdir(parents=True)
    except OSError as error:
        raise CliError(f'cannot create the run directory {run_dir}: {error}') from None
    cases = [run_case(args, ratio, run_dir, domain_id) for ratio in args.friction_ratios]
    for case in cases:
        print(f'\n=== K = {case.params.velocity_constant:g}, C/alpha = '
              f'{case.params.friction_ratio:g} (recording {case.recording})')
        print_table(case.analysis.document())
    comparison = run_dir / 'comparison.png'
    from servo_backlash.plotting.demo import plot_comparison
    plot_comparison(comparison, [(c.params, c.analysis) for c in cases], args.step)
    print('\n' + what_it_shows([case.params.friction_ratio for case in cases]))
    print(f'\nfiles in {run_dir}:')
    for case in cases:
        print(f'  {case.recording}  (MCAP: servo-backlash analyze {case.recording})')
        print(f'  {case.plot}')
    print(f'  {comparison}')
    print(f'  logs: {run_dir}/*.log')
    return 0
