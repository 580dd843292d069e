"""The inverse of the spool's play, against the simulator's play operator, and its measurement."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path
from typing import Literal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plant_sim import valve
from plant_sim.flow_bench import play_test
from plant_sim.params import PlantParams
from pneumatic_arc.control import backlash, low_pass
from pneumatic_arc.control.area_map import measured_play_v
from pneumatic_arc.control.identification import play_width
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import runner, scenario

ROOT = Path(__file__).resolve().parents[1]


@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 0.5), st.sampled_from([0.0, 0.0, 0.01, 0.1]), st.sampled_from([1.0, 1.0, 0.5, 0.05]),
       st.sampled_from([0.0, 0.0, 1.0, 3.0]), st.lists(st.floats(0.0, 10.0), min_size=1, max_size=60))
def test_the_inverse_puts_the_simulated_spool_where_it_is_wanted(width: float, reversal: float, weight: float,
                                                                   kappa: float, wanted: list[float]) -> None:
    """Through the simulator's play operator the spool lands on the wanted voltage (a controller's
    0..10 V, away from the ends by half the play) exactly, or within ``reversal`` when small
    reversals are let through the play (within the reversal of the period, r + kappa s) and the side
    is decided on the voltage itself; the inverse's model of the spool is the simulator's spool
    whatever the side is decided on."""
    model = spool = decided = valve.CENTRE_V
    side, noise = 1.0, 0.0
    for u_d in wanted:
        command, side, decided, noise = backlash.inverse(model, side, decided, noise, u_d, width, reversal, weight,
                                                         kappa, 0.1)
        assert 0.0 <= command <= 10.0 and noise >= 0.0
        spool = valve.backlash(spool, command, width)
        model = backlash.spool_after(model, command, width)
        assert model == spool
        if weight == 1.0 and width / 2 <= u_d <= 10.0 - width / 2:
            assert abs(spool - u_d) <= reversal + kappa * noise + 1e-12


@pytest.mark.parametrize('weight', [1.0, 0.5, 0.2])
def test_a_low_passed_decision_ignores_an_alternating_voltage_below_its_closed_form_threshold(weight: float) -> None:
    """u_d = 5 + A (-1)^k (noise at its worst: a reversal every period). On the play's upper side the
    spool is held at 5 + A, and v, u_d low-passed with the weight a, settles to 5 +- B with
    B = a A / (2 - a); the side changes once v < y - r, so the command never jumps for
    r > A + B = 2 A / (2 - a) and jumps again and again below it (2 A for the decision on u_d itself)."""
    amplitude, width = 0.01, 0.04
    threshold = 2.0 * amplitude / (2.0 - weight)

    def side_changes(reversal: float) -> int:
        model = decided = valve.CENTRE_V
        side, changes, noise = 1.0, 0, 0.0
        for k in range(400):
            before = side
            command, side, decided, noise = backlash.inverse(model, side, decided, noise,
                                                             5.0 + amplitude * (-1.0) ** k, width, reversal, weight,
                                                             0.0, 0.01)
            model = backlash.spool_after(model, command, width)
            changes += side != before
        return changes

    assert side_changes(1.01 * threshold) == 0
    assert side_changes(0.99 * threshold) > 100


@pytest.mark.parametrize('weight', [1.0, 0.5])
def test_a_reversal_scaled_by_the_measured_noise_holds_above_its_closed_form_ratio(weight: float) -> None:
    """The same alternating u_d, the fixed reversal 0: v changes by 2B = 2 a A / (2 - a) every period,
    so s, its mean change, settles to 2B and the reversal to kappa 2B; the side holds once
    kappa 2B > A + B, kappa > 1/a, whatever A is (the reversal follows the noise), and turns again
    and again below it. Counted after s has settled (10 of its time constants)."""
    width, settle, periods = 0.04, 1000, 2000
    noise_weight = low_pass.weight(0.1, 1e-3)  # tau_s = 0.1 s: 100 periods

    def late_side_changes(kappa: float, amplitude: float) -> int:
        model = decided = valve.CENTRE_V
        side, changes, noise = 1.0, 0, 0.0
        for k in range(periods):
            before = side
            command, side, decided, noise = backlash.inverse(model, side, decided, noise,
                                                             5.0 + amplitude * (-1.0) ** k, width, 0.0, weight,
                                                             kappa, noise_weight)
            model = backlash.spool_after(model, command, width)
            changes += k >= settle and side != before
        assert noise == pytest.approx(2.0 * weight * amplitude / (2.0 - weight), rel=1e-3)
        return changes

    for amplitude in (0.003, 0.03):
        assert late_side_changes(1.02 / weight, amplitude) == 0
        assert late_side_changes(0.98 / weight, amplitude) > 100


def test_the_low_pass_weight_is_one_minus_exp_of_minus_the_period_over_tau() -> None:
    assert low_pass.weight(0.0, 1e-3) == 1.0
    assert low_pass.weight(1e-3 / np.log(2.0), 1e-3) == pytest.approx(0.5, rel=1e-12)


def test_no_play_sends_the_voltage_unchanged() -> None:
    for u_d in (0.0, 4.99, 5.0, 7.3, 10.0):
        assert backlash.inverse(5.0, 1.0, 5.0, 0.0, u_d, 0.0, 0.0, 0.5, 1.0, 0.1) == (u_d, 1.0, u_d, 0.0)
        assert backlash.spool_after(5.0, u_d, 0.0) == u_d


@pytest.mark.parametrize('controller', ['arc', 'pid'])
def test_with_the_inverse_a_valve_with_play_runs_as_one_without(controller: Literal['arc', 'pid']) -> None:
    """The closed loop on a plant with a 0.04 V play, the controller inverting exactly that play,
    follows the loop on the same plant without play and without the inverse (to rounding) until
    the carriage moves (valve A, open loop, has the play too and no inverse); the loop that
    ignores the play hunts about the closed centre and tracks worse. The gains are those tuned for
    the seed's Kalman filter (config/experiments/seed_filter/): a filter driven by the model
    predicts with the command applied, which the play leaves half its width from the spool, so with
    it the two loops differ by the model's error as well as by the inverse."""
    sc = scenario.load(ROOT / 'config/scenarios/step_moving.yaml')
    quiet = dataclasses.replace(sc.plant, pressure_noise_std_pa=0.0, valve_hysteresis_v=0.04)
    with_play = dataclasses.replace(sc, plant=quiet)
    without = dataclasses.replace(sc, plant=dataclasses.replace(quiet, valve_hysteresis_enabled=False))
    cfg = config_file.load(ROOT / 'config' / 'experiments' / 'seed_filter' / f'{controller}.yaml')
    assert not cfg.kalman.model_input

    def true_error(s: scenario.Scenario, play_v: float) -> np.ndarray:
        overrides: dict[str, object] = {'valve_hysteresis_v': play_v, 'valve_play_reversal_v': 0.0,
                                        'valve_play_reversal_noise_ratio': 0.0,
                                        'valve_play_decision_time_constant_s': 0.0}  # the exact inverse
        data = runner.run(s, controller, config=cfg, overrides=overrides).data
        still = data['time_s'] < float(sc.motion_spec['start_s'])
        return (data['p_b_true_pa'] - data['p_b_desired_pa'])[still]

    inverted, ideal, ignored = true_error(with_play, 0.04), true_error(without, 0.0), true_error(with_play, 0.0)
    assert np.max(np.abs(inverted - ideal)) < 1e-3  # Pa (0 here), against errors of up to ~1 kPa
    assert np.mean(np.abs(ignored)) > 2.0 * np.mean(np.abs(inverted))


