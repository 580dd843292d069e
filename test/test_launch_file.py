"""launch/session.launch.xml against the installed package and the nodes `experiment` starts.

`launch` is on no registry, so CI cannot run the file; this test holds it to what can be checked
without it: every executable and parameter file it names is installed, and it gives each node the
parameters `pneumatic-arc experiment` gives it (docs/howto/rig_bringup.md)."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from pneumatic_arc.experiment import session

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / 'install' / 'pneumatic_arc'
LAUNCH = ROOT / 'launch' / 'session.launch.xml'
needs_install = pytest.mark.skipif(not (INSTALL / 'lib' / 'pneumatic_arc' / 'plant_node').exists(),
                                   reason='no colcon install/ (run make setup)')


def _resolve(text: str, args: dict[str, str]) -> str:
    text = text.replace('$(find-pkg-share pneumatic_arc)', str(INSTALL / 'share' / 'pneumatic_arc'))
    return re.sub(r'\$\(var (\w+)\)', lambda m: args[m.group(1)], text)


def _active(element: ET.Element, values: dict[str, str]) -> bool:
    """launch's ``if`` / ``unless`` on an element (a substitution that resolves to true or false)."""
    for attr, wanted in (('if', 'true'), ('unless', 'false')):
        condition = element.get(attr)
        if condition is not None:
            value = _resolve(condition, values).lower()
            assert value in ('true', 'false'), condition
            if value != wanted:
                return False
    return True


def _launch_nodes(args: dict[str, str]) -> dict[str, tuple[set[str], list[str]]]:
    """Per node the launch file starts for these arguments: its parameter names and parameter files."""
    root = ET.parse(LAUNCH).getroot()
    values = {a.get('name', ''): a.get('default', '') for a in root.iter('arg')}
    values.update(args)
    values = {k: _resolve(v, values) for k, v in values.items()}  # defaults that name other arguments
    nodes: dict[str, tuple[set[str], list[str]]] = {}

    def visit(element: ET.Element) -> None:
        for child in element:
            if not _active(child, values):
                continue
            if child.tag == 'group':
                visit(child)
            elif child.tag == 'node':
                assert child.get('pkg') == 'pneumatic_arc'
                names = {p.get('name', '') for p in child.iter('param') if p.get('name')}
                files = [_resolve(p.get('from', ''), values) for p in child.iter('param') if p.get('from')]
                nodes[_resolve(child.get('exec', ''), values)] = (names, files)

    visit(root)
    return nodes


@needs_install
@pytest.mark.parametrize(('controller', 'motion'), [('arc', 'open_loop'), ('pid', 'open_loop'), ('arc', 'motion_arc'),
                                                    ('pid', 'motion_pid')])
def test_launch_file_starts_the_session_nodes_with_the_session_parameters(controller: str, motion: str,
                                                                          tmp_path: Path) -> None:
    assert (INSTALL / 'share' / 'pneumatic_arc' / 'launch' / 'session.launch.xml').read_text() == LAUNCH.read_text()
    launched = _launch_nodes({'scenario': '/s.yaml', 'bag': '/b', 'controller': controller, 'motion': motion})
    params = INSTALL / 'share' / 'pneumatic_arc' / 'config' / f'{controller}.yaml'
    motion_params = INSTALL / 'share' / 'pneumatic_arc' / 'config' / f'{motion}.yaml'
    common, plan = session.session_plan('/s.yaml', controller, tmp_path / 'bag', params, 'realtime',
                                        {'backend': 'udp', 'rig_address': 'udp://h:1'}, motion=motion,
                                        motion_params=motion_params)
    assert list(launched) == [node for node, _ in plan]
    for node, extra in plan:
        assert (INSTALL / 'lib' / 'pneumatic_arc' / node).exists()
        args = common + extra
        names = {args[i + 1].split(':=')[0] for i in range(0, len(args), 2) if args[i] == '-p'}
        files = [args[i + 1] for i in range(0, len(args), 2) if args[i] == '--params-file']
        launch_names, launch_files = launched[node]
        # the recorder's git revision is the checkout's; an installed launch has none to give
        assert launch_names == names - {'git_revision'}, node
        assert launch_files == files and all(Path(f).exists() for f in launch_files), node


def test_launch_file_chooses_best_effort_sensors_and_commands_in_real_time_only() -> None:
    root = ET.parse(LAUNCH).getroot()
    [let] = [e for e in root.iter('let') if e.get('name') == 'stream_qos']
    assert let.get('value') == "$(eval \"'best_effort' if '$(var mode)' == 'realtime' else 'reliable'\")"
    qos = [p.get('value') for p in root.iter('param') if p.get('name') in ('sensor_qos', 'command_qos')]
    assert qos and set(qos) == {'$(var stream_qos)'}


@needs_install
def test_launch_file_composed_starts_one_process_with_what_experiment_compose_gives_it(tmp_path: Path) -> None:
    launched = _launch_nodes({'scenario': '/s.yaml', 'bag': '/b', 'controller': 'pid', 'composed': 'true'})
    params = INSTALL / 'share' / 'pneumatic_arc' / 'config' / 'pid.yaml'
    motion_params = INSTALL / 'share' / 'pneumatic_arc' / 'config' / 'open_loop.yaml'
    common, plan = session.session_plan('/s.yaml', 'pid', tmp_path / 'bag', params, 'realtime',
                                        {'backend': 'udp', 'rig_address': 'udp://h:1'}, motion_params=motion_params)
    [(node, extra)] = session.composed_plan(plan, params, tmp_path / 'stats.json', motion_params=motion_params)
    assert list(launched) == [node] and (INSTALL / 'lib' / 'pneumatic_arc' / node).exists()
    args = common + extra
    names = {args[i + 1].split(':=')[0] for i in range(0, len(args), 2) if args[i] == '-p'}
    files = [args[i + 1] for i in range(0, len(args), 2) if args[i] == '--params-file']
    launch_names, launch_files = launched[node]
    # the session's own statistics file and git revision; a launch has neither to give
    assert launch_names == names - {'git_revision', 'stats_file'}
    assert launch_files == files
    assert 'background' not in launch_names  # one process is set up once, as the bridge asks
