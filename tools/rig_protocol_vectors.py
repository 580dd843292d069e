"""Write test/data/rig_protocol_vectors.json: datagrams of the rig protocol as the codec encodes them.

One datagram of each type (its fields by name with their offset and type, its bytes as hex, its
CRC-32), and datagrams a receiver rejects, each with the first check it fails (docs/rig_protocol.md,
"What a receiver checks"). The Python tests (test/test_rig_protocol.py) and a target's own tests read
the same file, so the byte layout is kept once, in pneumatic_arc/rig/link/protocol.py. Run it again after a
change of the protocol and commit the file: ``python tools/rig_protocol_vectors.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import struct
import zlib
from pathlib import Path
from typing import Any

from pneumatic_arc.rig.link import protocol as p

OUT = Path(__file__).resolve().parents[1] / 'test' / 'data' / 'rig_protocol_vectors.json'
TYPE_NAMES = {'B': 'u8', 'H': 'u16', 'I': 'u32', 'i': 'i32', 'Q': 'u64', 'd': 'f64'}
SESSION = 0x1234ABCD
"""The session of every example: a number with four different bytes shows their order."""

EXAMPLES: list[tuple[str, p.Datagram, int]] = [
    ('hello', p.Hello(SESSION, p.Mode.REALTIME, 1_000_000, 50, 5.0, 5.0), 0),
    ('hello_lockstep', p.Hello(SESSION, p.Mode.LOCKSTEP, 1_000_000, 20, 5.0, 4.5), 1),
    ('welcome', p.Welcome(SESSION, 1_000_000, 50, 10_000, 0.0, 10.0, 900_000.0, 'ACME rig 1.2'), 0),
    ('welcome_until_bye', p.Welcome(SESSION, 1_000_000, 50, 0, 0.5, 9.5, 0.0, 'ACME rig 1.2'), 1),
    ('refuse_period', p.Refuse(SESSION, p.Refusal.PERIOD, p.VERSION, 'this target samples every 2000000 ns'), 2),
    ('refuse_version', p.Refuse(0, p.Refusal.VERSION, p.VERSION, 'this target speaks version 2'), 3),
    ('start', p.Start(SESSION), 2),
    ('sample_0', p.Sample(SESSION, 0, 0, 250_000.0, 330_000.0, 551_325.0, 0.125, 0.0, 0, -1, 5.0, 5.0), 4),
    ('sample', p.Sample(SESSION, 1234, 1_234_017_500, 251_000.5, 329_500.25, 550_000.0, 0.2, -0.0625,
                        0, 1232, 4.25, 6.5), 5),
    ('sample_watchdog', p.Sample(SESSION, 1300, 1_300_003_000, 250_000.0, 330_000.0, 551_000.0, 0.25, 0.0,
                                 p.STATUS_SAFE_STATE | p.STATUS_WATCHDOG, -1, 5.0, 5.0), 6),
    ('sample_no_applied', p.Sample(SESSION, 7, 7_000_000, 250_000.0, 330_000.0, 551_325.0, 0.125, 0.0, 0, 5,
                                   math.nan, math.nan), 7),
    ('command', p.Command(SESSION, 1234, 4.25, 6.5, 0), 3),
    ('command_safe', p.Command(SESSION, 1235, 5.0, 5.0, p.COMMAND_SAFE_STATE), 4),
    ('bye_finished', p.Bye(SESSION, p.ByeReason.FINISHED), 8),
    ('bye_stopped', p.Bye(SESSION, p.ByeReason.STOPPED), 5),
    ('stats', p.Stats(SESSION, 10_000, 9_990, 12, 40, 1, 3, 2, 1, 420, 1_810), 9),
]


def layout(cls: Any) -> list[tuple[int, str, str]]:
    """(offset, type, field name) of each payload field of ``cls``, from its struct format."""
    names = [f.name for f in dataclasses.fields(cls)]
    offset, out = p.HEADER.size, list[tuple[int, str, str]]()
    for count, char in re.findall(r'(\d*)([a-zA-Z])', cls.LAYOUT.format.lstrip('<')):
        n = int(count or 1)
        if char == 'x':
            offset += n
        elif char == 's':
            out.append((offset, f'bytes[{n}]', names[len(out)]))
            offset += n
        else:
            for _ in range(n):
                out.append((offset, TYPE_NAMES[char], names[len(out)]))
                offset += struct.calcsize('<' + char)
    return out


def _value(value: Any) -> Any:
    """A field's value for JSON: a NaN as null (the document says which NaN a sender sends)."""
    if isinstance(value, float) and math.isnan(value):
        return None
    return int(value) if isinstance(value, int) else value


def vector(name: str, datagram: p.Datagram, sequence: int) -> dict[str, Any]:
    data = p.encode(datagram, sequence)
    fields = [{'name': n, 'offset': o, 'type': t, 'value': _value(getattr(datagram, n))}
              for o, t, n in layout(type(datagram))]
    return {'name': name, 'type': int(datagram.KIND), 'type_name': datagram.KIND.name, 'version': p.VERSION,
            'flags': 0, 'sequence': sequence, 'size': len(data), 'fields': fields,
            'crc32': f'0x{struct.unpack_from("<I", data, len(data) - 4)[0]:08X}', 'hex': data.hex()}


def _framed(body: bytes) -> bytes:
    """``body`` with its CRC-32 appended (a datagram whose checksum is right, whatever else is wrong)."""
    return body + struct.pack('<I', zlib.crc32(body))


