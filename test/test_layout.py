"""The package installs in the ROS 2 (ament_python) layout, the way colcon installs it.

colcon's ament_python build runs ``setup.py install --prefix P
--single-version-externally-managed --record F``; ``ros2 run servo_backlash plant_node`` then
needs ``P/lib/servo_backlash/plant_node``, the ament index marker and
``P/share/servo_backlash/package.xml``.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest

import servo_backlash

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'servo_backlash'
ENTRY_POINTS = {
    'servo-backlash': 'servo_backlash.cli.main:entry_point',
    'plant_node': 'servo_backlash.nodes.plant_node:main',
    'analysis_node': 'servo_backlash.nodes.analysis_node:main',
}
EXEC_DEPENDS = (
    'rclpy', 'std_msgs', 'sensor_msgs', 'std_srvs', 'diagnostic_msgs', 'rosgraph_msgs',
    'trajectory_msgs',
    'builtin_interfaces', 'rcl_interfaces', 'ament_index_python', 'launch', 'launch_ros',
    'python3-numpy', 'python3-scipy', 'python3-matplotlib', 'python3-yaml',
)
# A yaml file added to the copy, so that the config/*.yaml rule is exercised whatever config/
# holds in the repo.
PROBE_YAML = 'layout_probe.yaml'
LAUNCH_FILE = 'servo.launch.py'
BUILD_TIMEOUT_S = 120


def copy_source(destination: Path) -> Path:
    """Copy what a clone holds of the package (no venv, caches or build output)."""
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '*.egg-info', 'build')
    destination.mkdir(parents=True)
    for name in ('servo_backlash', 'resource', 'config', 'launch'):
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, destination / name, ignore=ignore)
    # pyproject.toml too: a [project] table in it would change what setuptools installs.
    for name in ('setup.py', 'setup.cfg', 'package.xml', 'pyproject.toml', 'README.md'):
        if (REPO / name).is_file():
            shutil.copy2(REPO / name, destination / name)
    (destination / 'config').mkdir(exist_ok=True)
    (destination / 'config' / PROBE_YAML).write_text('probe: true\n')
    # A clone also has test/; as a package (it may get __init__.py files) it must stay out.
    (destination / 'test' / 'core').mkdir(parents=True)
    (destination / 'test' / '__init__.py').write_text('')
    (destination / 'test' / 'core' / '__init__.py').write_text('')
    return destination


def run(command: list[str], cwd: Path, env: dict[str, str] | None = None) -> str:
    """Run ``command``; fail the test with its output if it exits non-zero."""
    result = subprocess.run(
        command, cwd=cwd, env=env, capture_output=True, text=True, timeout=BUILD_TIMEOUT_S)
    if result.returncode != 0:
        pytest.fail(f'{command} exited {result.returncode}\n{result.stdout}\n{result.stderr}')
    return result.stdout


def yaml_names(source: Path) -> list[str]:
    return sorted(path.name for path in (source / 'config').glob('*.yaml'))


def launch_names(source: Path) -> list[str]:
    return sorted(path.name for path in (source / 'launch').glob('*'))


def assert_ros_layout(prefix: Path, source: Path) -> None:
    """What `ros2 run` / ament_index need under an install prefix."""
    lib = prefix / 'lib' / PACKAGE
    for executable in ENTRY_POINTS:
        assert (lib / executable).is_file(), f'{lib / executable} missing'
        assert os.access(lib / executable, os.X_OK), f'{lib / executable} not executable'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    share = prefix / 'share' / PACKAGE
    assert (share / 'package.xml').read_bytes() == (source / 'package.xml').read_bytes()
    assert PROBE_YAML in yaml_names(source)
    assert yaml_names(share) == yaml_names(source)
    # `ros2 launch servo_backlash servo.launch.py` looks in share/servo_backlash (any folder).
    assert launch_names(source) == [LAUNCH_FILE]
    assert launch_names(share) == launch_names(source)
    assert (share / 'launch' / LAUNCH_FILE).read_bytes() == (
        source / 'launch' / LAUNCH_FILE).read_bytes()


@dataclass(frozen=True)
class SetupPyInstall:
    source: Path
    prefix: Path
    record: Path


@pytest.fixture(scope='module')
def setup_py_install(tmp_path_factory: pytest.TempPathFactory) -> SetupPyInstall:
    root = tmp_path_factory.mktemp('setup_py_install')
    source = copy_source(root / 'src')
    prefix, record = root / 'prefix', root / 'install_record.txt'
    run([sys.executable, 'setup.py', 'install', '--prefix', str(prefix),
         '--single-version-externally-managed', '--record', str(record)], cwd=source)
    return SetupPyInstall(source, prefix, record)


def site_packages(prefix: Path) -> Path:
    found = [init.parent.parent for init in prefix.glob(f'**/site-packages/{PACKAGE}/__init__.py')]
    assert len(found) == 1, found
    return found[0]


def test_setup_py_install_gives_the_ros_layout(setup_py_install: SetupPyInstall) -> None:
    assert_ros_layout(setup_py_install.prefix, setup_py_install.source)
    # The ament_python convention moves the scripts out of bin/ (setup.cfg).
    assert not (setup_py_install.prefix / 'bin').exists()


def test_ament_index_finds_the_package(
        setup_py_install: SetupPyInstall, monkeypatch: pytest.MonkeyPatch) -> None:
    """How ``ros2 run servo_backlash NAME`` finds NAME: ament index, then prefix/lib/PACKAGE."""
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(setup_py_install.prefix))
    prefix = Path(get_package_prefix(PACKAGE))
    assert prefix == setup_py_install.prefix
    share = Path(get_package_share_directory(PACKAGE))
    assert share == setup_py_install.prefix / 'share' / PACKAGE
    assert sorted(path.name for path in (prefix / 'lib' / PACKAGE).iterdir()) == sorted(
        ENTRY_POINTS)


def test_setup_py_install_leaves_the_tests_out(setup_py_install: SetupPyInstall) -> None:
    site = site_packages(setup_py_install.prefix)
    assert not (site / 'test').exists()
    python = f'py{sys.version_info.major}.{sys.version_info.minor}'
    assert sorted(path.name for path in site.iterdir()) == sorted(
        [PACKAGE, f'{PACKAGE}-{servo_backlash.__version__}-{python}.egg-info'])


def test_install_record_lists_executables_and_data(setup_py_install: SetupPyInstall) -> None:
    """colcon reads the record to know (and later remove) what the package installed."""
    recorded = {Path(line) for line in setup_py_install.record.read_text().splitlines()}
    prefix = setup_py_install.prefix
    expected = {prefix / 'lib' / PACKAGE / name for name in ENTRY_POINTS} | {
        prefix / 'share' / PACKAGE / 'package.xml',
        prefix / 'share' / PACKAGE / 'config' / PROBE_YAML,
        prefix / 'share' / PACKAGE / 'launch' / LAUNCH_FILE,
        prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE,
    }
    assert expected <= recorded, expected - recorded


_METADATA_PROBE = """
import importlib.metadata, json, re, sys
site = sys.argv[1]
dist, = [d for d in importlib.metadata.distributions(path=[site])
         if re.sub(r'[-_.]+', '-', d.metadata['Name']).lower() == 'servo-backlash']
