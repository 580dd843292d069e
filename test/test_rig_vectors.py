"""The rig protocol's test vectors (test/data/rig_protocol_vectors.json): the codec reproduces them, a
decoder written from the byte tables of docs/rig_protocol.md (struct and a bitwise CRC, not the codec)
reads them, the document quotes them as they are, and every rejected one fails the check it names."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import re
import struct
from pathlib import Path
from typing import Any

import pytest

from pneumatic_arc.rig.link import protocol as p

ROOT = Path(__file__).resolve().parents[1]
VECTORS = json.loads((ROOT / 'test' / 'data' / 'rig_protocol_vectors.json').read_text())
DOC = (ROOT / 'docs' / 'rig_protocol.md').read_text()

# docs/rig_protocol.md's byte tables, written out by hand: (offset, struct code, field) of each payload
DOC_TABLES: dict[int, list[tuple[int, str, str]]] = {
    1: [(12, 'I', 'session'), (16, 'B', 'mode'), (20, 'I', 'period_ns'), (24, 'I', 'watchdog_ms'),
        (28, 'd', 'safe_voltage_a_v'), (36, 'd', 'safe_voltage_b_v')],
    2: [(12, 'I', 'session'), (16, 'I', 'period_ns'), (20, 'I', 'watchdog_ms'), (24, 'I', 'periods'),
        (28, 'd', 'min_voltage_v'), (36, 'd', 'max_voltage_v'), (44, 'd', 'max_pressure_pa'), (52, '32s', 'identity')],
    3: [(12, 'I', 'session'), (16, 'B', 'reason'), (18, 'H', 'target_version'), (20, '64s', 'text')],
    4: [(12, 'I', 'session')],
    5: [(12, 'I', 'session'), (16, 'I', 'index'), (20, 'Q', 'target_time_ns'), (28, 'd', 'pressure_a_pa'),
        (36, 'd', 'pressure_b_pa'), (44, 'd', 'supply_pressure_pa'), (52, 'd', 'position_m'),
        (60, 'd', 'velocity_m_per_s'), (68, 'I', 'status'), (72, 'i', 'applied_index'),
        (76, 'd', 'applied_valve_a_v'), (84, 'd', 'applied_valve_b_v')],
    6: [(12, 'I', 'session'), (16, 'I', 'answers'), (20, 'd', 'valve_a_v'), (28, 'd', 'valve_b_v'), (36, 'B', 'flags')],
    7: [(12, 'I', 'session'), (16, 'B', 'reason')],
    8: [(12, 'I', 'session'), *((16 + 4 * i, 'I', name) for i, name in enumerate((
        'periods', 'commands_applied', 'missed_periods', 'safe_state_periods', 'watchdog_trips', 'bad_datagrams',
        'stale_commands', 'overruns', 'latency_p50_us', 'latency_p99_us')))],
}
DOC_SIZES = {1: 48, 2: 88, 3: 88, 4: 20, 5: 96, 6: 44, 7: 24, 8: 60}
DOC_TYPES = {'B': 'u8', 'H': 'u16', 'I': 'u32', 'i': 'i32', 'Q': 'u64', 'd': 'f64', '32s': 'bytes[32]',
             '64s': 'bytes[64]'}


def crc32(data: bytes, register: int = 0xFFFFFFFF) -> int:
    """The document's CRC-32, bit by bit: reflected 0xEDB88320, the register given, final XOR 0xFFFFFFFF."""
    for byte in data:
        register ^= byte
        for _ in range(8):
            register = (register >> 1) ^ (0xEDB88320 if register & 1 else 0)
    return register ^ 0xFFFFFFFF


def doc_decode(data: bytes) -> dict[str, Any]:
    """A datagram read from the document's tables alone: header, size, CRC, then the payload's fields."""
    magic, version, kind, flags, sequence = struct.unpack_from('<4sHBBI', data)
    assert (magic, version, flags) == (b'PARC', 2, 0) and len(data) == DOC_SIZES[kind]
    assert struct.unpack_from('<I', data, len(data) - 4)[0] == crc32(data[:-4])
    fields: dict[str, Any] = {'type': kind, 'sequence': sequence}
    for offset, code, name in DOC_TABLES[kind]:
        (value,) = struct.unpack_from('<' + code, data, offset)
        fields[name] = value.split(b'\0', 1)[0].decode('utf-8') if isinstance(value, bytes) else value
    return fields


