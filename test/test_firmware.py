"""The C reference target's core (firmware/core) through ctypes: the protocol's test vectors byte for
byte, each rejected datagram by the check it names, and the target's rules (H, S, R, L, C, W, V, X, N)
on a clock the test sets, with the in-memory rig behind it."""

from __future__ import annotations

import ctypes
import json
import math
import zlib
from pathlib import Path
from typing import Any

import pytest
from firmware_support import (
    BRIDGE,
    BRIDGE_SIDE,
    BYE,
    COMMAND,
    ENDING,
    HELLO,
    IDLE,
    OPEN,
    REFUSE,
    RUNNING,
    SAMPLE,
    SERVES_LOCKSTEP,
    SERVES_REALTIME,
    START,
    STATS,
    STATS_FIELDS,
    STATUS_OVERRUN,
    STATUS_SAFE,
    STATUS_VENTING,
    STATUS_WATCHDOG,
    TARGET_SIDE,
    WAITING,
    WELCOME,
    Harness,
    Msg,
    build,
    decode,
    encode,
    message,
    of_type,
    text_of,
)

ROOT = Path(__file__).resolve().parents[1]
VECTORS = json.loads((ROOT / 'test' / 'data' / 'rig_protocol_vectors.json').read_text())
P = 1_000_000          # ns, 1 kHz
W = 50_000_000         # ns, the bridge's default watchdog
SESSION = 0x1234ABCD


@pytest.fixture(scope='module')
def lib() -> ctypes.CDLL:
    return build()


# --- the wire: test vectors ----------------------------------------------------------------------------

def test_the_ctypes_mirror_has_the_c_size(lib: ctypes.CDLL) -> None:
    assert ctypes.sizeof(Msg) == lib.harness_msg_size()


def test_the_table_crc32_is_zlibs_with_the_documented_check_value(lib: ctypes.CDLL) -> None:
    assert lib.parc_crc32(b'123456789', 9) == int(VECTORS['crc32']['check_value'], 16) == 0xCBF43926
    for vector in VECTORS['datagrams']:
        data = bytes.fromhex(vector['hex'])[:-4]
        assert lib.parc_crc32(data, len(data)) == zlib.crc32(data) == int(vector['crc32'], 16)


def _field_equals(actual: object, expected: object) -> bool:
    if expected is None:            # a NaN in the file
        return isinstance(actual, float) and math.isnan(actual)
    if isinstance(expected, str):   # a text field (E5)
        return text_of(actual) == expected
    return actual == expected


@pytest.mark.parametrize('vector', VECTORS['datagrams'], ids=lambda v: v['name'])
def test_every_vector_decodes_to_its_fields_and_encodes_byte_for_byte(lib: ctypes.CDLL, vector: dict) -> None:
    data = bytes.fromhex(vector['hex'])
    check, msg = decode(lib, data)
    assert check == 0
    assert (msg.version, msg.type, msg.flags, msg.sequence) == (2, vector['type'], 0, vector['sequence'])
    assert len(data) == vector['size'] == VECTORS['sizes'][vector['type_name']]
    for field in vector['fields']:
        actual = msg.session if field['name'] == 'session' else getattr(msg.payload(), field['name'])
        assert _field_equals(actual, field['value']), field
    assert encode(lib, msg) == data
    # and built from the file's fields alone, not from what the decoder read
    fresh = Msg(type=vector['type'], sequence=vector['sequence'])
    for field in vector['fields']:
        value = math.nan if field['value'] is None else field['value']
        if field['name'] == 'session':
            fresh.session = value
        elif isinstance(value, str):
            raw = value.encode()
            getattr(fresh.payload(), field['name'])[:len(raw)] = list(raw)
        else:
            setattr(fresh.payload(), field['name'], value)
    assert encode(lib, fresh) == data


@pytest.mark.parametrize('vector', VECTORS['rejected'], ids=lambda v: v['name'])
def test_every_rejected_vector_fails_the_check_it_names(lib: ctypes.CDLL, vector: dict) -> None:
    data = bytes.fromhex(vector['hex'])
    sides = {'any': (TARGET_SIDE, BRIDGE_SIDE), 'target': (TARGET_SIDE,), 'bridge': (BRIDGE_SIDE,)}
    for side in sides[vector['receiver']]:
        check, _ = decode(lib, data, side)
        assert f'F{check}' == vector['check'], (vector['name'], side)


