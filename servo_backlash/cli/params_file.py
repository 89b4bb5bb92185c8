"""One joint's block in a plant params file: written new, or merged into an existing file.

``identify --joint NAME --params-out FILE`` writes ``NAME: {velocity_constant: ..., ...}`` under
the plant's ``ros__parameters`` (a new file also lists ``joints: [NAME]``), or merges it into a
params file of the plant whose ``joints`` name NAME: only the joint's values change, where the
file states them, the missing ones join NAME's map, every other byte stays, and the merged text
must read back as the same parameters but for the new values, else nothing is written
(docs/cli.md#identify).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import os
from pathlib import Path
from typing import Any

from servo_backlash.cli.main import CliError

__all__ = ['joint_params_file', 'merge_joint', 'check_target', 'write_joint']

Values = Sequence[tuple[str, float]]


def _flow(values: Values) -> str:
    return '{' + ', '.join(f'{name}: {float(value)!r}' for name, value in values) + '}'


def joint_params_file(joint: str, values: Values) -> str:
    """A new params file of the plant with one joint."""
    return '\n'.join([
        f'# servo-backlash identify: the identified joint {joint}, for',
        '#   servo-backlash plant --ros-args --params-file THIS_FILE',
        '/**/servo_plant:', '  ros__parameters:', f'    joints: [{joint}]',
        f'    {joint}: {_flow(values)}']) + '\n'


def _loader() -> Any:
    from servo_backlash.cli.param import _loader as loader  # YAML 1.2's floats (1e-05)

    return loader()


def _load(text: str) -> Any:
    import yaml

    return yaml.load(text, Loader=_loader())


def _plant_node(root: Any, path: object) -> Any:
    """The node of the plant's parameters (a MappingNode with ``joints``) in ``root``."""
    import yaml

    if not isinstance(root, yaml.MappingNode):
        raise CliError(f'{path} is not a ROS 2 params file (no map of node names)')
    found = []
    for key, value in root.value:
        name = str(key.value).rsplit('/', 1)[-1]
        if name not in ('servo_plant', '**') or not isinstance(value, yaml.MappingNode):
            continue
        for inner_key, inner in value.value:
            if inner_key.value == 'ros__parameters' and isinstance(inner, yaml.MappingNode):
                found.append((key.value, inner))
    with_joints = [(name, node) for name, node in found
                   if any(k.value == 'joints' for k, _ in node.value)]
    if not with_joints:
        what = ('has no joints (a single servo\'s parameters)' if found else
                'has no ros__parameters of servo_plant')
        raise CliError(f'{path} {what}: not a params file of a plant with joints; refusing '
                       'to change it')
    if len(with_joints) > 1:
        raise CliError(f'{path}: joints are set for {len(with_joints)} nodes '
                       f'({", ".join(name for name, _ in with_joints)}); refusing to choose')
    node = with_joints[0][1]
    if node.flow_style:
        raise CliError(f'{path}: ros__parameters is written in flow style; refusing to '
                       'change it')
    return node


def _end(node: Any) -> int:
    """The index just after the last character of ``node``'s own text (a block collection's
    end mark lies past its trailing comments and indentation)."""
    import yaml

    if isinstance(node, yaml.ScalarNode) or node.flow_style or not node.value:
        return int(node.end_mark.index)
    last = node.value[-1]
    return _end(last[1] if isinstance(last, tuple) else last)


def _line_end(text: str, index: int) -> int:
    """The index of the newline ending the line that holds ``index`` (or len(text))."""
    end = text.find('\n', index)
    return len(text) if end < 0 else end


