"""config/arm.yaml starts a three-joint plant with the parameters it states, and a joint's
block merged into a copy (what ``identify --joint --params-out`` writes) is what a second
plant started with that copy holds. Judged by the plant's own plant_description per joint."""

from __future__ import annotations

from pathlib import Path
import shutil
from typing import TYPE_CHECKING

import pytest
import yaml

from servo_backlash.cli.params_file import write_joint
from servo_backlash.nodes.joints import PHYSICS_NAMES
from servo_backlash.nodes.parameters import PLANT_PARAMETERS

if TYPE_CHECKING:
    from conftest import StartNode

from harness import fresh_namespace, own_clock
from test_joints import JointListener

pytestmark = pytest.mark.ros

ARM = Path(__file__).resolve().parents[2] / 'config' / 'arm.yaml'
JOINTS = ('shoulder', 'elbow', 'wrist')
IDENTIFIED = [('velocity_constant', 5.5), ('motor_time_constant', 0.75),
              ('coulomb_friction', 0.125), ('backlash_half_width', 0.3)]


def stated(path: Path, joint: str, name: str) -> float:
    """The value the file gives ``joint``'s ``name``: its own, else the top level's, else
    the plant's default."""
    section = yaml.safe_load(path.read_text())['/**/servo_plant']['ros__parameters']
    default = next(spec.default for spec in PLANT_PARAMETERS if spec.name == name)
    return float(section.get(joint, {}).get(name, section.get(name, default)))


def described(plant_node: StartNode, path: Path) -> dict[str, dict[str, float]]:
    """Each joint's model as the plant started with ``path`` describes it."""
    namespace = fresh_namespace()
    with plant_node(*own_clock(namespace), '--params-file', str(path)) as process:
        listener = JointListener(namespace, process)
        try:
            listener.wait_for(lambda: all(listener.joint_descriptions(j) for j in JOINTS),
                              'the three joints described')
            return {joint: {name: listener.joint_descriptions(joint)[0].number(name)
                            for name in PHYSICS_NAMES} for joint in JOINTS}
        finally:
            listener.close()


def test_the_arm_config_and_a_merged_joint_block_reach_the_plant(
        plant_node: StartNode, ros_domain_id: int, tmp_path: Path) -> None:
    first = described(plant_node, ARM)
    for joint in JOINTS:
        assert first[joint] == {name: stated(ARM, joint, name) for name in PHYSICS_NAMES}
    assert first['shoulder']['velocity_constant'] == 10.0
    assert first['shoulder']['coulomb_friction'] == 0.0
    assert len({tuple(model.values()) for model in first.values()}) == 3
    copy = tmp_path / 'arm.yaml'
    shutil.copy(ARM, copy)
    write_joint(copy, 'elbow', IDENTIFIED, lambda text: text)
    second = described(plant_node, copy)
    assert second['elbow'] == {**first['elbow'], **dict(IDENTIFIED)}
    assert second['shoulder'] == first['shoulder'] and second['wrist'] == first['wrist']
