"""bag repair never harms a bag: it refuses a live one, restores lost metadata from the file's own copy,
rebuilds a crashed one beside the kept original, and answers every other case with one sentence."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bag_support import crashed_copy, session_bag, session_writer, snapshot

from pneumatic_arc.bag import reader
from pneumatic_arc.bag.repair import repair
from pneumatic_arc.bag.writer import BagError
from pneumatic_arc.cli.main import main

ROOT = Path(__file__).resolve().parents[1]


def test_a_bag_being_recorded_is_refused_and_left_as_it_was(tmp_path: Path) -> None:
    writer = session_writer(tmp_path / 'live', 300)
    before = snapshot(tmp_path)
    with pytest.raises(BagError, match=r'live is being recorded \(a session holds live.mcap open\); repair it once'):
        repair(tmp_path / 'live')
    assert snapshot(tmp_path) == before  # not renamed, not rewritten, no scratch directory beside it
    writer.close()
    assert repair(tmp_path / 'live').repaired is False  # the session's end: its bag is complete
    assert len(reader.read(tmp_path / 'live').data['time_s']) == 300


def test_a_recorder_process_holds_its_bag_until_it_dies_however_it_dies(tmp_path: Path) -> None:
    """The lock is the kernel's: another process's live writer is refused, and once that process is
    killed outright (SIGKILL, no clean-up) the same bag is repaired."""
    code = ('import sys, time; sys.path.insert(0, "test"); from pathlib import Path; '
            'from bag_support import session_writer; '
            f'w = session_writer(Path({str(tmp_path / "bag")!r}), 300); print("ready", flush=True); time.sleep(60)')
    proc = subprocess.Popen([sys.executable, '-c', code], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == 'ready'
        before = snapshot(tmp_path)
        with pytest.raises(BagError, match='is being recorded'):
            repair(tmp_path / 'bag')
        assert snapshot(tmp_path) == before
    finally:
        proc.kill()
        proc.wait(timeout=10)
    result = repair(tmp_path / 'bag')
    assert result.rebuilt and result.messages == 601
    assert reader.read(tmp_path / 'bag').custom_data['recovered'] == 'true'


def test_lost_metadata_comes_back_from_the_mcap_files_own_copy(tmp_path: Path) -> None:
    bag = session_bag(tmp_path / 'bag', 400, custom={'mode': 'lockstep'})
    original = reader.read(bag)
    for name in ('metadata.yaml', 'session.yaml'):
        (bag / name).unlink()
    mcap_before = snapshot(bag)
    result = repair(bag)
    assert result.repaired and not result.rebuilt and result.messages == 801
    assert snapshot(bag).items() >= mcap_before.items()  # the MCAP file is not touched
    assert sorted(p.name for p in bag.iterdir()) == ['bag.mcap', 'metadata.yaml']
    restored = reader.read(bag)
    assert restored.custom_data == original.custom_data  # the scenario and the controller are back
    np.testing.assert_array_equal(restored.data['p_b_measured_pa'], original.data['p_b_measured_pa'])


def test_a_crashed_bag_named_by_its_file_is_rebuilt_and_its_original_kept(tmp_path: Path) -> None:
    writer = session_writer(tmp_path / 'live', 500)
    bag = crashed_copy(writer, tmp_path / 'crashed')
    writer.close()
    original = (bag / 'crashed.mcap').read_bytes()
    result = repair(bag / 'crashed.mcap')  # the file, not its directory
    assert result.bag == bag and result.rebuilt and result.messages == 1001
    assert (bag / 'crashed.mcap.crashed').read_bytes() == original
    rec = reader.read(bag)
    assert rec.custom_data['controller'] == 'arc' and rec.custom_data['recovered'] == 'true'
    assert int(np.sum(np.isfinite(rec.data['u_b_v']))) == 500
    # a second crash and repair keeps both originals
    (bag / 'metadata.yaml').unlink()
    (bag / 'crashed.mcap').write_bytes((bag / 'crashed.mcap').read_bytes()[:-500])
    assert repair(bag).rebuilt
    assert (bag / 'crashed.mcap.crashed').read_bytes() == original and (bag / 'crashed.mcap.crashed.1').exists()


def _foreign_bag(path: Path) -> Path:
    """Another program's rosbag2 bag: its own message type, cut short by a crash."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg('geometry_msgs/Point where\nfloat64 speed\n', 'other_pkg/msg/Probe'))
    probe, point = store.types['other_pkg/msg/Probe'], store.types['geometry_msgs/msg/Point']
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/probe', 'other_pkg/msg/Probe', typestore=store)
        for i in range(100):
            writer.write(connection, i * 1000, store.serialize_cdr(probe(where=point(x=1.0, y=2.0, z=3.0), speed=1.0),
                                                                   'other_pkg/msg/Probe'))
    (path / 'metadata.yaml').unlink()
    mcap = path / f'{path.name}.mcap'
    mcap.write_bytes(mcap.read_bytes()[:-300])  # no summary: a crash
    return path


