"""The polytropic factors a_in and a_out of Eq. (1), fitted to chamber tests at fixed volume.

With the volume fixed, Eq. (1) integrates to p_b(t) - p_b(0) = a R T_s / V_b (m(t) - m(0)): the
pressure change is linear in the mass delivered, with slope a R T_s / V_b. Each test's a is the
least-squares slope (with an intercept, for the sensor's offset at the start); a path's factor is
the mean over its tests, which span the opening speeds the controller uses. Heat exchange with the
wall makes a fast fill nearly adiabatic (a -> k) and a slow one nearer isothermal (a -> 1), so
the spread across tests is reported beside the mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plant_sim.chamber_bench import ChamberTest
from plant_sim.param_spec import ParameterError, with_overrides
from pneumatic_arc.bounds import MAX_YAML_BYTES, InputBoundError, load_yaml, read_text
from pneumatic_arc.control.flow_model import FlowModelParams
from pneumatic_arc.tables import TableError, read_columns_csv, write_columns_csv

IDENTIFIED_KEYS = ('alpha_in', 'alpha_out')
"""What a flow-model file may set; the rest of FlowModelParams keeps its defaults."""
TEST_COLUMNS = ('time_s', 'pressure_pa', 'delivered_mass_kg')
"""A chamber test as a table: time since the valve step, measured pressure (absolute), totaliser."""


@dataclass(frozen=True)
class TestFit:
    """The fitted factor of one test and what the test covered."""

    voltage_v: float
    duration_s: float
    start_pa: float
    end_pa: float
    alpha: float


def isothermal_rise_pa(test: ChamberTest, gas_constant_j_per_kg_k: float | None = None) -> np.ndarray:
    """R T_s / V_b (m - m(0)) [Pa]: the pressure change the delivered mass makes at a = 1 (R from
    FlowModelParams unless given)."""
    r = FlowModelParams().gas_constant_j_per_kg_k if gas_constant_j_per_kg_k is None else gas_constant_j_per_kg_k
    return r * test.supply_temperature_k / test.volume_m3 * test.delivered_mass_kg


def fit_test(test: ChamberTest, gas_constant_j_per_kg_k: float | None = None) -> TestFit:
    """a of one test: least squares of p - p(0) on R T_s / V_b (m - m(0)) with an intercept."""
    x = isothermal_rise_pa(test, gas_constant_j_per_kg_k)
    y = test.pressure_pa - test.pressure_pa[0]
    if len(x) < 10 or not np.ptp(x) > 0.0:
        msg = f'chamber test at {test.voltage_v:g} V has too few samples or no flow; open the valve further.'
        raise ValueError(msg)
    slope, _ = np.polyfit(x, y, 1)
    return TestFit(test.voltage_v, float(test.time_s[-1]), float(test.pressure_pa[0]), float(test.pressure_pa[-1]),
                   float(slope))


def identify(charging: list[ChamberTest], discharging: list[ChamberTest]) -> tuple[FlowModelParams, list[TestFit]]:
    """FlowModelParams with a_in, a_out the mean factor of each path's tests, and every test's fit."""
    fits_in = [fit_test(t) for t in charging]
    fits_out = [fit_test(t) for t in discharging]
    model = FlowModelParams(alpha_in=float(np.mean([f.alpha for f in fits_in])),
                            alpha_out=float(np.mean([f.alpha for f in fits_out])))
    return model, fits_in + fits_out


def read_test_csv(path: Path, *, volume_m3: float, supply_temperature_k: float) -> ChamberTest:
    """A chamber test measured on a rig (TEST_COLUMNS, one row per sample; valve voltage unknown)."""
    data = read_columns_csv(path, TEST_COLUMNS, row_hint='a time, an absolute pressure > 0 and a mass',
                            row_ok=lambda row: row[1] > 0.0)
    if len(data) < 10 or np.any(np.diff(data[:, 0]) <= 0):
        msg = f'{path}: needs at least 10 rows with time_s rising strictly.'
        raise TableError(msg)
    return ChamberTest(math.nan, data[:, 0].copy(), data[:, 1].copy(), data[:, 2].copy(), volume_m3,
                       supply_temperature_k)


def write_test_csv(path: Path, test: ChamberTest) -> None:
    """A chamber test in the format :func:`read_test_csv` reads."""
    write_columns_csv(path, dict(zip(TEST_COLUMNS, (test.time_s, test.pressure_pa, test.delivered_mass_kg),
                                     strict=True)))


def save(path: Path, model: FlowModelParams, header: str) -> None:
    """Write the identified factors as YAML under a comment header saying where they came from."""
    lines = [f'# {line}' for line in header.splitlines()]
    lines += [f'{key}: {getattr(model, key):.4f}' for key in IDENTIFIED_KEYS]
    path.write_text('\n'.join(lines) + '\n')


def load(path: Path) -> FlowModelParams:
    """FlowModelParams with the factors of a file written by :func:`save`; raises ParameterError."""
    try:
        text = read_text(path, MAX_YAML_BYTES, 'a flow model')
    except FileNotFoundError:
        msg = f'flow model {path} does not exist; create it with `pneumatic-arc identify-thermal`.'
        raise ParameterError(msg) from None
    except InputBoundError as exc:
        raise ParameterError(f'flow model {exc}') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f'flow model {path}: cannot read it ({exc}).') from None
    return parse(text, str(path))


def parse(text: str, source: str) -> FlowModelParams:
    """FlowModelParams from the text of a flow-model file (``source`` names it in errors)."""
    try:
        data = load_yaml(text, f'flow model {source}')
    except InputBoundError as exc:
        raise ParameterError(str(exc)) from None
    except Exception as exc:  # ruamel raises many types for bad YAML
        msg = f'flow model {source} is not valid YAML: {exc}'
        raise ParameterError(msg) from None
    if not isinstance(data, dict):
        msg = f'flow model {source}: expected the keys {", ".join(IDENTIFIED_KEYS)}.'
        raise ParameterError(msg)
    unknown = sorted(set(data) - set(IDENTIFIED_KEYS))
    if unknown:
        msg = (f'flow model {source}: unknown key(s) {", ".join(map(str, unknown))}; '
               f'allowed: {", ".join(IDENTIFIED_KEYS)}.')
        raise ParameterError(msg)
    return with_overrides(FlowModelParams(), data, source)
