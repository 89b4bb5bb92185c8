"""``analyze_recording``: the half cycles of one recording and how its run ended, typed.

One call reads the file once (``load_recording``), takes the model from the options or the
file, finds the half cycles (``core.halfcycles.run_analysis``) and the ending
(``core.halfcycles.run_ending``: at rest, a sustained oscillation, or neither) in the window
read; ``RecordingAnalysis.document()`` is the JSON ``analyze`` prints (docs/cli.md#from-python).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import stat

import numpy as np

from servo_backlash.core.halfcycles.analyzer import AnalyzedHalfCycle
from servo_backlash.core.halfcycles.run_analysis import (
    analyze_events,
    moved_half_cycles,
    RunAnalysis,
    sample_analysis,
    SampleAnalysis,
)
from servo_backlash.core.halfcycles.run_ending import model_at, run_ending, RunWindow
from servo_backlash.core.model.params import PlantParams
from servo_backlash.recording.errors import condition_note, empty_file, RecordingError
from servo_backlash.recording.load import load_recording, Recording, RecordingOptions
from servo_backlash.recording.mcap_scan import Progress
from servo_backlash.recording.reader import resolve_topic, STATUS

__all__ = ['AnalyzeOptions', 'RecordingAnalysis', 'analyze_recording', 'AnalysisError',
           'MissingModel', 'MODEL_QUANTITIES', 'ROW_KEYS', 'SOURCES']

SOURCES = ('auto', 'events', 'samples')
MODEL_QUANTITIES = ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
                    'backlash_half_width')
# Model quantities a file may lack (files written before them): PlantParams' default then.
OPTIONAL_QUANTITIES = ('input_offset',)
ROW_KEYS = ('t_start', 't_end', 'amplitude', 'decrement', 'half_period', 'predicted_decrement',
            'predicted_half_period', 'input_angle', 'outcome')


class AnalysisError(RecordingError):
    """A recording that cannot be analyzed as asked; the message names the file."""


class MissingModel(AnalysisError):
    """The model is neither given nor in the file; ``missing`` names the quantities."""

    def __init__(self, message: str, missing: tuple[str, ...]) -> None:
        super().__init__(message)
        self.missing = missing


class BadStoredModel(AnalysisError):
    """A stored model value that is not a number; ``quantity`` names it."""

    def __init__(self, message: str, quantity: str) -> None:
        super().__init__(message)
        self.quantity = quantity


@dataclass(frozen=True)
class AnalyzeOptions:
    """How to analyze a recording.

    Attributes:
        recording: topics, joints and window (``RecordingOptions``).
        source: 'auto' (the exact events when the file has usable ones, else the samples),
            'events' or 'samples'.
        velocity_constant [1/s] K, motor_time_constant [s] T_m, coulomb_friction [rad/s] C,
            backlash_half_width [rad] α, input_offset [rad] θ_d: the model; None takes the
            file's (θ_d: 0 when the file has none).
        noise_level: σ [rad] of the angle noise for the sample detector (None: estimated).
    """

    recording: RecordingOptions = field(default_factory=RecordingOptions)
    source: str = 'auto'
    velocity_constant: float | None = None
    motor_time_constant: float | None = None
    coulomb_friction: float | None = None
    backlash_half_width: float | None = None
    noise_level: float | None = None
    input_offset: float | None = None


@dataclass(frozen=True)
class RecordingAnalysis:
    """What one recording holds: its data, the model used and the analysis of the run.

    Attributes:
        recording: the data read (``Recording``).
        params: the model used.
        run: half cycles and ending (``core.halfcycles.run_analysis.RunAnalysis``).
        observe: 'motor' or 'load': the angle the half cycles are of.
        reason: why there is no half cycle (None when there is one).
        noise_sigma, noise_quantum: σ [rad] and count q [rad] the sample detector used
            (given or found; NaN when the half cycles come from the exact events).
        input_moved: half cycles left out because θi moved during them (a trajectory's
            samples; counted from the exact events, None from samples, where the detector
            restarts at each sample without counting).
    """

    recording: Recording
    params: PlantParams
    run: RunAnalysis
    observe: str
    reason: str | None
    noise_sigma: float = math.nan
    noise_quantum: float = math.nan
    sample_warnings: tuple[str, ...] = ()
    input_moved: int | None = 0

    @property
    def warnings(self) -> tuple[str, ...]:
        """The reader's warnings, then the sample detector's."""
        return self.recording.warnings + self.sample_warnings

    @property
    def half_cycles(self) -> tuple[AnalyzedHalfCycle, ...]:
        return self.run.half_cycles

    @property
    def source(self) -> str:
        return self.run.source

    def rows(self) -> list[dict[str, object]]:
        """One dict per half cycle with the ``ROW_KEYS``."""
        rows = []
        for cycle in self.half_cycles:
            doc = cycle.as_dict()
            rows.append({key: doc[key] for key in ROW_KEYS})
        return rows

    def left_out(self) -> dict[str, object]:
        """The half cycles left out because the input moved (a trajectory), and why."""
        moves = int(self.recording.trajectory_time.size)
        return {'input_moved': self.input_moved, 'trajectory_samples': moves,
                'reason': None if not moves else (
                    'eq. (28) is for a constant input: a half cycle during which a '
                    'trajectory moved the input is not reported' + (
                        '' if self.input_moved is not None else
                        ' (from samples the chain restarts at each trajectory sample; the '
                        'half cycles so left out are not counted)'))}

    def document(self) -> dict[str, object]:
        """The JSON document: ``half_cycles`` (rows) and ``summary``."""
        rec = self.recording
        return {'half_cycles': self.rows(), 'summary': {
            **self.run.summary_dict(), 'file': rec.path, 'truncated': rec.truncated,
            'reason': self.reason, 'observe': self.observe, 'input_source': rec.input_source,
            'final_input': rec.final_input(), 'rejected_inputs': rec.rejected_inputs,
            'time_source': rec.time_source, 'sample_count': rec.sample_count,
            'first_sample_time': rec.first_sample_time,
            'parameter_sets': [item.as_dict() for item in rec.parameter_sets],
            'left_out': self.left_out(),
            'warnings': list(self.warnings),
            'noise': None if math.isnan(self.noise_sigma) else {
                'sigma': self.noise_sigma, 'quantum': self.noise_quantum}}}


def check_file(path: Path) -> None:
    """AnalysisError unless ``path`` is a non-empty regular file."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise AnalysisError(f'{path}: no such file') from None
    except OSError as error:
        raise AnalysisError(f'{path}: {error.strerror or error}') from None
    if stat.S_ISDIR(mode):
        inside = ', '.join(sorted(p.name for p in path.glob('*.mcap'))) or 'none'
        raise AnalysisError(f'{path} is a directory; give an .mcap file (.mcap files in '
                            f'it: {inside})')
    if not stat.S_ISREG(mode):
        kind = ('a character device' if stat.S_ISCHR(mode) else 'a block device'
                if stat.S_ISBLK(mode) else 'a pipe' if stat.S_ISFIFO(mode) else 'a socket'
                if stat.S_ISSOCK(mode) else 'special')
        raise AnalysisError(f'{path} is {kind}, not a regular file: not an MCAP recording')
    if os.stat(path).st_size == 0:
        raise AnalysisError(empty_file(path))


