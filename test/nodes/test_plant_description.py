"""plant_description states the plant's input_limit and θi, and is published again when
input_limit changes, which the analysis does not take as a model change.

Judges independent of the nodes: the messages are parsed by the test listeners
(test/nodes/conftest.py, analysis_helpers.py), the recording's Metadata records by the mcap
reader.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from analysis_helpers import recording_args, running, StartAnalysis, Watcher
from harness import fresh_namespace, own_clock
from mcap.reader import make_reader
import pytest

if TYPE_CHECKING:
    from conftest import MakeListener, StartNode

pytestmark = pytest.mark.ros


@pytest.mark.parametrize(('limit', 'initial', 'command', 'new_limit'), [
    (50.0, 0.5, 3.0, 20.0),
    (1000.0, -2.25, -7.5, 8.0),
])
def test_the_description_states_input_limit_and_input_angle(
        plant_node: StartNode, make_listener: MakeListener, limit: float, initial: float,
        command: float, new_limit: float) -> None:
    namespace = fresh_namespace()
    with plant_node(*own_clock(namespace), '-p', f'input_limit:={limit!r}',
                    '-p', f'initial_input_angle:={initial!r}',
                    '-p', f'initial_motor_angle:={initial!r}',
                    '-p', f'initial_load_angle:={initial!r}') as process:
        listener = make_listener(namespace, process)
        first = listener.wait_ready()
        listener.publish_input(command)
        listener.wait_for_event('input_change')
        (result,) = listener.set_parameters({'input_limit': new_limit})
        assert result.successful, result.reason
        listener.wait_for(lambda: len(listener.descriptions) >= 2, 'the description again')
        again = listener.descriptions[1]
        (result,) = listener.set_parameters({'coulomb_friction': 1.5})
        assert result.successful, result.reason
        listener.wait_for(lambda: len(listener.descriptions) >= 3, 'the new model')
        changed = listener.descriptions[2]
    assert (first.number('input_limit'), first.number('input_angle')) == (limit, initial)
    assert (again.number('input_limit'), again.number('input_angle')) == (new_limit, command)
    # input_limit is not part of the model: same parameter set, same time origin
    assert (again.parameter_set, again.time_origin_ns) == (
        first.parameter_set, first.time_origin_ns)
    assert again.number('coulomb_friction') == first.number('coulomb_friction')
    assert changed.parameter_set == first.parameter_set + 1
    assert changed.number('coulomb_friction') == 1.5
    assert changed.number('input_limit') == new_limit


def metadata_count(path: Path, name: str) -> int:
    with path.open('rb') as stream:
        return sum(record.name == name for record in make_reader(stream).iter_metadata())


def test_the_analysis_takes_a_new_input_limit_as_no_model_change(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    """The description published again for input_limit: no new predictions, no restart, no
    new model in the recording's Metadata; a model change after it is taken."""
    directory = tmp_path / 'rec'
    with running(plant_node, analysis_node, watcher, [],
                 recording_args(directory), 'events'):
        predictions = len(watcher.predictions)
        (result,) = watcher.set_plant_parameters({'input_limit': 20.0})
        assert result.successful, result.reason
        watcher.wait_for(lambda: len(watcher.descriptions) >= 2, 'the description again')
        watcher.analysis_barrier()
        watcher.barrier()
        after_limit = len(watcher.predictions)
        (result,) = watcher.set_plant_parameters({'coulomb_friction': 1.5})
        assert result.successful, result.reason
        watcher.wait_for(lambda: len(watcher.predictions) > after_limit, 'new predictions')
        watcher.analysis_barrier()
        watcher.wait_for(lambda: watcher.analysis_status() is not None, 'diagnostics')
        status = watcher.analysis_status()
    assert watcher.descriptions[1].values['input_limit'] == '20.0'
    assert after_limit == predictions
    assert status is not None and status['plant_restarts'] == '0'
    assert metadata_count(directory / 'run.mcap', 'servo_backlash') == 2  # start + friction
