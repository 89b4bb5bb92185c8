"""SourceChoice (nodes/analysis_source.py): which source the analysis takes, by setting."""

from __future__ import annotations

from servo_backlash.nodes.analysis_source import Source, SourceChoice
from servo_backlash.nodes.parameters import ANALYSIS_PARAMETERS


def in_use(choice: SourceChoice) -> Source:
    return choice.in_use  # read anew each time (mypy would narrow the property)


def test_the_settings_are_the_parameter_choices() -> None:
    spec, = (spec for spec in ANALYSIS_PARAMETERS if spec.name == 'source')
    assert tuple(source.value for source in Source) == spec.choices
    assert SourceChoice(str(spec.default)).setting is Source.AUTO


def test_auto_takes_events_while_published_and_once_one_came() -> None:
    choice = SourceChoice('auto')
    assert in_use(choice) is Source.SAMPLES
    assert choice.publisher(True)  # appeared: the chain restarts
    assert in_use(choice) is Source.EVENTS
    assert not choice.publisher(True)
    assert not choice.publisher(False)
    assert in_use(choice) is Source.SAMPLES
    assert choice.event()
    assert in_use(choice) is Source.EVENTS  # an event came: events from now on
    assert not choice.publisher(False) and in_use(choice) is Source.EVENTS


def test_a_fixed_setting_is_what_is_in_use() -> None:
    events, samples = SourceChoice('events'), SourceChoice('samples')
    assert in_use(events) is Source.EVENTS and events.event()
    assert in_use(samples) is Source.SAMPLES and not samples.event()
    samples.publisher(True)
    assert in_use(samples) is Source.SAMPLES
    samples.setting = Source.AUTO  # set at run time: no event came, but a publisher is there
    assert in_use(samples) is Source.EVENTS
