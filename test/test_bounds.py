"""Bounded by what the machine has: worker processes no more than the CPUs and started as work needs
them, a run refused before it starts when it would not fit in the memory free now, and inputs read
within their bounds (a table's size, a YAML file's size and nesting), each one sentence and exit 2."""

from __future__ import annotations

import multiprocessing
import os
import resource
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import pytest
from graph_support import SHORT, needs_install

from pneumatic_arc.bounds import MAX_TABLE_BYTES, MAX_YAML_DEPTH, format_bytes
from pneumatic_arc.cli.main import main
from pneumatic_arc.experiment import closed_loop, config, engine, footprint, runner, scenario, session

ROOT = Path(__file__).resolve().parents[1]
STEP = (ROOT / 'config' / 'scenarios' / 'step_moving.yaml').read_text()
DAY = STEP.replace('duration: 10.0', 'duration: 86400.0')
DAY_AT_100_KHZ = DAY.replace('control_rate: 1000.0', 'control_rate: 100000.0')
TINY = (STEP.split('reference:')[0].replace('duration: 10.0', 'duration: 1e-9')
        + 'reference:\n  type: step\n  initial_pa: 250000.0\n  final_pa: 350000.0\n  time_s: 0.0\n  bandwidth_hz: 2.0\n'
        + 'motion:\n  type: none\n')
"""A run of 1e-9 s whose every other time is 0: shorter than a period, and nothing else wrong with it."""
LIMIT_BYTES = 1 << 30
"""RLIMIT_DATA of the commands run under a memory limit: today's simulate holds some 230 MiB."""


