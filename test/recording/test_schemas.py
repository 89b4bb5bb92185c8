"""Full message definitions: rosbag2's layout, parsed by rosbags and mcap_ros2."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
import sys

from mcap_ros2._dynamic import generate_dynamic
import pytest
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from rosbags.typesys.store import Typestore

from servo_backlash.recording import schemas
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.schemas import (
    message_definition,
    msg_dependencies,
    SEPARATOR,
    share_directory,
    type_hash,
)

SHARE = Path(sys.prefix) / 'share'
USED_TYPES = [
    'std_msgs/msg/Float64', 'sensor_msgs/msg/JointState', 'diagnostic_msgs/msg/DiagnosticArray',
    'diagnostic_msgs/msg/DiagnosticStatus', 'diagnostic_msgs/msg/KeyValue',
    'rosgraph_msgs/msg/Clock', 'std_msgs/msg/Float64MultiArray', 'std_msgs/msg/String',
]
INSTALLED = sorted(f'{p.parent.parent.name}/msg/{p.stem}' for p in SHARE.glob('*/msg/*.msg'))


def _msg_text(package: str, name: str) -> str:
    return (SHARE / package / 'msg' / f'{name}.msg').read_text()


def test_joint_state_is_laid_out_like_rosbag2() -> None:
    expected = (
        _msg_text('sensor_msgs', 'JointState')
        + f'\n{SEPARATOR}\nMSG: std_msgs/Header\n' + _msg_text('std_msgs', 'Header')
        + f'\n{SEPARATOR}\nMSG: builtin_interfaces/Time\n'
        + _msg_text('builtin_interfaces', 'Time'))
    definition = message_definition('sensor_msgs/msg/JointState')
    assert definition.encoding == 'ros2msg'
    assert definition.name == 'sensor_msgs/msg/JointState'
    assert definition.text == expected


def test_dependencies_come_depth_first_in_sorted_order() -> None:
    text = message_definition('diagnostic_msgs/msg/DiagnosticArray').text
    blocks = [line for line in text.splitlines() if line.startswith('MSG: ')]
    # DiagnosticArray needs DiagnosticStatus (-> KeyValue) and std_msgs/Header (-> Time);
    # 'diagnostic_msgs/DiagnosticStatus' < 'std_msgs/Header'; each type appears once.
    assert blocks == ['MSG: diagnostic_msgs/DiagnosticStatus', 'MSG: diagnostic_msgs/KeyValue',
                      'MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time']
    assert text.count(SEPARATOR) == 4


@pytest.mark.parametrize('msgtype', INSTALLED)
def test_every_installed_type_parses_like_the_reference(
        msgtype: str, typestore: Typestore) -> None:
    definition = message_definition(msgtype)
    types = get_types_from_msg(definition.text, msgtype)
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    if msgtype in typestore.fielddefs:
        assert store.fielddefs[msgtype] == typestore.fielddefs[msgtype]
    generate_dynamic(msgtype, definition.text)  # mcap_ros2's parser accepts it


@pytest.mark.parametrize('msgtype', USED_TYPES)
def test_used_types_are_installed_and_hashed(msgtype: str, typestore: Typestore) -> None:
    assert msgtype in INSTALLED
    assert type_hash(msgtype) == typestore.hash_rihs01(msgtype)


@pytest.mark.parametrize(('text', 'expected'), [
    ('# comment with pkg/Fake inside\nfloat64 x\n', []),
    ('uint8 OK=0\nstring NAME="a # b/c"\n', []),
    ('string<=10 bounded\nstring<=5[<=3] names\nint32[4] fixed\n', []),
    ('float64 gain 1.5  # default value\nbool flag true\n', []),
    ('Point[] points\ngeometry_msgs/Pose pose\n  Point p  # indented\n',
     ['geometry_msgs/Pose', 'pkg/Point']),
    ('other_msgs/Thing[<=4] things\nother_msgs/Thing again\n', ['other_msgs/Thing']),
    ('\n\n   \nwstring w\nchar c\nbyte b\n', []),
])
def test_msg_dependencies(text: str, expected: list[str]) -> None:
    assert msg_dependencies(text, 'pkg') == expected


@pytest.mark.parametrize('msgtype', ['sensor_msgs/JointState', 'sensor_msgs/msg/JointState'])
def test_short_and_long_names_give_the_same_schema(msgtype: str) -> None:
    assert message_definition(msgtype).name == 'sensor_msgs/msg/JointState'


@pytest.mark.parametrize(('msgtype', 'match'), [
    ('sensor_msgs/msg/NoSuchType', 'no message definition for sensor_msgs/msg/NoSuchType'),
    ('no_such_pkg/msg/Thing', 'package no_such_pkg is not installed'),
    ('JointState', 'not a ROS 2 message type name'),
    ('sensor_msgs/msg/Joint State', 'not a ROS 2 message type name'),
])
def test_unknown_types_raise(msgtype: str, match: str) -> None:
    with pytest.raises(RecordingError, match=match):
        message_definition(msgtype)


@pytest.fixture
def fake_prefix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """An AMENT prefix with a package whose types exist as .idl only, or are broken."""
    msg = tmp_path / 'share' / 'fake_msgs' / 'msg'
    msg.mkdir(parents=True)
    (msg / 'Inner.idl').write_text(
        'module fake_msgs {\n  module msg {\n    struct Inner {\n      double value;\n'
        '    };\n  };\n};\n')
    (msg / 'Outer.idl').write_text(
        '#include "fake_msgs/msg/Inner.idl"\n\nmodule fake_msgs {\n  module msg {\n'
        '    struct Outer {\n      fake_msgs::msg::Inner inner;\n      int32 count;\n'
        '    };\n  };\n};\n')
    (msg / 'Broken.msg').write_text('float64 x\nfake_msgs/Missing y\n')
    (msg / 'Garbled.msg').write_text('float64 x\n%%% y\n')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    for cached in (share_directory, message_definition, type_hash):
        cached.cache_clear()
    yield tmp_path
    for cached in (share_directory, message_definition, type_hash):
        cached.cache_clear()


def test_idl_only_types_become_ros2idl(fake_prefix: Path) -> None:
    definition = message_definition('fake_msgs/msg/Outer')
    assert definition.encoding == 'ros2idl'
    assert definition.text.startswith(f'{SEPARATOR}\nIDL: fake_msgs/msg/Outer\n#include')
    assert f'\n{SEPARATOR}\nIDL: fake_msgs/msg/Inner\nmodule fake_msgs' in definition.text
    types = {}
    for block in definition.text.split(SEPARATOR + '\n')[1:]:
        _, idl = block.split('\n', 1)
        # rosbags 0.11.9's IDL parser rejects #include lines (rosidl's own .idl files too)
        idl = '\n'.join(x for x in idl.splitlines() if not x.startswith('#include'))
        types.update(get_types_from_idl(idl))
    assert set(types) == {'fake_msgs/msg/Outer', 'fake_msgs/msg/Inner'}
    assert share_directory('fake_msgs') == fake_prefix / 'share' / 'fake_msgs'
    assert schemas.share_directory('sensor_msgs') is not None  # the venv stays reachable


@pytest.mark.parametrize(('msgtype', 'match'), [
    ('fake_msgs/msg/Broken', 'no installed .msg file for nested type fake_msgs/Missing'),
    ('fake_msgs/msg/Garbled', "line 2: cannot parse field type '%%%'"),
])
def test_broken_definitions_raise(fake_prefix: Path, msgtype: str, match: str) -> None:
    with pytest.raises(RecordingError, match=match):
        message_definition(msgtype)