def test_each_side_takes_only_the_types_it_receives(lib: ctypes.CDLL) -> None:
    """F9: a target HELLO, START, COMMAND, BYE; a bridge WELCOME, REFUSE, SAMPLE, STATS, BYE."""
    for vector in VECTORS['datagrams']:
        data = bytes.fromhex(vector['hex'])
        at_target = vector['type'] in (HELLO, START, COMMAND, BYE)
        at_bridge = vector['type'] in (WELCOME, REFUSE, SAMPLE, STATS, BYE)
        assert decode(lib, data, TARGET_SIDE)[0] == (0 if at_target else 9), vector['name']
        assert decode(lib, data, BRIDGE_SIDE)[0] == (0 if at_bridge else 9), vector['name']


def test_a_nan_is_sent_as_the_quiet_nan_whatever_its_bits(lib: ctypes.CDLL) -> None:
    """E3: a NaN with a payload of its own goes out as 0x7FF8000000000000."""
    odd_nan = ctypes.c_double.from_buffer_copy((0xFFF0000000000001).to_bytes(8, 'little')).value
    data = encode(lib, message(COMMAND, SESSION, answers=1, valve_a_v=odd_nan, valve_b_v=5.0))
    assert data[20:28] == (0x7FF8000000000000).to_bytes(8, 'little')


# --- the target's session machine on a test clock ----------------------------------------------------

def _open(h: Harness, *, mode: int = 0, watchdog_ms: int = 50, safe: float = 5.0) -> None:
    answer = h.send(HELLO, SESSION, mode=mode, period_ns=P, watchdog_ms=watchdog_ms, safe_voltage_a_v=safe,
                    safe_voltage_b_v=safe)
    assert [s.msg.type for s in answer] == [WELCOME] and h.state == OPEN


def _run_realtime(h: Harness, periods: int) -> int:
    """START, then every sample answered at once with 6 V on valve B, until ``periods`` ticks after T0;
    returns T0."""
    sample0 = of_type(h.send(START, SESSION), SAMPLE)
    assert [s.u.sample.index for s in sample0] == [0] and h.state == WAITING
    h.at(h.now_ns + 300_000)
    h.send(COMMAND, SESSION, answers=0, valve_a_v=5.0, valve_b_v=6.0)
    t0 = h.now_ns
    for j in range(1, periods + 1):
        for sample in of_type(h.run_until(t0 + j * P), SAMPLE):
            h.at(h.now_ns + 200_000)
            h.send(COMMAND, SESSION, answers=sample.u.sample.index, valve_a_v=5.0, valve_b_v=6.0)
    return t0


def _stats(h: Harness) -> dict[str, int]:
    stats = of_type(h.sent, STATS)
    assert stats, 'no STATS sent'
    return {name: getattr(stats[-1].u.stats, name) for name in STATS_FIELDS}


def test_a_hello_is_refused_by_the_first_h2_check_it_fails_and_opens_nothing(lib: ctypes.CDLL) -> None:
    h = Harness(lib, modes=SERVES_REALTIME, watchdog_limit_ms=50)
    cases: list[tuple[dict[str, Any], int]] = [  # (HELLO fields, reason): mode, period, watchdog, safe voltages
        (dict(mode=1, period_ns=2 * P, watchdog_ms=0, safe_voltage_a_v=11.0), 3),
        (dict(mode=0, period_ns=2 * P, watchdog_ms=0, safe_voltage_a_v=11.0), 2),
        (dict(mode=0, period_ns=P, watchdog_ms=0, safe_voltage_a_v=11.0), 6),
        (dict(mode=0, period_ns=P, watchdog_ms=51, safe_voltage_a_v=5.0), 6),
        (dict(mode=0, period_ns=P, watchdog_ms=50, safe_voltage_a_v=11.0), 7),
        (dict(mode=0, period_ns=P, watchdog_ms=50, safe_voltage_a_v=math.nan), 7),
    ]
    for number, (fields, reason) in enumerate(cases, 1):
        answer = h.send(HELLO, number, safe_voltage_b_v=5.0, **fields)
        assert [(s.msg.type, s.msg.session, s.msg.u.refuse.reason) for s in answer] == [(REFUSE, number, reason)]
        assert answer[0].msg.u.refuse.target_version == 2 and text_of(answer[0].msg.u.refuse.text)
        assert answer[0].to == BRIDGE and h.state == IDLE
    h2 = Harness(lib, modes=SERVES_REALTIME, period_ns=P)
    answer = h2.send(HELLO, 7, mode=0, period_ns=P, watchdog_ms=1, safe_voltage_a_v=0.0, safe_voltage_b_v=10.0)
    assert [s.msg.type for s in answer] == [WELCOME]   # the bounds themselves are taken


