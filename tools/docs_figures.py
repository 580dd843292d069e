"""``make docs-figures``: write the docs' tables of figures from the commands that measure them.

A table in README.md or docs/ that a command prints sits between two markers::

    <!-- table: NAME -->            the first table NAME prints (``NAME 2``: its second)
    | ... |
    <!-- end table -->

NAME is a key of ``COMMANDS``, a command whose output's Markdown tables (runs of lines starting
with ``|``; a sweep's summary as a text block) fill the blocks, or of ``GENERATED``, a table
written from the code (the plant's parameters, the CLI's options, a bag's columns). Without
options every block is written again; ``--check`` writes nothing and exits 1 naming every block
that differs from what its command prints now (the test suite runs it), and ``--only NAME...``
limits either to those sources. Each command runs once, however many blocks
quote it. Timings that depend on the machine are not in such blocks: docs/explanation/realtime.md
quotes them with their date and machine.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r'^<!-- table: (?P<name>[a-z0-9-]+)(?: (?P<index>\d+))? -->$')
END = '<!-- end table -->'

SCENARIOS = ROOT / 'config' / 'scenarios'
FAMILY = [SCENARIOS / 'sine_moving.yaml', *(SCENARIOS / 'family' / f'{n}.yaml'
                                            for n in ('fast_sine', 'fast_rising_step', 'fast_falling_step'))]
CLI = [sys.executable, '-m', 'pneumatic_arc.cli']
COMMANDS: dict[str, list[str]] = {
    'demo': [*CLI, 'demo', '--in-process'],
    'noise-floor': [sys.executable, 'bench/noise_floor.py'],
    'seed-spread': [sys.executable, 'bench/seed_spread.py'],
    'peaks': [sys.executable, 'bench/peaks.py'],
    'play-decision': [sys.executable, 'bench/play_decision.py'],
    'spool-play': [sys.executable, 'bench/spool_play.py'],
    'robustness': [sys.executable, 'bench/robustness.py'],
    'kalman-input': [sys.executable, 'bench/kalman_input.py'],
    'sweep-sine': [*CLI, 'sweep', str(SCENARIOS / 'sine_moving.yaml'), '--variants', '12'],
    'sweep-family': [*CLI, 'sweep', *map(str, FAMILY), '--variants', '100'],
    'identify-thermal': [*CLI, 'identify-thermal', '--out', '{tmp}/flow_model.yaml'],
}
"""The commands behind the tables, run from the repository's root ({tmp}: a scratch directory)."""


def plant_parameters() -> str:
    """Every key a scenario's ``plant:`` accepts, from ``PlantParams`` (one source of defaults)."""
    import dataclasses

    from plant_sim.param_spec import describe
    from plant_sim.params import PlantParams

    lines = ['| key | default | unit | range | what |', '|---|---|---|---|---|']
    for f in dataclasses.fields(PlantParams):
        d = describe(PlantParams, f.name)
        lo, hi = d.get('lo'), d.get('hi')
        span = '-' if lo is None and hi is None else f"{_g(lo)}..{_g(hi)}"
        default = f.default if not isinstance(f.default, float) else f'{f.default:g}'
        lines.append(f"| `{f.name}` | {default} | {d.get('unit') or '-'} | {span} | {d.get('doc', '')} |")
    return '\n'.join(lines)


def _g(value: float | None) -> str:
    return '' if value is None else f'{value:g}'


def cli_options() -> str:
    """A section per command of ``pneumatic-arc``, from its argument parser."""
    from pneumatic_arc.cli.main import build_parser

    sections = []
    for command, sub, summary in _subcommands(build_parser()):
        rows = [f'## pneumatic-arc {command}', '', f'{summary[:1].upper()}{summary[1:]}.', '',
                '| argument | what |', '|---|---|']
        for action in sub._actions:  # argparse keeps a parser's arguments only here
            if action.dest == 'help':
                continue
            usage = _usage(action).replace('|', '\\|')  # a pipe in a table cell, escaped
            rows.append(f'| `{usage}` | {_cell(action)} |')
        sections.append('\n'.join(rows))
    return '\n\n'.join(sections)


def _usage(action: argparse.Action) -> str:
    """How an argument is written: ``--controller arc|pid``, ``--seed SEED``, ``scenario``."""
    if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
        value = '|'.join(map(str, action.choices))
    else:
        value = str(action.metavar or action.dest.upper())
    if not action.option_strings:
        return value if action.choices is not None else action.dest
    takes = action.nargs != 0
    return ', '.join(action.option_strings) + (f' {value}' if takes else '')


def _expanded_help(action: argparse.Action) -> str:
    """The help as ``--help`` prints it: ``%(default)s`` and the other ``%(name)s`` filled in, as argparse does."""
    text = action.help or ''
    if '%' not in text:
        return text
    params = {name: value for name, value in vars(action).items() if value is not argparse.SUPPRESS}
    if action.choices is not None:
        params['choices'] = ', '.join(map(str, action.choices))
    return text % params


def _cell(action: argparse.Action) -> str:
    text = _expanded_help(action)
    if action.required and action.option_strings:
        text = f'required; {text}' if text else 'required'
    if action.default not in (None, False, [], argparse.SUPPRESS) and action.option_strings and 'default' not in text:
        text = f'{text} (default: {action.default})'.lstrip()
    return text.replace('|', '\\|')


