"""The docs' tables of figures against what their commands print now (tools/docs_figures.py).

A change that moves a quoted number, an option or a parameter fails here, so the docs are written
again (``make docs-figures``) instead of drifting. The slow studies' tables are re-measured by
``make docs-figures`` alone; the ones checked here take seconds each."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / 'tools' / 'docs_figures.py'


def check(*sources: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(TOOL), '--check', '--only', *sources], cwd=cwd,
                          capture_output=True, text=True, timeout=600, check=False)


def test_the_tables_written_from_the_code_match_it() -> None:
    """The CLI's options (docs/reference/cli.md), the plant's parameters (scenario.md) and a bag's
    columns (bag.md) are the code's."""
    done = check('cli', 'plant-params', 'bag-columns')
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.slow
def test_the_quick_measured_tables_match_what_their_commands_print() -> None:
    """The results table (README, results.md), the noise floor, the seed spread, the peaks, the
    thermal identification and the tutorial's sweep."""
    done = check('demo', 'noise-floor', 'seed-spread', 'peaks', 'identify-thermal', 'sweep-sine')
    assert done.returncode == 0, done.stdout + done.stderr


def test_a_stale_table_is_named_and_left_unchanged_by_the_check(tmp_path: Path) -> None:
    """--check on a copy whose CLI table lost a row exits 1 naming the block, and writes nothing."""
    docs = tmp_path / 'docs' / 'reference'
    docs.mkdir(parents=True)
    page = (ROOT / 'docs' / 'reference' / 'cli.md').read_text()
    stale = page.replace('| `--json` | print the metrics as one JSON object |\n', '', 1)
    assert stale != page
    (docs / 'cli.md').write_text(stale)
    (tmp_path / 'README.md').write_text('# a copy\n')
    (tmp_path / 'tools').mkdir()
    (tmp_path / 'tools' / 'docs_figures.py').write_text(TOOL.read_text())
    done = subprocess.run([sys.executable, str(tmp_path / 'tools' / 'docs_figures.py'), '--check', '--only', 'cli'],
                          cwd=ROOT, capture_output=True, text=True, timeout=120, check=False,
                          env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert done.returncode == 1, done.stdout + done.stderr
    assert 'docs/reference/cli.md' in done.stdout
    assert (docs / 'cli.md').read_text() == stale


def test_each_option_of_the_cli_table_says_what_help_prints() -> None:
    """Every option's cell in docs/reference/cli.md holds its help as argparse's own formatter
    expands it (``%(default)s`` filled in: ``--motion``'s ``open_loop``), never a placeholder."""
    import argparse
    import re

    from pneumatic_arc.cli.main import build_parser

    sys.path.insert(0, str(ROOT / 'tools'))
    try:
        import docs_figures
    finally:
        sys.path.remove(str(ROOT / 'tools'))
    table = docs_figures.cli_options()
    assert '%(' not in table
    for _command, sub, _summary in docs_figures._subcommands(build_parser()):
        formatter = sub._get_formatter()
        for action in sub._actions:
            if action.help and action.help is not argparse.SUPPRESS and action.dest != 'help':
                printed = re.sub(r'\s+', ' ', formatter._expand_help(action)).replace('|', '\\|')
                assert printed in table, printed
