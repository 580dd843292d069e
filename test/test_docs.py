"""The documentation's own rules: a README that is a front door, pages of a readable length, no
history in names, links that resolve, and the folder indexes of config/ and bench/ complete."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r'\]\(([^)#\s]+)(?:#[^)]*)?\)')
HISTORY = re.compile('|'.join(('th[i]s round', 'l[a]st round', r'r[o]unds? (ago|before)', r'iss[u]e [0-9]+')), re.I)
"""What a name must not say (when a thing came, not what it is); spelled so this file does not say it."""


def tracked(*paths: str) -> list[Path]:
    """The files git tracks under ``paths`` (a checkout's untracked outputs are not the project's)."""
    out = subprocess.run(['git', 'ls-files', '-z', '--', *paths], cwd=ROOT, capture_output=True, check=True)
    return [ROOT / p for p in out.stdout.decode().split('\0') if p and (ROOT / p).is_file()]


def test_the_readme_is_a_front_door_that_opens_with_the_two_commands() -> None:
    lines = (ROOT / 'README.md').read_text().splitlines()
    assert len(lines) <= 250, len(lines)
    head = '\n'.join(lines[:40])
    assert 'make demo' in head and 'make test' in head


def test_no_docs_page_is_longer_than_400_lines() -> None:
    long = {p.relative_to(ROOT).as_posix(): n for p in tracked('docs') if p.suffix == '.md'
            and (n := len(p.read_text().splitlines())) > 400}
    assert not long, long


def test_no_history_in_the_docs_the_config_the_code_or_the_tests() -> None:
    found = []
    for path in tracked('README.md', 'docs', 'config', 'pneumatic_arc', 'plant_sim', 'bench', 'test'):
        if path.suffix in ('.png', '.mcap'):
            continue
        for number, line in enumerate(path.read_text(errors='replace').splitlines(), 1):
            if HISTORY.search(line):
                found.append(f'{path.relative_to(ROOT)}:{number}: {line.strip()[:80]}')
    assert not found, '\n'.join(found)


def test_the_relative_links_of_the_pages_outside_docs_resolve() -> None:
    """README.md and bench/README.md (docs/ is checked by its Sphinx build, warnings as errors)."""
    for page in ('README.md', 'bench/README.md'):
        path = ROOT / page
        targets = [t for t in LINK.findall(path.read_text()) if '://' not in t]
        assert targets, page
        missing = [t for t in targets if not (path.parent / t).exists()]
        assert not missing, (page, missing)


def _listed(index: Path) -> set[str]:
    """The file names in the first column of an index page's table."""
    return {m for line in index.read_text().splitlines() if (m := _first_cell(line))}


def _first_cell(line: str) -> str | None:
    m = re.match(r'\| `([^`]+)` \|', line)
    return m[1] if m else None


def test_config_readme_lists_every_file_of_config_with_its_use() -> None:
    files = {p.relative_to(ROOT / 'config').as_posix() for p in tracked('config') if p.name != 'README.md'}
    assert _listed(ROOT / 'config' / 'README.md') == files


def test_bench_readme_names_every_script_and_a_make_target_for_each() -> None:
    scripts = {p.name for p in tracked('bench') if p.suffix == '.py'}
    text = (ROOT / 'bench' / 'README.md').read_text()
    named = set(re.findall(r'`([a-z_]+\.py)`', text))
    assert named == scripts
    makefile = (ROOT / 'Makefile').read_text()
    for target in re.findall(r'^\| `make ([a-z-]+)` \|', text, re.M):
        assert re.search(rf'^{target}:', makefile, re.M), target
