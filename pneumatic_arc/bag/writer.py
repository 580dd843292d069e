"""Write raw (CDR) messages to a rosbag2 MCAP bag (version 9) with the definitions embedded.

Crash safety: rosbags closes an MCAP chunk at 1 MiB and writes the index and ``metadata.yaml``
only at close, so a killed writer would leave nothing. Here the pending chunk is closed and
flushed to the file at least every ``flush_interval_s`` of wall time, and the session's custom
data is written at once to ``session.yaml`` beside the MCAP file, so ``pneumatic-arc bag repair``
can rebuild index and metadata from what reached the disk.

Real time: closing a chunk writes its message index in Python, about 1 µs a message, in the
thread that records. In a composed session that is the control loop's thread, so a chunk of half
a second (some 3500 messages) stalled the loop for several periods at once. A chunk is therefore
also closed after ``chunk_messages`` messages, which bounds each stall to a fraction of a period
for the same total work (docs/explanation/realtime.md).

While it records, the writer holds an exclusive ``flock`` on its MCAP file (:func:`recording`):
``bag repair`` refuses a bag whose file is locked so, and the kernel drops the lock when the
recorder's process ends, however it ends, so a crashed recording is never taken for a live one.
"""

from __future__ import annotations

import fcntl
import io
import time
from pathlib import Path
from typing import BinaryIO

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from pneumatic_arc import paths
from pneumatic_arc.bag.topics import CUSTOM_TYPES, EVENT_TOPICS, TOPICS

# What every publisher of the graph offers (pneumatic_arc.nodes.qos): reliable, keep last 1000, volatile.
GRAPH_QOS = Qos(QosHistory.KEEP_LAST, 1000, QosReliability.RELIABLE, QosDurability.VOLATILE, QosTime(0, 0),
                QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)


class BagError(ValueError):
    """A bag path a user supplied is unusable (exists already, not a bag, missing topics)."""


def typestore() -> Typestore:
    """Jazzy's types plus pneumatic_arc_msgs, read from their .msg files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in CUSTOM_TYPES:
        text = (paths.msg_dir() / f'{name}.msg').read_text()
        types.update(get_types_from_msg(text, f'pneumatic_arc_msgs/msg/{name}'))
    store.register(types)
    return store


def lock_file(file: Path) -> BinaryIO | None:
    """``file`` opened and locked exclusively, or None if another open file holds its lock."""
    handle = file.open('rb')
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        return None
    return handle


def recording(bag: Path) -> Path | None:
    """The MCAP file of ``bag`` that a writer holds open now (a session records it), or None."""
    for file in sorted(bag.glob('*.mcap')):
        handle = lock_file(file)
        if handle is None:
            return file
        handle.close()
    return None


SIDECAR = 'session.yaml'
"""Beside the MCAP file: the custom data, written when the bag is opened (for repair after a crash)."""
CHUNK_MESSAGES = 256
"""A chunk is closed after this many messages at most (module docstring): some 40 periods of a session."""


class BagWriter:
    """One MCAP bag; ``write`` takes a topic, a stamp [ns] and serialized CDR bytes."""

    def __init__(self, path: Path, custom_data: dict[str, str], *, flush_interval_s: float = 0.5,
                 chunk_messages: int = CHUNK_MESSAGES) -> None:
        if chunk_messages < 1:
            msg = f'chunk_messages must be at least 1, not {chunk_messages}.'
            raise ValueError(msg)
        if path.exists():
            msg = f'{path} exists already, not overwriting; choose another --bag directory.'
            raise BagError(msg)
        store = typestore()
        self._writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except WriterError as exc:
            raise BagError(f'{path}: {exc}') from None
        storage_path = getattr(self._writer.storage, 'path', None)
        self._lock = lock_file(storage_path) if storage_path is not None else None
        self._connections = {topic: self._writer.add_connection(topic, msgtype, typestore=store,
                                                                offered_qos_profiles=[GRAPH_QOS])
                             for topic, msgtype in {**TOPICS, **EVENT_TOPICS}.items()}
        self.path = path
        self.custom = dict(custom_data)
        for key, value in custom_data.items():
            self._writer.set_custom_data(key, value)
        self._write_sidecar()
        self.count = 0
        self.flush_interval_s = flush_interval_s
        self.chunk_messages = chunk_messages
        self._pending = 0
        self._flushed_at = time.monotonic()

    def _write_sidecar(self) -> None:
        buffer = io.StringIO()
        YAML(typ='safe', pure=True).dump(self.custom, buffer)
        (self.path / SIDECAR).write_text(buffer.getvalue())

    def set_custom(self, key: str, value: str) -> None:
        """Add or replace one custom-data entry (in the metadata at close, in the sidecar at once)."""
        self.custom[key] = value
        self._writer.set_custom_data(key, value)
        self._write_sidecar()

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Append one message (bag time = its header stamp)."""
        self._writer.write(self._connections[topic], stamp_ns, data)
        self.count += 1
        self._pending += 1
        if self._pending >= self.chunk_messages or time.monotonic() - self._flushed_at > self.flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Close the pending chunk and push it to the file (what a crash cannot take back)."""
        storage = getattr(self._writer, 'storage', None)
        chunk = getattr(storage, 'chunk', None)
        if chunk is not None and chunk.msgs:
            storage.close_chunk()  # type: ignore[union-attr]
        bio = getattr(storage, 'bio', None)
        if bio is not None:
            bio.flush()
        self._pending = 0
        self._flushed_at = time.monotonic()

    def close(self) -> None:
        """Write the index and metadata.yaml, then let go of the file's lock."""
        try:
            self._writer.close()
        finally:
            if self._lock is not None:
                self._lock.close()
                self._lock = None
