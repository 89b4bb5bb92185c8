"""README.md and docs/*.md: every relative link resolves, and the front page keeps its promises.

A link is ``[text](target)`` or ``![alt](target)`` outside code; ``target`` is a path relative
to the file, optionally with ``#anchor``, which must be a heading of the target file under
GitHub's rule (lower case, punctuation dropped, spaces to hyphens, ``-1``, ``-2`` for repeats).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
import re
import shlex

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCUMENTS = [REPO / 'README.md', *sorted((REPO / 'docs').glob('*.md'))]
_FENCE = re.compile(r'^(```|~~~).*?^\1[^\n]*$', re.MULTILINE | re.DOTALL)
_INLINE_CODE = re.compile(r'`[^`\n]*`')
_LINK = re.compile(r'!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*([^)\s]+)(?:\s+"[^"]*")?\s*\)')
_HEADING = re.compile(r'^#{1,6}\s+(.*?)\s*#*\s*$', re.MULTILINE)


@dataclass(frozen=True)
class Link:
    source: Path
    target: str


def without_code(text: str) -> str:
    return _INLINE_CODE.sub('', _FENCE.sub('', text))


def links(path: Path) -> list[Link]:
    return [Link(path, target) for target in _LINK.findall(without_code(path.read_text()))]


def slug(heading: str) -> str:
    """GitHub's anchor of a heading (formatting marks and punctuation dropped)."""
    text = re.sub(r'[`*]', '', heading).strip().lower()
    return re.sub(r'[^\w\- ]', '', text).replace(' ', '-')


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    found = set()
    for heading in _HEADING.findall(_FENCE.sub('', path.read_text())):
        base = slug(heading)
        count = seen.get(base, 0)
        seen[base] = count + 1
        found.add(base if count == 0 else f'{base}-{count}')
    return found


def problem(link: Link) -> str | None:
    """Why ``link`` does not resolve, or None."""
    if re.match(r'^[a-z][a-z0-9+.-]*:', link.target):  # http:, https:, mailto:
        return None
    path_text, _, anchor = link.target.partition('#')
    target = (link.source.parent / path_text).resolve() if path_text else link.source
    if not target.exists():
        return f'{link.target}: no such file {target}'
    if anchor:
        if target.suffix != '.md':
            return f'{link.target}: an anchor into a non-Markdown file'
        if anchor not in anchors(target):
            return f'{link.target}: no heading #{anchor} in {target.name}'
    return None


ALL_LINKS = [link for document in DOCUMENTS for link in links(document)]


def test_the_documents_have_links() -> None:
    assert {link.source.name for link in ALL_LINKS} >= {
        'README.md', 'ros-interface.md', 'cli.md', 'limits.md'}
    names = {path.name for path in DOCUMENTS}
    assert names >= {'README.md', 'ros-interface.md', 'cli.md', 'performance.md',
                     'verification.md', 'limits.md', 'reproducing.md'}


@pytest.mark.parametrize('link', ALL_LINKS,
                         ids=[f'{link.source.name}:{link.target}' for link in ALL_LINKS])
def test_every_relative_link_resolves(link: Link) -> None:
    assert problem(link) is None, problem(link)


@pytest.mark.parametrize('heading, anchor', [
    ('The model', 'the-model'),
    ('Quick start: two terminals', 'quick-start-two-terminals'),
    ('On a full ROS 2 Jazzy install', 'on-a-full-ros-2-jazzy-install'),
    ('`plant`, `analysis`', 'plant-analysis'),
    ('plant_node', 'plant_node'),
    ('Fig. 6(a)–(c): closed-loop |θo/θi| against ω', 'fig-6ac-closed-loop-θoθi-against-ω'),
])
def test_slug(heading: str, anchor: str) -> None:
    assert slug(heading) == anchor


@pytest.mark.parametrize('text, target, expected', [
    ('[ok](other.md)', 'other.md', None),
    ('[ok](other.md#a-heading)', 'other.md#a-heading', None),
    ('[ok](#local)', '#local', None),
    ('[ok](https://example.invalid/x)', 'https://example.invalid/x', None),
    ('[bad](missing.md)', 'missing.md', 'no such file'),
    ('[bad](other.md#nowhere)', 'other.md#nowhere', 'no heading #nowhere'),
    ('![bad](figures/none.png)', 'figures/none.png', 'no such file'),
])
def test_the_checker_finds_broken_links(
        tmp_path: Path, text: str, target: str, expected: str | None) -> None:
    (tmp_path / 'other.md').write_text('# Title\n\n## A heading\n')
    source = tmp_path / 'doc.md'
    source.write_text(f'## Local\n\n{text}\n\n`[code](skipped.md)`\n\n```\n[x](skipped.md)\n```\n')
    found = links(source)
    assert found == [Link(source, target)]
    reason = problem(found[0])
    assert (reason is None) if expected is None else (reason is not None and expected in reason)


