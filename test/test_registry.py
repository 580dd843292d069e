"""The registry of controllers: one entry per controller, and everything that chose by name asks it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pneumatic_arc.bag import reader, topics
from pneumatic_arc.control import registry
from pneumatic_arc.experiment import closed_loop, config, runner, scenario, session

ROOT = Path(__file__).resolve().parents[1]


def test_every_controller_names_what_the_table_the_bag_and_a_session_need() -> None:
    entry_points = (ROOT / 'setup.py').read_text()
    for spec in registry.REGISTRY.values():
        assert spec.valve in ('a', 'b')
        spec.params()  # its defaults validate
        assert f"'{spec.node} = pneumatic_arc.nodes." in entry_points, spec.node
        assert set(spec.columns) <= set(closed_loop.COLUMNS), spec.name
        assert spec.section in config.NODE_SECTIONS and config.NODE_SECTIONS[spec.section] is spec.params
        if spec.state_topic:
            assert topics.TOPICS[spec.state_topic] == f'pneumatic_arc_msgs/msg/{spec.state_type}'
            laid = {(f, c) for t, f, c in reader.FIELDS if t == spec.state_topic}
            assert laid == set(spec.state_columns), spec.name
    assert registry.names('b') == ('arc', 'pid')
    assert 'open_loop' in registry.names('a')


def test_a_name_that_is_not_the_valves_controller_is_one_sentence() -> None:
    with pytest.raises(registry.ControllerError, match=r"'open_loop' is not one of the valve B's controllers \(arc"):
        registry.spec('open_loop', 'b')
    with pytest.raises(registry.ControllerError, match=r"'pid' is not one of the valve A's controllers"):
        registry.spec('pid', 'a')
    sc = scenario.load(ROOT / 'config' / 'scenarios' / 'sine_moving.yaml')
    with pytest.raises(registry.ControllerError, match="'arc' is not one of the valve A's"):
        runner.run(dataclasses.replace(sc, duration_s=0.01), 'pid', motion='arc')


def test_a_session_starts_the_node_of_each_valves_controller(tmp_path: Path) -> None:
    params = config.session_file('pid')
    _, plan = session.session_plan('/s.yaml', 'pid', tmp_path / 'bag', params, 'lockstep', {}, motion='open_loop')
    nodes = [node for node, _ in plan]
    assert nodes == ['recorder_node', 'kalman_node', 'trajectory_node', 'open_loop_node', 'pid_node', 'plant_node']
    recorder = dict(plan)['recorder_node']
    assert '-p' in recorder and 'controller:=pid' in recorder and 'motion_controller:=open_loop' in recorder


def test_the_open_loop_run_table_is_the_compiled_step_of_the_registry() -> None:
    """Valve A's column is the open loop's own step on the period's inputs: vented before the motion, the
    flow law inside it (against the law called directly)."""
    from pneumatic_arc.control import open_loop
    from pneumatic_arc.control.area_map import AreaMap
    from pneumatic_arc.control.chamber_model import ChamberModel

    sc = dataclasses.replace(scenario.load(ROOT / 'config' / 'scenarios' / 'step_moving.yaml'), duration_s=4.2)
    d = runner.run(sc, 'arc').data
    k = 4100  # inside the motion (4 s .. 7 s)
    assert np.all(d['u_a_v'][:4000] == open_loop.VENT_V)
    law = open_loop.OpenLoopController(open_loop.OpenLoopParams(), ChamberModel.from_plant(sc.plant),
                                       AreaMap.load(config.DEFAULT_AREA_MAP), config.flow_model())
    from pneumatic_arc.experiment.motion import make_motion
    _, v_d, a_d, _, active = make_motion(sc).sample(k * sc.period_s)
    assert active
    expected = open_loop.flow_command_v(law.constants, law.area_map.grid, d['p_a_measured_pa'][k],
                                        d['p_b_measured_pa'][k], d['p_s_estimate_pa'][k], d['x_measured_m'][k],
                                        v_d, a_d)
    assert d['u_a_v'][k] == expected
