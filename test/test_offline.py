"""Offline tools without ROS: figures, replay of recorded inputs, sweeps, valve identification files."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pneumatic_arc.bag.reader import Recording
from pneumatic_arc.control.flow_model import FlowModelParams
from pneumatic_arc.control.identification import SweepFileError, read_sweep_csv, write_sweep_csv
from pneumatic_arc.evaluation import figures
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import replay, runner, scenario, sweep

ROOT = Path(__file__).resolve().parents[1]


def short(name: str, duration: float = 1.5) -> scenario.Scenario:
    return dataclasses.replace(scenario.load(ROOT / 'config' / 'scenarios' / f'{name}.yaml'), duration_s=duration)


def as_recording(result: runner.RunResult, tmp_path: Path) -> Recording:
    """What a recorder would have stored for this run: its series, scenario and parameter file."""
    custom = {'controller': result.controller, 'scenario': result.scenario.path.read_text(),
              'parameters_0': config_file.session_file(result.controller).read_text()}
    return Recording(tmp_path, dict(result.data), custom, partial=False)


def test_replay_uses_the_flow_model_and_valve_map_stored_in_the_bag(tmp_path: Path) -> None:
    """A bag run with other polytropic factors replays exactly with them, not with the shipped file."""
    text = (ROOT / 'config' / 'scenarios' / 'step_moving.yaml').read_text()
    path = tmp_path / 'short.yaml'
    path.write_text(text.replace('duration: 10.0', 'duration: 2.0').replace('start_s: 4.0', 'start_s: 1.2')
                    .replace('end_s: 7.0', 'end_s: 1.9'))
    seed_model = FlowModelParams()  # the seed's 1.4 / 1.0, not config/flow_model.yaml
    rec = as_recording(runner.run(scenario.load(path), 'arc', model=seed_model), tmp_path)
    assert replay.replay(rec).max_abs_difference['u_b_v'] > 1e-3  # the shipped file: other commands
    rec.custom_data['flow_model'] = f'alpha_in: {seed_model.alpha_in}\nalpha_out: {seed_model.alpha_out}\n'
    rec.custom_data['area_map'] = config_file.DEFAULT_AREA_MAP.read_text()
    assert all(v == 0.0 for v in replay.replay(rec).max_abs_difference.values())
    rec.custom_data['flow_model'] = 'alpha_in: 7.0\n'
    with pytest.raises(replay.ReplayError, match='alpha_in'):
        replay.replay(rec)


@pytest.mark.parametrize('controller', ['arc', 'pid'])
def test_replay_with_the_recorded_parameters_reproduces_the_recording(controller: str, tmp_path: Path) -> None:
    text = (ROOT / 'config' / 'scenarios' / 'sine_moving.yaml').read_text()
    path = tmp_path / 'short.yaml'
    path.write_text(text.replace('duration: 10.0', 'duration: 2.0').replace('start_s: 4.0', 'start_s: 1.2')
                    .replace('end_s: 7.0', 'end_s: 1.9'))
    rec = as_recording(runner.run(scenario.load(path), controller), tmp_path)
    same = replay.replay(rec)
    assert same.max_abs_difference
    assert all(v == 0.0 for v in same.max_abs_difference.values()), same.max_abs_difference
    other = replay.replay(rec, {'process_noise_pa_per_s2': 3e7})
    assert other.max_abs_difference['p_b_estimate_pa'] > 10.0  # a faster filter, visibly other estimates
    with pytest.raises(replay.ReplayError, match='not a parameter'):
        replay.replay(rec, {'warp_drive': 1.0})
    with pytest.raises(replay.ReplayError, match='process_noise_pa_per_s2'):
        replay.replay(rec, {'process_noise_pa_per_s2': -1.0})
    # chamber B's filter the other way (driven by the model, or not) than the shipped file has it
    cfg = config_file.load(config_file.session_file(controller))
    cfg = dataclasses.replace(cfg, kalman=dataclasses.replace(cfg.kalman, model_input=not cfg.kalman.model_input))
    config_file.write(tmp_path / 'other.yaml', cfg, controller, 'test')
    rec = as_recording(runner.run(scenario.load(path), controller, config=cfg), tmp_path)
    rec.custom_data['parameters_0'] = (tmp_path / 'other.yaml').read_text()
    same = replay.replay(rec)
    assert all(v == 0.0 for v in same.max_abs_difference.values()), same.max_abs_difference


def test_figures_are_drawn_for_arc_and_pid_on_shared_axes(tmp_path: Path) -> None:
    sc = short('step_moving', 1.0)
    runs = [figures.Series(kind.upper(), sc.name, kind, runner.run(sc, kind).data) for kind in ('arc', 'pid')]
    files = figures.draw(runs, tmp_path / 'figs')
    names = {f.name for f in files}
    assert {'step_moving_fig4_motion.png', 'step_moving_fig5_tracking.png', 'step_moving_fig6_errors.png',
            'step_moving_fig9_control.png', 'step_moving_arc_estimates.png',
            'step_moving_kalman_innovation.png'} <= names
    assert all(f.stat().st_size > 10_000 for f in files)
    report = tmp_path / 'report.md'
    figures.markdown_report('| table |', files, report, ['a note'])
    assert '](figs/step_moving_fig5_tracking.png)' in report.read_text()


def test_a_closed_loop_motion_run_gets_its_tracking_figure_with_both_valves(tmp_path: Path) -> None:
    """Where valve A tracks a position reference: a figure of the position and x_d, the error on the true and the
    measured position, and both valves' commands, the lines being the run's own columns; none for an open loop."""
    import dataclasses

    from pneumatic_arc.experiment import config as config_file

    sc = dataclasses.replace(scenario.load(ROOT / 'config' / 'scenarios' / 'motion_sine.yaml'), duration_s=1.5)
    data = runner.run(sc, 'arc', config=config_file.load_session('arc', 'motion_arc'), motion='motion_arc').data
    fig = figures.motion_figure(sc.name, [figures.Series('ARC + motion_arc', sc.name, 'arc', data)])
    ax_x, ax_e, ax_u = fig.axes
    np.testing.assert_array_equal(xy(ax_x.lines[1])[:, 1], 1e3 * data['x_true_m'])
    np.testing.assert_array_equal(xy(ax_e.lines[0])[:, 1], 1e3 * (data['x_true_m'] - data['x_desired_m']))
    np.testing.assert_array_equal(xy(ax_u.lines[0])[:, 1], data['u_a_v'])
    np.testing.assert_array_equal(xy(ax_u.lines[1])[:, 1], data['u_b_v'])
    files = {f.name for f in figures.draw([figures.Series('ARC', sc.name, 'arc', data)], tmp_path / 'figs')}
    assert 'motion_sine_motion_tracking.png' in files
    open_loop = runner.run(short('step_moving', 1.0), 'arc').data
    assert not any('motion_tracking' in f.name for f in figures.draw(
        [figures.Series('ARC', 'step_moving', 'arc', open_loop)], tmp_path / 'open'))


def xy(line: Any) -> np.ndarray:
    """A drawn line's points, (n, 2)."""
    return np.asarray(line.get_xydata(), dtype=float)


