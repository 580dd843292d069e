"""evaluate's tables and figures of closed-loop motion: each run named by both valves' controllers (and
the timing mode where the bags differ in it), the position metrics beside chamber B's, and figures that
tell the runs apart; runs with valve A in open loop keep chamber B's table alone."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import matplotlib.colors as mcolors
import pytest

from pneumatic_arc.bag.provenance import Provenance
from pneumatic_arc.cli.common import _summary
from pneumatic_arc.cli.graph import run_labels
from pneumatic_arc.evaluation import figures
from pneumatic_arc.evaluation.motion_report import motion_tables
from pneumatic_arc.evaluation.report import comparison_table
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import runner, scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def motion_runs() -> list[runner.RunResult]:
    """motion_points (four moves) with chamber B on ARC and valve A on each closed-loop controller."""
    sc = scenario.load(ROOT / 'config' / 'scenarios' / 'motion_points.yaml')
    return [runner.run(sc, 'arc', config=config_file.load_session('arc', motion), motion=motion)
            for motion in ('motion_arc', 'motion_pid')]


def cells(table: str) -> list[list[str]]:
    """The body rows of a Markdown table, cell by cell."""
    return [[c.strip() for c in line.strip('|').split('|')] for line in table.splitlines()[2:]]


def test_the_tables_name_valve_as_controller_and_hold_the_json_position_metrics(
        motion_runs: list[runner.RunResult]) -> None:
    summaries = [_summary(r) for r in motion_runs]
    rows = [(r.scenario, 'arc', s) for r, s in zip(motion_runs, summaries, strict=True)]
    pressure = cells(comparison_table(rows))
    assert [row[1] for row in pressure[:2]] == ['ARC + motion_arc', 'ARC + motion_pid']
    position, moves = (cells(t) for t in motion_tables(rows, ['ARC + motion_arc', 'ARC + motion_pid']).split('\n\n'))
    for row, s in zip(position, summaries, strict=True):
        p = s['position']
        assert row[1] == f"ARC + {s['motion_controller']}"
        assert float(row[5]) == pytest.approx(1e3 * p['true']['max_abs_error_m'], abs=5e-4)
        assert float(row[6]) == pytest.approx(1e3 * p['true']['mean_abs_error_m'], abs=5e-5)
        assert float(row[2]) == pytest.approx(1e3 * p['measured']['max_abs_error_m'], abs=5e-4)
    assert len(moves) == sum(len(s['position']['moves']) for s in summaries) == 8
    for row, mv in zip(moves, [mv for s in summaries for mv in s['position']['moves']], strict=True):
        assert float(row[3]) == pytest.approx(mv['target_m'], abs=5e-4)
        assert float(row[4]) == pytest.approx(1e6 * mv['overshoot_m'], abs=0.05)
        assert float(row[6]) == pytest.approx(1e6 * mv['final_error_m'], abs=0.05)


def test_an_open_loop_run_keeps_chamber_bs_table_alone() -> None:
    sc = dataclasses.replace(scenario.load(ROOT / 'config' / 'scenarios' / 'step_moving.yaml'), duration_s=1.0)
    s = _summary(runner.run(sc, 'arc'))
    assert s['position'] is not None  # back_and_forth has a position reference, fed forward
    rows = [(sc, 'arc', s)]
    assert cells(comparison_table(rows))[0][1] == 'ARC'
    assert motion_tables(rows, ['ARC']) == ''


def made(mode: str) -> Provenance:
    return Provenance(mode, True, None, None)


def test_labels_carry_the_mode_where_the_bags_differ_in_it_and_the_bag_where_still_alike() -> None:
    closed: dict[str, Any] = {'motion_controller': 'motion_arc', 'position': {}}
    open_loop: dict[str, Any] = {'motion_controller': 'open_loop', 'position': None}
    assert run_labels(['arc', 'arc'], [closed, open_loop], [made('lockstep')] * 2, ['a', 'b']) == [
        'ARC + motion_arc', 'ARC']
    assert run_labels(['arc', 'arc'], [closed, closed], [made('lockstep'), made('realtime')], ['a', 'b']) == [
        'ARC + motion_arc (lockstep)', 'ARC + motion_arc (realtime)']
    assert run_labels(['arc', 'arc'], [closed, closed], [made('lockstep')] * 2, ['bags/a', 'bags/b']) == [
        'ARC + motion_arc [a]', 'ARC + motion_arc [b]']


def test_the_carriage_figure_of_closed_loop_runs_says_so_and_draws_each_run_its_colour(
        motion_runs: list[runner.RunResult]) -> None:
    name = motion_runs[0].scenario.name
    runs = [figures.Series(f'ARC + {r.motion_controller} ({mode})', name, 'arc', r.data,
                           motion_controller=r.motion_controller)
            for mode in ('lockstep', 'realtime') for r in motion_runs]
    fig = figures.carriage_figure(name, runs)
    ax_x = fig.axes[0]
    assert ax_x.get_title() == f'{name}: motion of the carriage, valve A in closed loop (motion_arc, motion_pid)'
    drawn = [line for line in ax_x.lines if line.get_label() != 'desired']
    assert [line.get_label() for line in drawn] == [r.label for r in runs]
    assert len({mcolors.to_hex(line.get_color()) for line in drawn}) == 4
    tracking = figures.motion_figure(name, runs)
    assert len({mcolors.to_hex(line.get_color()) for line in tracking.axes[0].lines[1:]}) == 4
    open_loop = [dataclasses.replace(r, motion_controller='open_loop', label=k.upper(), controller=k)
                 for r, k in zip(runs[:2], ('arc', 'pid'), strict=True)]
    fig = figures.carriage_figure(name, open_loop)
    assert fig.axes[0].get_title() == f'{name}: open-loop motion of the carriage (seed Fig. 4)'
    assert [mcolors.to_hex(line.get_color()) for line in fig.axes[0].lines[1:]] == [
        mcolors.to_hex('tab:blue'), mcolors.to_hex('tab:red')]  # the seed's colours, ARC and PID
