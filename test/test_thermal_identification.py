"""Polytropic factors of Eq. (1) from chamber tests: closed-form limits, the shipped file, bad files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from plant_sim import PlantParams
from plant_sim.chamber_bench import run_test
from plant_sim.param_spec import ParameterError
from pneumatic_arc.control import thermal_identification as thermal
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.tables import TableError

ROOT = Path(__file__).resolve().parents[1]


def exact_rig(**changes: object) -> PlantParams:
    """No sensor noise, lag or quantisation, valve straight at the chamber: Eq. (1) holds exactly."""
    base = {'sensor_noise_enabled': False, 'sensor_lag_enabled': False, 'sensor_quantisation_enabled': False,
            'tube_enabled': False}
    return PlantParams(**{**base, **changes})  # type: ignore[arg-type]


def test_adiabatic_charging_gives_the_heat_capacity_ratio() -> None:
    """No heat exchange: gas entering at T_s gives dp/dt = k R T_s q / V exactly, so a = k."""
    test = run_test(exact_rig(heat_transfer_enabled=False), 6.0, 2e5, 4e5, seed=0, meter_noise_relative=0.0)
    assert thermal.fit_test(test).alpha == pytest.approx(1.4, abs=2e-3)


@pytest.mark.parametrize(('voltage_v', 'start_pa', 'stop_pa'), [(6.0, 2e5, 4e5), (4.0, 4e5, 2e5)])
def test_strong_wall_heat_exchange_gives_the_isothermal_factor(voltage_v: float, start_pa: float,
                                                               stop_pa: float) -> None:
    """A film coefficient so large the gas stays at the wall temperature: a = 1 both ways."""
    rig = exact_rig(wall_heat_transfer_w_per_m2_k=1e4)
    fit = thermal.fit_test(run_test(rig, voltage_v, start_pa, stop_pa, seed=0, meter_noise_relative=0.0))
    assert fit.alpha == pytest.approx(1.0, abs=0.01)


def test_the_default_rig_lies_between_isothermal_and_adiabatic_and_discharges_nearer_isothermal() -> None:
    charging = [run_test(PlantParams(), u, 2e5, 4e5, seed=i) for i, u in enumerate((5.5, 6.5))]
    discharging = [run_test(PlantParams(), u, 4e5, 2e5, seed=10 + i) for i, u in enumerate((4.5, 3.5))]
    model, fits = thermal.identify(charging, discharging)
    assert all(1.0 < f.alpha < 1.4 for f in fits)
    assert model.alpha_out < model.alpha_in
    assert fits[0].alpha < fits[1].alpha  # the slower fill exchanges more heat


def test_shipped_flow_model_is_what_the_command_writes(tmp_path: Path) -> None:
    shipped = config_file.flow_model()
    header = config_file.DEFAULT_FLOW_MODEL.read_text().splitlines()[1]
    command = header.split('Produced by: pneumatic-arc ')[1].split()
    if '--plot' in command:  # the figure is not part of the result
        del command[command.index('--plot'):command.index('--plot') + 2]
    out = tmp_path / 'flow_model.yaml'
    done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', *command, '--out', str(out)],
                          capture_output=True, text=True, cwd=ROOT, check=False)
    assert done.returncode == 0, done.stderr
    again = thermal.load(out)
    assert (again.alpha_in, again.alpha_out) == (shipped.alpha_in, shipped.alpha_out)


def test_bad_flow_model_files_are_refused_with_the_key(tmp_path: Path) -> None:
    bad = tmp_path / 'fm.yaml'
    for text, needle in (('alpha_in: 1.3\nalpha_up: 1.1\n', 'alpha_up'), ('alpha_in: 9.0\n', 'alpha_in'),
                         ('alpha_in: [1\n', 'not valid YAML'), ('- 1\n', 'expected the keys')):
        bad.write_text(text)
        with pytest.raises(ParameterError, match=needle):
            thermal.load(bad)
    with pytest.raises(ParameterError, match='identify-thermal'):
        thermal.load(tmp_path / 'missing.yaml')


def test_identify_thermal_refuses_bad_arguments_without_a_traceback() -> None:
    for extra in (['--low-pa', '5e5', '--high-pa', '3e5'], ['--charging-voltages', '4.0']):
        done = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'identify-thermal', '--out', '/dev/null',
                               *extra], capture_output=True, text=True, cwd=ROOT, check=False)
        assert done.returncode == 2
        assert 'Traceback' not in done.stderr and done.stderr.strip()


def test_rig_tests_from_csv_give_the_same_factors(tmp_path: Path) -> None:
    """A rig's tests as tables (the --from-csv format) fit like the tests themselves."""
    p = PlantParams()
    tests = [run_test(p, 6.0, 2e5, 4e5, seed=0), run_test(p, 4.0, 4e5, 2e5, seed=1)]
    volume = p.dead_volume_m3 + p.piston_area_m2 * p.stroke_m
    back = []
    for i, test in enumerate(tests):
        path = tmp_path / f'test_{i}.csv'
        thermal.write_test_csv(path, test)
        back.append(thermal.read_test_csv(path, volume_m3=volume, supply_temperature_k=p.ambient_temperature_k))
    for test, again in zip(tests, back, strict=True):
        assert thermal.fit_test(again).alpha == pytest.approx(thermal.fit_test(test).alpha, rel=1e-6)
    bad = tmp_path / 'bad.csv'
    for text, needle in (('time_s,pressure_pa,delivered_mass_kg\n0,-5,0\n', 'line 2'),
                         ('time,p,m\n', 'header'),
                         ('time_s,pressure_pa,delivered_mass_kg\n' + '0,2e5,0\n' * 12, 'rising strictly')):
        bad.write_text(text)
        with pytest.raises(TableError, match=needle):
            thermal.read_test_csv(bad, volume_m3=volume, supply_temperature_k=293.15)