def _same(a: Any, b: Any) -> bool:
    """Equal, a NaN equal to a NaN (the vectors write a NaN as null)."""
    nan = (a is None or (isinstance(a, float) and math.isnan(a)), b is None or (isinstance(b, float) and math.isnan(b)))
    return all(nan) or (not any(nan) and a == b)


def test_the_crc_is_the_documented_one() -> None:
    check = int(VECTORS['crc32']['check_value'], 16)
    assert crc32(b'123456789') == check == 0xCBF43926
    assert crc32(b'123456789', register=0) != check  # a register started at 0 is another CRC


def test_the_file_is_what_the_generator_writes_from_the_codec() -> None:
    spec = importlib.util.spec_from_file_location('rig_protocol_vectors', ROOT / 'tools' / 'rig_protocol_vectors.py')
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert json.loads(tool.dumps(tool.vectors())) == VECTORS, 'run python tools/rig_protocol_vectors.py'


@pytest.mark.parametrize('vector', VECTORS['datagrams'], ids=lambda v: v['name'])
def test_the_codec_reproduces_the_vector(vector: dict[str, Any]) -> None:
    cls = p.TYPES[p.Kind(vector['type'])]
    values = {f['name']: math.nan if f['value'] is None else f['value'] for f in vector['fields']}
    datagram = cls(**values)
    assert p.encode(datagram, vector['sequence']).hex() == vector['hex']
    sequence, decoded = p.decode(bytes.fromhex(vector['hex']))
    assert sequence == vector['sequence']
    assert all(_same(getattr(decoded, k), v) for k, v in dataclasses.asdict(datagram).items())


@pytest.mark.parametrize('vector', VECTORS['datagrams'], ids=lambda v: v['name'])
def test_a_decoder_from_the_documents_tables_reads_the_vector(vector: dict[str, Any]) -> None:
    data = bytes.fromhex(vector['hex'])
    read = doc_decode(data)
    assert (read['type'], read['sequence'], len(data)) == (vector['type'], vector['sequence'], vector['size'])
    assert f'0x{crc32(data[:-4]):08X}' == vector['crc32']
    for field in vector['fields']:
        assert _same(read[field['name']], field['value']), field
    # the file's byte table (the codec's layout) is the document's
    assert [(f['offset'], f['type'], f['name']) for f in vector['fields']] == [
        (o, DOC_TYPES[c], n) for o, c, n in DOC_TABLES[vector['type']]]


@pytest.mark.parametrize('vector', VECTORS['rejected'], ids=lambda v: v['name'])
def test_a_rejected_datagram_fails_the_check_it_names(vector: dict[str, Any]) -> None:
    accept = {'target': p.TO_TARGET, 'bridge': p.TO_BRIDGE}.get(vector['receiver'])
    with pytest.raises(p.ProtocolError) as caught:
        p.decode(bytes.fromhex(vector['hex']), accept)
    assert f'F{int(caught.value.check)}' == vector['check']


def test_the_document_quotes_the_vectors_and_the_sizes() -> None:
    quoted = re.findall(r'^\| `(\w+)` \| .* \| (0x[0-9A-F]{8}) \| `([0-9a-f]+)` \|$', DOC, re.MULTILINE)
    by_name = {v['name']: v for v in VECTORS['datagrams']}
    assert {by_name[name]['type'] for name, _, _ in quoted} == set(DOC_SIZES)  # one of each type at least
    for name, crc, data in quoted:
        assert (crc, data) == (by_name[name]['crc32'], by_name[name]['hex'])
    sizes = re.search(r'\*\*F6\*\* \| the size is the type\'s \(([^)]*)\)', DOC)
    assert sizes is not None
    assert dict(re.findall(r'([A-Z]+) (\d+)', sizes.group(1))) == {k: str(v) for k, v in VECTORS['sizes'].items()}
    assert {p.Kind[k]: v for k, v in VECTORS['sizes'].items()} == p.SIZES