scripts = [ep for ep in dist.entry_points if ep.group == 'console_scripts']
cli, = [ep for ep in scripts if ep.name == 'servo-backlash']
function = cli.load()
print(json.dumps({
    'version': dist.version,
    'console_scripts': {ep.name: ep.value for ep in scripts},
    'cli_module_file': sys.modules[function.__module__].__file__,
}))
"""


def test_installed_metadata_and_entry_points(setup_py_install: SetupPyInstall) -> None:
    """The metadata beside the installed code: version, the three console scripts, loadable."""
    site = site_packages(setup_py_install.prefix)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(site), *filter(None, [os.environ.get('PYTHONPATH')])]))
    output = run([sys.executable, '-c', _METADATA_PROBE, str(site)],
                 cwd=setup_py_install.prefix, env=env)
    probe = json.loads(output)
    assert probe['version'] == servo_backlash.__version__
    assert probe['console_scripts'] == ENTRY_POINTS
    assert Path(probe['cli_module_file']) == site / PACKAGE / 'cli' / 'main.py'


def test_installed_cli_script_runs(setup_py_install: SetupPyInstall) -> None:
    """``P/lib/servo_backlash/servo-backlash --version``, with P's site-packages on the path."""
    site = site_packages(setup_py_install.prefix)
    env = dict(os.environ, PYTHONPATH=str(site))
    script = setup_py_install.prefix / 'lib' / PACKAGE / 'servo-backlash'
    output = run([str(script), '--version'], cwd=setup_py_install.prefix, env=env)
    assert output.split() == ['servo-backlash', servo_backlash.__version__]
    for name in ENTRY_POINTS:
        first_line = (script.parent / name).read_text().splitlines()[0]
        assert first_line == f'#!{sys.executable}'