def test_the_error_figure_marks_each_runs_max_and_mean_and_the_sensor_noise_floor() -> None:
    sc = short('step_moving', 1.0)
    start_s, floor = 0.3, (1.9, 0.4)
    runs = [figures.Series(kind.upper(), sc.name, kind, runner.run(sc, kind).data, metrics_start_s=start_s,
                           noise_floor_kpa=floor) for kind in ('arc', 'pid')]
    fig = figures.error_figure(sc.name, runs)
    measured, true = fig.axes[0], fig.axes[1]
    assert 'seed' not in fig.get_suptitle().lower() and 'measured' in fig.get_suptitle()
    assert 'of ARC and PID,' in fig.get_suptitle()
    assert 'of ARC,' in figures.error_figure(sc.name, runs[:1]).get_suptitle()  # names only the runs it shows
    levels = {round(abs(float(xy(line)[0, 1])), 9) for line in measured.lines if len(xy(line)) == 2}
    assert {0.4, 1.9} <= levels  # the sensor alone: its mean and max |e| over the window
    for ax, column in ((measured, 'p_b_measured_pa'), (true, 'p_b_true_pa')):
        markers = [(float(xy(line)[0, 0]), float(xy(line)[0, 1])) for line in ax.lines if line.get_marker() == 'o']
        dashed = {round(abs(float(xy(line)[0, 1])), 9) for line in ax.lines if line.get_linestyle() == '--'}
        for run in runs:
            t = run.data['time_s']
            e = (run.data[column] - run.data['p_b_desired_pa'])[t >= start_s] / 1e3
            k = int(np.argmax(np.abs(e)))
            assert (float(t[t >= start_s][k]), float(e[k])) in markers  # the largest |e| after the start
            assert round(float(np.mean(np.abs(e))), 9) in dashed  # +- the mean |e|
    plt.close(fig)