def test_a_datagram_of_another_version_gets_refuse_1_with_session_0_and_counts_bad(lib: ctypes.CDLL) -> None:
    version_1 = next(v for v in VECTORS['rejected'] if v['name'] == 'version_1')
    h = Harness(lib)
    answer = h.send(0, 0, raw=bytes.fromhex(version_1['hex']))
    assert [(s.msg.type, s.msg.session, s.msg.u.refuse.reason) for s in answer] == [(REFUSE, 0, 1)]
    assert h.state == IDLE
    _open(h)
    h.send(0, 0, raw=bytes.fromhex(version_1['hex']))
    corrupt = bytearray(encode(lib, message(COMMAND, SESSION, answers=0, valve_a_v=5.0, valve_b_v=5.0)))
    corrupt[20] ^= 0x01
    assert h.send(0, 0, raw=bytes(corrupt)) == []   # F3 before F4: never answered
    h.send(BYE, SESSION, reason=1)
    assert _stats(h)['bad_datagrams'] == 2


def test_a_repeated_hello_is_welcomed_again_and_another_session_is_refused_busy(lib: ctypes.CDLL) -> None:
    h = Harness(lib)
    _open(h)
    again = h.send(HELLO, SESSION, mode=0, period_ns=P, watchdog_ms=50, safe_voltage_a_v=5.0, safe_voltage_b_v=5.0)
    assert [s.msg.type for s in again] == [WELCOME] and h.state == OPEN
    busy = h.send(HELLO, SESSION + 1, mode=0, period_ns=P, watchdog_ms=50, safe_voltage_a_v=5.0,
                  safe_voltage_b_v=5.0)
    assert [(s.msg.type, s.msg.session, s.msg.u.refuse.reason) for s in busy] == [(REFUSE, SESSION + 1, 4)]
    elsewhere = h.send(HELLO, SESSION, sender=(BRIDGE[0], BRIDGE[1] + 1), mode=0, period_ns=P, watchdog_ms=50,
                       safe_voltage_a_v=5.0, safe_voltage_b_v=5.0)
    assert [(s.msg.type, s.msg.u.refuse.reason) for s in elsewhere] == [(REFUSE, 4)]


def test_sample_0_is_resent_every_50_ms_with_the_same_payload_until_a_valid_command(lib: ctypes.CDLL) -> None:
    h = Harness(lib)
    _open(h)
    first = of_type(h.send(START, SESSION), SAMPLE)[0]
    resent = of_type(h.run_until(h.now_ns + 175_000_000), SAMPLE)
    assert len(resent) == 3
    for s in resent:
        assert bytes(s.u.sample) == bytes(first.u.sample) and s.sequence > first.sequence
    assert first.u.sample.applied_index == -1 and first.u.sample.status == 0 and first.u.sample.target_time_ns == 0
    a, b, safe = h.valves()
    assert (a, b, safe) == (5.0, 5.0, True) and h.state == WAITING   # W5


