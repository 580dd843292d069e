"""NAME=VALUE on the command line: one reader (YAML 1.2) for --set, --bridge-param, --plant-variant and --weight."""

from __future__ import annotations

import pytest

from plant_sim.param_spec import ParameterError
from pneumatic_arc.assignments import read_assignment, read_value
from pneumatic_arc.cli.common import _parse_sets
from pneumatic_arc.cli.graph import bridge_params
from pneumatic_arc.experiment.tuning import parse_variant

NUMBERS = [('3e5', 300000.0), ('1e1', 10.0), ('+1e3', 1000.0), ('5e-06', 5e-06), ('300000.0', 300000.0),
           ('.5', 0.5), ('5', 5)]


@pytest.mark.parametrize(('text', 'number'), NUMBERS)
def test_a_number_reads_the_same_whichever_option_takes_it(text: str, number: float) -> None:
    """``--bridge-param max_pressure_b_pa=3e5`` was refused (PyYAML 1.1 reads 3e5 as a string) while
    ``--set k_p_per_s=1e1`` was taken: each option now reads its value with the scenario loader's YAML 1.2."""
    assert read_value(text) == number and type(read_value(text)) is type(number)
    assert _parse_sets([f'k_p_per_s={text}']) == {'k_p_per_s': number}
    assert parse_variant(f'supply_pressure_pa={text}') == {'supply_pressure_pa': number}
    if number >= 1.2e5:
        assert bridge_params([f'max_pressure_b_pa={text}']) == {'max_pressure_b_pa': repr(float(number))}


def test_words_and_mistakes() -> None:
    assert read_value('true') is True and read_value('yes') == 'yes' and read_value('nan') == 'nan'
    assert read_assignment('cq_initial=1.0 0.0 0.0', '--set') == ('cq_initial', '1.0 0.0 0.0')
    for pair, says in (('k_p_per_s', '--set takes NAME=VALUE'), ('=3', '--set takes NAME=VALUE'),
                       ('k_p_per_s=', '--set k_p_per_s= is empty'), ('k_p_per_s=[1', 'cannot be read')):
        with pytest.raises(ParameterError, match=says):
            read_assignment(pair, '--set')
    with pytest.raises(ParameterError, match='max_pressure_b_pa must be finite, not inf'):
        bridge_params(['max_pressure_b_pa=.inf'])
    with pytest.raises(ParameterError, match="max_pressure_b_pa must be a number in Pa abs, not 'nan'"):
        bridge_params(['max_pressure_b_pa=nan'])
    with pytest.raises(ParameterError, match="safe_voltage_v = 4 V is not the valves' closed centre"):
        bridge_params(['safe_voltage_v=4.0'])  # a rule over several fields, before any node starts
    assert bridge_params(['safe_voltage_v=4', 'safe_voltage_off_centre=true']) == {
        'safe_voltage_v': '4.0', 'safe_voltage_off_centre': 'true'}
