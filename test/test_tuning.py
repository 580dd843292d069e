"""The one tuning procedure: seeded, starts from the code defaults, stays in its box, same for both."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from graph_support import SHORT

from plant_sim.param_spec import ParameterError
from pneumatic_arc.control.arc import ArcParams
from pneumatic_arc.control.pid import PidParams
from pneumatic_arc.estimation.kalman import KalmanParams
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario, tuning

ROOT = Path(__file__).resolve().parents[1]


def short(tmp_path: Path) -> scenario.Scenario:
    text = (ROOT / 'config' / 'scenarios' / 'step_moving.yaml').read_text()
    path = tmp_path / 'short.yaml'
    path.write_text(text.replace('duration: 10.0', 'duration: 1.5').replace('start_s: 4.0', 'start_s: 1.2')
                    .replace('end_s: 7.0', 'end_s: 1.4'))
    return scenario.load(path)


@pytest.mark.parametrize('kind', ['arc', 'pid'])
def test_search_is_seeded_starts_at_the_defaults_and_stays_in_its_box(kind: str, tmp_path: Path) -> None:
    sc = short(tmp_path)
    cfg = config_file.load(config_file.session_file(kind))
    first = tuning.tune(kind, [sc], cfg, budget=4, seed=5)
    again = tuning.tune(kind, [sc], cfg, budget=4, seed=5)
    assert first == again  # one answer for a budget and a seed
    defaults = {**dataclasses.asdict(ArcParams() if kind == 'arc' else PidParams()),
                **dataclasses.asdict(KalmanParams())}
    box = tuning.search_space(kind, cfg)
    for name, value in first[0].values.items():  # evaluation 1: the code's defaults (clipped to the box)
        lo, hi = box[name]
        assert value == pytest.approx(min(max(float(defaults[name]), lo), hi), rel=1e-5)
    for trial in first:
        assert set(trial.values) == set(box)
        assert all(box[n][0] * (1 - 1e-6) <= v <= box[n][1] * (1 + 1e-6) for n, v in trial.values.items())
        assert trial.cost > 0.0 and not math.isnan(trial.cost)
    # both controllers search the Kalman noise the same way, and where their file inverts the
    # spool's play, how far a reversal must go before the inverse turns, its part that follows the
    # noise, and the low-pass it decides on (all absent without a play)
    # (chamber B's filter for valve B's controllers; the carriage's for both of valve A's, chamber A's for the one
    # that reads chamber A's estimate)
    valve_b = [n for n in tuning.KALMAN_KEYS if n not in KalmanParams.VALVE_A_FIELDS]
    assert valve_b and all(n in tuning.SEARCH_SPACE[k] for n in valve_b for k in ('arc', 'pid'))
    assert all('jerk_noise_m_per_s3' in tuning.SEARCH_SPACE[k] for k in ('motion_arc', 'motion_pid'))
    assert 'chamber_a_process_noise_pa_per_s2' in tuning.SEARCH_SPACE['motion_arc']
    with_play = tuning.apply(cfg, kind, {'valve_hysteresis_v': 0.04})
    own = cfg.arc if kind == 'arc' else cfg.pid
    assert all((key in box) == (own.valve_hysteresis_v > 0) for key in tuning.PLAY_KEYS)
    assert set(tuning.search_space(kind, with_play)) == set(tuning.SEARCH_SPACE[kind])


def test_plant_variants_add_every_scenario_on_each_changed_plant(tmp_path: Path) -> None:
    sc = short(tmp_path)
    variants = [tuning.parse_variant('valve_area_scale=0.75'),
                tuning.parse_variant('valve_area_scale=1.25, supply_pressure_pa=4e5')]
    assert variants[1] == {'valve_area_scale': 1.25, 'supply_pressure_pa': 4e5}
    out = tuning.with_variants([sc], variants)
    assert [s.plant.valve_area_scale for s in out] == [1.0, 0.75, 1.25]
    assert out[2].plant.supply_pressure_pa == 4e5 and out[0].plant == sc.plant
    for bad, needle in (('valve_area_scale', 'KEY=VALUE'), ('', 'changes nothing'),
                        ('warp_factor=9', 'warp_factor'), ('valve_area_scale=-1', 'valve_area_scale')):
        with pytest.raises(ParameterError, match=needle):
            tuning.with_variants([sc], [tuning.parse_variant(bad)])


def test_tune_refuses_a_bad_variant_without_a_traceback(tmp_path: Path) -> None:
    sc = short(tmp_path)
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'tune', str(sc.path), '--controller', 'pid',
                           '--budget', '2', '--dry-run', '--plant-variant', 'bore_m=lots'],
                          cwd=ROOT, capture_output=True, text=True, check=False)
    assert done.returncode == 2 and 'bore_m' in done.stderr and 'Traceback' not in done.stderr


def test_a_weighed_scenario_counts_its_weight_in_the_cost_and_bad_weights_are_refused(tmp_path: Path) -> None:
    """``tune --weight FILE=W``: the cost is the weighted mean of the runs' own costs, each run scored
    on its own by the runner; the weight goes to the file's run on its own plant, not to its variants."""
    from pneumatic_arc.experiment import runner

    sc = short(tmp_path)
    runs = tuning.with_variants([sc], [tuning.parse_variant('valve_area_scale=0.75')])
    cfg = config_file.load(config_file.session_file('pid'))
    own = [tuning.cost_of(runner.run(r, 'pid', seed=r.seed + tuning.TUNING_SEED_OFFSET, config=cfg)) for r in runs]
    assert own[0] != own[1]
    weights = tuning.weights_of(runs, {0: 3.0})
    assert weights == [3.0, 1.0]
    assert tuning.evaluate(('pid', runs, cfg, {}, weights)) == pytest.approx((3.0 * own[0] + own[1]) / 4.0, rel=1e-12)
    assert tuning.evaluate(('pid', runs, cfg, {}, [1.0, 1.0])) == pytest.approx((own[0] + own[1]) / 2.0, rel=1e-12)
    with pytest.raises(ParameterError, match='positive'):
        tuning.weights_of(runs, {0: -1.0})
    for bad, needle in ((f'{sc.path}=lots', 'not a number'), ('elsewhere.yaml=2', 'one of the scenario files'),
                        (f'{sc.path}=0', 'positive'), ('2', 'FILE=W')):
        done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'tune', str(sc.path), '--controller', 'pid',
                               '--budget', '1', '--dry-run', '--weight', bad],
                              cwd=ROOT, capture_output=True, text=True, check=False)
        assert done.returncode == 2 and needle in done.stderr and 'Traceback' not in done.stderr, (bad, done.stderr)
        assert len(done.stderr.strip().splitlines()) == 1


