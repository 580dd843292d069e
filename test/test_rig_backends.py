"""A rig backend is a plug-in: a package of its own registers it as an entry point of the group
``pneumatic_arc.rig_backends``; ``backend:=NAME`` then runs a session through it, and
``rig-check --backends`` lists it. The package here is written into tmp_path, found on a path, never
installed into the shared venv."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import strict
from graph_support import needs_install, short_file

from plant_sim.param_spec import ParameterError
from pneumatic_arc.rig.bridge import registry
from pneumatic_arc.rig.bridge.params import BridgeParams

BACKEND = '''"""A plug-in rig backend: the project's simulator under another name and identity."""

import dataclasses

from pneumatic_arc.rig.bridge.sim import SimBackend


class TinyBackend(SimBackend):
    def open(self, setup):
        return dataclasses.replace(super().open(setup), identity='tiny plug-in rig')


class NotABackend:
    pass
'''


@pytest.fixture
def plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A package 'tiny-rig' with its dist-info (entry points 'tiny' and 'broken'), on sys.path and PYTHONPATH."""
    site = tmp_path / 'site'
    (site / 'tiny_rig').mkdir(parents=True)
    (site / 'tiny_rig' / '__init__.py').write_text(BACKEND)
    info = site / 'tiny_rig-0.1.dist-info'
    info.mkdir()
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: tiny-rig\nVersion: 0.1\n')
    (info / 'entry_points.txt').write_text('[pneumatic_arc.rig_backends]\ntiny = tiny_rig:TinyBackend\n'
                                           'broken = tiny_rig:NotABackend\n')
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv('PYTHONPATH', os.pathsep.join([str(site), os.environ.get('PYTHONPATH', '')]))
    registry.backends.cache_clear()
    try:
        yield site
    finally:
        registry.backends.cache_clear()


def test_sim_and_udp_are_registered_as_any_backend_is() -> None:
    found = registry.backends()
    assert found['sim'].value == 'pneumatic_arc.rig.bridge.sim:SimBackend'
    assert found['udp'].value == 'pneumatic_arc.rig.bridge.udp:UdpBackend'
    with pytest.raises(ParameterError, match=r"plant_node: backend must be 'sim' or 'udp', not 'tiny'"):
        BridgeParams(backend='tiny')  # not installed here


def test_a_backend_from_a_package_of_its_own_is_found_listed_and_checked(plugin: Path) -> None:
    assert {'sim', 'udp', 'tiny', 'broken'} <= set(registry.names())
    assert BridgeParams(backend='tiny').backend == 'tiny'
    assert registry.load('tiny').__name__ == 'TinyBackend'
    with pytest.raises(registry.BackendError, match=r"the rig backend 'broken' \(tiny_rig:NotABackend\) is not a "
                                                    r'subclass of pneumatic_arc\.rig\.bridge\.backend\.Backend'):
        registry.load('broken')
    with pytest.raises(ParameterError, match=r"backend must be 'broken', 'sim', 'tiny' or 'udp', not 'nope'"):
        BridgeParams(backend='nope')
    listed = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'rig-check', '--backends'], check=True,
                            capture_output=True, text=True, timeout=60).stdout
    assert any(line.split()[:2] == ['tiny', 'tiny_rig:TinyBackend'] and '(tiny-rig)' in line
               for line in listed.splitlines()), listed


@needs_install
def test_a_lockstep_session_runs_through_a_plugged_in_backend(plugin: Path, tmp_path: Path) -> None:
    import numpy as np

    from pneumatic_arc.bag import reader as bag_reader
    from pneumatic_arc.experiment import runner, scenario, session

    sc = scenario.load(short_file(tmp_path, 0.8, motion_end_s=0.7))
    result = session.run_session(sc, 'arc', tmp_path / 'bag', compose=True, quiet=True,
                                 plant_overrides={'backend': 'tiny'})
    recorded = bag_reader.read(result.bag)
    rig = strict.loads(recorded.custom_data['rig'])
    assert rig['backend'] == 'tiny' and rig['target']['identity'] == 'tiny plug-in rig'
    assert result.stats['rig']['identity'] == 'tiny plug-in rig'
    # the plug-in drives the simulator: the session is the in-process run's, step for step
    reference = runner.run(sc, 'arc')
    assert len(recorded.data['time_s']) == sc.steps
    np.testing.assert_array_equal(recorded.data['p_b_measured_pa'], reference.data['p_b_measured_pa'])