def model(options: AnalyzeOptions, stored: dict[str, str], path: str) -> PlantParams:
    """The model: each quantity from ``options``, else from ``stored`` (the file's)."""
    values: dict[str, float] = {}
    for name in MODEL_QUANTITIES + OPTIONAL_QUANTITIES:
        given = getattr(options, name)
        if given is not None:
            values[name] = given
        elif name in stored:
            try:
                values[name] = float(stored[name])
            except ValueError:
                raise BadStoredModel(f'{path}: servo_backlash metadata {name} = '
                                     f'{stored[name]!r} is not a number', name) from None
    missing = tuple(name for name in MODEL_QUANTITIES if name not in values)
    if missing:
        raise MissingModel(f'{path} has no servo_backlash metadata nor plant_description '
                           f'with the model; give {", ".join(missing)}', missing)
    try:
        return PlantParams(**values)
    except ValueError as error:
        raise AnalysisError(f'{path}: {error}') from None


def analyze_recording(path: str | os.PathLike[str], options: AnalyzeOptions | None = None,
                      progress: Progress | None = None) -> RecordingAnalysis:
    """Read ``path`` once and analyze it (AnalysisError / RecordingError: one line, naming
    the file; nothing is written)."""
    options = options or AnalyzeOptions()
    if options.source not in SOURCES:
        raise ValueError(f'source must be one of {", ".join(SOURCES)}, got {options.source!r}')
    check_file(Path(path))
    try:
        rec = load_recording(path, options.recording, progress)
    except (RecordingError, ValueError) as error:
        text = str(error)
        raise AnalysisError(text if text.startswith(str(path)) else f'{path}: {text}') from None
    params = model(options, dict(rec.stored_model), rec.path)
    sets = _model_sets(options, rec)
    if sets:
        params = model_at(sets, params, _last_time(rec))  # the model in force at the end
    source = _source(options, rec)
    observe = 'motor' if rec.motor_angle is not None else 'load'
    sigma = quantum = math.nan
    detector_warnings: tuple[str, ...] = ()
    moved: int | None = None
    if source == 'events':
        moves = [(float(t), rec.input_at(float(t))) for t in rec.trajectory_time]
        models = ([sets[k][1] if k >= 0 else params for k in rec.event_models] if sets
                  else [params] * len(rec.events))
        found = analyze_events(params, rec.events, models, moves)
        moved = moved_half_cycles(rec.events, [t for t, _ in moves])
    else:
        samples = _from_samples(options, rec, sets[0][1] if sets else params, observe, sets)
        found = list(samples.half_cycles)
        sigma, quantum = samples.noise_sigma, samples.noise_quantum
        detector_warnings = samples.warnings()
    level = options.noise_level if options.noise_level is not None else (
        None if math.isnan(sigma) else sigma)
    window = RunWindow(rec.time, rec.motor_angle, rec.load_angle, rec.events, rec.input_time,
                       rec.input_known, rec.trajectory_time, rec.final_input(), rec.input_at)
    run = run_ending(window, params, source, found, observe, level, sets,
                     options.recording.start)
    return RecordingAnalysis(rec, params, run, observe,
                             None if found or run.rests else _reason(options, rec), sigma,
                             quantum, detector_warnings, moved)