def _header(kind: int, *, version: int = p.VERSION, flags: int = 0, sequence: int = 0) -> bytes:
    return p.HEADER.pack(p.MAGIC, version, kind, flags, sequence)


def rejected() -> list[dict[str, Any]]:
    """Datagrams a receiver drops, each with the first check it fails and what the receiver does."""
    hello = p.encode(EXAMPLES[0][1], 0)
    command = p.encode(p.Command(SESSION, 1234, 4.25, 6.5, 0), 3)
    flipped = bytearray(hello)
    flipped[20] ^= 0x01  # one bit of the period
    v1_hello = _framed(_header(1, version=1) + hello[12:-4])
    v3_short = _framed(_header(1, version=3) + bytes(4))  # another version with a layout this one does not know
    v3_bad_crc = bytearray(_framed(_header(1, version=3) + hello[12:-4]))
    v3_bad_crc[-1] ^= 0x80
    cases = [
        ('short', 'any', p.Check.LENGTH, hello[:15], '15 bytes: shorter than a header and a checksum'),
        ('magic', 'any', p.Check.MAGIC, b'PARD' + hello[4:], 'PARD instead of PARC'),
        ('checksum', 'any', p.Check.CHECKSUM, bytes(flipped), 'one bit of the HELLO period flipped'),
        ('checksum_before_version', 'any', p.Check.CHECKSUM, bytes(v3_bad_crc),
         'version 3 and a wrong checksum: dropped as corrupt, never answered with REFUSE 1'),
        ('version_1', 'target', p.Check.VERSION, v1_hello,
         'a HELLO of protocol version 1: a target answers REFUSE reason 1 (session 0)'),
        ('version_before_size', 'any', p.Check.VERSION, v3_short,
         'version 3 with a size no type of version 2 has: the version rule, not a size error'),
        ('type', 'any', p.Check.TYPE, _framed(_header(9) + bytes(8)), 'type 9'),
        ('size', 'any', p.Check.SIZE, _framed(_header(4) + struct.pack('<II', SESSION, 0)),
         'a START of 24 bytes (20 expected)'),
        ('flags', 'any', p.Check.FLAGS, _framed(_header(4, flags=1) + struct.pack('<I', SESSION)),
         'a START whose header flags are 1'),
        ('hello_mode', 'target', p.Check.CODE, _framed(hello[:16] + b'\x02' + hello[17:-4]), 'HELLO mode 2'),
        ('command_flags', 'target', p.Check.CODE, _framed(command[:36] + b'\x02' + command[37:-4]),
         'COMMAND flags 2 (a bit this version does not define)'),
        ('refuse_reason', 'bridge', p.Check.CODE,
         _framed(_header(3) + struct.pack(f'<IBxH{p.TEXT_BYTES}s', SESSION, 8, p.VERSION, b'')), 'REFUSE reason 8'),
        ('bye_reason', 'any', p.Check.CODE, _framed(_header(7) + struct.pack('<IB3x', SESSION, 3)), 'BYE reason 3'),
        ('sample_at_target', 'target', p.Check.DIRECTION, p.encode(EXAMPLES[8][1], 5),
         'a SAMPLE reaching a target'),
        ('command_at_bridge', 'bridge', p.Check.DIRECTION, command, 'a COMMAND reaching a bridge'),
    ]
    return [{'name': name, 'receiver': receiver, 'check': f'F{int(check)}', 'hex': data.hex(), 'why': why}
            for name, receiver, check, data, why in cases]


def vectors() -> dict[str, Any]:
    return {
        'about': 'Rig protocol test vectors, written by tools/rig_protocol_vectors.py from '
                 'pneumatic_arc/rig/link/protocol.py; docs/rig_protocol.md is the specification.',
        'protocol_version': p.VERSION,
        'byte_order': 'little-endian; f64 is IEEE 754 binary64; a null value is a NaN, sent as 0x7FF8000000000000',
        'crc32': {'polynomial_reflected': '0xEDB88320', 'register_initial': '0xFFFFFFFF', 'final_xor': '0xFFFFFFFF',
                  'covers': 'every byte before the last four', 'stored': 'u32 little-endian, the last four bytes',
                  'check_input_ascii': '123456789', 'check_value': f'0x{zlib.crc32(b"123456789"):08X}'},
        'sizes': {k.name: v for k, v in p.SIZES.items()},
        'datagrams': [vector(*example) for example in EXAMPLES],
        'rejected': rejected(),
    }


def dumps(value: Any, indent: str = '') -> str:
    """JSON with one line per field and per rejected datagram, the rest indented: readable, and diffable."""
    inner = indent + ' '
    flat = isinstance(value, dict) and not any(isinstance(v, (dict, list)) for v in value.values())
    if flat and len(indent) > 2:
        return json.dumps(value)
    if isinstance(value, dict):
        items = [f'{inner}{json.dumps(k)}: {dumps(v, inner)}' for k, v in value.items()]
        return '{\n' + ',\n'.join(items) + f'\n{indent}}}'
    if isinstance(value, list):
        return '[\n' + ',\n'.join(inner + dumps(v, inner) for v in value) + f'\n{indent}]'
    return json.dumps(value)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=OUT, help=f'where to write (default: {OUT})')
    args = parser.parse_args()
    args.out.write_text(dumps(vectors()) + '\n')
    print(f'{args.out}: {len(EXAMPLES)} datagrams and {len(rejected())} rejected ones, protocol version {p.VERSION}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
