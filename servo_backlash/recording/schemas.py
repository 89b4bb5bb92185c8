"""Full ROS 2 message definitions for MCAP Schema records, as rosbag2 writes them.

A ``ros2msg`` schema is the type's own ``.msg`` file text, followed, for every nested type
met in a depth-first walk (each type's dependencies visited in sorted order, each type
once), by ``'\\n' + '=' * 80 + '\\n' + 'MSG: pkg/Name\\n'`` and that type's ``.msg`` text. A
type that has only an ``.idl`` file becomes a ``ros2idl`` schema, every block (the root one
too) preceded by ``'=' * 80 + '\\nIDL: pkg/msg/Name\\n'``. This is the layout of rosbag2's
``LocalMessageDefinitionSource``; the texts are read from the installed share directories.

No rclpy here: the files are found with ament_index_python when AMENT_PREFIX_PATH is set,
else under ``$AMENT_PREFIX_PATH/share`` or ``sys.prefix/share`` (the venv's wheels).
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import json
import os
from pathlib import Path
import re
import sys

from servo_backlash.recording.errors import RecordingError

__all__ = [
    'MessageDefinition', 'SEPARATOR', 'PRIMITIVE_TYPES', 'canonical_type',
    'message_definition', 'msg_dependencies', 'idl_dependencies', 'share_directory',
    'type_hash',
]

SEPARATOR = '=' * 80
PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})
_MAX_DEPTH = 50
_NAME = r'[A-Za-z][A-Za-z0-9_]*'
_TYPE_NAME = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')
_FIELD_TYPE = re.compile(rf'^(?:{_NAME}/)?{_NAME}$')
_IDL_INCLUDE = re.compile(r'^#include\s+[<"]([A-Za-z0-9_/]+)\.idl[>"]', re.MULTILINE)


@dataclass(frozen=True)
class MessageDefinition:
    """The data of one MCAP Schema record.

    Attributes:
        name: canonical type name, e.g. ``sensor_msgs/msg/JointState`` (the Schema name).
        encoding: ``ros2msg`` or ``ros2idl`` (the Schema encoding).
        text: the full definition with its dependency blocks (the Schema data, UTF-8).
    """

    name: str
    encoding: str
    text: str


def _split(msgtype: str) -> tuple[str, str, str]:
    match = _TYPE_NAME.match(msgtype)
    if match is None:
        raise RecordingError(
            f'not a ROS 2 message type name: {msgtype!r} (expected pkg/msg/Name or pkg/Name)')
    package, namespace, name = match.groups()
    return package, namespace or 'msg', name


def canonical_type(msgtype: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name``; RecordingError if malformed."""
    package, namespace, name = _split(msgtype)
    return f'{package}/{namespace}/{name}'


def _share_roots() -> list[Path]:
    roots = [Path(prefix) / 'share'
             for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if prefix]
    roots.append(Path(sys.prefix) / 'share')
    return roots


@functools.cache
def share_directory(package: str) -> Path | None:
    """The installed share directory of ``package``, or None if it is not installed."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(package))
    except Exception:  # noqa: BLE001 - not on the ament index (unset env, missing package)
        pass
    for root in _share_roots():
        if (root / package / 'package.xml').is_file() or (root / package / 'msg').is_dir():
            return root / package
    return None


def _interface_file(package: str, namespace: str, name: str, extension: str) -> Path | None:
    share = share_directory(package)
    if share is None:
        return None
    path = share / namespace / f'{name}{extension}'
    return path if path.is_file() else None


def msg_dependencies(text: str, package: str) -> list[str]:
    """Nested types named by the fields and constants of ``.msg`` text, sorted, as written.

    Each non-blank, non-comment line starts with its type: strip an array suffix
    (``[]``, ``[3]``, ``[<=3]``) and a string bound (``string<=10``); primitives are skipped;
    a bare ``Name`` means ``package/Name``. Names and default values after the type are
    ignored, so comments, constants and defaults (``string s "a # b"``) do not matter.
    """
    found: set[str] = set()
    for number, raw_line in enumerate(text.splitlines(), start=1):
        line = raw_line.strip()
        if not line or line.startswith('#'):
            continue
        token = line.split(None, 1)[0]
        base = token.split('[', 1)[0].split('<=', 1)[0]
        if base in PRIMITIVE_TYPES:
            continue
        if not _FIELD_TYPE.match(base):
            raise RecordingError(f'line {number}: cannot parse field type {token!r} in '
                                 f'a message of package {package}: {raw_line!r}')
        found.add(base if '/' in base else f'{package}/{base}')
    return sorted(found)


def idl_dependencies(text: str) -> list[str]:
    """Types named by the ``#include <pkg/msg/Name.idl>`` lines of IDL text, sorted."""
    return sorted(set(_IDL_INCLUDE.findall(text)))


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as error:
        raise RecordingError(f'cannot read message definition {path}: {error}') from error