def test_a_goal_scores_the_figure_it_names_on_the_seed_it_names(tmp_path: Path) -> None:
    """``tuning.Goal``: the true mean or peak [kPa] of the run at the scenario's own seed (here read
    straight off the run's table), or for 'aims' the largest of mean, peak and TV over their limits,
    the largest over the runs; J on the tuning seeds by default; a search with a goal reports
    as its lowest the figure its best values give, and keeps a study of its own in a journal."""
    import numpy as np

    from pneumatic_arc.experiment import optuna_search, runner

    sc = short(tmp_path)
    cfg = config_file.load(config_file.session_file('arc'))
    data = runner.run(sc, 'arc', config=cfg).data
    window = data['time_s'] >= sc.metrics_start_s
    error = np.abs(data['p_b_true_pa'] - data['p_b_desired_pa'])[window]
    work: tuning.Work = ('arc', [sc], cfg, {}, [1.0])
    own = tuning.Goal('true_mean', seed_offset=0)
    assert tuning.evaluate(work, own) == pytest.approx(error.mean() / 1000.0, rel=1e-12)
    assert tuning.evaluate(work, tuning.Goal('true_peak', seed_offset=0)) == pytest.approx(error.max() / 1000.0,
                                                                                        rel=1e-12)
    u, t = data['u_b_v'][window], data['time_s'][window]
    tv = np.abs(np.diff(u)).sum() / (t[-1] - t[0])
    mean, peak = error.mean() / 1000.0, error.max() / 1000.0
    # 'aims': the largest figure / limit of a run, the largest over the runs
    cases = (((2 * mean, 2 * peak, 2 * tv), 0.5), ((mean, peak / 4, tv), 4.0), ((mean, peak, tv / 3), 3.0))
    for lims, expected in cases:
        aims = tuning.Goal('aims', seed_offset=0, limits=(lims, (10 * mean, 10 * peak, 10 * tv)))
        assert tuning.evaluate(('arc', [sc, sc], cfg, {}, [1.0, 1.0]), aims) == pytest.approx(expected, rel=1e-9)
    with pytest.raises(ValueError, match='one limit triple a run'):
        tuning.evaluate(work, tuning.Goal('aims', seed_offset=0, limits=()))
    tuned = runner.run(sc, 'arc', seed=sc.seed + tuning.TUNING_SEED_OFFSET, config=cfg)
    assert tuning.evaluate(work) == tuning.cost_of(tuned) != tuning.evaluate(work, tuning.Goal('cost', seed_offset=0))
    trials = optuna_search.tune('arc', [sc], cfg, budget=4, seed=1, batch=2, goal=own,
                                start=tuning.config_in_box('arc', cfg))
    best = min(trials, key=lambda tr: tr.cost)
    assert trials[0].cost == pytest.approx(error.mean() / 1000.0, rel=1e-12)
    assert best.cost == tuning.evaluate(('arc', [sc], cfg, best.values, [1.0]), own)
    assert optuna_search.study_name('arc', 'cmaes', 1, 2, [sc]) == optuna_search.study_name(
        'arc', 'cmaes', 1, 2, [sc], goal=tuning.COST) != optuna_search.study_name('arc', 'cmaes', 1, 2, [sc], goal=own)


