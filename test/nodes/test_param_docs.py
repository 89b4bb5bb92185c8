"""The parameter tables of docs/ros-interface.md: rendered from ParamSpec, held equal to the file.

When a parameter is added to servo_backlash/nodes/parameters.py, test_docs_tables_are_current
fails until ``python -m servo_backlash.nodes.param_docs --update docs/ros-interface.md`` is run.
"""

from __future__ import annotations

from pathlib import Path
import re
from typing import Any

import pytest
import yaml

from servo_backlash.nodes.param_docs import (
    DocsError,
    format_number,
    main,
    render_document,
    render_table,
    TABLES,
)
from servo_backlash.nodes.parameters import ParamSpec

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / 'docs' / 'ros-interface.md'
CONFIG = REPO / 'config' / 'servo.yaml'
COLUMNS = ['name', 'type', 'unit', 'default', 'range', 'symbol', 'start-up only', 'meaning']


def cells(line: str) -> list[str]:
    """The cells of one Markdown table row (``\\|`` is a literal bar, not a separator)."""
    assert line.startswith('|') and line.endswith('|'), line
    return [cell.strip().replace('\\|', '|') for cell in re.split(r'(?<!\\)\|', line)[1:-1]]


def parse_table(table: str) -> list[dict[str, str]]:
    header, rule, *rows = table.strip().splitlines()
    assert cells(header) == COLUMNS
    assert set(rule) <= {'|', '-'}
    parsed = []
    for row in rows:
        values = cells(row)
        assert len(values) == len(COLUMNS), row
        parsed.append(dict(zip(COLUMNS, values, strict=True)))
    return parsed


def test_docs_tables_are_current() -> None:
    text = DOCS.read_text(encoding='utf-8')
    assert render_document(text) == text, (
        'run: python -m servo_backlash.nodes.param_docs --update docs/ros-interface.md')
    assert main(['--check', str(DOCS)]) == 0


def yaml_default(text: str) -> Any:
    """A rendered default read back the way a params file is read (YAML)."""
    text = text.strip('`')
    if ', ' in text or '/' in text:
        return [yaml.safe_load(item) for item in text.split(', ')]
    return yaml.safe_load(text)


@pytest.mark.parametrize('node', sorted(TABLES))
def test_each_row_agrees_with_the_config_file(node: str) -> None:
    """The config file is written by hand: an independent account of names and defaults."""
    rows = parse_table(render_table(TABLES[node]))
    config = yaml.safe_load(CONFIG.read_text())[f'/**/{node}']['ros__parameters']
    names = [row['name'].strip('`') for row in rows]
    assert names == [spec.name for spec in TABLES[node]]
    assert sorted(names) == sorted(config)
    for row in rows:
        name = row['name'].strip('`')
        expected = config[name]
        assert yaml_default(row['default']) == expected, name
        assert row['type'] == {bool: 'bool', int: 'integer', float: 'double', str: 'string',
                               list: 'string array'}[type(expected)], name
        assert row['start-up only'] in ('yes', 'no')


@pytest.mark.parametrize('value, text', [
    (0, '0'), (0.0, '0'), (1.0, '1'), (1000.0, '1000'), (10000.0, '10000'), (0.05, '0.05'),
    (0.01, '0.01'), (1e-6, '1e-6'), (1e6, '1e6'), (1e9, '1e9'), (2**62, '2^62'),
    (2.5e-12, '2.5e-12'), (-3.0, '-3'),
])
def test_format_number(value: float, text: str) -> None:
    assert format_number(value) == text


@pytest.mark.parametrize('spec, expected_range', [
    (ParamSpec('a', 1.0, 's', '', 'd.', minimum=0.0, maximum=2.0), '[0, 2]'),
    (ParamSpec('a', 1.0, 's', '', 'd.', minimum=0.05), '≥ 0.05'),
    (ParamSpec('a', 1.0, 's', '', 'd.', maximum=1e9), '≤ 1e9'),
    (ParamSpec('a', 1.0, 's', '', 'd.'), '–'),
    (ParamSpec('a', 'x', '', '', 'd.', choices=('x', 'y')), 'x | y'),
])
def test_range_column(spec: ParamSpec, expected_range: str) -> None:
    row, = parse_table(render_table([spec]))
    assert row['range'] == expected_range


def test_a_bar_in_a_description_stays_in_its_cell() -> None:
    spec = ParamSpec('limit', 1.0, 'rad', 'L', 'Largest |x| taken; |a - b| <= c.', read_only=True)
    row, = parse_table(render_table([spec]))
    assert row == {'name': '`limit`', 'type': 'double', 'unit': 'rad', 'default': '`1.0`',
                   'range': '–', 'symbol': 'L', 'start-up only': 'yes',
                   'meaning': 'Largest |x| taken; |a - b| <= c.'}


def document(*nodes: str, body: str = 'stale\n') -> str:
    blocks = ''.join(f'<!-- param-table: {n} -->\n{body}<!-- /param-table -->\n' for n in nodes)
    return f'# Title\n\ntext before\n\n{blocks}\ntext after\n'


def test_render_document_replaces_only_the_blocks() -> None:
    rendered = render_document(document(*TABLES))
    assert rendered.startswith('# Title\n\ntext before\n\n')
    assert rendered.endswith('\ntext after\n')
    assert 'stale' not in rendered
    for node, specs in TABLES.items():
        assert f'<!-- param-table: {node} -->\n{render_table(specs)}<!-- /param-table -->' in (
            rendered)
    assert render_document(rendered) == rendered


@pytest.mark.parametrize('text, match', [
    (document('servo_plant'), r'no <!-- param-table: servo_analysis -->'),
    (document(), r'no <!-- param-table: servo_plant -->'),
    (document('servo_plant', 'servo_analysis', 'servo_other'), r"unknown node 'servo_other'"),
])
def test_render_document_refuses_bad_markers(text: str, match: str) -> None:
    with pytest.raises(DocsError, match=match):
        render_document(text)


def test_check_and_update(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'doc.md'
    stale = document(*TABLES)
    path.write_text(stale)
    assert main(['--check', str(path)]) == 1
    assert 'out of date' in capsys.readouterr().err
    assert path.read_text() == stale
    assert main(['--update', str(path)]) == 0
    assert path.read_text() == render_document(stale)
    assert main(['--check', str(path)]) == 0


@pytest.mark.parametrize('content', [None, 'no markers here\n', b'\xff\xfe'])
def test_bad_files_are_one_line_and_left_alone(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str | bytes | None) -> None:
    path = tmp_path / 'doc.md'
    if isinstance(content, str):
        path.write_text(content)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    assert main(['--update', str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and 'error:' in err and 'Traceback' not in err
    assert path.exists() == (content is not None)
    if content is not None:
        assert path.read_bytes() == (content.encode() if isinstance(content, str) else content)


def test_print_gives_every_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 0
    out = capsys.readouterr().out
    for node, specs in TABLES.items():
        assert f'<!-- param-table: {node} -->\n{render_table(specs)}<!-- /param-table -->' in out
