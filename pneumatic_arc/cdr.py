"""The CDR layout of the graph's fixed-size messages, read from their .msg files.

One place knows how a pneumatic_arc_msgs message lies in little-endian CDR (what DDS carries and
rosbag2 stores): the bag reader decodes whole topics column-wise with it, and the nodes' per-period
path packs and unpacks single messages with it (:class:`Codec`), which is several times cheaper
in CPython than building message objects (``make bench`` shows the figures). Layout: a 4-byte
encapsulation header, then the std_msgs/Header (int32 sec, uint32 nanosec, the frame_id string as
uint32 length and bytes with their NUL), then the fields, each aligned to its own size relative
to the payload after the encapsulation header; nested types lie in line.
"""

from __future__ import annotations

import struct
from collections import namedtuple
from functools import cache
from typing import Any

from pneumatic_arc import paths

ENCAPSULATION = b'\x00\x01\x00\x00'
"""CDR little-endian, no options."""
FLUID_PRESSURE_FIELDS = (('float64', 'fluid_pressure'), ('float64', 'variance'))
_TYPES = {'float64': ('<f8', 'd', 8), 'bool': ('|b1', '?', 1), 'uint32': ('<u4', 'I', 4)}
"""ROS type: (numpy dtype, struct code, width in bytes)."""
_BY_DTYPE = {dtype: (code, width) for dtype, code, width in _TYPES.values()}
NANOSECONDS = 1_000_000_000


@cache
def msg_fields(msgtype: str) -> tuple[tuple[str, str], ...] | None:
    """(type, name) of the fields after the Header of a fixed-size message; None otherwise.

    Nested pneumatic_arc_msgs types are expanded in line as ``member.field``; constants are skipped.
    """
    if msgtype == 'sensor_msgs/msg/FluidPressure':
        return FLUID_PRESSURE_FIELDS
    package, _, name = msgtype.split('/')
    if package != 'pneumatic_arc_msgs':
        return None
    fields: list[tuple[str, str]] = []
    for line in (paths.msg_dir() / f'{name}.msg').read_text().splitlines():
        words = line.split('#')[0].split()
        if len(words) < 2 or words[0] == 'std_msgs/Header' or '=' in words[1]:
            continue  # the header, a constant
        if (paths.msg_dir() / f'{words[0]}.msg').exists():
            inner = msg_fields(f'pneumatic_arc_msgs/msg/{words[0]}')
            if inner is None:
                return None
            fields.extend((t, f'{words[1]}.{n}') for t, n in inner)
        elif words[0].partition('[')[0] not in _TYPES or words[0].endswith('[]'):
            return None  # variable length or a type this layout does not know
        else:
            fields.append((words[0], words[1]))
    return tuple(fields)


@cache
def batch_points(msgtype: str) -> int | None:
    """POINTS of a batched pneumatic_arc_msgs type (one message carries that many periods: RigTruth,
    ArcState, PidState; point i at ``header.stamp + i * period_ns``, the first ``count`` valid); None
    for a type of one message a period."""
    package, _, name = msgtype.split('/')
    path = paths.msg_dir() / f'{name}.msg'
    if package != 'pneumatic_arc_msgs' or not path.exists():
        return None
    for line in path.read_text().splitlines():
        words = line.split('#')[0].split()
        if len(words) == 2 and words[1].startswith('POINTS='):
            return int(words[1].removeprefix('POINTS='))
    return None


def cdr_offsets(fields: tuple[tuple[str, str], ...], frame_id_length: int) -> dict[str, tuple[int, str, int]]:
    """Byte offset in the buffer (encapsulation header included), numpy dtype and count of each field.

    ``frame_id_length`` counts the frame_id's bytes with its NUL (1 for an empty frame_id).
    """
    offsets: dict[str, tuple[int, str, int]] = {}
    position = 12 + frame_id_length
    for type_name, name in fields:
        base, _, size = type_name.partition('[')
        count = int(size.rstrip(']')) if size else 1
        dtype, _, width = _TYPES[base]
        position = (position + width - 1) // width * width
        offsets[name] = (4 + position, dtype, count)
        position += width * count
    return offsets


class Codec:
    """Pack and unpack one fixed-size pneumatic_arc_msgs type: (stamp [ns], field values) <-> CDR bytes.

    Values come in the order of :attr:`names` (arrays flattened; ``view`` names them with ``_``
    for ``.``). ``pack`` writes an empty frame_id; ``unpack`` reads any frame_id length.
    """

    def __init__(self, name: str) -> None:
        fields = msg_fields(f'pneumatic_arc_msgs/msg/{name}')
        if fields is None:
            msg = f'{name} is not a fixed-size pneumatic_arc_msgs type.'
            raise ValueError(msg)
        self.fields = fields
        self.names = tuple(f'{n}.{i}' if c > 1 else n for n, (_, _, c) in cdr_offsets(fields, 1).items()
                           for i in range(c))
        self.view: Any = namedtuple(name, [n.replace('.', '_') for n in self.names])  # type: ignore[misc]
        empty_frame_id = self._struct(1)
        self._pack = empty_frame_id.pack
        self._structs = {1: empty_frame_id}

    def _struct(self, frame_id_length: int) -> struct.Struct:
        fmt = f'<4siII{frame_id_length}s'
        position = 16 + frame_id_length
        for offset, dtype, count in cdr_offsets(self.fields, frame_id_length).values():
            code, width = _BY_DTYPE[dtype]
            if offset > position:
                fmt += f'{offset - position}x'
            fmt += code * count
            position = offset + width * count
        return struct.Struct(fmt)

    def pack(self, stamp_ns: int, *values: float | bool | int) -> bytes:
        """The CDR bytes of one message stamped ``stamp_ns`` with an empty frame_id."""
        return self._pack(ENCAPSULATION, stamp_ns // NANOSECONDS, stamp_ns % NANOSECONDS, 1, b'\x00', *values)

    def unpack(self, data: bytes) -> tuple[int, Any]:
        """(stamp [ns], the field values as a :attr:`view`) of one message's CDR bytes."""
        frame_id_length = int.from_bytes(data[12:16], 'little')
        s = self._structs.get(frame_id_length)
        if s is None:
            s = self._structs[frame_id_length] = self._struct(frame_id_length)
        _, sec, nanosec, _, _, *values = s.unpack_from(data)
        return sec * NANOSECONDS + nanosec, self.view._make(values)
