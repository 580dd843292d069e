"""A parameter given that no node of the process declares is refused at start-up (pneumatic_arc/undeclared.py).

The rule on names alone, then against rclpy itself: what ``-p``, ``-p node:name``, a parameter
file's ``/**`` and ``<node>:`` sections hand each node of a process, in a context of this test.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from pneumatic_arc.experiment import domains
from pneumatic_arc.undeclared import SWITCH, NodeNames, find, sentence


def _names(node: str, given: set[str], declared: set[str], ignores: bool = False) -> NodeNames:
    return NodeNames(node, frozenset(given), frozenset(declared), ignores)


def test_a_node_alone_must_declare_every_name_it_was_given() -> None:
    plant = _names('plant_node', {'max_pressure_b', 'mode'}, {'max_pressure_b_pa', 'mode', 'safe_voltage_v'})
    found = find([plant])
    assert [(u.name, u.nodes, u.nearest) for u in found] == [
        ('max_pressure_b', ('plant_node',), ('max_pressure_b_pa',))]
    said = sentence(found, 'plant_node', alone=True)
    assert said.startswith('plant_node: max_pressure_b (nearest: max_pressure_b_pa) is not a parameter of plant_node;')
    assert f'-p {SWITCH}:=true' in said and said.count('.') == 1 and said.endswith(').')


def test_a_name_given_to_every_node_needs_one_node_that_declares_it() -> None:
    given = {'k_p_per_s', 'bag_path', 'k_p_per_sec'}
    nodes = [_names('composed_session', given, {'controller'}), _names('arc_node', given, {'k_p_per_s'}),
             _names('recorder_node', given, {'bag_path'})]
    found = find(nodes)
    assert [(u.name, u.everywhere, u.nearest) for u in found] == [('k_p_per_sec', True, ('k_p_per_s',))]
    assert 'k_p_per_sec (nearest: k_p_per_s) is a parameter of no node of composed_session' in sentence(
        found, 'composed_session', alone=False)


def test_a_name_given_to_some_nodes_must_be_declared_by_each() -> None:
    # kalman_node's own section names k_p_per_s, which arc_node declares: still refused for kalman_node
    nodes = [_names('kalman_node', {'k_p_per_s'}, {'measurement_noise_pa'}), _names('arc_node', set(), {'k_p_per_s'})]
    found = find(nodes)
    assert [(u.name, u.nodes, u.everywhere) for u in found] == [('k_p_per_s', ('kalman_node',), False)]
    assert 'given to kalman_node, is not a parameter of it' in sentence(found, 'composed_session', alone=False)


def test_the_switch_turns_a_refusal_into_a_warning_for_the_nodes_that_set_it() -> None:
    found = find([_names('plant_node', {'typo'}, {'mode'}, ignores=True)])
    assert [u.ignored for u in found] == [True]
    mixed = find([_names('a', {'x'}, set(), ignores=True), _names('b', {'x', 'y'}, {'y'})])
    assert [(u.name, u.ignored) for u in mixed] == [('x', False)]  # b does not ignore it


@pytest.fixture
def context() -> Iterator[Any]:
    """A private rclpy context factory: ``context(args)`` initialised for this test, shut down after."""
    import os

    import rclpy

    made: list[Any] = []
    saved = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')}
    os.environ['ROS_DOMAIN_ID'] = str(domains.scratch())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    def make(args: list[str]) -> Any:
        ctx = rclpy.Context()
        rclpy.init(args=['--ros-args', *args], context=ctx)
        made.append(ctx)
        return ctx

    yield make
    for ctx in made:
        rclpy.shutdown(context=ctx)
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _node(ctx: Any, name: str, declares: tuple[str, ...]) -> Any:
    from rclpy.node import Node

    from pneumatic_arc.nodes.parameters import declare

    node = Node(name, context=ctx)
    for each in declares:
        declare(node, each, 0.0, 'a test parameter')
    declare(node, SWITCH, False, 'the switch')
    return node


def test_what_rclpy_hands_each_node_is_checked_per_node_and_per_process(context: Any, tmp_path: Path) -> None:
    from pneumatic_arc.nodes.parameters import check_declared, names_of

    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    use_sim_time: false\n'
                      'arc_node:\n  ros__parameters:\n    k_p_per_s: 20.0\n'
                      'kalman_node:\n  ros__parameters:\n    measurement_noise_pa: 400.0\n'
                      'plant_node:\n  ros__parameters:\n    max_pressure_b: 3.0e5\n')
    ctx = context(['--params-file', str(params), '-p', 'use_sim_time:=false'])
    arc = _node(ctx, 'arc_node', ('k_p_per_s',))
    kalman = _node(ctx, 'kalman_node', ('measurement_noise_pa',))
    logger = arc.get_logger()
    # another node's section and rclpy's own use_sim_time do not concern a node
    check_declared([names_of(arc)], 'arc_node', logger)
    check_declared([names_of(kalman)], 'kalman_node', logger)
    check_declared([names_of(arc), names_of(kalman)], 'composed_session', logger)
    plant = _node(ctx, 'plant_node', ('max_pressure_b_pa',))
    with pytest.raises(ValueError, match=r'^plant_node: max_pressure_b \(nearest: max_pressure_b_pa\) is not a '
                                         r'parameter of plant_node'):
        check_declared([names_of(plant)], 'plant_node', logger)
    for node in (arc, kalman, plant):
        node.destroy_node()


def test_a_global_argument_needs_a_declaring_node_a_targeted_one_its_own(context: Any) -> None:
    from pneumatic_arc.nodes.parameters import check_declared, names_of

    ctx = context(['-p', 'k_p_per_s:=20.0', '-p', 'kalman_node:eta_pa:=1000.0'])
    arc = _node(ctx, 'arc_node', ('k_p_per_s', 'eta_pa'))
    kalman = _node(ctx, 'kalman_node', ('measurement_noise_pa',))
    logger = arc.get_logger()
    check_declared([names_of(arc)], 'arc_node', logger)
    with pytest.raises(ValueError, match=r'^kalman_node: eta_pa \(no declared name is near it\) and k_p_per_s '
                                         r'\(no declared name is near it\) are not parameters of kalman_node'):
        check_declared([names_of(kalman)], 'kalman_node', logger)
    # composed: the global k_p_per_s is arc_node's; the eta_pa kalman_node alone was given is its own to declare
    with pytest.raises(ValueError, match=r'eta_pa \(no declared name is near it\), given to kalman_node, is not a '
                                         r'parameter of it; correct the name') as refused:
        check_declared([names_of(arc), names_of(kalman)], 'composed_session', logger)
    assert 'k_p_per_s' not in str(refused.value)
    arc.destroy_node()
    kalman.destroy_node()


def test_with_the_switch_the_node_starts_and_logs_each_name(context: Any) -> None:
    from pneumatic_arc.nodes.parameters import check_declared, names_of

    ctx = context(['-p', 'max_pressure_b:=300000.0', '-p', f'{SWITCH}:=true'])
    plant = _node(ctx, 'plant_node', ('max_pressure_b_pa',))
    warned: list[str] = []

    class Logger:
        def warning(self, text: str) -> None:
            warned.append(text)

    check_declared([names_of(plant)], 'plant_node', Logger())
    assert warned == [f'ignoring the parameter max_pressure_b, which plant_node does not declare ({SWITCH} is true)']
    assert plant.get_parameter('max_pressure_b_pa').value == 0.0  # the declared default, nothing taken from the typo
    plant.destroy_node()
