"""Every --json output and every JSON file the package writes parses with a strict parser."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import strict
from graph_support import SHORT, needs_install

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str) -> str:
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout


def _without_truth(bag: Path, out: Path) -> Path:
    """``bag`` as a real rig would have recorded it: every topic but the simulator's truth."""
    from mcap.reader import make_reader

    from pneumatic_arc.bag.reader import read
    from pneumatic_arc.bag.writer import BagWriter

    custom = read(bag).custom_data
    writer = BagWriter(out, {k: v for k, v in custom.items() if k != 'recovered'})
    (mcap,) = bag.glob('*.mcap')
    with mcap.open('rb') as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.topic != '/rig/truth':
                writer.write(channel.topic, message.log_time, message.data)
    writer.close()
    return out


def test_simulate_and_sweep_json_are_strict(tmp_path: Path) -> None:
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    sim = strict.loads(_cli('simulate', str(path), '--controller', 'arc', '--json', '--out', str(tmp_path / 'o')))
    assert sim['measured']['steady_state_error_pa'] is not None  # a step: it has one
    assert strict.loads((tmp_path / 'o' / 'short_step_arc.json').read_text())['scenario'] == 'short_step'
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'sweep', str(path), '--variants', '2',
                           '--jobs', '1', '--json'], cwd=ROOT, capture_output=True, text=True, timeout=300, check=True)
    sweep = strict.loads(done.stdout)
    assert len(sweep['runs']) == 4  # two plants, both controllers
    # the table and the progress (plain lines off a terminal) went to stderr
    assert 'ARC ahead of PID' in done.stderr and '4/4 runs' in done.stderr


@needs_install
def test_experiment_and_evaluate_json_are_strict_with_and_without_truth(tmp_path: Path) -> None:
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    bag = tmp_path / 'bag'
    run = strict.loads(_cli('experiment', str(path), '--controller', 'pid', '--compose', '--quiet', '--json',
                            '--bag', str(bag)))
    assert run['true'] is not None
    rig = _without_truth(bag, tmp_path / 'rig_bag')
    both = [strict.loads(line) for line in _cli('evaluate', str(bag), str(rig), '--json').splitlines() if line.strip()]
    assert [b['true'] is None for b in both] == [False, True]
    assert all(b['measured']['max_abs_error_pa'] > 0 for b in both)
    # the bag says how it was made: lockstep, one process, what real-time set-up that process got,
    # and the bridge's timing statistics
    made = both[0]['made']
    assert made['mode'] == 'lockstep' and made['composed'] is True
    (process,) = made['realtime'].values()
    assert process['process'] == 'composed_session' and process['scheduler'] == 'SCHED_OTHER'
    assert made['timing']['missing_commands'] == 0 and made['timing']['real_time_factor'] > 0


@needs_install
def test_evaluate_names_the_mode_and_warns_when_real_time_and_lockstep_bags_are_compared(tmp_path: Path) -> None:
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    bags = {mode: tmp_path / mode for mode in ('lockstep', 'realtime')}
    for mode, bag in bags.items():
        _cli('experiment', str(path), '--controller', 'arc', '--mode', mode, '--quiet', '--bag', str(bag))
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'evaluate', *map(str, bags.values())],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert '(lockstep, a process per node)' in done.stdout and '(realtime, a process per node)' in done.stdout
    assert 'warning: this comparison mixes real-time and lockstep bags' in done.stderr
    one = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'evaluate', str(bags['realtime'])],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert 'mixes' not in one.stderr
    processes = strict.loads(_cli('evaluate', str(bags['realtime']), '--json'))['made']['realtime']
    assert {p['node'] for p in processes.values()} >= {'plant_node', 'kalman_node', 'arc_node', 'recorder_node'}
