"""The per-period messages' CDR codecs and header stamps (integer nanoseconds of session time)."""

from __future__ import annotations

from builtin_interfaces.msg import Time

from pneumatic_arc.cdr import Codec

SAMPLE = Codec('RigSample')
ESTIMATES, VALVE = Codec('PressureEstimates'), Codec('ValveCommand')
NANOSECONDS = 1_000_000_000


def stamp(ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=ns // NANOSECONDS, nanosec=ns % NANOSECONDS)


def stamp_ns(t: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(t.sec) * NANOSECONDS + int(t.nanosec)


