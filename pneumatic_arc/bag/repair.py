"""Rebuild a bag that a crash left without index and metadata (like ``ros2 bag reindex``).

A recorder killed mid-session leaves an MCAP file whose chunks reached the disk (the writer flushes
one at least every half second) but no summary and no ``metadata.yaml``. The records are read
sequentially up to the first damaged one, and a complete bag is written in the same directory
from them, with the custom data of the ``session.yaml`` sidecar plus ``recovered: true``. The
original file is kept beside it as ``<name>.mcap.crashed``.
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from ruamel.yaml import YAML

from pneumatic_arc.bag.writer import GRAPH_QOS, SIDECAR, BagError, typestore


@dataclass(frozen=True)
class RepairResult:
    """What a repair found and wrote."""

    bag: Path
    repaired: bool
    messages: int
    last_stamp_ns: int
    reason: str


def _is_complete(bag: Path) -> bool:
    if not (bag / 'metadata.yaml').exists():
        return False
    try:
        with AnyReader([bag]) as reader:
            _ = reader.message_count
        return True
    except Exception:  # any failure means: rebuild it
        return False


def repair(bag: Path) -> RepairResult:
    """Rebuild ``bag`` in place if it needs it (see module docstring)."""
    if not bag.is_dir():
        msg = f'{bag}: no such bag directory.'
        raise BagError(msg)
    if _is_complete(bag):
        return RepairResult(bag, False, 0, 0, 'the bag is complete; nothing to repair')
    files = sorted(bag.glob('*.mcap'))
    if len(files) != 1:
        msg = f'{bag}: expected one .mcap file to rebuild from, found {len(files)}.'
        raise BagError(msg)
    source = files[0]
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    messages: list[tuple[int, int, bytes]] = []
    damaged = ''
    with source.open('rb') as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, schemas.get(record.schema_id, ''))
                elif isinstance(record, Message) and record.channel_id in channels:
                    messages.append((record.channel_id, record.log_time, record.data))
        except Exception as exc:  # the crash cut a record: keep everything before it
            damaged = f'{type(exc).__name__} after {len(messages)} messages'
    if not messages:
        msg = f'{source}: no complete message survived; nothing to rebuild.'
        raise BagError(msg)
    custom: dict[str, str] = {}
    sidecar = bag / SIDECAR
    if sidecar.exists():
        loaded = YAML(typ='safe', pure=True).load(sidecar.read_text()) or {}
        custom = {str(k): str(v) for k, v in loaded.items()}
    custom['recovered'] = 'true'
    custom['recovered_messages'] = str(len(messages))
    store = typestore()
    # the scratch bag has the same name, so its file and metadata.yaml keep their names when moved
    scratch = Path(tempfile.mkdtemp(prefix='pneumatic_arc_repair_', dir=bag.parent)) / bag.name
    with Writer(scratch, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {cid: writer.add_connection(topic, msgtype, typestore=store, offered_qos_profiles=[GRAPH_QOS])
                       for cid, (topic, msgtype) in channels.items()}
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        for cid, stamp, data in sorted(messages, key=lambda m: m[1]):
            writer.write(connections[cid], stamp, data)
    source.rename(source.with_name(source.name + '.crashed'))
    for item in scratch.iterdir():
        shutil.move(str(item), bag / item.name)
    shutil.rmtree(scratch.parent)
    last = max(m[1] for m in messages)
    return RepairResult(bag, True, len(messages), last, damaged or 'the file ended cleanly without its summary')
