"""The venv install: pip puts the console scripts in <env>/bin, and the pins are what is installed.

setup.cfg sends ``setup.py install``/``develop`` scripts to lib/servo_backlash (for ``ros2 run``);
pip builds a wheel instead and writes the scripts itself, so ``pip install -e .`` must still give
``.venv/bin/servo-backlash``. Installing into ``--prefix P`` uses the same scheme as a venv
(``P/bin``, ``P/lib/python3.11/site-packages``) without creating one.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
import importlib.metadata
import importlib.util
import os
from pathlib import Path
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

import servo_backlash
from test.test_layout import copy_source, ENTRY_POINTS, PACKAGE, REPO, run


def require_build_backend() -> None:
    """``--no-build-isolation`` builds with this environment's setuptools (+ wheel if < 70.1)."""
    setuptools_version = importlib.metadata.version('setuptools')
    major, minor = (int(part) for part in setuptools_version.split('.')[:2])
    if (major, minor) < (70, 1) and importlib.util.find_spec('wheel') is None:
        pytest.skip(f'setuptools {setuptools_version} needs wheel to build: run make venv')


@pytest.mark.parametrize('editable', [True, False], ids=['editable', 'wheel'])
def test_pip_install_puts_scripts_in_bin(tmp_path: Path, editable: bool) -> None:
    require_build_backend()
    source = copy_source(tmp_path / 'src')
    prefix = tmp_path / 'prefix'
    # --ignore-installed: without it pip would first uninstall the venv's own servo_backlash.
    run([sys.executable, '-m', 'pip', 'install', '--ignore-installed', '--no-index', '--no-deps',
         '--no-build-isolation', '--disable-pip-version-check', '--no-warn-script-location',
         '--prefix', str(prefix), *(['-e'] if editable else []), str(source)], cwd=tmp_path)
    for name in ENTRY_POINTS:
        script = prefix / 'bin' / name
        assert script.is_file() and os.access(script, os.X_OK), script
    assert not (prefix / 'lib' / PACKAGE).exists()
    if not editable:
        # A wheel carries the data files too (an editable install does not: code must not
        # look config/ up through the ament index when run from the venv).
        marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
        assert marker.is_file()
        assert (prefix / 'share' / PACKAGE / 'package.xml').is_file()

    # Which servo_backlash the prefix imports: the source tree itself when editable.
    site_dir, = prefix.glob('lib/python*/site-packages')
    probe = (f'import site; site.addsitedir({str(site_dir)!r}); import servo_backlash; '
             'print(servo_backlash.__file__)')
    where = run([sys.executable, '-S', '-c', probe], cwd=tmp_path).strip()
    installed_copy = site_dir / PACKAGE / '__init__.py'
    assert Path(where) == (source / PACKAGE / '__init__.py' if editable else installed_copy)
    assert installed_copy.exists() != editable

    output = run([str(prefix / 'bin' / 'servo-backlash'), '--version'], cwd=tmp_path,
                 env=dict(os.environ, PYTHONPATH=str(site_dir if not editable else source)))
    assert output.split() == ['servo-backlash', servo_backlash.__version__]


# The project venv (make venv) -------------------------------------------------------------------

def require_project_venv() -> None:
    """These tests describe REPO/.venv; elsewhere (a ROS install, colcon test) they do not hold."""
    if Path(sys.prefix).resolve() != (REPO / '.venv').resolve():
        pytest.skip(f'not running in the project venv {REPO / ".venv"} (sys.prefix {sys.prefix})')


@dataclass(frozen=True)
class Pin:
    name: str
    version: str
    origin: str


_PIN = re.compile(r'(?P<name>[A-Za-z0-9][A-Za-z0-9._-]*)(\[[A-Za-z0-9,._-]+\])?==(?P<version>\S+)')


def read_pins(path: Path) -> list[Pin]:
    """Every requirement of ``path`` (following ``-r``), each of which must be an exact pin."""
    pins: list[Pin] = []
    for number, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.split('#', 1)[0].strip()
        if not line:
            continue
        if line.startswith('-r '):
            pins.extend(read_pins(path.parent / line[3:].strip()))
            continue
        match = _PIN.fullmatch(line)
        assert match, f'{path.name}:{number}: not an exact pin: {raw!r}'
        pins.append(Pin(match['name'], match['version'], f'{path.name}:{number}'))
    return pins


DEV_PINS = read_pins(REPO / 'requirements-dev.txt')


def test_requirements_dev_includes_runtime_pins() -> None:
    runtime = read_pins(REPO / 'requirements.txt')
    assert runtime and set(runtime) <= set(DEV_PINS)
    names = [pin.name.lower() for pin in DEV_PINS]
    assert len(names) == len(set(names)), 'a package is pinned twice'


@pytest.mark.parametrize('pin', DEV_PINS, ids=[pin.name for pin in DEV_PINS])
def test_environment_matches_pin(pin: Pin) -> None:
    """The running environment is the pinned one (make venv reinstalls when a pin changes)."""
    require_project_venv()
    try:
        installed = importlib.metadata.version(pin.name)
    except importlib.metadata.PackageNotFoundError:
        pytest.fail(f'{pin.name} ({pin.origin}) is not installed: run make venv')
    assert installed == pin.version, f'{pin.origin}: pinned {pin.version}, installed {installed}'