@pytest.mark.parametrize('sampler', ['cmaes', 'tpe'])
def test_optuna_search_is_seeded_starts_at_the_defaults_and_does_not_depend_on_jobs(sampler: str,
                                                                                   tmp_path: Path) -> None:
    from pneumatic_arc.experiment import optuna_search

    sc = short(tmp_path)
    cfg = config_file.load(config_file.session_file('pid'))
    one = optuna_search.tune('pid', [sc], cfg, budget=6, sampler=sampler, seed=3, batch=3, jobs=1)
    two = optuna_search.tune('pid', [sc], cfg, budget=6, sampler=sampler, seed=3, batch=3, jobs=2)
    assert one == two  # ask and tell in fixed batches: where the trials ran does not matter
    assert len(one) == 6
    assert one[0].values == pytest.approx(tuning.defaults_in_box('pid', cfg), rel=1e-5)  # trial 0
    box = tuning.search_space('pid', cfg)
    assert all(box[n][0] * (1 - 1e-6) <= v <= box[n][1] * (1 + 1e-6) for t in one for n, v in t.values.items())
    other = optuna_search.tune('pid', [sc], cfg, budget=6, sampler=sampler, seed=4, batch=3, jobs=1)
    assert [t.values for t in other[1:]] != [t.values for t in one[1:]]  # the seed matters
    start = tuning.config_in_box('pid', cfg)  # --from-config: the shipped gains are trial 0
    assert start != tuning.defaults_in_box('pid', cfg)
    going_on = optuna_search.tune('pid', [sc], cfg, budget=4, sampler=sampler, seed=3, batch=2, start=start)
    assert going_on[0].values == pytest.approx(start, rel=1e-5)


