"""Where a command writes is checked before it starts: a path it cannot write is one sentence, exit 2,
and nothing has run (no bag read, no sweep run, no node started)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from bag_support import session_bag
from graph_support import SHORT

from pneumatic_arc.experiment import config as config_file

ROOT = Path(__file__).resolve().parents[1]


def cli(args: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture
def places(tmp_path: Path) -> dict[str, Path]:
    """A bag, a scenario file, an existing directory and an existing file."""
    (tmp_path / 'short.yaml').write_text(SHORT)
    (tmp_path / 'a_dir').mkdir()
    (tmp_path / 'a_file').write_text('keep me\n')
    bag = session_bag(tmp_path / 'bag', 300,
                      custom={'parameters_0': config_file.session_file('arc').read_text()})
    return {'bag': bag, 'scenario': tmp_path / 'short.yaml', 'dir': tmp_path / 'a_dir', 'file': tmp_path / 'a_file'}


CASES = [
    # (arguments with the places, what the sentence says, what shows that the work never started)
    (['evaluate', 'bag', '--report', 'dir'], '--report {dir}: that is a directory; give a file name, such as '
                                             '{dir}/report.md.', 'no figures'),
    (['evaluate', 'bag', '--plots', 'file'], '--plots {file}: that is a file; give a directory', 'no figures'),
    (['evaluate', 'bag', '--plots', 'file/figures'], '--plots {file}/figures: {file} is not a directory', 'no figures'),
    (['replay', 'bag', '--out', 'file'], '--out {file}: that is a file; give a directory', 'nothing printed'),
    (['sweep', 'scenario', '--variants', '1', '--plot', 'dir/x.txt'],
     '--plot {dir}/x.txt: matplotlib cannot write a .txt figure; end the name in .png', 'nothing printed'),
    (['experiment', 'scenario', '--controller', 'arc', '--bag', '/dev/null/bag'],
     '--bag /dev/null/bag: /dev/null is not a directory, so nothing can be created in it.', 'no session'),
    (['experiment', 'scenario', '--controller', 'arc', '--bag', '/proc/bag'],
     '--bag /proc/bag: nothing can be created in /proc', 'no session'),
    (['experiment', 'scenario', '--controller', 'arc', '--bag', 'dir'],
     '--bag {dir} exists already, not overwriting; choose another --bag directory.', 'no session'),
]

IDS = ['evaluate-report-dir', 'evaluate-plots-file', 'evaluate-plots-under-a-file', 'replay-out-file',
       'sweep-plot-txt', 'experiment-bag-under-dev-null', 'experiment-bag-in-proc', 'experiment-bag-exists']


@pytest.mark.parametrize(('args', 'says', 'unstarted'), CASES, ids=IDS)
def test_a_path_a_command_cannot_write_is_one_sentence_before_any_work(places: dict[str, Path], args: list[str],
                                                                      says: str, unstarted: str) -> None:
    def place(arg: str) -> str:
        head, _, tail = arg.partition('/')
        return str(places[head]) + (f'/{tail}' if tail else '') if head in places else arg

    out = cli([place(a) for a in args])
    assert out.returncode == 2, out.stderr
    expected = says.format(**{k: str(v) for k, v in places.items()})
    assert out.stderr.startswith(f'pneumatic-arc: error: {expected}'), out.stderr
    assert out.stderr.count('\n') == 1 and 'Traceback' not in out.stderr and 'repair' not in out.stderr
    if unstarted == 'no figures':
        assert not (places['bag'].parent / 'figures').exists() and out.stdout == ''
    elif unstarted == 'nothing printed':
        assert out.stdout == ''
    else:
        assert 'session short_step' not in out.stderr  # the line a session prints before its nodes start
    assert places['file'].read_text() == 'keep me\n' and list(places['dir'].iterdir()) == []
