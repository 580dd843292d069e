"""Rebuild what a crash or a lost file left of a bag (like ``ros2 bag reindex``), never harming it.

What :func:`repair` does, by what it finds in the bag directory (or in the directory of a file
it is given):

- a bag a session records now (its writer holds the MCAP file's lock,
  :func:`pneumatic_arc.bag.writer.recording`): refused, nothing touched;
- a complete bag: nothing to do;
- a complete MCAP file whose ``metadata.yaml`` was lost: the file holds the writer's own copy of
  it (the ``rosbag2`` metadata record written at close), so ``metadata.yaml`` is written from
  that, custom data and all, and the MCAP file is left as it is;
- an MCAP file a crash cut short (the writer flushes a chunk at least every half second, but
  writes index, summary and ``metadata.yaml`` only at close): its records are read in sequence up
  to the first damaged one, and a complete bag is written in the same directory from them, with
  the message definitions the file holds and the custom data of the old ``metadata.yaml`` or of
  the ``session.yaml`` sidecar, plus ``recovered: true``. The originals are kept beside it as
  ``<name>.crashed``;
- an empty file, a directory without one MCAP file, another program's bag: one sentence, nothing
  touched.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

from pneumatic_arc.bag.topics import TOPICS
from pneumatic_arc.bag.writer import GRAPH_QOS, SIDECAR, BagError, lock_file, recording, typestore

METADATA = 'metadata.yaml'


@dataclass(frozen=True)
class RepairResult:
    """What a repair found and wrote."""

    bag: Path
    repaired: bool
    messages: int
    last_stamp_ns: int
    reason: str
    kept: tuple[Path, ...] = ()
    """The original files, kept beside the rebuilt ones (``<name>.crashed``)."""
    rebuilt: bool = False
    """A new MCAP file was written from the old one's records (else at most metadata.yaml was)."""


@dataclass
class _Contents:
    """The records of an MCAP file read in sequence."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)
    """(channel id, log time [ns], data) of every complete message."""
    complete: bool = False
    """The file's footer was reached: nothing is missing but the index and the metadata."""
    damage: str = ''
    """What stopped the reading before the footer ('' if nothing did)."""


def _bag_directory(path: Path) -> Path:
    """The bag directory ``path`` names: itself, or the directory of a file in it."""
    if not path.exists():
        msg = f'{path}: no such bag directory or file.'
        raise BagError(msg)
    if path.is_dir():
        return path
    if path.stat().st_size == 0:
        msg = f'{path} is empty (0 bytes): nothing was ever written to it, so there is nothing to repair.'
        raise BagError(msg)
    return path.parent


def _source(bag: Path) -> Path:
    """The one MCAP file of ``bag``."""
    files = sorted(bag.glob('*.mcap'))
    if not files:
        msg = f'{bag} holds no .mcap file: it is not a bag, and there is nothing to repair.'
        raise BagError(msg)
    if len(files) > 1:
        msg = f'{bag} holds {len(files)} .mcap files; repair rebuilds a bag of one (the recorder writes one).'
        raise BagError(msg)
    if files[0].stat().st_size == 0:
        msg = f'{files[0]} is empty (0 bytes): its recorder stopped before writing anything; nothing to repair.'
        raise BagError(msg)
    return files[0]


@contextmanager
def _exclusive(bag: Path, source: Path) -> Iterator[None]:
    """Hold ``source``'s lock while repairing: refuse a bag whose recorder holds it."""
    handle = lock_file(source)
    if handle is None:
        msg = (f'{bag} is being recorded (a session holds {source.name} open); repair it once that session has '
               'ended: a session that crashed lets go of it.')
        raise BagError(msg)
    try:
        yield
    finally:
        handle.close()


def _is_complete(bag: Path) -> bool:
    if not (bag / METADATA).exists():
        return False
    try:
        with AnyReader([bag]) as reader:
            _ = reader.message_count
        return True
    except Exception:  # any failure means: rebuild it
        return False


def stored_metadata(source: Path) -> str | None:
    """The writer's own copy of ``metadata.yaml`` in a complete MCAP file (its ``rosbag2`` metadata
    record), or None (a file cut short has none)."""
    try:
        with source.open('rb') as f:
            reader = make_reader(f)
            if reader.get_summary() is None:
                return None
            for record in reader.iter_metadata():
                text = record.metadata.get('serialized_metadata') if record.name == 'rosbag2' else None
                if text and isinstance(YAML(typ='safe', pure=True).load(text), dict):
                    return text
    except Exception:  # a file cut short or damaged at its end: no summary to find the record by
        return None
    return None