def test_optuna_study_resumes_from_its_journal_and_a_failed_candidate_is_a_failed_trial(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from pneumatic_arc.experiment import optuna_search

    sc = short(tmp_path)
    cfg = config_file.load(config_file.session_file('pid'))
    journal = tmp_path / 'study.journal'
    first = optuna_search.tune('pid', [sc], cfg, budget=3, sampler='tpe', seed=1, batch=3, storage=journal)
    found: list[int] = []
    calls: list[dict[str, float]] = []

    def fails_every_other(args: tuple[Any, ...], goal: tuning.Goal = tuning.COST) -> float:
        assert goal == tuning.COST
        calls.append(args[3])
        return math.inf if len(calls) % 2 else 1.0

    monkeypatch.setattr(optuna_search, 'evaluate', fails_every_other)
    resumed = optuna_search.tune('pid', [sc], cfg, budget=7, sampler='tpe', seed=1, batch=2, storage=journal,
                                 resumed=found.append)
    # a different batch is a different command: a study of its own, nothing to resume
    assert found == [] and len(resumed) == 7
    calls.clear()
    again = optuna_search.tune('pid', [sc], cfg, budget=5, sampler='tpe', seed=1, batch=3, storage=journal,
                               resumed=found.append)
    assert found == [3]  # the same command found its three trials and ran two more
    assert again[:3] == first and len(calls) == 2
    assert [math.isinf(t.cost) for t in again[3:]] == [True, False]  # the failed one is kept, as failed


def test_tune_with_optuna_resumes_from_the_command_line_and_refuses_storage_without_it(tmp_path: Path) -> None:
    sc = short(tmp_path)
    base = [sys.executable, '-m', 'pneumatic_arc.cli', 'tune', str(sc.path), '--controller', 'pid', '--dry-run',
            '--batch', '2', '--jobs', '1']
    journal = str(tmp_path / 'study.journal')
    refused = subprocess.run([*base, '--budget', '2', '--sampler', 'legacy', '--storage', journal], cwd=ROOT,
                             capture_output=True, text=True)
    assert refused.returncode == 2 and 'needs --sampler cmaes or tpe' in refused.stderr
    refused = subprocess.run([*base, '--budget', '2', '--sampler', 'legacy', '--from-config'], cwd=ROOT,
                             capture_output=True, text=True)
    assert refused.returncode == 2 and '--from-config starts an Optuna study' in refused.stderr
    first = subprocess.run([*base, '--budget', '2', '--sampler', 'tpe', '--storage', journal], cwd=ROOT,
                           capture_output=True, text=True, check=True)
    again = subprocess.run([*base, '--budget', '4', '--sampler', 'tpe', '--storage', journal], cwd=ROOT,
                           capture_output=True, text=True, check=True)
    # not a terminal: plain lines, one a trial
    assert [line[:7] for line in first.stdout.splitlines()[:2]] == ['[  1/2]', '[  2/2]']
    assert 'resuming the study in' in again.stdout and '2 trials found' in again.stdout
    assert '[  3/4]' in again.stdout and '[  1/4]' not in again.stdout


@pytest.mark.parametrize('kind', ['arc', 'pid'])
def test_the_shipped_family_is_what_the_shipped_headers_ran(kind: str) -> None:
    """``make tuning-procedure`` runs :func:`tuning.shipped_family`: the scenario files, plant variants
    and weights of the command in each shipped file's header, read back from the header."""
    import shlex

    header = next(line for line in (ROOT / 'config' / f'{kind}.yaml').read_text().splitlines()
                  if line.startswith(f'# tuned {kind}: pneumatic-arc tune '))
    words = shlex.split(header.split(': ', 1)[1].rsplit('  (cost', 1)[0])[2:]
    files = words[:words.index('--controller')]
    assert files == [f'config/scenarios/{name}.yaml' for name in tuning.SHIPPED_FAMILY]
    variants = [words[i + 1] for i, w in enumerate(words) if w == '--plant-variant']
    assert variants == list(tuning.SHIPPED_VARIANTS)
    weights = dict(words[i + 1].rsplit('=', 1) for i, w in enumerate(words) if w == '--weight')
    assert {Path(f).stem: float(w) for f, w in weights.items()} == tuning.SHIPPED_WEIGHTS
    scenarios, runs_weights = tuning.shipped_family(ROOT / 'config' / 'scenarios')
    assert len(scenarios) == len(runs_weights) == 15
    assert runs_weights[:2] == [6.5, 6.5] and set(runs_weights[2:]) == {1.0}
    assert sum(runs_weights[:2]) == sum(runs_weights[2:])  # the two weigh as much as the other 13 together
    assert tuning.shipped_family(ROOT / 'config' / 'scenarios', weighted=False)[1] == [1.0] * 15


def test_compass_search_grids_the_play_threshold_pair_first_and_polls_from_its_best(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the file inverts a play, the trials after the start are the grid over the reversal and
    its noise ratio (only those two moved, every combination at most half a decade apart along each,
    both ends of the box in), and the polls start at the grid's best: on a cost whose minimum sits
    at a grid point, the search ends there, a fixed reversal's file notwithstanding."""
    import numpy as np

    from pneumatic_arc.experiment import compass_search

    cfg = tuning.apply(config_file.load(config_file.session_file('arc')), 'arc', {'valve_hysteresis_v': 0.04})
    box = tuning.search_space('arc', cfg)
    start = tuning.config_in_box('arc', cfg)
    names, lo, hi = tuning.log_box(box)
    grid = compass_search.pair_grid(names, lo, hi, np.log10([start[n] for n in names]))
    corner = tuning.values_at(names, grid[-1])  # kappa and r at the top of their box
    target = tuning.values_at(names, grid[len(grid) // 2])

    def cost(work: tuning.Work) -> float:
        return float(sum((np.log10(work[3][n] / target[n])) ** 2 for n in compass_search.PAIR))

    monkeypatch.setattr(tuning, 'evaluate', cost)
    trials = compass_search.tune('arc', [], cfg, budget=1 + len(grid) + 2 * len(box))
    pair = set(compass_search.PAIR)
    assert trials[0].values == pytest.approx(start, rel=1e-5)
    for trial in trials[1:1 + len(grid)]:
        moved = {n for n in box if not math.isclose(trial.values[n], start[n], rel_tol=1e-9)}
        assert moved <= pair and moved
    assert corner == pytest.approx({**start, **{n: box[n][1] for n in pair}}, rel=1e-5)
    for n in pair:
        values = sorted({round(math.log10(t.values[n]), 9) for t in trials[1:1 + len(grid)]})
        assert values[0] == pytest.approx(math.log10(box[n][0])) and max(np.diff(values)) <= 0.5 + 1e-5
    best = min(trials, key=lambda t: t.cost)
    assert best.cost == pytest.approx(0.0, abs=1e-12) and best.values == pytest.approx(target, rel=1e-9)


def test_compass_search_finds_a_known_minimum_from_the_file_and_stays_in_its_box(monkeypatch: pytest.MonkeyPatch,
                                                                               tmp_path: Path) -> None:
    """On a cost with a known minimum in log space (in place of the runs), the compass search starts at the
    file's gains, tries one parameter at a time, ends within its smallest step of the minimum along every
    parameter it can reach, stops at the budget, and gives one answer; the real cost runs from the CLI."""
    import numpy as np

    from pneumatic_arc.experiment import compass_search

    cfg = config_file.load(config_file.session_file('pid'))
    box = tuning.search_space('pid', cfg)
    start = tuning.config_in_box('pid', cfg)
    # the minimum 0.3 decades from the file's gains along every parameter (up, or down where up leaves the box),
    # so the test does not depend on where the shipped file sits in the box
    target = {n: start[n] * 10.0 ** (0.3 if start[n] * 10.0 ** 0.3 <= hi else -0.3) for n, (_, hi) in box.items()}
    scale = {n: 1.0 + i for i, n in enumerate(box)}  # a different curvature along each parameter

    def cost(work: tuning.Work) -> float:
        values = work[3]
        return float(sum(scale[n] * (np.log10(values[n] / target[n])) ** 2 for n in values))

    monkeypatch.setattr(tuning, 'evaluate', cost)  # every sampler scores through tuning.score
    trials = compass_search.tune('pid', [], cfg, budget=400)
    assert trials == compass_search.tune('pid', [], cfg, budget=400)
    assert trials[0].values == pytest.approx(tuning.config_in_box('pid', cfg), rel=1e-5)
    def apart(a: tuning.Trial, b: tuning.Trial) -> int:
        return sum(not math.isclose(a.values[n], b.values[n], rel_tol=1e-9) for n in box)

    for i, trial in enumerate(trials[1:], start=1):  # one parameter at a time, about a point it has been at
        assert any(apart(trial, earlier) == 1 for earlier in trials[:i])
    for trial in trials:
        assert all(box[n][0] * (1 - 1e-6) <= v <= box[n][1] * (1 + 1e-6) for n, v in trial.values.items())
    best = min(trials, key=lambda t: t.cost)
    for n in box:
        assert abs(math.log10(best.values[n] / target[n])) <= compass_search.STEPS_DECADES[-1] / 2 + 1e-6, n
    assert len(trials) < 400  # it ended by itself, after a sweep without a move at the smallest step
    assert len(compass_search.tune('pid', [], cfg, budget=9)) <= 9

    sc = short(tmp_path)
    base = [sys.executable, '-m', 'pneumatic_arc.cli', 'tune', str(sc.path), '--controller', 'pid', '--dry-run',
            '--jobs', '1', '--sampler', 'compass']
    refused = subprocess.run([*base, '--budget', '3'], cwd=ROOT, capture_output=True, text=True)
    assert refused.returncode == 2 and 'add --from-config' in refused.stderr and 'Traceback' not in refused.stderr
    # PID's file has no play to invert: 7 parameters, none on the box's edge, so 1 + 14 candidates a first poll
    edge = sum(math.isclose(start[n], b, rel_tol=1e-9) for n, bounds in box.items() for b in bounds)
    first = 1 + 2 * len(box) - edge
    ran = subprocess.run([*base, '--budget', str(first), '--from-config'], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert f'[{first:3d}/{first}]' in ran.stdout and 'best cost' in ran.stdout


def test_a_storage_or_a_parameter_file_that_cannot_be_one_is_one_sentence_before_any_trial(tmp_path: Path) -> None:
    """``tune --storage`` in a missing directory, a directory, a file that is not a journal, and ``tune`` /
    ``simulate --config`` of random bytes: tracebacks before; each one sentence and exit 2, no trial run."""
    sc = short(tmp_path)
    noise = tmp_path / 'noise.bin'
    noise.write_bytes(bytes(range(128, 256)) * 4)
    text = tmp_path / 'notes.txt'
    text.write_text('a note, not a journal\n')
    tune = ['tune', str(sc.path), '--controller', 'pid', '--budget', '1', '--dry-run']
    cases = [
        ([*tune, '--storage', str(tmp_path / 'missing' / 'study.log')],
         f'--storage {tmp_path / "missing" / "study.log"}: the directory {tmp_path / "missing"} does not exist.'),
        ([*tune, '--storage', str(tmp_path)], f'--storage {tmp_path} is a directory; give a file'),
        ([*tune, '--storage', str(noise)], f'--storage {noise} is not an Optuna journal'),
        ([*tune, '--storage', str(text)], f'--storage {text} is not an Optuna journal'),
        ([*tune, '--config', str(noise)], f'{noise}: not a parameter file (not UTF-8 text: byte 0 is 0x80).'),
        (['simulate', str(sc.path), '--controller', 'arc', '--config', str(noise)],
         f'{noise}: not a parameter file (not UTF-8 text'),
        (['simulate', str(sc.path), '--controller', 'arc', '--config', str(tmp_path)],
         f'{tmp_path} is a directory, not a parameter file.'),
    ]
    for args, says in cases:
        done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', *args], cwd=ROOT, capture_output=True,
                              text=True, timeout=120)
        said = done.stderr.strip().splitlines()
        assert done.returncode == 2 and len(said) == 1 and said[0].startswith(f'pneumatic-arc: error: {says}'), \
            (args, done.stderr)
        assert not done.stdout, (args, done.stdout)  # no trial reported, no metrics printed
    assert text.read_text() == 'a note, not a journal\n' and not (tmp_path / 'missing').exists()
    assert noise.read_bytes() == bytes(range(128, 256)) * 4  # Optuna appended nothing to a file not its own


def test_tune_searches_a_motion_controller_and_writes_only_its_file(tmp_path: Path) -> None:
    """``tune --controller motion_pid``: valve A's controller is searched with chamber B on the shipped ARC,
    its trial 0 is the code's defaults clipped into the box, and the file written holds its section with
    those values and the estimator's valve A fields, not chamber B's controller."""
    from pneumatic_arc.experiment import runner

    text = (ROOT / 'config' / 'scenarios' / 'motion_sine.yaml').read_text().replace('duration: 10.0', 'duration: 1.6')
    sc_path = tmp_path / 'motion_short.yaml'
    sc_path.write_text(text)
    target = tmp_path / 'motion_pid.yaml'
    target.write_text((ROOT / 'config' / 'motion_pid.yaml').read_text())
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'tune', str(sc_path), '--controller',
                           'motion_pid', '--budget', '1', '--jobs', '1', '--config', str(target)],
                          cwd=ROOT, capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    written = config_file.load_files([config_file.session_file('arc'), target])
    base = tuning.base_config('motion_pid', ROOT / 'config' / 'motion_pid.yaml')
    start = tuning.defaults_in_box('motion_pid', base)
    own = {k: v for k, v in start.items() if k not in tuning.KALMAN_KEYS}
    assert {k: getattr(written.motion_pid, k) for k in own} == pytest.approx(own, rel=1e-5)
    assert written.kalman.jerk_noise_m_per_s3 == pytest.approx(start['jerk_noise_m_per_s3'], rel=1e-5)
    assert 'arc_node:' not in target.read_text() and 'motion_pid_node:' in target.read_text()
    sc = scenario.load(sc_path)
    expected = tuning.cost_of(runner.run(sc, 'arc', seed=sc.seed + tuning.TUNING_SEED_OFFSET,
                                         config=tuning.apply(base, 'motion_pid', start), motion='motion_pid'))
    assert f'best cost {expected:.4f}' in done.stdout


def test_a_search_from_a_files_gains_keeps_the_files_stages_in_its_header(tmp_path: Path) -> None:
    """The header holds the whole procedure: a search from the file's gains (``--from-config``) adds its
    command after the stages of the file it read; a search from the code defaults names only itself."""
    sc_path = tmp_path / 'short.yaml'
    sc_path.write_text(SHORT)
    target = tmp_path / 'pid.yaml'
    target.write_text((ROOT / 'config' / 'pid.yaml').read_text())
    shipped = [line for line in target.read_text().splitlines() if line.startswith('# tuned pid')]

    def tune(*extra: str) -> list[str]:
        done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'tune', str(sc_path), '--controller', 'pid',
                               '--budget', '1', '--jobs', '1', '--config', str(target), *extra],
                              cwd=ROOT, capture_output=True, text=True, check=False)
        assert done.returncode == 0, done.stderr
        return [line for line in target.read_text().splitlines() if line.startswith('# tuned pid')]

    after_compass = tune('--sampler', 'compass', '--from-config')
    assert shipped and after_compass[:-1] == shipped
    assert after_compass[-1].startswith('# tuned pid, then: pneumatic-arc tune ')
    assert '--sampler compass' in after_compass[-1]
    fresh = tune('--sampler', 'cmaes')
    assert len(fresh) == 1 and fresh[0].startswith('# tuned pid: pneumatic-arc tune ')