def write(tmp_path: Path, text: str, name: str = 's.yaml') -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def limited(args: list[str], timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    """``pneumatic-arc ARGS`` with its data segment limited to :data:`LIMIT_BYTES` (a command that
    read or allocated without bound fails fast with a MemoryError instead of filling the machine)."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_DATA, (LIMIT_BYTES, LIMIT_BYTES))

    return subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout_s, preexec_fn=limit)


def one_sentence(done: subprocess.CompletedProcess[str]) -> str:
    assert done.returncode == 2 and 'Traceback' not in done.stderr, done.stderr[-2000:]
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr[-2000:]
    return lines[0]


# --- worker processes: no more than the CPUs, started as work needs them

def _pid_after_a_while(_item: int) -> int:
    time.sleep(0.05)
    return os.getpid()


def test_jobs_beyond_the_cpus_start_no_more_worker_processes_than_cpus() -> None:
    with engine.executor(jobs=64) as run:
        results = run(_pid_after_a_while, range(8))
        first = next(results)
        started = len(multiprocessing.active_children())
        pids = {first, *results}
    assert started <= engine.usable_cpus()  # not 64
    assert len(pids) <= engine.usable_cpus()


def test_worker_processes_start_as_work_needs_them() -> None:
    pool = engine.OnDemandPool(limit=4)
    try:
        assert pool.size == 0 and multiprocessing.active_children() == []  # nothing before the first task
        assert list(pool.map(_pid_after_a_while, [0])) != []
        assert pool.size == 1 and len(multiprocessing.active_children()) == 1  # one task, one process
        assert len(set(pool.map(_pid_after_a_while, range(3)))) <= 3
        assert pool.size == 3
    finally:
        pool.close()
    assert multiprocessing.active_children() == []


def test_sweep_with_jobs_beyond_the_cpus_says_so_in_one_line_and_gives_the_same_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, SHORT.replace('duration: 1.2', 'duration: 0.3').replace('end_s: 1.1', 'end_s: 0.25')
                 .replace('start_s: 0.5', 'start_s: 0.1').replace('time_s: 0.2', 'time_s: 0.05'))
    assert main(['sweep', str(path), '--variants', '1', '--jobs', '64', '--json']) == 0
    many = capsys.readouterr()
    assert main(['sweep', str(path), '--variants', '1', '--jobs', '1', '--json']) == 0
    one = capsys.readouterr()
    cap = [line for line in many.err.splitlines() if '--jobs 64' in line]
    assert cap == [f'pneumatic-arc: --jobs 64 asks for more worker processes than the {engine.usable_cpus()} CPUs '
                   f'this command may use: running at most {engine.usable_cpus()} (the results are the same).']
    assert '--jobs' not in one.err and many.out == one.out


# --- a run that would not fit in the memory free now is refused before it starts

def test_the_runners_figure_bounds_what_a_run_holds_per_period(short_scenario: scenario.Scenario) -> None:
    """RUNNER_BYTES_PER_PERIOD against tracemalloc's peak of real runs of two lengths (numpy traces
    its arrays): the growth per period is below the figure, and not far below it."""
    import dataclasses

    runner.run(dataclasses.replace(short_scenario, duration_s=0.05), 'pid')  # compiled loop loaded
    peaks = []
    for duration in (3.0, 9.0):
        sc = dataclasses.replace(short_scenario, duration_s=duration)
        tracemalloc.start()
        try:
            runner.run(sc, 'pid')
            peaks.append((sc.steps, tracemalloc.get_traced_memory()[1]))
        finally:
            tracemalloc.stop()
    (n1, p1), (n2, p2) = peaks
    per_period = (p2 - p1) / (n2 - n1)
    assert 0.8 * footprint.RUNNER_BYTES_PER_PERIOD < per_period <= footprint.RUNNER_BYTES_PER_PERIOD
    assert footprint.FLOAT_BYTES * (2 * len(closed_loop.COLUMNS) + 8) == footprint.RUNNER_BYTES_PER_PERIOD


def test_a_day_in_process_is_refused_before_the_run_with_the_size_it_needs(tmp_path: Path,
                                                                            monkeypatch: pytest.MonkeyPatch,
                                                                            capsys: pytest.CaptureFixture[str]) -> None:
    def no_table(periods: int) -> None:
        raise AssertionError(f'a table of {periods} periods was allocated')

    monkeypatch.setattr(closed_loop, 'empty_table', no_table)
    monkeypatch.setattr(footprint, 'free_memory_bytes', lambda: 16 << 30)
    path = write(tmp_path, DAY)
    needed = format_bytes(86_400_000 * footprint.RUNNER_BYTES_PER_PERIOD)
    tune = ['tune', str(path), '--controller', 'pid', '--budget', '1', '--jobs', '1', '--dry-run']
    for argv, who in ((['simulate', str(path), '--controller', 'arc'], 'simulate'),
                      (['sweep', str(path), '--variants', '1', '--jobs', '1'], 'sweep'), (tune, 'tune')):
        assert main(argv) == 2, argv
        said = capsys.readouterr().err.strip().splitlines()
        assert said[-1] == (f'pneumatic-arc: error: {path}: {who} would hold {needed} in memory (86 400 000 periods: '
                            f'86400 s at 1000 Hz, 1216 B a period), more than 90% of the 16 GiB free now: shorten '
                            'duration (at most 12715 s fit at this rate) or lower control_rate.'), said
    with pytest.raises(footprint.FootprintError, match=r'the in-process run would hold 97.8 GiB'):
        runner.run(scenario.load(path), 'pid')  # the library's callers are refused as well


def test_a_day_under_a_memory_limit_is_one_sentence_not_a_memory_error(tmp_path: Path) -> None:
    """The limit the process runs under (RLIMIT_DATA here, a cgroup's memory.max, MemAvailable) is
    what is free: without the check, numpy's MemoryError for the table was the answer."""
    said = one_sentence(limited(['simulate', str(write(tmp_path, DAY)), '--controller', 'pid']))
    assert 'simulate would hold 97.8 GiB in memory' in said and 'free now' in said


def test_a_session_that_would_not_fit_is_refused_before_any_node_starts(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    def no_session(*_args: object, **_kwargs: object) -> None:
        raise AssertionError('the session was started')

    monkeypatch.setattr(session, 'run_session', no_session)
    monkeypatch.setattr(footprint, 'free_memory_bytes', lambda: 16 << 30)
    bag = tmp_path / 'bag'
    assert main(['experiment', str(write(tmp_path, DAY)), '--controller', 'arc', '--bag', str(bag)]) == 2
    said = capsys.readouterr().err.strip().splitlines()
    assert len(said) == 1 and "the session's evaluation of its bag would hold 206 GiB in memory" in said[0], said
    assert not bag.exists()


def test_a_session_whose_bag_would_not_fit_on_its_disk_is_refused(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(footprint, 'free_memory_bytes', lambda: 1 << 50)
    monkeypatch.setattr(footprint, 'free_disk_bytes', lambda _path: 10 << 30)
    sc = scenario.load(write(tmp_path, DAY))
    with pytest.raises(footprint.FootprintError, match=rf'the recorder would write 82.4 GiB to {tmp_path} .* more '
                                                        r'than 90% of the 10 GiB free there'):
        footprint.check(sc, *footprint.session_needs(tmp_path / 'bag'))


def test_rig_target_refuses_more_periods_than_the_protocol_counts(tmp_path: Path) -> None:
    said = one_sentence(limited(['rig-target', str(write(tmp_path, DAY_AT_100_KHZ)), '--listen', '127.0.0.1:0'],
                                timeout_s=30))
    assert '8640000000 periods are more than the rig protocol counts (4294967295' in said


@needs_install
def test_a_recorder_started_alone_refuses_a_scenario_whose_index_would_not_fit(tmp_path: Path) -> None:
    path = write(tmp_path, DAY_AT_100_KHZ)
    done = subprocess.run([str(session.executable('recorder_node')), '--ros-args', '-p', f'scenario_file:={path}',
                           '-p', f'bag_path:={tmp_path / "bag"}'], env=session.session_environment(),
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and 'Traceback' not in done.stderr, done.stderr
    said = done.stderr.strip().splitlines()
    assert len(said) == 1 and 'recorder_node: error: ' in said[0] and f'{path}: the recorder would ' in said[0], said
    assert not (tmp_path / 'bag').exists()


# --- inputs read within bounds

def test_a_reference_table_at_dev_zero_is_refused_by_its_size(tmp_path: Path) -> None:
    text = STEP.split('reference:')[0] + 'reference:\n  type: csv\n  path: /dev/zero\nmotion:\n  type: none\n'
    said = one_sentence(limited(['simulate', str(write(tmp_path, text)), '--controller', 'pid']))
    assert f'/dev/zero: larger than the {format_bytes(MAX_TABLE_BYTES)} a table may be' in said


def test_a_table_past_the_size_bound_is_refused_with_its_size(tmp_path: Path) -> None:
    from pneumatic_arc.experiment.trajectories import TrajectoryError, read_table

    big = tmp_path / 'big.csv'
    with big.open('wb') as f:
        f.write(b'time_s,pressure_pa\n')
        f.truncate(MAX_TABLE_BYTES + (1 << 20))  # sparse: a table of 65 MiB
    with pytest.raises(TrajectoryError, match=r'big.csv: larger than the 64 MiB a table may be \(it holds 65 MiB\): '
                                              'thin it out, the rows are interpolated linearly'):
        read_table(big, ('time_s', 'pressure_pa'), lo=1e3, hi=1e6)


DEEP = '[' * 2000 + ']' * 2000


@pytest.mark.parametrize('command', ['simulate', 'tune'])
def test_a_scenario_nested_2000_levels_deep_is_one_sentence(tmp_path: Path, command: str) -> None:
    path = write(tmp_path, STEP + f'controller:\n  k_p_per_s: {DEEP}\n')
    extra = ['--budget', '1', '--dry-run'] if command == 'tune' else []
    said = one_sentence(limited([command, str(path), '--controller', 'arc', *extra]))
    assert said == (f'pneumatic-arc: error: {path}: nested deeper than the {MAX_YAML_DEPTH} levels of mappings and '
                    'sequences a YAML file may have.')


def test_a_parameter_file_nested_too_deep_or_too_large_is_a_config_error(tmp_path: Path) -> None:
    shipped = (ROOT / 'config' / 'arc.yaml').read_text()
    deep = write(tmp_path, shipped + f'other_node:\n  ros__parameters:\n    x: {DEEP}\n', 'deep.yaml')
    with pytest.raises(config.ConfigError, match=f'deep.yaml: nested deeper than the {MAX_YAML_DEPTH} levels'):
        config.load(deep)
    large = write(tmp_path, shipped + '#' * (2 << 20) + '\n', 'large.yaml')
    with pytest.raises(config.ConfigError, match=r'large.yaml: larger than the 1 MiB a parameter file may be'):
        config.load(large)


@needs_install
def test_a_node_given_a_scenario_nested_2000_levels_deep_says_so_in_one_sentence(tmp_path: Path) -> None:
    path = write(tmp_path, STEP + f'controller:\n  k_p_per_s: {DEEP}\n')
    done = subprocess.run([str(session.executable('plant_node')), '--ros-args', '-p', f'scenario_file:={path}'],
                          env=session.session_environment(), capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and 'Traceback' not in done.stderr, done.stderr[-2000:]
    said = done.stderr.strip().splitlines()
    assert len(said) == 1 and f'{path}: nested deeper than the {MAX_YAML_DEPTH} levels' in said[0], said


def test_a_duration_shorter_than_a_period_is_refused_before_any_work(tmp_path: Path,
                                                                      monkeypatch: pytest.MonkeyPatch,
                                                                      capsys: pytest.CaptureFixture[str]) -> None:
    def no_run(*_args: object, **_kwargs: object) -> None:
        raise AssertionError('a run was started')

    monkeypatch.setattr(runner, 'run', no_run)
    monkeypatch.setattr(session, 'run_session', no_run)
    path = write(tmp_path, TINY)
    for argv in (['simulate', str(path), '--controller', 'arc', '--json'], ['sweep', str(path), '--variants', '1'],
                 ['tune', str(path), '--controller', 'pid', '--budget', '1', '--jobs', '1', '--dry-run'],
                 ['experiment', str(path), '--controller', 'arc', '--bag', str(tmp_path / 'bag')]):
        assert main(argv) == 2, argv
        said = capsys.readouterr().err.strip().splitlines()
        assert said == [f'pneumatic-arc: error: {path}: duration = 1e-09 s is shorter than one control period '
                        '(0.001 s at control_rate 1000 Hz): make it at least one period.'], said
    assert not (tmp_path / 'bag').exists()


def test_tune_refuses_a_scenario_too_short_to_score_before_any_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """One period is a run (simulate prints its figures), but not one tune can score: every candidate
    would cost infinity, and the command reported that as its best, exit 0."""
    def no_run(*_args: object, **_kwargs: object) -> None:
        raise AssertionError('a run was started')

    monkeypatch.setattr(runner, 'run', no_run)
    path = write(tmp_path, TINY.replace('duration: 1e-9', 'duration: 0.001'))
    assert main(['tune', str(path), '--controller', 'pid', '--budget', '2', '--jobs', '1', '--dry-run']) == 2
    said = capsys.readouterr().err.strip().splitlines()
    assert said == [f'pneumatic-arc: error: {path}: tune scores a run on at least 2 periods from metrics.start_s (TV '
                    'of the command), this one has 1: lengthen duration or lower metrics.start_s.'], said