def merge_joint(text: str, joint: str, values: Values, path: object) -> str:
    """``text`` (a params file of the plant) with ``joint``'s ``values``; CliError when it
    is not such a file or does not name ``joint`` in its ``joints``."""
    import yaml

    try:
        root = yaml.compose(text, Loader=_loader())
    except yaml.YAMLError as error:
        raise CliError(f'{path} is not a YAML file: {error}'.splitlines()[0]) from None
    params = _plant_node(root, path)
    entries = {k.value: v for k, v in params.value}
    joints = _load(yaml.serialize(entries['joints']))
    if not isinstance(joints, list) or joint not in joints:
        raise CliError(f'{path}: joints is {joints!r}, without {joint!r}: add it to joints '
                       'first (the plant refuses the parameters of a joint it does not have)')
    block = entries.get(joint)
    if block is not None and not isinstance(block, yaml.MappingNode):
        raise CliError(f'{path}: {joint} is not a map of parameters')
    edits: list[tuple[int, int, str]] = []  # (start, end, replacement)
    missing = []
    inner = {} if block is None else {k.value: v for k, v in block.value}
    for name, value in values:
        node = entries.get(f'{joint}.{name}', inner.get(name))
        if node is None:
            missing.append((name, value))
        elif not isinstance(node, yaml.ScalarNode):
            raise CliError(f'{path}: {joint}.{name} is not a number')
        else:
            edits.append((node.start_mark.index, node.end_mark.index, repr(float(value))))
    if missing and block is None:
        # A new map after the last parameter, indented like the parameters.
        column = params.value[0][0].start_mark.column
        at = _line_end(text, _end(params) - 1)
        edits.append((at, at, '\n' + ' ' * column + f'{joint}: {_flow(missing)}'))
    elif missing and block is not None and block.flow_style:
        close = block.end_mark.index - 1  # the '}'
        lead = ', ' if block.value else ''
        edits.append((close, close, lead + _flow(missing)[1:-1]))
    elif missing and block is not None:
        column = block.value[0][0].start_mark.column
        at = _line_end(text, _end(block) - 1)
        edits.append((at, at, ''.join(f'\n{" " * column}{name}: {float(value)!r}'
                                      for name, value in missing)))
    merged = text
    for start, end, new in sorted(edits, reverse=True):
        merged = merged[:start] + new + merged[end:]
    _check(text, merged, joint, values, path)
    return merged


def _check(before: str, after: str, joint: str, values: Values, path: object) -> None:
    """The merged text holds what ``before`` held, but for ``joint``'s new values."""
    import yaml

    def flat(document: Any) -> dict[tuple[str, str], Any]:
        out: dict[tuple[str, str], Any] = {}
        for node, entries in (document or {}).items():
            for key, value in ((entries or {}).get('ros__parameters') or {}).items():
                if isinstance(value, dict):
                    out.update({(node, f'{key}.{k}'): v for k, v in value.items()})
                else:
                    out[(node, str(key))] = value
            out.update({(node, f'~{key}'): value for key, value in (entries or {}).items()
                        if key != 'ros__parameters'})
        out[('', '')] = {k: v for k, v in (document or {}).items()
                         if not isinstance(v, dict)}
        return out

    try:
        old, new = flat(_load(before)), flat(_load(after))
    except (yaml.YAMLError, AttributeError):
        raise CliError(f'{path}: the merge would not read back; the file is left as it '
                       'was') from None
    changed = {f'{joint}.{name}': float(value) for name, value in values}
    nodes = {node for node, key in new if key in changed}
    expected = {**old, **{(node, key): value for node in nodes
                          for key, value in changed.items()}}
    if new != expected or (values and len(nodes) != 1):
        raise CliError(f'{path}: merging {joint} would change more than its parameters; '
                       'the file is left as it was')


def check_target(path: Path, joint: str) -> None:
    """Before the work: CliError unless ``path`` is new or a params file that takes
    ``joint``'s block."""
    if os.path.lexists(path):
        merge_joint(_read(path), joint, [], path)


def write_joint(path: Path, joint: str, values: Values, header: Callable[[str], str]) -> None:
    """``joint``'s block into ``path``: a new file (``header`` adds its comment lines), or
    merged into the existing one, which is then replaced atomically (a temporary file
    renamed over it)."""
    from servo_backlash.cli.common import write_file

    if not os.path.lexists(path):
        text = header(joint_params_file(joint, values))
        write_file(path, lambda target: target.write_text(text))
        return
    merged = merge_joint(_read(path), joint, values, path)
    mode = os.stat(path).st_mode & 0o7777

    def write(target: Path) -> None:
        target.write_text(merged)
        os.chmod(target, mode)

    write_file(path, write, replace=True)


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise CliError(f'cannot read {path}: {getattr(error, "strerror", None) or error}'
                       ) from None
