"""The one tuning procedure: seeded, starts from the code defaults, stays in its box, same for both."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import pytest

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
    box = tuning.SEARCH_SPACE[kind]
    for name, value in first[0].values.items():  # evaluation 1: the code's defaults (clipped to the box)
        lo, hi = box[name]
        assert value == pytest.approx(min(max(float(defaults[name]), lo), hi), rel=1e-5)
    for trial in first:
        assert set(trial.values) == set(box)
        assert all(box[n][0] * (1 - 1e-6) <= v <= box[n][1] * (1 + 1e-6) for n, v in trial.values.items())
        assert trial.cost > 0.0 and not math.isnan(trial.cost)
    # both controllers search the Kalman noise the same way
    assert all(n in tuning.SEARCH_SPACE['arc'] and n in tuning.SEARCH_SPACE['pid'] for n in tuning.KALMAN_KEYS)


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
