"""launch/servo.launch.py, as far as this machine allows (no `launch`/`launch_ros` wheels exist).

The file is parsed, its imports are held to the documented launch/launch_ros API, and it is run
against small stand-ins for those modules that record what it builds: the two node actions, the
parameters file, the namespace and the ``record`` override. The names it uses are checked
against the package itself (setup.py's executables, config/servo.yaml's keys, the ParamSpec
declarations). test_layout.py checks that setup.py and colcon install it.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
import importlib.util
from pathlib import Path
import sys
import types
from typing import Any
import xml.etree.ElementTree as ET

import pytest
import yaml

from servo_backlash.nodes.parameters import ANALYSIS_PARAMETERS
from test.test_layout import ENTRY_POINTS, PACKAGE, REPO

LAUNCH_FILE = REPO / 'launch' / 'servo.launch.py'

# The launch/launch_ros names the file may import: the public API of ROS 2 Jazzy's launch 3.4
# and launch_ros 0.26 (launch.actions.DeclareLaunchArgument, launch_ros.actions.Node, ...).
KNOWN_API = {
    'launch': {'LaunchDescription'},
    'launch.actions': {'DeclareLaunchArgument'},
    'launch.substitutions': {'LaunchConfiguration', 'PathJoinSubstitution'},
    'launch_ros.actions': {'Node'},
    'launch_ros.parameter_descriptions': {'ParameterValue'},
    'launch_ros.substitutions': {'FindPackageShare'},
}


@dataclass(frozen=True)
class LaunchConfiguration:
    variable_name: str


@dataclass(frozen=True)
class FindPackageShare:
    package: str


@dataclass(frozen=True)
class PathJoinSubstitution:
    substitutions: list[Any]


@dataclass(frozen=True)
class ParameterValue:
    value: Any
    value_type: Any = None


@dataclass(frozen=True)
class DeclareLaunchArgument:
    name: str
    default_value: str | None = None
    description: str | None = None
    choices: list[str] | None = None


@dataclass(frozen=True)
class Node:
    package: str
    executable: str
    name: str | None = None
    namespace: Any = None
    parameters: list[Any] = field(default_factory=list)
    output: str | None = None


@dataclass(frozen=True)
class LaunchDescription:
    entities: list[Any]


def fake_modules() -> dict[str, types.ModuleType]:
    """Stand-ins for the launch/launch_ros modules of KNOWN_API, with the classes above."""
    classes = {cls.__name__: cls for cls in (
        LaunchConfiguration, FindPackageShare, PathJoinSubstitution, ParameterValue,
        DeclareLaunchArgument, Node, LaunchDescription)}
    modules = {name: types.ModuleType(name) for name in ('launch', 'launch_ros', *KNOWN_API)}
    for module_name, names in KNOWN_API.items():
        for name in names:
            setattr(modules[module_name], name, classes[name])
    return modules


@pytest.fixture
def description(monkeypatch: pytest.MonkeyPatch) -> LaunchDescription:
    for name, module in fake_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('servo_launch', LAUNCH_FILE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = module.generate_launch_description()
    assert isinstance(result, LaunchDescription)
    return result


def of_type(description: LaunchDescription, kind: type) -> list[Any]:
    return [entity for entity in description.entities if isinstance(entity, kind)]


def node(description: LaunchDescription, executable: str) -> Node:
    found, = [n for n in of_type(description, Node) if n.executable == executable]
    return found


def test_imports_only_the_known_launch_api() -> None:
    tree = ast.parse(LAUNCH_FILE.read_text(), str(LAUNCH_FILE))
    imported: dict[str, set[str]] = {}
    for statement in ast.walk(tree):
        assert not isinstance(statement, ast.Import), 'import the names from their modules'
        if isinstance(statement, ast.ImportFrom) and statement.module != '__future__':
            assert statement.module is not None
            imported.setdefault(statement.module, set()).update(a.name for a in statement.names)
    assert imported, 'the launch file imports nothing'
    for module, names in imported.items():
        assert names <= KNOWN_API.get(module, set()), (module, names)
    functions = [s.name for s in tree.body if isinstance(s, ast.FunctionDef)]
    assert 'generate_launch_description' in functions
    # rosdep installs what package.xml names: the launch file's imports must be among them.
    manifest = ET.parse(REPO / 'package.xml').getroot()
    exec_depends = {element.text for element in manifest.findall('exec_depend')}
    assert {module.split('.')[0] for module in imported} <= exec_depends


def test_the_arguments_are_namespace_and_record(description: LaunchDescription) -> None:
    arguments = {a.name: a for a in of_type(description, DeclareLaunchArgument)}
    assert sorted(arguments) == ['namespace', 'record']
    assert arguments['namespace'].default_value == ''
    record_default = {spec.name: spec.default for spec in ANALYSIS_PARAMETERS}['record']
    assert arguments['record'].default_value == str(record_default).lower()
    assert arguments['record'].choices == ['true', 'false']
    for argument in arguments.values():
        assert argument.description


@pytest.mark.parametrize('executable, node_name', [
    ('plant_node', 'servo_plant'), ('analysis_node', 'servo_analysis')])
def test_each_node_runs_an_installed_executable(
        description: LaunchDescription, executable: str, node_name: str) -> None:
    action = node(description, executable)
    assert action.package == PACKAGE
    assert executable in ENTRY_POINTS  # setup.py's console scripts, installed to lib/PACKAGE
    assert action.name == node_name
    assert action.namespace == LaunchConfiguration('namespace')
    # Its parameters: the installed config/servo.yaml first, which has a section for it.
    parameters_file = action.parameters[0]
    assert parameters_file == PathJoinSubstitution(
        [FindPackageShare(PACKAGE), 'config', 'servo.yaml'])
    relative = Path(*parameters_file.substitutions[1:])
    config = yaml.safe_load((REPO / relative).read_text())
    assert f'/**/{node_name}' in config
    ros_node_source = (REPO / PACKAGE / 'nodes' / f'{executable}.py').read_text()
    assert f"super().__init__('{node_name}'" in ros_node_source


def test_only_the_analysis_node_takes_the_record_override(
        description: LaunchDescription) -> None:
    assert len(of_type(description, Node)) == 2
    assert len(node(description, 'plant_node').parameters) == 1
    analysis = node(description, 'analysis_node').parameters
    assert len(analysis) == 2
    assert analysis[1] == {'record': ParameterValue(LaunchConfiguration('record'), bool)}
    assert 'record' in {spec.name for spec in ANALYSIS_PARAMETERS}


def test_every_configuration_used_is_declared(description: LaunchDescription) -> None:
    declared = {a.name for a in of_type(description, DeclareLaunchArgument)}
    used: set[str] = set()

    def visit(value: Any) -> None:
        if isinstance(value, LaunchConfiguration):
            used.add(value.variable_name)
        elif isinstance(value, list | tuple):
            for item in value:
                visit(item)
        elif isinstance(value, dict):
            for item in value.values():
                visit(item)
        elif isinstance(value, ParameterValue | PathJoinSubstitution | Node):
            visit(list(vars(value).values()))

    visit(description.entities)
    assert used == declared