def _subcommands(parser: argparse.ArgumentParser, prefix: str = '') -> list[tuple[str, argparse.ArgumentParser, str]]:
    """(command, its parser, its one-line help) of every command, nested ones (``bag repair``) by their path."""
    found = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {choice.dest: str(choice.help or '') for choice in action._choices_actions}
            for name, sub in action.choices.items():
                nested = _subcommands(sub, f'{prefix}{name} ')
                found += nested or [(f'{prefix}{name}', sub, helps.get(name, ''))]
    return found


def bag_columns() -> str:
    """The columns a bag is read into, from the reader's own table."""
    from pneumatic_arc.bag.reader import FIELDS, PREVIEW_COLUMNS, PREVIEW_TOPIC

    rows = ['| column | topic | field |', '|---|---|---|']
    rows += [f'| `{column}` | `{topic}` | `{field}` |' for topic, field, column in FIELDS]
    rows += [f'| `{column}` | `{PREVIEW_TOPIC}` | `{field}` (each point on its period) |'
             for field, column in PREVIEW_COLUMNS]
    return '\n'.join(rows)


def rig_checks() -> str:
    """Every check of ``rig-check``, from its catalogue."""
    from pneumatic_arc.rig.check.catalogue import markdown_table

    return markdown_table()


GENERATED: dict[str, Callable[[], str]] = {'plant-params': plant_parameters, 'cli': cli_options,
                                           'bag-columns': bag_columns, 'rigcheck': rig_checks}


def tables_of(text: str) -> list[str]:
    """The Markdown tables in a command's output, in order: runs of lines starting with '|'."""
    tables: list[list[str]] = []
    previous = False
    for line in text.splitlines():
        is_row = line.startswith('|')
        if is_row and not previous:
            tables.append([])
        if is_row:
            tables[-1].append(line.rstrip())
        previous = is_row
    return ['\n'.join(t) for t in tables]


def sweep_summary(text: str) -> list[str]:
    """A sweep's summary as a text block: its statistics and ratios, not its progress, the ranges
    line (the command's first) or where the figure went."""
    lines = [line.rstrip() for line in text.strip().splitlines()[1:]
             if not re.fullmatch(r'\d+/\d+ runs', line.strip()) and not line.startswith('figure written')]
    while lines and not lines[0]:
        lines.pop(0)
    return ['\n'.join(['```text', *lines, '```'])]


EXTRACT: dict[str, Callable[[str], list[str]]] = {'sweep-sine': sweep_summary, 'sweep-family': sweep_summary}
"""Sources whose output is not Markdown tables: how their blocks are cut from it."""


def output_of(name: str) -> str:
    """What source ``name`` prints now (a generated one: its text)."""
    if name in GENERATED:
        return GENERATED[name]()
    with tempfile.TemporaryDirectory() as tmp:
        command = [part.replace('{tmp}', tmp) for part in COMMANDS[name]]
        env = {**os.environ, 'PYTHONPATH': f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, env=env, check=False)
    if done.returncode != 0:
        raise SystemExit(f'docs_figures: {" ".join(command)} failed (exit {done.returncode}):\n{done.stderr[-2000:]}')
    return done.stdout + '\n' + done.stderr  # sweep prints its table to stderr with --json only


def blocks(path: Path) -> list[tuple[int, int, str, int]]:
    """(first line, end marker line, source, table index) of every marked block of a file."""
    lines = path.read_text().splitlines()
    found = []
    for i, line in enumerate(lines):
        m = MARKER.match(line.strip())
        if m:
            end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == END), None)
            if end is None:
                raise SystemExit(f'docs_figures: {path}:{i + 1}: a table marker without {END}.')
            found.append((i, end, m['name'], int(m['index'] or 1)))
    return found


def documents() -> list[Path]:
    return [ROOT / 'README.md', *sorted((ROOT / 'docs').rglob('*.md'))]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--check', action='store_true', help='write nothing; exit 1 if a block differs')
    parser.add_argument('--only', nargs='+', metavar='NAME', help='only these sources')
    args = parser.parse_args(argv)
    known = set(COMMANDS) | set(GENERATED)
    for name in args.only or ():
        if name not in known:
            raise SystemExit(f'docs_figures: no source {name!r} (known: {", ".join(sorted(known))}).')
    outputs: dict[str, list[str]] = {}
    stale = []
    for path in documents():
        lines = path.read_text().splitlines()
        changed = False
        for start, end, name, index in reversed(blocks(path)):
            if name not in known:
                raise SystemExit(f'docs_figures: {path.relative_to(ROOT)}:{start + 1}: no source {name!r}.')
            if args.only and name not in args.only:
                continue
            if name not in outputs:
                print(f'docs_figures: running {name} ...', file=sys.stderr, flush=True)
                text = output_of(name)
                outputs[name] = [text] if name in GENERATED else EXTRACT.get(name, tables_of)(text)
            if index > len(outputs[name]):
                raise SystemExit(f'docs_figures: {path.relative_to(ROOT)}:{start + 1}: {name} prints '
                                 f'{len(outputs[name])} tables, not {index}.')
            now = outputs[name][index - 1].splitlines()
            if lines[start + 1:end] != now:
                stale.append(f'{path.relative_to(ROOT)}:{start + 1} ({name} {index})')
                lines[start + 1:end] = now
                changed = True
        if changed and not args.check:
            path.write_text('\n'.join(lines) + '\n')
    if stale:
        print(('differs from what its command prints now: ' if args.check else 'written: ') + ', '.join(stale))
    return 1 if stale and args.check else 0


if __name__ == '__main__':
    raise SystemExit(main())
