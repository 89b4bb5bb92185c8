"""The accuracy tables of docs/verification.md are bench_samples' output, and it is current.

The tables are rendered from ``bench/results/`` by ``python -m bench.accuracy_tables --update
docs/verification.md``; this test fails until that is run. The stored output is checked against
bench_samples itself: two rows of it are rerun here (a few seconds), every row in the soak test
(about 2 min; ``python -m bench.accuracy_tables --run`` rewrites the stored output).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bench import accuracy_tables
from bench.accuracy_tables import CASES, DocsError, render_block, render_document

DOCUMENT = Path(__file__).resolve().parents[1] / 'docs' / 'verification.md'


def test_the_tables_are_rendered_from_the_stored_output() -> None:
    text = DOCUMENT.read_text()
    for name in CASES:
        assert f'<!-- accuracy-table: {name} -->' in text
    assert render_document(text) == text, (
        'run: python -m bench.accuracy_tables --update docs/verification.md')


def test_the_stored_output_covers_the_grid() -> None:
    from bench import bench_samples

    for case in CASES.values():
        rows = accuracy_tables.bench_rows(case.output.read_text())
        assert len(rows) == 2 * len(bench_samples.grid.GRID), case.output.name
        assert case.output.read_text().startswith(
            f'accuracy over {case.seeds} seeds at {case.rate:g} Hz, {case.rest:g} s of rest')


def _stored_row(name: str, observe: str, gain: float, ratio: float, alpha: float) -> str:
    prefix = f'| {observe} | {alpha:g} | {gain:g} | {ratio:g} |'
    rows = [line for line in CASES[name].output.read_text().splitlines()
            if line.startswith(prefix)]
    assert len(rows) == 1, prefix
    return rows[0]


def _rerun(name: str, observe: str, gain: float, ratio: float, alpha: float) -> str:
    from bench import bench_samples

    case = CASES[name]
    return bench_samples.accuracy_row(observe, gain, ratio, alpha, case.seeds, case.rate,
                                      case.rest, case.level)


@pytest.mark.parametrize('name, observe, gain, ratio, alpha', [
    ('1khz', 'load', 4.0, 2.5, 0.05),
    ('500hz', 'load', 10.0, 2.5, 1.0),
])
def test_rows_of_the_stored_output_are_what_bench_samples_prints(
        name: str, observe: str, gain: float, ratio: float, alpha: float) -> None:
    assert _rerun(name, observe, gain, ratio, alpha) == _stored_row(
        name, observe, gain, ratio, alpha), (
        'run: python -m bench.accuracy_tables --run --update docs/verification.md')


@pytest.mark.soak
@pytest.mark.parametrize('name', list(CASES))
def test_the_whole_stored_output_is_what_bench_samples_prints(name: str) -> None:
    assert accuracy_tables.run(CASES[name]) == CASES[name].output.read_text()


def test_a_row_renders_as_the_docs_write_it() -> None:
    text = ('accuracy over 20 seeds\n'
            '| load | 0.05 | 4 | 2.5 | 2 | 1 | 2.56 (25) | 8.3e-04 (0.01) | 12.67 (40) |\n')
    block = render_block(CASES['1khz'], text)
    assert ('| load only | 0.05 | 4 | 2.5 | 2 | 1 | 2.56 (25) | 8.3e-4 (1e-2) | 12.67 (40) |'
            in block)
    assert '19 of 20 runs gave exactly the half cycles' in block


def test_the_renderer_refuses_what_it_cannot_render() -> None:
    with pytest.raises(DocsError, match='no <!-- accuracy-table'):
        render_document('# nothing here\n')
    with pytest.raises(DocsError, match="unknown case 'x'"):
        render_document('<!-- accuracy-table: x -->\n<!-- /accuracy-table -->\n')
    with pytest.raises(DocsError, match='no table rows'):
        render_document('<!-- accuracy-table: 1khz -->\n<!-- /accuracy-table -->\n',
                        {'1khz': 'nothing\n'})