def _keep(path: Path) -> Path:
    """Rename ``path`` to a free ``<name>.crashed`` beside it (never over an earlier one)."""
    target = path.with_name(path.name + '.crashed')
    n = 1
    while target.exists():
        target = path.with_name(f'{path.name}.crashed.{n}')
        n += 1
    path.rename(target)
    return target


def _restore_metadata(bag: Path, source: Path, text: str) -> RepairResult:
    """Write ``metadata.yaml`` from the MCAP file's own copy; the file itself is not touched."""
    yaml = YAML(typ='safe', pure=True)
    loaded = yaml.load(text)
    # the record holds what goes under rosbag2_bagfile_information (rosbags and rosbag2 alike)
    data = loaded if 'rosbag2_bagfile_information' in loaded else {'rosbag2_bagfile_information': loaded}
    info = data['rosbag2_bagfile_information']
    info['relative_file_paths'] = [source.name]  # the file may have been renamed since it was written
    for entry in info.get('files') or []:
        entry['path'] = source.name
    kept = (_keep(bag / METADATA),) if (bag / METADATA).exists() else ()
    out = StringIO()
    yaml.default_flow_style = False
    yaml.dump(data, out)
    (bag / METADATA).write_text(out.getvalue())
    start = int(info.get('starting_time', {}).get('nanoseconds_since_epoch', 0))
    last = start + int(info.get('duration', {}).get('nanoseconds', 0))
    count = int(info.get('message_count', 0))
    reason = (f'{METADATA} rebuilt from the copy {source.name} holds (custom data included); the MCAP file is '
              'unchanged')
    return RepairResult(bag, True, count, last, reason, kept)


def _scan(source: Path) -> _Contents:
    """Every record of ``source`` up to the first damaged one."""
    contents = _Contents()
    with source.open('rb') as f:
        try:
            for record in StreamReader(f).records:
                if isinstance(record, Schema):
                    contents.schemas[record.id] = record
                elif isinstance(record, Channel):
                    contents.channels[record.id] = record
                elif isinstance(record, Message) and record.channel_id in contents.channels:
                    contents.messages.append((record.channel_id, record.log_time, record.data))
                elif isinstance(record, Footer):
                    contents.complete = True
        except Exception as exc:  # the crash cut a record: keep everything before it
            contents.damage = f'{type(exc).__name__} after {len(contents.messages)} messages'
    return contents


def _kinds(contents: _Contents) -> set[tuple[str, str]]:
    schemas = contents.schemas
    return {(c.topic, schemas[c.schema_id].name if c.schema_id in schemas else '?') for c in contents.channels.values()}


def _refuse_foreign(bag: Path, contents: _Contents) -> None:
    """One sentence for a bag that is not the recorder's (nothing of it is touched)."""
    kinds = _kinds(contents)
    if kinds & set(TOPICS.items()):
        return
    listed = ', '.join(f'{topic} ({msgtype})' for topic, msgtype in sorted(kinds)[:3]) or 'none'
    more = f' and {len(kinds) - 3} more' if len(kinds) > 3 else ''
    msg = (f'{bag} is not a bag pneumatic_arc recorded (its topics: {listed}{more}); `bag repair` rebuilds only '
           'the bags its recorder writes, so use the tools of the program that wrote this one.')
    raise BagError(msg)


def _definition(schema: Schema) -> tuple[str, str]:
    """(message definition, RIHS01 hash) of a schema as the file holds it: the bag keeps the layout
    its messages were written in, which may be an older one than the code's."""
    text = schema.data.decode()
    try:
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(text, schema.name))
        return text, store.hash_rihs01(schema.name)
    except Exception:  # a definition rosbags cannot parse (an IDL schema): the code's own, if it knows the type
        store = typestore()
        if schema.name not in store.types:
            msg = f'the message definition of {schema.name} in the file cannot be read; nothing was changed.'
            raise BagError(msg) from None
        return store.generate_msgdef(schema.name, ros_version=2)[0], store.hash_rihs01(schema.name)


def _custom_data(bag: Path) -> dict[str, str]:
    """The session's custom data: from the old metadata.yaml (a bag cut after it closed), else the sidecar."""
    yaml = YAML(typ='safe', pure=True)
    try:
        meta = yaml.load((bag / METADATA).read_text()) if (bag / METADATA).exists() else None
        custom: Any = (meta or {}).get('rosbag2_bagfile_information', {}).get('custom_data')
    except Exception:  # a metadata file as damaged as the rest: the sidecar then
        custom = None
    if not custom and (bag / SIDECAR).exists():
        custom = yaml.load((bag / SIDECAR).read_text())
    return {str(k): str(v) for k, v in (custom or {}).items()}