def test_the_readme_is_a_front_page() -> None:
    """At most 12 KB: the reference lives in docs/ (issue 24)."""
    assert len((REPO / 'README.md').read_bytes()) <= 12 * 1024


def test_the_first_screen_keeps_the_two_commands() -> None:
    first_screen = (REPO / 'README.md').read_text().splitlines()[:20]
    assert any(line.startswith('make demo ') for line in first_screen)
    assert any(line.startswith('make test ') for line in first_screen)


@pytest.mark.parametrize('phrase', [
    'K = 1e20', 'in earlier runs', 'an earlier build', "reviewer's", 'earlier versions',
    'used to', 'this session'])
def test_history_stays_in_history(phrase: str) -> None:
    for document in DOCUMENTS:
        if document.name != 'history.md':
            assert phrase not in document.read_text(), f'{document.name}: {phrase!r}'


# Subcommands the docs may describe before servo_backlash.cli.main.SUBCOMMANDS registers them;
# their examples are parsed once they are registered. Empty: every documented one is.
PENDING_SUBCOMMANDS: set[str] = set()
_SH_BLOCK = re.compile(r'^```sh\n(.*?)^```', re.MULTILINE | re.DOTALL)


def example_commands(path: Path) -> list[list[str]]:
    """The ``servo-backlash ...`` command lines of the ``sh`` blocks of ``path``."""
    commands = []
    for block in _SH_BLOCK.findall(path.read_text()):
        for line in block.replace('\\\n', ' ').splitlines():
            words = shlex.split(line.removeprefix('$ '), comments=True)
            while words and words[-1] in ('&', '\\'):
                words.pop()
            if words[:1] == ['servo-backlash']:
                commands.append(words[1:])
    return commands


EXAMPLES = [(path, words) for path in DOCUMENTS for words in example_commands(path)]


def test_the_readme_has_examples() -> None:
    readme = {words[0] for path, words in EXAMPLES if path.name == 'README.md'}
    assert readme >= {'simulate', 'describe', 'transient', 'figures', 'plant', 'analysis',
                      'step', 'steps', 'watch', 'analyze', 'identify', 'recover', 'demo'}


def test_every_registered_subcommand_is_documented() -> None:
    """Each subcommand of the parser has a README example and a section in docs/cli.md."""
    from servo_backlash.cli.main import build_parser

    parser = build_parser()
    registered = {name for action in parser._actions
                  if isinstance(action, argparse._SubParsersAction) for name in action.choices}
    readme = {words[0] for path, words in EXAMPLES if path.name == 'README.md'}
    sections = {name for heading in _HEADING.findall((REPO / 'docs' / 'cli.md').read_text())
                for name in re.findall(r'[a-z]+', heading)}
    assert registered - readme == set()
    assert registered - sections == set()


def test_no_merge_placeholder_is_left() -> None:
    """Merge placeholders (``<!-- lead: ... -->``) are all filled."""
    for document in DOCUMENTS:
        notes = re.findall(r'<!-- lead: (.*?)-->', document.read_text(), re.DOTALL)
        assert not notes, f'{document.name}: {notes[0][:60]!r}'


@pytest.mark.parametrize('path, words', EXAMPLES,
                         ids=[f'{path.name}:{" ".join(words)}' for path, words in EXAMPLES])
def test_every_example_parses(path: Path, words: list[str]) -> None:
    """Each example's subcommand exists and its options parse (nothing is run)."""
    from servo_backlash.cli.main import build_parser

    parser = build_parser()
    registered = {name for action in parser._actions
                  if isinstance(action, argparse._SubParsersAction) for name in action.choices}
    if words[0] not in registered:
        assert words[0] in PENDING_SUBCOMMANDS, f'{path.name}: unknown subcommand {words[0]}'
        pytest.skip(f'{words[0]} is not registered yet')
    if '--ros-args' in words:  # everything from --ros-args on goes to the node
        words = words[:words.index('--ros-args')]
    try:
        parser.parse_args(words)
    except SystemExit as error:
        pytest.fail(f'{path.name}: servo-backlash {" ".join(words)} exits {error.code}')