def test_commands_that_fail_c2_c3_c4_are_stale_and_the_newest_valid_one_is_applied(lib: ctypes.CDLL) -> None:
    h = Harness(lib, max_pressure_pa=0.0)
    _open(h)
    h.send(COMMAND, SESSION, answers=0, valve_a_v=5.0, valve_b_v=5.0)    # before START: C2
    h.send(START, SESSION)
    h.send(COMMAND, SESSION, answers=1, valve_a_v=5.0, valve_b_v=5.0)    # a sample not sent: C2
    h.send(COMMAND, SESSION, answers=0, valve_a_v=10.5, valve_b_v=5.0)   # C4
    h.send(COMMAND, SESSION, answers=0, valve_a_v=5.0, valve_b_v=math.nan)   # C4
    h.send(COMMAND, SESSION, answers=0, valve_a_v=4.0, valve_b_v=7.0)    # valid: T0
    assert h.state == RUNNING and h.valves() == (4.0, 7.0, False)
    h.send(COMMAND, SESSION, answers=0, valve_a_v=5.0, valve_b_v=5.0)    # a duplicate: C3
    samples = of_type(h.run_until(h.now_ns + 3 * P + 1), SAMPLE)
    assert [s.u.sample.index for s in samples] == [1, 2, 3]
    assert (samples[0].u.sample.applied_index, samples[0].u.sample.applied_valve_b_v) == (0, 7.0)   # R7
    h.send(COMMAND, SESSION, answers=2, valve_a_v=5.0, valve_b_v=6.0)
    h.send(COMMAND, SESSION, answers=3, valve_a_v=5.0, valve_b_v=6.5)    # newer: replaces it before the tick
    h.send(COMMAND, SESSION, answers=2, valve_a_v=5.0, valve_b_v=6.0)    # older, late: C3
    samples = of_type(h.run_until(h.now_ns + 2 * P), SAMPLE)
    assert h.valves()[1] == 6.5 and samples[-1].u.sample.applied_index == 3
    h.send(BYE, SESSION, reason=1)
    stats = _stats(h)
    assert (stats['commands_applied'], stats['stale_commands']) == (3, 6)


def test_the_watchdog_holds_the_safe_state_within_w_plus_p_of_the_last_command_and_recovers(lib: ctypes.CDLL) -> None:
    h = Harness(lib)
    _open(h)
    t0 = _run_realtime(h, 100)
    last_command_ns = h.now_ns   # the answer to sample 100 went in at this time
    ticks = of_type(h.run_until(last_command_ns + W + 3 * P), SAMPLE)
    safe_from = next(s.u.sample.index - 1 for s in ticks if s.u.sample.status & STATUS_WATCHDOG)   # R7: period k - 1
    tripped_at = t0 + safe_from * P
    assert last_command_ns + W <= tripped_at < last_command_ns + W + P   # W4
    first_safe = next(s.u.sample for s in ticks if s.u.sample.index == safe_from + 1)
    assert first_safe.status & STATUS_SAFE and first_safe.applied_index == -1
    assert (first_safe.applied_valve_a_v, first_safe.applied_valve_b_v) == (5.0, 5.0)
    assert h.valves() == (5.0, 5.0, True)   # the rig itself holds it
    # W3: the first tick after a new valid command takes it
    newest = ticks[-1].u.sample.index
    h.send(COMMAND, SESSION, answers=newest, valve_a_v=5.0, valve_b_v=6.0)
    after = of_type(h.run_until(h.now_ns + 2 * P), SAMPLE)
    assert h.valves() == (5.0, 6.0, False) and not after[-1].u.sample.status & STATUS_SAFE
    h.send(BYE, SESSION, reason=1)
    stats = _stats(h)
    assert stats['watchdog_trips'] == 1
    assert stats['safe_state_periods'] == newest - safe_from + 1


def test_an_overrun_tick_skips_the_indices_it_slept_through_and_counts_them(lib: ctypes.CDLL) -> None:
    h = Harness(lib)
    _open(h)
    t0 = _run_realtime(h, 10)
    h.at(t0 + 14 * P + 400_000)   # ticks 11, 12, 13 never come: the poll is late
    samples = of_type(h.run_until(h.now_ns), SAMPLE)
    assert [s.u.sample.index for s in samples] == [14]   # R4
    assert h.tick_lateness_ns[-1] == 3 * P + 400_000      # late against tick 11, the one it was waiting for
    assert samples[0].u.sample.status & STATUS_OVERRUN and samples[0].u.sample.target_time_ns >= 14 * P
    h.send(BYE, SESSION, reason=1)
    stats = _stats(h)
    # N3: the three ticks that never came; tick 14 has the answer to sample 10, the newest one sent
    assert stats['overruns'] == 3 and stats['missed_periods'] == 3
    assert stats['periods'] == 14