def _write_rebuilt(scratch: Path, contents: _Contents, custom: dict[str, str]) -> None:
    definitions = {sid: _definition(schema) for sid, schema in contents.schemas.items()}
    with Writer(scratch, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for cid, channel in contents.channels.items():
            msgdef, digest = definitions[channel.schema_id]
            connections[cid] = writer.add_connection(channel.topic, contents.schemas[channel.schema_id].name,
                                                     msgdef=msgdef, rihs01=digest, offered_qos_profiles=[GRAPH_QOS])
        for key, value in custom.items():
            writer.set_custom_data(key, value)
        for cid, stamp, data in sorted(contents.messages, key=lambda m: m[1]):
            writer.write(connections[cid], stamp, data)


def _rebuild(bag: Path, source: Path, contents: _Contents) -> RepairResult:
    """A complete bag from the records read, in place of the originals (kept as ``*.crashed``)."""
    if not contents.messages:
        msg = f'{source}: no complete message survived; nothing to rebuild.'
        raise BagError(msg)
    custom = _custom_data(bag)
    custom['recovered'] = 'true'
    custom['recovered_messages'] = str(len(contents.messages))
    # the scratch bag has the same name, so its file and metadata.yaml keep their names when moved
    scratch_dir = Path(tempfile.mkdtemp(prefix='pneumatic_arc_repair_', dir=bag.parent))
    try:
        _write_rebuilt(scratch_dir / bag.name, contents, custom)
        kept = [_keep(source)] + ([_keep(bag / METADATA)] if (bag / METADATA).exists() else [])
        for item in (scratch_dir / bag.name).iterdir():
            shutil.move(str(item), bag / item.name)
    finally:
        shutil.rmtree(scratch_dir, ignore_errors=True)
    if contents.damage:
        reason = f'the file breaks off: {contents.damage}'
    elif contents.complete:
        reason = f'the file is complete, but {METADATA} was missing and the file holds no copy of it'
    else:
        reason = 'the file ends after its last complete record, without index and summary'
    last = max(m[1] for m in contents.messages)
    return RepairResult(bag, True, len(contents.messages), last, reason, tuple(kept), rebuilt=True)


def repair(path: Path) -> RepairResult:
    """Make the bag at ``path`` (its directory or a file in it) readable, if it needs it (module docstring)."""
    bag = _bag_directory(path)
    source = _source(bag)
    with _exclusive(bag, source):
        if _is_complete(bag):
            return RepairResult(bag, False, 0, 0, 'the bag is complete; nothing to repair')
        text = stored_metadata(source)
        if text is not None:
            return _restore_metadata(bag, source, text)
        contents = _scan(source)
        _refuse_foreign(bag, contents)
        return _rebuild(bag, source, contents)


def _intact_until_ns(source: Path) -> int | None:
    """The last bag time in the intact part of ``source`` (its chunks read whole, not opened), or None."""
    end: int | None = None
    with source.open('rb') as f:
        try:
            for record in StreamReader(f, emit_chunks=True).records:
                stamp = (record.message_end_time if isinstance(record, Chunk) and record.message_end_time
                         else record.log_time if isinstance(record, Message) else None)
                if stamp is not None:
                    end = max(end or 0, stamp)
        except Exception:  # where the crash cut it
            pass
    return end


def advice(path: Path) -> str:
    """What ``bag repair`` would do for the bag at ``path`` that cannot be read, as a sentence to
    add to the error ('' where it cannot help: no such bag, no MCAP file, an empty one)."""
    bag = path if path.is_dir() else path.parent
    files = sorted(bag.glob('*.mcap')) if bag.is_dir() else []
    if len(files) != 1 or files[0].stat().st_size == 0:
        return ''
    if recording(bag) is not None:
        return ' It is being recorded: read it once its session has ended.'
    if stored_metadata(files[0]) is not None:
        return f' `pneumatic-arc bag repair {bag}` rebuilds its {METADATA} from the copy the MCAP file holds.'
    end_ns = _intact_until_ns(files[0])
    if end_ns is None:
        return ''
    return f' `pneumatic-arc bag repair {bag}` recovers it up to bag time {end_ns / 1e9:.3f} s.'