def test_editable_install_of_this_tree() -> None:
    """In the venv the package is this source tree, installed editable (make venv)."""
    require_project_venv()
    try:
        distribution = importlib.metadata.distribution(PACKAGE)
    except importlib.metadata.PackageNotFoundError:
        pytest.fail(f'{PACKAGE} is not installed in {sys.prefix}: run make venv')
    assert distribution.version == servo_backlash.__version__
    scripts = {ep.name: ep.value for ep in distribution.entry_points
               if ep.group == 'console_scripts'}
    assert scripts == ENTRY_POINTS
    bin_dir = Path(sys.executable).parent
    for name in ENTRY_POINTS:
        assert (bin_dir / name).is_file(), bin_dir / name
    where = subprocess.run(
        [sys.executable, '-c', 'import servo_backlash; print(servo_backlash.__file__)'],
        cwd=Path('/'), capture_output=True, text=True, check=True).stdout.strip()
    assert Path(where) == REPO / PACKAGE / '__init__.py'


# Every third-party import of the package is declared -------------------------------------------

# Top-level module -> (rosdep key in package.xml, requirement in requirements.txt). None: not
# declared there, because it comes with another declared package (ROS messages and libraries
# with ros-jazzy-rclpy) or has no rosdep key (the MCAP stack and numba are pip-only on a ROS
# install).
DECLARED_IMPORTS: dict[str, tuple[str | None, str | None]] = {
    'rclpy': ('rclpy', 'ros-jazzy-rclpy'),
    'std_msgs': ('std_msgs', 'ros-jazzy-common-interfaces'),
    'sensor_msgs': ('sensor_msgs', 'ros-jazzy-common-interfaces'),
    'std_srvs': ('std_srvs', 'ros-jazzy-common-interfaces'),
    'diagnostic_msgs': ('diagnostic_msgs', 'ros-jazzy-common-interfaces'),
    'trajectory_msgs': ('trajectory_msgs', 'ros-jazzy-common-interfaces'),
    'rosgraph_msgs': ('rosgraph_msgs', None),
    'builtin_interfaces': ('builtin_interfaces', None),
    'rcl_interfaces': ('rcl_interfaces', None),
    'ament_index_python': ('ament_index_python', None),
    'numpy': ('python3-numpy', 'numpy'),
    'scipy': ('python3-scipy', 'scipy'),
    'matplotlib': ('python3-matplotlib', 'matplotlib'),
    'yaml': ('python3-yaml', 'PyYAML'),
    'mcap': (None, 'mcap'),
    'mcap_ros2': (None, 'mcap-ros2-support'),
    'lz4': (None, 'lz4'),
    'zstandard': (None, 'zstandard'),
    'backports': (None, 'backports.zstd'),
    'numba': (None, 'numba'),  # optional on a ROS install (engine='compiled'): pip only
}


def third_party_imports(package_dir: Path, root: Path = REPO) -> dict[str, set[str]]:
    """Top-level modules imported anywhere in ``package_dir`` (lazy imports too) -> files."""
    found: dict[str, set[str]] = {}
    for path in sorted(package_dir.rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [node.module]
            else:
                continue
            for module in modules:
                top = module.split('.')[0]
                if top not in sys.stdlib_module_names and top not in (PACKAGE, '__future__'):
                    found.setdefault(top, set()).add(str(path.relative_to(root)))
    return found


def test_every_third_party_import_is_declared() -> None:
    manifest = ET.parse(REPO / 'package.xml').getroot()
    exec_depends = {element.text for element in manifest.findall('exec_depend')}
    requirements = {pin.name.lower() for pin in read_pins(REPO / 'requirements.txt')}
    problems = []
    for module, files in sorted(third_party_imports(REPO / PACKAGE).items()):
        if module not in DECLARED_IMPORTS:
            problems.append(f'{module} (imported in {sorted(files)}) is undeclared: add it to '
                            'package.xml and/or requirements.txt, and to DECLARED_IMPORTS')
            continue
        rosdep_key, requirement = DECLARED_IMPORTS[module]
        if rosdep_key is not None and rosdep_key not in exec_depends:
            problems.append(f'{module}: package.xml lacks <exec_depend>{rosdep_key}')
        if requirement is not None and requirement.lower() not in requirements:
            problems.append(f'{module}: requirements.txt lacks {requirement}')
    assert not problems, '\n'.join(problems)


def test_third_party_imports_finds_imports(tmp_path: Path) -> None:
    package = tmp_path / PACKAGE
    package.mkdir()
    (package / 'a.py').write_text(
        'from __future__ import annotations\nimport os, numpy.linalg\nfrom . import b\n'
        'def f() -> None:\n    from rclpy.node import Node\n')
    found = third_party_imports(package, root=tmp_path)
    assert found == {'numpy': {f'{PACKAGE}/a.py'}, 'rclpy': {f'{PACKAGE}/a.py'}}