def test_periods_an_overrun_skips_in_the_safe_state_count_as_safe_periods(lib: ctypes.CDLL) -> None:
    """N4 with R4: the valves held the safe state over the periods whose tick never came."""
    h = Harness(lib)
    _open(h)
    t0 = _run_realtime(h, 10)
    samples = of_type(h.run_until(t0 + 70 * P), SAMPLE)
    tripped = next(s.u.sample.index - 1 for s in samples if s.u.sample.status & STATUS_WATCHDOG)
    h.at(t0 + 75 * P + 500_000)   # ticks 71..74 never come
    h.run_until(h.now_ns)
    h.send(BYE, SESSION, reason=1)
    stats = _stats(h)
    assert stats['overruns'] == 4
    assert stats['safe_state_periods'] == (70 - tripped + 1) + 4 + 1


def test_a_session_of_n_periods_ends_with_three_stats_and_bye_0_copies_10_ms_apart(lib: ctypes.CDLL) -> None:
    h = Harness(lib, periods=20)
    _open(h)
    t0 = _run_realtime(h, 19)
    out = h.run_until(t0 + 20 * P + 30_000_000)
    assert max(s.u.sample.index for s in of_type(h.sent, SAMPLE)) == 19   # R6: samples 0..N-1
    ends = [(s.msg.type, s.at_ns) for s in out if s.msg.type in (STATS, BYE)]
    assert [k for k, _ in ends] == [STATS, BYE] * 3
    times = [t for k, t in ends if k == BYE]
    assert [t - times[0] for t in times] == [0, 10_000_000, 20_000_000]   # X3
    assert {b.u.bye.reason for b in of_type(out, BYE)} == {0} and h.state == IDLE
    stats = _stats(h)
    assert (stats['periods'], stats['commands_applied'], stats['missed_periods']) == (20, 20, 0)
    # S3: what comes of the closed session is dropped unanswered; S4: an unknown one is refused 5
    assert h.send(COMMAND, SESSION, answers=19, valve_a_v=5.0, valve_b_v=5.0) == []
    refused = h.send(START, 99)
    assert [(s.msg.type, s.msg.session, s.msg.u.refuse.reason) for s in refused] == [(REFUSE, 99, 5)]


def test_lockstep_answers_each_valid_command_with_the_next_sample_at_once(lib: ctypes.CDLL) -> None:
    h = Harness(lib, modes=SERVES_LOCKSTEP, periods=5)
    _open(h, mode=1, watchdog_ms=20)
    waiting = of_type(h.send(START, SESSION), SAMPLE)[0]
    for k in range(5):
        assert waiting.u.sample.index == k and waiting.u.sample.target_time_ns == k * P   # L2
        h.at(h.now_ns + 30_000_000)   # slower than the watchdog: lockstep has none (L5)
        out = h.send(COMMAND, SESSION, answers=k, valve_a_v=5.0, valve_b_v=5.5)
        if k < 4:
            waiting = of_type(out, SAMPLE)[0]
            assert waiting.u.sample.applied_index == k and waiting.u.sample.status == 0
    assert [b.u.bye.reason for b in of_type(h.sent, BYE)] == [0]   # L4: no sample 5
    stats = _stats(h)
    assert (stats['periods'], stats['commands_applied'], stats['watchdog_trips']) == (5, 5, 0)
    assert stats['latency_p50_us'] == 30_000


def test_a_chamber_above_the_hard_limit_vents_whatever_the_command(lib: ctypes.CDLL) -> None:
    h = Harness(lib, max_pressure_pa=500_000.0)
    _open(h)
    t0 = _run_realtime(h, 5)
    lib.harness_set_pressures(300_000.0, 520_000.0)
    samples = of_type(h.run_until(t0 + 7 * P), SAMPLE)
    a, b, _ = h.valves()
    assert (a, b) == (5.0, 0.0)   # V1: valve B held at the venting voltage, A as commanded
    assert samples[-1].u.sample.status & STATUS_VENTING and samples[-1].u.sample.applied_valve_b_v == 0.0


def test_the_bridges_bye_ends_the_session_with_bye_1_and_the_safe_state(lib: ctypes.CDLL) -> None:
    h = Harness(lib)
    _open(h)
    _run_realtime(h, 3)
    out = h.send(BYE, SESSION, reason=1)
    assert [b.u.bye.reason for b in of_type(out, BYE)] == [1] and h.state == ENDING
    assert h.valves() == (5.0, 5.0, True)   # X2
    assert h.send(BYE, SESSION, reason=1) == []   # its own late copies: dropped (S3)