# package.xml (REP 149, format 3) --------------------------------------------------------------

@pytest.fixture(scope='module')
def manifest() -> ET.Element:
    return ET.parse(REPO / 'package.xml').getroot()


def test_package_xml_identity(manifest: ET.Element) -> None:
    assert manifest.tag == 'package'
    assert manifest.get('format') == '3'
    assert manifest.findtext('name') == PACKAGE
    assert manifest.findtext('version') == servo_backlash.__version__
    assert manifest.findtext('license') == 'Apache-2.0'
    assert manifest.findtext('export/build_type') == 'ament_python'
    assert (manifest.findtext('description') or '').strip()
    maintainer = manifest.find('maintainer')
    assert maintainer is not None and maintainer.get('email') and maintainer.text


@pytest.mark.parametrize('dependency', EXEC_DEPENDS)
def test_package_xml_exec_depends(manifest: ET.Element, dependency: str) -> None:
    assert dependency in [element.text for element in manifest.findall('exec_depend')]


def test_package_xml_test_depends(manifest: ET.Element) -> None:
    assert [element.text for element in manifest.findall('test_depend')] == ['python3-pytest']


def test_package_xml_is_valid_for_catkin_pkg() -> None:
    """catkin_pkg is the parser rosdep, bloom and colcon use; it validates REP 149 rules."""
    package_module = pytest.importorskip('catkin_pkg.package', reason='colcon-ros not installed')
    package = package_module.parse_package(str(REPO / 'package.xml'))
    package.validate()
    assert package.package_format == 3
    assert package.get_build_type() == 'ament_python'
    assert package.version == servo_backlash.__version__


# colcon --------------------------------------------------------------------------------------

def colcon_command() -> Path:
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.is_file():
        pytest.skip('colcon not installed in this environment (requirements-dev.txt has it)')
    return colcon


@pytest.mark.parametrize('symlink_install', [False, True], ids=['install', 'symlink-install'])
def test_colcon_build(tmp_path: Path, symlink_install: bool) -> None:
    """A ROS 2 workspace build: colcon recognises ament_python and installs the ROS layout.

    --symlink-install goes through ``setup.py develop``, which takes [develop] script_dir (or,
    without it, [install] install_scripts); the plain build through ``setup.py install``.
    """
    colcon = colcon_command()
    workspace = tmp_path / 'ws'
    source = copy_source(workspace / 'src' / PACKAGE)
    env = dict(os.environ, COLCON_HOME=str(tmp_path / 'colcon_home'))
    colcon_args = [str(colcon), '--log-base', str(tmp_path / 'log')]
    build = [*colcon_args, 'build', '--base-paths', 'src', '--build-base', 'build',
             '--install-base', 'install']
    run(build + (['--symlink-install'] if symlink_install else []), cwd=workspace, env=env)
    prefix = workspace / 'install' / PACKAGE
    assert_ros_layout(prefix, source)
    assert (prefix / 'share' / 'colcon-core' / 'packages' / PACKAGE).is_file()
    # Only colcon-ros's ament_python build adds the package to AMENT_PREFIX_PATH (a package.xml
    # it did not understand would have been built as plain Python, without this hook).
    assert (prefix / 'share' / PACKAGE / 'hook' / 'ament_prefix_path.dsv').is_file()
    manifest = prefix / 'share' / PACKAGE / 'package.xml'
    assert manifest.is_symlink() == symlink_install
