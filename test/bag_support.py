"""Small session bags written without ROS, and what a crash leaves of them, for the bag and evaluate tests."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

from graph_support import SHORT

from pneumatic_arc.bag.writer import BagWriter, typestore
from pneumatic_arc.cdr import Codec

PERIOD_NS = 1_000_000
"""SHORT's control period (1 kHz)."""
STEPS = 1200
"""SHORT's periods (1.2 s)."""


def preview_cdr(points: int) -> bytes:
    """A reference preview from stamp 0 holding 300 kPa for ``points`` periods."""
    store = typestore()
    names = 'pneumatic_arc_msgs/msg/ReferencePreview'
    Header, Time, Duration = (store.types[n] for n in ('std_msgs/msg/Header', 'builtin_interfaces/msg/Time',
                                                       'builtin_interfaces/msg/Duration'))
    import numpy as np
    msg = store.types[names](header=Header(stamp=Time(sec=0, nanosec=0), frame_id=''),
                             sample_period=Duration(sec=0, nanosec=PERIOD_NS),
                             pressure_pa=np.full(points, 3e5), rate_pa_per_s=np.zeros(points),
                             position_m=np.full(points, 0.1), velocity_m_per_s=np.zeros(points),
                             acceleration_m_per_s2=np.zeros(points), jerk_m_per_s3=np.zeros(points))
    return bytes(store.serialize_cdr(msg, names))


def session_writer(path: Path, periods: int, *, custom: dict[str, str] | None = None,
                   skip_commands: tuple[int, ...] = ()) -> BagWriter:
    """An open writer holding ``periods`` periods of SHORT (samples, valve B commands, the preview),
    flushed to the file; ``custom`` adds to (or replaces) its custom data."""
    sample, valve = Codec('RigSample'), Codec('ValveCommand')
    writer = BagWriter(path, {'scenario': SHORT, 'scenario_file': 'short.yaml', 'controller': 'arc',
                              'control_rate_hz': '1000.0', 'steps': str(STEPS), **(custom or {})})
    writer.write('/reference/preview', 0, preview_cdr(STEPS))
    for k in range(periods):
        ns = k * PERIOD_NS
        writer.write('/rig/sample', ns, sample.pack(ns, 2e5, 3e5 + 10.0 * (k % 7), 5.5e5, 0.1, 0.0, 0.0, 0, 5.0, 5.5))
        if k not in skip_commands:
            writer.write('/valve_b/command', ns, valve.pack(ns, 5.5, False))
    writer.flush()
    return writer


def session_bag(path: Path, periods: int, **kwargs: object) -> Path:
    """A complete bag of ``periods`` periods (see :func:`session_writer`)."""
    session_writer(path, periods, **kwargs).close()  # type: ignore[arg-type]
    return path


def crashed_copy(writer: BagWriter, dest: Path) -> Path:
    """What a crash of ``writer``'s process leaves now: the MCAP file as far as flushed, and the
    sidecar, without index, summary or metadata.yaml."""
    dest.mkdir()
    writer.flush()
    shutil.copy(next(writer.path.glob('*.mcap')), dest / f'{dest.name}.mcap')
    shutil.copy(writer.path / 'session.yaml', dest / 'session.yaml')
    return dest


def snapshot(directory: Path) -> dict[str, str]:
    """Every file under ``directory`` (relative name: SHA-256 of its bytes), to compare before and after."""
    return {str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(directory.rglob('*')) if p.is_file()}
