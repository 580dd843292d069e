"""The plant's ISO 6358 law and the controller's Eq. (2)-(4), against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant_sim import gas
from pneumatic_arc.control.flow_model import FlowModelParams, flow_coefficient, flow_parameter


def test_choked_constant_and_ct_match_their_closed_forms() -> None:
    k, r = 1.4, 287.0
    expected = math.sqrt(k / r * (2 / (k + 1)) ** ((k + 1) / (k - 1)))
    assert gas.choked_flow_constant(r, k) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(0.040418, abs=1e-6)
    assert FlowModelParams().c_t == pytest.approx(0.2588, abs=1e-4)


def test_flow_function_is_continuous_and_vanishes_at_equal_pressures() -> None:
    b, lam = 0.3, 0.999
    assert gas.flow_function(b, b, lam) == 1.0
    assert gas.flow_function(b + 1e-9, b, lam) == pytest.approx(1.0, abs=1e-6)
    assert gas.flow_function(lam + 1e-12, b, lam) == pytest.approx(gas.flow_function(lam, b, lam), rel=1e-6)
    assert gas.flow_function(1.0, b, lam) == 0.0


def test_model_flow_parameter_is_continuous_at_b_and_lambda() -> None:
    """The corrected Eq. (3): with /(1-b) the subsonic branch meets the linear tail at lambda."""
    m = FlowModelParams()
    choked = flow_parameter(0.1, m)
    assert flow_parameter(m.critical_ratio + 1e-9, m) == pytest.approx(choked, rel=1e-6)
    lam = m.laminar_ratio
    assert flow_parameter(lam - 1e-12, m) == pytest.approx(flow_parameter(lam + 1e-12, m), rel=1e-6)
    ratios = np.linspace(0.0, 1.0, 2001)
    values = np.array([flow_parameter(pr, m) for pr in ratios])
    assert np.all(np.diff(values) <= 1e-15)  # never rises with the pressure ratio


def test_plant_law_equals_model_law_when_constants_agree() -> None:
    """Same b, lambda and a constant discharge coefficient: the two laws are the same function."""
    m = FlowModelParams()
    c_ch = gas.choked_flow_constant(287.0, 1.4)
    for pr in (0.1, 0.3, 0.5, 0.8, 0.9995):
        plant = gas.orifice_mass_flow(1e-5, 5e5, 293.15, pr * 5e5, 293.15, 0.3, 0.999, 1.0, 0.0, c_ch)
        model = 1e-5 * flow_coefficient(pr, (1.0, 0.0, 0.0)) * flow_parameter(pr, m) * 5e5 / math.sqrt(293.15)
        assert plant == pytest.approx(model, rel=1e-9)


def test_orifice_flow_is_signed_by_the_pressure_difference() -> None:
    c_ch = gas.choked_flow_constant(287.0, 1.4)
    args = (0.3, 0.999, 1.0, -0.15, c_ch)
    forward = gas.orifice_mass_flow(1e-5, 4e5, 293.15, 2e5, 293.15, *args)
    backward = gas.orifice_mass_flow(1e-5, 2e5, 293.15, 4e5, 293.15, *args)
    assert forward > 0 and backward == pytest.approx(-forward)
    assert gas.orifice_mass_flow(1e-5, 3e5, 293.15, 3e5, 293.15, *args) == 0.0