def _model_sets(options: AnalyzeOptions, rec: Recording) -> list[tuple[float, PlantParams]]:
    """(time [s], model) of each parameter set of the file, with the quantities the options
    give in place of the file's; empty when the options give the whole model, or the file's
    model is the analysis node's own (model_override), or the file states no set."""
    given = {name: getattr(options, name) for name in MODEL_QUANTITIES + OPTIONAL_QUANTITIES
             if getattr(options, name) is not None}
    whole = all(name in given for name in MODEL_QUANTITIES)
    if whole or rec.metadata.get('servo_backlash', {}).get('model_source') == 'model_override':
        return []
    try:
        return [(item.time, PlantParams(**{**item.params.as_dict(), **given}))
                for item in rec.parameter_sets]
    except ValueError as error:
        raise AnalysisError(f'{rec.path}: {error}') from None


def _last_time(rec: Recording) -> float:
    """[s] the window's last sample or event, whichever is later (-inf: neither)."""
    times = [float(rec.time[-1])] if rec.sample_count else []
    times += [offset + event.time for offset, event in rec.events[-1:]]
    return max(times, default=-math.inf)


def _source(options: AnalyzeOptions, rec: Recording) -> str:
    if options.source == 'samples':
        return 'samples'
    usable = rec.events_topic is not None and rec.events_in_file > 0
    if options.source == 'events' and not usable:
        requested = options.recording.events_topic or 'events'
        present = dict(rec.topics)
        named = resolve_topic(requested, present)
        if named is not None and present[named] != STATUS:
            raise AnalysisError(f'{rec.path}: topic {named} has type {present[named]}, '
                                f'expected {STATUS}')
        if rec.events_topic is None:
            raise AnalysisError(f'{rec.path}: no {requested} topic; topics: '
                                f'{", ".join(sorted(present))}')
        raise AnalysisError(f'{rec.path}: no usable events on {rec.events_topic} (they need '
                            'the plant_description for their time origin); try --source '
                            'samples')
    return 'events' if usable else 'samples'


def _from_samples(options: AnalyzeOptions, rec: Recording, params: PlantParams,
                  observe: str, sets: list[tuple[float, PlantParams]]) -> SampleAnalysis:
    nan = np.full(rec.time.size, np.nan)
    motor = rec.motor_angle if rec.motor_angle is not None else nan
    load = rec.load_angle if rec.load_angle is not None else nan
    try:
        return sample_analysis(
            params, rec.time, motor, load, rec.motor_velocity, rec.input_time,
            rec.input_value, rec.initial_input, noise_level=options.noise_level,
            observe=observe, model_changes=sets[1:])
    except ValueError as error:
        raise AnalysisError(f'{rec.path}: {error}') from None


def _reason(options: AnalyzeOptions, rec: Recording) -> str:
    start, end = options.recording.start, options.recording.end
    window = '' if start is None and end is None else f' between {start} s and {end} s'
    damage = f'; {condition_note(rec.problems)}' if rec.truncated else ''
    return f'no half cycle{window} ({rec.sample_count} samples read{damage})'
