"""docs/reference/parameters.md against the nodes' own declarations, and what starts the nodes against it.

The tables are written from the declarations (``python -m pneumatic_arc.nodes.parameter_table``);
every parameter the session, the launch file and the shipped parameter files give a node is one that
node declares (a node refuses any other at start-up, :mod:`pneumatic_arc.undeclared`); and the
``ros2 param set`` answers the page quotes are the ones this rclpy gives.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import pytest

from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import domains, session
from pneumatic_arc.nodes import parameter_table
from pneumatic_arc.rig.bridge.params import FIELDS

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / 'docs' / 'reference' / 'parameters.md'
COMPOSED_OWN = {'controller', 'motion_controller', 'use_intra_process_comms'}
"""composed_session's own node declares these (and the switch) beside its nodes'."""


@pytest.fixture(scope='module')
def declared() -> Iterator[dict[str, list[parameter_table.Declared]]]:
    saved = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')}
    os.environ['ROS_DOMAIN_ID'] = str(domains.scratch())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    try:
        yield parameter_table.collect()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _names(declared: dict[str, list[parameter_table.Declared]]) -> dict[str, set[str]]:
    return {node: {d.name for d in table} for node, table in declared.items()}


def test_the_parameter_tables_are_the_nodes_declarations(declared: dict[str, list[parameter_table.Declared]]) -> None:
    assert parameter_table.rewrite(DOC, declared) == DOC.read_text(), \
        'docs/reference/parameters.md: run `python -m pneumatic_arc.nodes.parameter_table`'
    text = DOC.read_text()
    for name in ('area_map_file', 'flow_model_file', 'model_input', 'preview_horizon_s', 'wait_for_recorder',
                 'ignore_undeclared_parameters'):
        assert f'| `{name}` |' in text, name
    assert '`recorder/ready`' in text


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
@pytest.mark.parametrize('controller', ['arc', 'pid'])
def test_every_parameter_a_session_gives_a_node_is_one_it_declares(
        declared: dict[str, list[parameter_table.Declared]], controller: str, mode: str, tmp_path: Path) -> None:
    names = _names(declared)
    params = config_file.session_file(controller)
    rig = {name: '1' for name in FIELDS}  # what --rig and --bridge-param may add
    common, plan = session.session_plan('/s.yaml', controller, tmp_path / 'bag', params, mode, rig)
    for node, extra in plan:
        extra += ['-p', 'stats_file:=x', *[a for k in session.realtime_setup(20, True).get(node, {})
                                           for a in ('-p', f'{k}:=1')]]
        given = {a.split(':=')[0] for a in [*common, *extra] if ':=' in a}
        assert given <= names[node], (node, given - names[node])
    [(_, merged)] = session.composed_plan(plan, params, tmp_path / 'stats.json', intra_process=False)
    union = set().union(*names.values()) | COMPOSED_OWN
    given = {a.split(':=')[0] for a in [*common, *merged] if ':=' in a}
    assert given <= union, given - union


def test_the_launch_file_and_the_shipped_parameter_files_name_declared_parameters(
        declared: dict[str, list[parameter_table.Declared]]) -> None:
    names = _names(declared)
    union = set().union(*names.values()) | COMPOSED_OWN
    for element in ET.parse(ROOT / 'launch' / 'session.launch.xml').getroot().iter('node'):
        node = re.sub(r'\$\(var controller\)', 'arc', element.get('exec', '')).replace('$(var motion)', 'open_loop')
        given = {p.get('name', '') for p in element.iter('param') if p.get('name')}
        assert given <= (union if node == 'composed_session' else names[node]), (node, given)
    for path in sorted((ROOT / 'config').rglob('*.yaml')):
        text = path.read_text()
        if 'ros__parameters' not in text:
            continue  # scenarios, the valve map, the flow model
        for node, section in config_file.read_sections(path).items():
            assert set(section) <= names[node], (path, node, set(section) - names[node])


def _doc_answers() -> list[tuple[str, str]]:
    """(request, printed) rows of the page's ``ros2 param set`` table."""
    rows = re.findall(r'^\| `(ros2 param set [^`]+)`[^|]*\| `([^`]+)` \|$', DOC.read_text(), flags=re.MULTILINE)
    assert len(rows) >= 5
    return rows


def test_the_ros2_param_set_answers_quoted_are_this_rclpys() -> None:
    """What ros2cli's ``param set`` does (ros2param/verb/set.py): the value read by
    ``get_parameter_value``, sent to the node's parameter service, which calls
    ``set_parameters_atomically`` (an undeclared name: the exception's text), then printed as
    ``Set parameter successful`` or ``Setting parameter failed: REASON``."""
    import shlex

    import rclpy
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rclpy.exceptions import ParameterNotDeclaredException
    from rclpy.parameter import Parameter, get_parameter_value

    from pneumatic_arc.nodes.arc_node import ArcNode

    saved = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = str(domains.scratch())
    rclpy.init(args=['--ros-args', '-p', f'scenario_file:={config_file.SCENARIO_DIR / "sine_moving.yaml"}'])
    try:
        node = ArcNode()
        for request, printed in _doc_answers():
            _, _, _, _, name, value = shlex.split(request)
            message = ParameterMsg(name=name, value=get_parameter_value(string_value=value))
            try:
                result = node.set_parameters_atomically([Parameter.from_parameter_msg(message)])
                reason, ok = result.reason, result.successful
            except ParameterNotDeclaredException as exc:
                reason, ok = str(exc), False
            said = 'Set parameter successful' if ok else 'Setting parameter failed'
            said += f': {reason}' if reason else ''
            assert said == printed, request
        node.destroy_node()
    finally:
        rclpy.shutdown()
        if saved is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = saved