@pytest.mark.parametrize('width', [0.0, 0.04, 0.2])
def test_the_play_test_measures_the_simulated_play(width: float) -> None:
    plant = PlantParams(valve_hysteresis_v=width, valve_hysteresis_enabled=width > 0)
    for seed in range(3):
        t = play_test(plant, np.round(np.arange(5.0, 10.0001, 0.02), 6), rng=np.random.default_rng(seed))
        assert play_width(t.voltage_v, t.flow_up_kg_s, t.flow_down_kg_s) == pytest.approx(width, abs=0.004)


def test_the_shipped_controllers_invert_the_play_the_valve_map_measured_or_none() -> None:
    """Each shipped file inverts the play identify-valve measured, or none (the tuning procedure
    chooses whether, docs/explanation/gains.md); never another width."""
    measured = measured_play_v(ROOT / 'config/valve_area_map.yaml')
    assert measured == pytest.approx(0.04, abs=0.004)  # the simulated valve's play
    for kind in ('arc', 'pid'):
        cfg = config_file.load(config_file.session_file(kind))
        width = (cfg.arc if kind == 'arc' else cfg.pid).valve_hysteresis_v
        assert width == 0.0 or width == pytest.approx(measured, abs=5e-5), kind


def test_identify_valve_reads_a_measured_play_test_and_refuses_a_bad_one(tmp_path: Path) -> None:
    cli = [sys.executable, '-m', 'pneumatic_arc.cli', 'identify-valve', '--points', '41']
    sim = subprocess.run([*cli, '--out', str(tmp_path / 'sim.yaml'), '--save-sweep', str(tmp_path / 's.csv'),
                          '--save-play', str(tmp_path / 'p.csv')], cwd=ROOT, capture_output=True, text=True, check=True)
    rig = subprocess.run([*cli, '--out', str(tmp_path / 'rig.yaml'), '--from-csv', str(tmp_path / 's.csv'),
                          '--play-csv', str(tmp_path / 'p.csv')], cwd=ROOT, capture_output=True, text=True, check=True)
    plays = [measured_play_v(tmp_path / f) for f in ('sim.yaml', 'rig.yaml')]
    assert plays[0] is not None and plays[1] is not None
    assert plays[0] == plays[1] == pytest.approx(0.04, abs=0.004)
    assert f'spool play {plays[0]:.4f} V' in sim.stdout and f'spool play {plays[1]:.4f} V' in rig.stdout
    no_play = subprocess.run([*cli, '--out', str(tmp_path / 'n.yaml'), '--from-csv', str(tmp_path / 's.csv')],
                             cwd=ROOT, capture_output=True, text=True, check=True)
    assert 'not measured' in no_play.stdout
    assert measured_play_v(tmp_path / 'n.yaml') is None
    (tmp_path / 'bad.csv').write_text('voltage_v,charging_flow_up_kg_s,charging_flow_down_kg_s\n5,0,0\n6,0,0\n7,0,0\n'
                                      '8,0,0\n9,0,0\n')
    for bad in ('bad.csv', 'missing.csv'):
        out = subprocess.run([*cli, '--out', str(tmp_path / 'x.yaml'), '--play-csv', str(tmp_path / bad)], cwd=ROOT,
                             capture_output=True, text=True)
        assert out.returncode == 2 and 'Traceback' not in out.stderr and bad in out.stderr, out.stderr
        assert not (tmp_path / 'x.yaml').exists()