@pytest.mark.parametrize(('case', 'says'), [
    ('empty file', r'empty.mcap is empty \(0 bytes\): nothing was ever written to it'),
    ('empty bag', r'bag.mcap is empty \(0 bytes\): its recorder stopped before writing anything'),
    ('foreign bag', r'foreign is not a bag pneumatic_arc recorded \(its topics: /probe \(other_pkg/msg/Probe\)\)'),
    ('no bag', r'plain holds no \.mcap file: it is not a bag'),
])
def test_what_repair_cannot_help_is_one_sentence_and_nothing_is_touched(tmp_path: Path, case: str,
                                                                        says: str, capsys: pytest.CaptureFixture[str]
                                                                        ) -> None:
    if case == 'empty file':
        target = tmp_path / 'empty.mcap'
        target.touch()
    elif case == 'empty bag':
        target = tmp_path / 'bag'
        target.mkdir()
        (target / 'bag.mcap').touch()
    elif case == 'foreign bag':
        target = _foreign_bag(tmp_path / 'foreign')
    else:
        target = tmp_path / 'plain'
        target.mkdir()
        (target / 'notes.txt').write_text('hello\n')
    before = snapshot(tmp_path)
    with pytest.raises(BagError, match=says):
        repair(target)
    assert main(['bag', 'repair', str(target)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err
    assert snapshot(tmp_path) == before


def test_evaluate_of_a_cut_bag_says_how_much_repair_recovers_and_repair_does(tmp_path: Path) -> None:
    writer = session_writer(tmp_path / 'live', 700)
    bag = crashed_copy(writer, tmp_path / 'cut')
    writer.close()
    out = subprocess.run([sys.executable, '-m', 'pneumatic_arc.cli', 'evaluate', str(bag)], cwd=ROOT,
                         capture_output=True, text=True)
    assert out.returncode == 2 and 'Traceback' not in out.stderr
    assert f'`pneumatic-arc bag repair {bag}` recovers it up to bag time 0.699 s.' in out.stderr
    repair(bag)
    assert int(np.max(np.nonzero(np.isfinite(reader.read(bag).data['u_b_v']))[0])) == 699
    # a bag cut short after it was complete (a copy that broke off): metadata.yaml says more than the file holds
    broken = session_bag(tmp_path / 'broken', 700, custom={'mode': 'lockstep'})
    (broken / 'broken.mcap').write_bytes((broken / 'broken.mcap').read_bytes()[:120_000])
    with pytest.raises(BagError, match=r'File end magic is invalid\)\. `pneumatic-arc bag repair .*broken` recovers it '
                                       r'up to bag time 0\.\d{3} s\.'):
        reader.read(broken)
    result = repair(broken)
    assert result.rebuilt and sorted(p.name for p in result.kept) == ['broken.mcap.crashed', 'metadata.yaml.crashed']
    rebuilt = reader.read(broken)
    assert rebuilt.custom_data['mode'] == 'lockstep' and rebuilt.custom_data['recovered'] == 'true'
    # a complete file without its metadata.yaml: the advice is the metadata
    complete = session_bag(tmp_path / 'complete', 50)
    (complete / 'metadata.yaml').unlink()
    with pytest.raises(BagError, match=r'bag repair .*complete` rebuilds its metadata.yaml from the copy'):
        reader.read(complete)
    # no advice where there is nothing to repair
    with pytest.raises(BagError) as missing:
        reader.read(tmp_path / 'nowhere')
    assert 'repair' not in str(missing.value)


def test_a_repaired_bag_that_ends_before_the_metrics_window_is_one_sentence(tmp_path: Path) -> None:
    """SHORT's metrics start at 0.1 s; the crash came at 0.05 s."""
    writer = session_writer(tmp_path / 'live', 50)
    bag = crashed_copy(writer, tmp_path / 'early')
    writer.close()
    repair(bag)
    out = subprocess.run([sys.executable, '-W', 'error::RuntimeWarning', '-m', 'pneumatic_arc.cli', 'evaluate',
                          str(bag)], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip() == (f'pneumatic-arc: error: {bag}: the bag ends at bag time 0.049 s, before the '
                                  'metrics window starts (metrics.start_s = 0.1 s): there is nothing to evaluate.')
