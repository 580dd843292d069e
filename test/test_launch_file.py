"""launch/session.launch.xml against the installed package and the nodes `experiment` starts.

`launch` is on no registry, so CI cannot run the file; this test holds it to what can be checked
without it: every executable and parameter file it names is installed, and it gives each node the
parameters `pneumatic-arc experiment` gives it (docs: README, "Launch")."""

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


def _launch_nodes(args: dict[str, str]) -> dict[str, tuple[set[str], list[str]]]:
    """Per node of the launch file: its parameter names and its parameter files, for these arguments."""
    root = ET.parse(LAUNCH).getroot()
    values = {a.get('name', ''): a.get('default', '') for a in root.iter('arg')}
    values.update(args)
    values = {k: _resolve(v, values) for k, v in values.items()}  # defaults that name other arguments
    nodes: dict[str, tuple[set[str], list[str]]] = {}
    for node in root.iter('node'):
        assert node.get('pkg') == 'pneumatic_arc'
        names = {p.get('name', '') for p in node.iter('param') if p.get('name')}
        files = [_resolve(p.get('from', ''), values) for p in node.iter('param') if p.get('from')]
        nodes[_resolve(node.get('exec', ''), values)] = (names, files)
    return nodes


@needs_install
@pytest.mark.parametrize('controller', ['arc', 'pid'])
def test_launch_file_starts_the_session_nodes_with_the_session_parameters(controller: str, tmp_path: Path) -> None:
    assert (INSTALL / 'share' / 'pneumatic_arc' / 'launch' / 'session.launch.xml').read_text() == LAUNCH.read_text()
    launched = _launch_nodes({'scenario': '/s.yaml', 'bag': '/b', 'controller': controller})
    params = INSTALL / 'share' / 'pneumatic_arc' / 'config' / f'{controller}.yaml'
    common, plan = session.session_plan('/s.yaml', controller, tmp_path / 'bag', params, 'realtime',
                                        {'backend': 'udp', 'rig_address': 'udp://h:1'})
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


def test_launch_file_chooses_best_effort_sensors_in_real_time_only() -> None:
    text = LAUNCH.read_text()
    assert '''$(eval &quot;'best_effort' if '$(var mode)' == 'realtime' else 'reliable'&quot;)''' in text