def test_the_sweep_histogram_counts_whole_plants_with_its_legend_clear_of_the_bars() -> None:
    rng = np.random.default_rng(0)
    outcomes = [sweep.Outcome(i, kind, {}, float(rng.uniform(1e3, 3e3)), float(rng.uniform(1e2, 3e2)), True)
                for i in range(7) for kind in ('arc', 'pid')]
    fig = figures.sweep_histogram_figure(outcomes, 'sine_moving')
    fig.canvas.draw()
    legends = [legend.get_window_extent() for ax in fig.axes if (legend := ax.get_legend()) is not None]
    legends += [legend.get_window_extent() for legend in fig.legends]
    assert legends
    for ax in fig.axes:
        ticks = ax.yaxis.get_major_locator()()
        assert np.all(ticks == np.round(ticks)), ticks  # counts of plants: whole numbers
        for bar in ax.patches:
            box = bar.get_window_extent()
            if box.height > 0:
                assert not any(box.overlaps(legend) for legend in legends)
    plt.close(fig)


def test_sweep_reports_every_run_and_flags_none_as_unstable_on_gentle_plants() -> None:
    sc = short('sine_moving', 1.2)
    outcomes = sweep.sweep(sc, 2, seed=3, jobs=1)
    assert len(outcomes) == 4 and all(o.stable for o in outcomes)
    stats = sweep.statistics(outcomes, 'arc')
    assert stats['runs'] == 2 and stats['unstable'] == 0
    assert stats['true_max_pa_median'] <= stats['true_max_pa_worst']
    plants = sweep.draw_plants(sc.plant, 50, seed=3)
    for p in plants:
        for key, (lo, hi) in sweep.RANGES.items():
            assert lo <= p[key] <= hi
        assert p['static_friction_n'] >= p['coulomb_friction_n']