def _msg_block(dependency: str) -> tuple[str, list[str]] | None:
    package, namespace, name = _split(dependency)
    path = _interface_file(package, namespace, name, '.msg')
    if path is None and name == 'Header' and namespace == 'msg':
        path = _interface_file('std_msgs', 'msg', 'Header', '.msg')  # legacy bare Header
    if path is None:
        return None
    text = _read(path)
    return text, msg_dependencies(text, package)


def _full_msg_text(msgtype: str, root: tuple[str, list[str]]) -> str:
    seen: set[str] = set()

    def expand(block: tuple[str, list[str]], depth: int) -> str:
        if depth > _MAX_DEPTH:
            raise RecordingError(f'nesting deeper than {_MAX_DEPTH} in {msgtype}')
        text, dependencies = block
        for dependency in dependencies:
            if dependency in seen:
                continue
            seen.add(dependency)
            nested = _msg_block(dependency)
            if nested is None:
                raise RecordingError(
                    f'{msgtype}: no installed .msg file for nested type {dependency} '
                    f'(searched {", ".join(str(r) for r in _share_roots())})')
            text += f'\n{SEPARATOR}\nMSG: {dependency}\n' + expand(nested, depth + 1)
        return text

    return expand(root, 1)


def _full_idl_text(msgtype: str, path: Path) -> str:
    seen = {msgtype}
    parts: list[str] = []

    def expand(name: str, text: str, depth: int) -> None:
        if depth > _MAX_DEPTH:
            raise RecordingError(f'nesting deeper than {_MAX_DEPTH} in {msgtype}')
        parts.append(f'{SEPARATOR}\nIDL: {name}\n{text}')
        for dependency in idl_dependencies(text):
            if dependency in seen:
                continue
            seen.add(dependency)
            package, namespace, type_name = _split(dependency)
            nested = _interface_file(package, namespace, type_name, '.idl')
            if nested is None:
                raise RecordingError(f'{msgtype}: no installed .idl file for {dependency}')
            expand(dependency, _read(nested), depth + 1)

    expand(msgtype, _read(path), 1)
    return '\n'.join(parts)


@functools.cache
def message_definition(msgtype: str) -> MessageDefinition:
    """The full definition of ``msgtype`` (``pkg/msg/Name`` or ``pkg/Name``).

    Raises RecordingError if the type or one of its nested types is not installed.
    """
    name = canonical_type(msgtype)
    package, namespace, type_name = _split(name)
    msg_path = _interface_file(package, namespace, type_name, '.msg')
    if msg_path is not None:
        text = _read(msg_path)
        full = _full_msg_text(name, (text, msg_dependencies(text, package)))
        return MessageDefinition(name, 'ros2msg', full)
    idl_path = _interface_file(package, namespace, type_name, '.idl')
    if idl_path is not None:
        return MessageDefinition(name, 'ros2idl', _full_idl_text(name, idl_path))
    share = share_directory(package)
    where = f'package {package} is not installed' if share is None else f'not in {share}'
    raise RecordingError(f'no message definition for {name}: {where}')


@functools.cache
def type_hash(msgtype: str) -> str | None:
    """The type's RIHS01 hash from the installed ``.json`` type description, else None.

    rosbag2 (Jazzy) stores it as the channel metadata ``topic_type_hash``.
    """
    name = canonical_type(msgtype)
    package, namespace, type_name = _split(name)
    path = _interface_file(package, namespace, type_name, '.json')
    if path is None:
        return None
    try:
        hashes = json.loads(path.read_text(encoding='utf-8'))['type_hashes']
        return next((str(entry['hash_string']) for entry in hashes
                     if entry.get('type_name') == name), None)
    except (OSError, ValueError, KeyError, TypeError):
        return None
