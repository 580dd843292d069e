"""The per-period messages' CDR codecs and header stamps (integer nanoseconds of session time).

Session time is the graph's clock: period k is stamped k T from 0, the bridge publishes it on /clock,
and every node of a session runs with ``use_sim_time`` (docs/graph.md, "Time"), so a stamp and a
node's clock agree, in lockstep and in real time alike. What is about wall time (the /diagnostics
timer, the recorder's look for its publishers) runs on :func:`steady_clock`."""

from __future__ import annotations

import struct

from builtin_interfaces.msg import Time
from rclpy.clock import Clock, ClockType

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


def steady_clock() -> Clock:
    """A monotonic clock for a node's timers that keep wall time whatever ``use_sim_time`` says."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def header_stamp_ns(cdr: bytes) -> int:
    """The header stamp of a serialized message that starts with std_msgs/Header.

    After the 4-byte encapsulation header (little-endian CDR) come int32 sec, uint32 nanosec.
    """
    sec, nanosec = struct.unpack_from('<iI', cdr, 4)
    return sec * NANOSECONDS + nanosec