def test_a_sweep_of_the_motion_controllers_gives_what_simulate_gives_run_by_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``sweep --controller arc --motion motion_arc motion_pid`` on two plants of a short motion_sine:
    each run's true pressure and position errors are those of ``simulate --json`` on a scenario file
    of that plant, and the statistics and the position comparison are theirs."""
    from ruamel.yaml import YAML

    from pneumatic_arc.cli.main import main

    yaml = YAML(typ='safe')
    data = yaml.load((ROOT / 'config' / 'scenarios' / 'motion_sine.yaml').read_text())
    data['duration'] = 1.6
    base = tmp_path / 'motion_short.yaml'
    yaml.dump(data, base)
    assert main(['sweep', str(base), '--variants', '2', '--jobs', '1', '--seed', '4', '--controller', 'arc',
                 '--motion', 'motion_arc', 'motion_pid', '--json']) == 0
    swept = json.loads(capsys.readouterr().out)
    assert sorted((r['variant'], r['motion_controller']) for r in swept['runs']) == [
        (0, 'motion_arc'), (0, 'motion_pid'), (1, 'motion_arc'), (1, 'motion_pid')]
    alone: dict[tuple[int, str], tuple[float, float, float, float]] = {}
    for run in swept['runs']:
        path = tmp_path / f"plant_{run['variant']}.yaml"
        yaml.dump({**data, 'plant': {**data['plant'], **run['plant']}}, path)
        assert main(['simulate', str(path), '--controller', 'arc', '--motion', run['motion_controller'], '--json']) == 0
        one = json.loads(capsys.readouterr().out)
        got = (one['true']['max_abs_error_pa'], one['true']['mean_abs_error_pa'],
               one['position']['true']['max_abs_error_m'], one['position']['true']['mean_abs_error_m'])
        assert (run['true_max_pa'], run['true_mean_pa'], run['true_max_x_m'], run['true_mean_x_m']) == got
        alone[(run['variant'], run['motion_controller'])] = got
    for motion in ('motion_arc', 'motion_pid'):
        peaks = [alone[(v, motion)][2] for v in (0, 1)]
        stats = swept['statistics'][f'arc+{motion}']
        assert stats['runs'] == 2 and stats['true_max_x_m_worst'] == max(peaks)
        assert stats['true_max_x_m_median'] == pytest.approx(float(np.median(peaks)), rel=1e-15)
    (position,) = swept['comparisons']
    assert (position['quantity'], position['arc'], position['comparator']) == ('position', 'arc+motion_arc',
                                                                                'arc+motion_pid')
    ahead = [alone[(v, 'motion_arc')][2] < alone[(v, 'motion_pid')][2] for v in (0, 1)]
    assert position['arc_ahead_fraction'] == sum(ahead) / 2 and swept['ratio'] == {
        k: v for k, v in position.items() if k not in ('quantity', 'arc', 'comparator')}


def test_a_sweep_of_a_voltage_table_under_a_closed_loop_motion_is_refused_before_any_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """A scenario whose motion is a table of valve A voltages with ``--motion motion_arc``: exit 2, one
    sentence naming the file, and no run started."""
    from pneumatic_arc.cli.main import main

    (tmp_path / 'valve_a.csv').write_text('time_s,voltage_v\n0,5\n0.5,7\n1.5,3\n')
    text = (ROOT / 'config' / 'scenarios' / 'step_moving.yaml').read_text().split('motion:')[0]
    path = tmp_path / 'voltages.yaml'
    path.write_text(text + 'motion:\n  type: csv\n  path: valve_a.csv\nmetrics:\n  start_s: 0.5\n')
    started: list[object] = []

    def sweep_started(*args: object, **kwargs: object) -> list[object]:
        started.append(args)
        return []

    monkeypatch.setattr(sweep, 'sweep', sweep_started)
    assert main(['sweep', str(path), '--variants', '1', '--jobs', '1', '--motion', 'motion_arc']) == 2
    err = capsys.readouterr().err
    assert f'{path}: motion type csv is a table of valve A voltages' in err and 'Traceback' not in err
    assert started == []


def test_unstable_runs_are_counted_not_averaged() -> None:
    stable = sweep.Outcome(0, 'arc', {}, 1e3, 1e2, True)
    wild = sweep.Outcome(1, 'arc', {}, 9e9, 9e8, False)
    stats = sweep.statistics([stable, wild], 'arc')
    assert stats['unstable'] == 1 and stats['true_max_pa_worst'] == 1e3


def test_a_family_of_references_runs_on_the_same_plants_and_ratios_pair_them_plant_by_plant() -> None:
    family = [short('sine_moving', 0.8), dataclasses.replace(short('step_moving', 0.8), name='step_short')]
    outcomes = sweep.sweep(family, 2, seed=3, jobs=1)
    assert len(outcomes) == 8  # two references x two plants x two controllers
    by_name = {n: [o for o in outcomes if o.scenario == n] for n in ('sine_moving', 'step_short')}
    assert [o.plant for o in by_name['sine_moving']] == [o.plant for o in by_name['step_short']]
    ratios = sweep.peak_ratios(outcomes, 'step_short')
    arc = [o.true_max_pa for o in by_name['step_short'] if o.controller == 'arc']
    pid = [o.true_max_pa for o in by_name['step_short'] if o.controller == 'pid']
    assert ratios.tolist() == [a / p for a, p in zip(arc, pid, strict=True)]
    assert sweep.statistics(outcomes, 'arc', 'step_short')['runs'] == 2


def test_peak_ratios_count_an_unstable_arc_as_behind_and_an_unstable_pid_as_ahead() -> None:
    runs = [sweep.Outcome(0, 'arc', {}, 1e3, 1e2, True, 's'), sweep.Outcome(0, 'pid', {}, 2e3, 1e2, True, 's'),
            sweep.Outcome(1, 'arc', {}, 9e9, 1e2, False, 's'), sweep.Outcome(1, 'pid', {}, 2e3, 1e2, True, 's'),
            sweep.Outcome(2, 'arc', {}, 3e3, 1e2, True, 's'), sweep.Outcome(2, 'pid', {}, 9e9, 1e2, False, 's')]
    ratios = sweep.peak_ratios(runs, 's')
    assert ratios.tolist() == [0.5, math.inf, 0.0]
    summary = sweep.ratio_summary(ratios)
    assert summary['arc_ahead_fraction'] == pytest.approx(2 / 3) and summary['arc_over_pid_peak_median'] == 0.5


def test_sweep_csv_round_trip_and_bad_files(tmp_path: Path) -> None:
    u = np.linspace(0, 10, 11)
    path = tmp_path / 's.csv'
    write_sweep_csv(path, u, u * 1e-3, (10 - u) * 1e-3)
    back = read_sweep_csv(path)
    np.testing.assert_allclose(back[1], u * 1e-3)
    bad = tmp_path / 'bad.csv'
    bad.write_text('voltage_v,charging_flow_kg_s,discharging_flow_kg_s\n0,1,1\n1,x,2\n')
    with pytest.raises(SweepFileError, match='line 3'):
        read_sweep_csv(bad)
    bad.write_text('u,q\n')
    with pytest.raises(SweepFileError, match='header'):
        read_sweep_csv(bad)


def test_identify_valve_from_csv_fits_the_same_map_as_from_the_simulator(tmp_path: Path) -> None:
    cli = [sys.executable, '-m', 'pneumatic_arc.cli', 'identify-valve']
    subprocess.run([*cli, '--out', str(tmp_path / 'sim.yaml'), '--save-sweep', str(tmp_path / 's.csv'),
                    '--plot', str(tmp_path / 'fit.png')], cwd=ROOT, check=True, capture_output=True)
    subprocess.run([*cli, '--from-csv', str(tmp_path / 's.csv'), '--out', str(tmp_path / 'csv.yaml')], cwd=ROOT,
                   check=True, capture_output=True)
    from pneumatic_arc.control.area_map import AreaMap
    a, b = AreaMap.load(tmp_path / 'sim.yaml'), AreaMap.load(tmp_path / 'csv.yaml')
    np.testing.assert_allclose(a.charging_area_m2, b.charging_area_m2, rtol=1e-6)
    assert (tmp_path / 'fit.png').stat().st_size > 10_000
    out = subprocess.run([*cli, '--from-csv', str(tmp_path / 'missing.csv')], cwd=ROOT, capture_output=True,
                         text=True)
    assert out.returncode == 2 and 'Traceback' not in out.stderr


@settings(max_examples=80, deadline=None)
@given(st.text(max_size=400))
def test_csv_readers_refuse_junk_with_a_clear_error(tmp_path_factory: pytest.TempPathFactory, text: str) -> None:
    from pneumatic_arc.experiment.trajectories import TrajectoryError, read_table

    path = tmp_path_factory.mktemp('csv') / 'x.csv'
    path.write_text(text)
    try:
        times, values = read_table(path, ('time_s', 'pressure_pa'), lo=1e3, hi=1e6)
        assert np.all(np.diff(times) > 0) and np.all((values >= 1e3) & (values <= 1e6))
    except TrajectoryError as exc:
        assert str(path) in str(exc)
    try:
        read_sweep_csv(path)
    except SweepFileError as exc:
        assert str(path) in str(exc)


def test_huge_and_empty_csv_files(tmp_path: Path) -> None:
    from pneumatic_arc.experiment.trajectories import TrajectoryError, read_table

    empty = tmp_path / 'empty.csv'
    empty.write_text('')
    with pytest.raises(TrajectoryError, match='empty'):
        read_table(empty, ('time_s', 'pressure_pa'), lo=1e3, hi=1e6)
    huge = tmp_path / 'huge.csv'
    rows = np.column_stack([np.arange(200_000) * 1e-3, np.full(200_000, 3e5)])
    np.savetxt(huge, rows, delimiter=',', header='time_s,pressure_pa', comments='')
    times, _ = read_table(huge, ('time_s', 'pressure_pa'), lo=1e3, hi=1e6)
    assert len(times) == 200_000



@pytest.mark.parametrize(('commanded', 'gaps'), [
    ([k for k in range(10) if k != 5], 1),  # one command lost in the middle
    (list(range(8)), 0),                    # the last two periods' commands cut off: no gap
    ([k for k in range(8) if k != 2], 1),   # both
])
def test_reader_counts_a_gap_inside_the_bag_but_not_a_cut_off_tail(tmp_path: Path, commanded: list[int],
                                                                    gaps: int) -> None:
    """A period without a valve B command before the last recorded one is a gap; the periods after the
    last recorded command (a crash cut the recording, samples of later periods came in first) are not."""
    from pneumatic_arc.bag import reader
    from pneumatic_arc.bag.writer import BagWriter
    from pneumatic_arc.cdr import Codec

    sample, valve = Codec('RigSample'), Codec('ValveCommand')
    sc_text = (ROOT / 'config' / 'scenarios' / 'step_moving.yaml').read_text()
    writer = BagWriter(tmp_path / 'bag', {'scenario': sc_text, 'controller': 'arc', 'steps': '10'})
    for k in range(10):
        writer.write('/rig/sample', k * 1_000_000,
                     sample.pack(k * 1_000_000, 2e5, 3e5, 5.5e5, 0.0, 0.0, 0.0, 0, 5.0, 5.0))
        if k in commanded:
            writer.write('/valve_b/command', k * 1_000_000, valve.pack(k * 1_000_000, 5.5, False))
    writer.close()
    rec = reader.read(tmp_path / 'bag')
    assert rec.missing_periods == gaps
    assert len(rec.data['time_s']) == 10  # ten periods of samples every time
    assert int(np.sum(np.isfinite(rec.data['u_b_v']))) == len(commanded)


def test_writer_closes_a_chunk_every_chunk_messages_and_a_second_reader_reads_them_all(tmp_path: Path) -> None:
    """A long recording is cut into chunks of at most ``chunk_messages`` (each chunk's index is
    written in the recording thread: a bounded stall), and the mcap library, not rosbags, reads back
    every message in order from an indexed, well-formed file."""
    from mcap.reader import make_reader

    from pneumatic_arc.bag.writer import BagWriter
    from pneumatic_arc.cdr import Codec

    sample = Codec('RigSample')
    writer = BagWriter(tmp_path / 'bag', {'controller': 'arc'}, flush_interval_s=1e9, chunk_messages=100)
    for k in range(1050):
        writer.write('/rig/sample', k * 1_000_000,
                     sample.pack(k * 1_000_000, 2e5, 3e5 + k, 5.5e5, 0.0, 0.0, 0.0, 0, 5.0, 5.0))
    writer.close()
    with (tmp_path / 'bag' / 'bag.mcap').open('rb') as f:
        reader = make_reader(f)
        stamps = [m.log_time for _, _, m in reader.iter_messages()]
        summary = reader.get_summary()
    assert stamps == [k * 1_000_000 for k in range(1050)]
    assert summary is not None
    assert len(summary.chunk_indexes) == 11  # ten full chunks of 100 and the last 50 at close
    # no chunk spans more than 100 messages
    assert max(c.message_end_time - c.message_start_time for c in summary.chunk_indexes) == 99 * 1_000_000
    with pytest.raises(ValueError, match='chunk_messages'):
        BagWriter(tmp_path / 'other', {}, chunk_messages=0)


def test_evaluate_calls_periods_without_a_command_damage_in_lockstep_and_unanswered_in_real_time() -> None:
    """A lockstep bridge waits for every answer, so a lockstep bag without a command for a period
    lost data; in real time a late chain answers only the newest sample, so the same gap is said
    as what it most likely is. Unreadable messages are damage in both."""
    from pneumatic_arc.cli.graph import gaps_note

    def note(mode: str, missing: int, unreadable: int = 0) -> str:
        return gaps_note(Recording(Path('b'), {}, {'mode': mode}, False, missing, unreadable), mode)

    assert note('lockstep', 0) == note('realtime', 0) == ''
    assert note('lockstep', 7) == ' (the bag is damaged: 7 control periods without data; the metrics cover the rest)'
    assert 'damaged' not in note('realtime', 7) and '7 samples without a valve B command' in note('realtime', 7)
    assert 'chain never answered' in note('realtime', 7)
    both = note('realtime', 7, 2)
    assert 'the bag is damaged: 2 unreadable message(s);' in both and 'control periods without data' not in both
    assert '7 samples without a valve B command' in both


def test_a_real_time_bag_says_its_lost_periods_by_the_names_experiment_gives_them(tmp_path: Path) -> None:
    """Periods the rig never sampled are the bridge's overruns and samples no command answered are
    said apart, and the bridge's periods without a fresh command (in the bag's statistics) beside
    them: evaluate's banner and experiment's timing line name each count alike."""
    from pneumatic_arc.bag import reader
    from pneumatic_arc.bag.writer import BagWriter
    from pneumatic_arc.cdr import Codec
    from pneumatic_arc.cli.graph import gaps_note, timing_line

    sample, valve = Codec('RigSample'), Codec('ValveCommand')
    stats = {'missing_commands': 3, 'overruns': 2, 'latency_p50_ms': 0.2, 'latency_p99_ms': 0.9,
             'real_time_factor': 1.0}
    sc_text = (ROOT / 'config' / 'scenarios' / 'step_moving.yaml').read_text()
    writer = BagWriter(tmp_path / 'bag', {'scenario': sc_text, 'controller': 'arc', 'steps': '10',
                                          'mode': 'realtime', 'rig': json.dumps({'statistics': stats})})
    for k in range(10):
        if k in (3, 4):
            continue  # the rig skipped these two indices: no sample, no command
        writer.write('/rig/sample', k * 1_000_000,
                     sample.pack(k * 1_000_000, 2e5, 3e5, 5.5e5, 0.0, 0.0, 0.0, 0, 5.0, 5.0))
        if k != 6:  # a sample the chain never answered
            writer.write('/valve_b/command', k * 1_000_000, valve.pack(k * 1_000_000, 5.5, False))
    writer.close()
    rec = reader.read(tmp_path / 'bag')
    assert (rec.missing_periods, rec.unsampled_periods) == (3, 2)
    banner = gaps_note(rec, 'realtime', stats)
    line = timing_line(stats)
    assert '2 overrun periods without a sample' in banner and '2 overrun periods without a sample' in line
    assert '3 periods without a fresh command' in banner and '3 periods without a fresh command' in line
    assert '1 samples without a valve B command' in banner


def test_a_session_says_which_wall_time_each_speed_figure_counts() -> None:
    """The summary's first line of a session counts the whole session, start-up included; the timing
    line counts the loop alone: each says so in the line."""
    from pneumatic_arc.cli.common import speed_line
    from pneumatic_arc.cli.graph import timing_line

    s = {'scenario': 'my_axis', 'controller': 'arc', 'seed': 7, 'sim_time_s': 7.0, 'wall_time_s': 6.02}
    assert speed_line(s, session=True) == ('my_axis / ARC (seed 7): 7.0 s simulated; the whole session took 6.02 s '
                                           'of wall time, start-up and shut-down included (1.2x real time)')
    assert speed_line(s) == 'my_axis / ARC (seed 7): 7.0 s simulated in 6.02 s (1.2x real time)'
    line = timing_line({'real_time_factor': 3.96, 'latency_p50_ms': 0.16, 'latency_p99_ms': 0.69})
    assert line.startswith('timing: the loop ran at 3.96x real time (its periods alone, start-up left out)')


def test_evaluate_says_partial_of_a_real_time_bag_cut_short_with_periods_missing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A real-time bag always lacks a few commands (samples the chain never answered); cut short, its
    banner still says partial, as its --json does."""
    from bag_support import STEPS, session_bag

    from pneumatic_arc.cli.main import main

    bag = session_bag(tmp_path / 'rt', STEPS // 2, custom={'mode': 'realtime'}, skip_commands=(100, 200))
    assert main(['evaluate', str(bag)]) == 0
    banner = capsys.readouterr().out.splitlines()[0]
    assert banner.startswith(f'{bag}: short_step / ARC (partial bag: the session ended early)'), banner
    assert '2 samples without a valve B command' in banner


@pytest.mark.parametrize(('missed', 'overruns', 'latency', 'warned'), [
    (31, 7, 0.4, True), (30, 7, 0.4, False), (900, 7, None, False),
    (3, 450, 0.4, True),  # few late commands, but 15 % of the samples skipped: the loop did not run at its rate
])
def test_a_real_time_session_that_missed_its_rate_says_so(capsys: pytest.CaptureFixture[str], missed: int,
                                                          overruns: int, latency: float | None, warned: bool) -> None:
    """Past 1 % of 3000 periods without a fresh command, or as many overrun periods, a real-time session
    warns, naming both counts as its timing line does; lockstep (no latency) never."""
    from pneumatic_arc.cli import graph

    graph._warn_if_behind({'missing_commands': missed, 'overruns': overruns, 'latency_p50_ms': latency}, 3000)
    err = capsys.readouterr().err
    assert ('did not hold real time' in err) == warned, err
    if warned:
        assert (f'of 3000 periods, {missed} periods without a fresh command ({missed / 3000:.1%}) and {overruns} '
                f'overrun periods without a sample ({overruns / 3000:.1%})') in err, err
