"""The per-period data flow's pieces: the CDR codec against rclpy's serializer, the reference preview."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from pneumatic_arc.cdr import Codec
from pneumatic_arc.experiment import scenario
from pneumatic_arc.experiment.motion import make_motion
from pneumatic_arc.experiment.preview import Preview, PreviewBuffer, make_preview
from pneumatic_arc.nodes.batches import PointBatch
from pneumatic_arc.realtime import CpuMeter, RealtimeRequest

MESSAGES = ('RigSample', 'RigTruth', 'PressureEstimates', 'ValveCommand', 'ArcState', 'PidState', 'MotionArcState',
            'MotionPidState')


@pytest.mark.parametrize('name', MESSAGES)
def test_codec_bytes_are_what_rclpy_reads_and_writes(name: str) -> None:
    """A second implementation of CDR (rclpy's generated type support) reads our bytes and writes them back."""
    msg_module = pytest.importorskip('pneumatic_arc_msgs.msg')
    serialization = pytest.importorskip('rclpy.serialization')
    codec = Codec(name)
    rng = np.random.default_rng(3)
    values: list[float | bool | int] = []
    for n in codec.names:
        kind = next(t for t, f in codec.fields if n == f or n.startswith(f + '.')).partition('[')[0]
        values.append(bool(rng.integers(2)) if kind == 'bool' else int(rng.integers(2**32)) if kind == 'uint32'
                      else float(rng.normal() * 1e5))
    stamp_ns = 12_345_678_901_234
    data = codec.pack(stamp_ns, *values)
    msg = serialization.deserialize_message(data, getattr(msg_module, name))
    assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == stamp_ns
    again = serialization.serialize_message(msg)
    assert len(again) == len(data)
    ns, view = codec.unpack(again)
    assert ns == stamp_ns and tuple(view) == tuple(values)
    msg.header.frame_id = 'rig_frame'  # a peer with a frame_id: other offsets, same values
    ns, view = codec.unpack(serialization.serialize_message(msg))
    assert ns == stamp_ns and tuple(view) == tuple(values)


def test_codec_refuses_a_variable_length_type() -> None:
    with pytest.raises(ValueError, match='ReferencePreview is not a fixed-size'):
        Codec('ReferencePreview')


def _preview(start_k: int, values: list[float]) -> Preview:
    arr = np.array(values)
    return Preview(start_k * 1_000_000, 1_000_000, arr, arr / 10.0, arr * 0.0)


def test_a_preview_whose_message_left_the_motion_empty_samples_nan_for_it() -> None:
    """A ReferencePreview whose publisher fills only the pressure (the motion's arrays empty, as a message
    left at its defaults has them) still gives the pressure, and NaN for the motion's derivatives."""
    arr = np.array([3e5, 3.1e5])
    buf = PreviewBuffer()
    buf.add(Preview(0, 1_000_000, arr, arr / 10.0, np.array([0.1, 0.1]), np.zeros(0), np.zeros(0), np.zeros(0)))
    sampled = buf.sample(1_000_000)
    assert sampled is not None and sampled[:3] == (3.1e5, 3.1e4, 0.1)
    assert all(math.isnan(v) for v in sampled[3:])


def test_preview_buffer_newer_replaces_older_from_its_first_point() -> None:
    buf = PreviewBuffer()
    assert buf.sample(0) is None
    buf.add(_preview(0, [1.0, 2.0, 3.0, 4.0, 5.0]))
    assert (buf.sample(1_000_000) or ())[:3] == (2.0, 0.2, 0.0)
    buf.add(_preview(3, [30.0]))  # shorter and newer: points 3.. of the older one are gone
    assert (buf.sample(2_000_000) or ())[:3] == (3.0, 0.3, 0.0)
    sampled = buf.sample(3_000_000)
    assert sampled is not None and sampled[:3] == (30.0, 3.0, 0.0)
    assert all(math.isnan(v) for v in sampled[3:])  # a preview that carries no motion derivatives
    assert buf.sample(4_000_000) is None  # the older preview's point 4 was replaced, and nothing covers it
    assert buf.sample(5_000_000) is None


@pytest.mark.parametrize(('name', 'first'), [('sine_moving', 4321), ('step_moving', 980), ('step_moving', 3990)])
def test_preview_points_are_the_runners_reference_samples(name: str, first: int) -> None:
    """Point i of a preview from step k0 is reference.sample((k0 + i) * T): what the in-process runner computes
    (the preview's compiled loops against the point-by-point calls; across the step's start and the motion's)."""
    from pathlib import Path

    sc = scenario.load(Path(__file__).resolve().parents[1] / 'config' / 'scenarios' / f'{name}.yaml')
    ref = sc.reference()
    motion = make_motion(sc)
    p = make_preview(ref, motion, first, 50, sc.period_s, 1_000_000)
    for i in range(50):
        t = (first + i) * sc.period_s
        assert (p.pressure_pa[i], p.rate_pa_per_s[i]) == ref.sample(t)
        x_d = motion.desired_position(t)
        assert p.position_m[i] == x_d or (x_d is None and math.isnan(p.position_m[i]))
    assert p.end_ns == (first + 50) * 1_000_000


def test_cpu_meter_counts_from_warm_up_and_real_time_request_is_validated() -> None:
    meter = CpuMeter(warmup=10, every=5)
    for k in range(200):
        sum(range(2000))  # some CPU per period
        meter.tick(k)
    assert meter.periods == 185  # from period 10 to the last reading at 195
    assert meter.ms_per_period is not None and meter.ms_per_period > 0.0
    with pytest.raises(ValueError, match='realtime_priority = 99 is impossible'):
        RealtimeRequest(priority=99)
    with pytest.raises(ValueError, match='names CPUs this machine lacks'):
        RealtimeRequest(cpus=(4096,))
    with pytest.raises(ValueError, match='exclude each other'):
        RealtimeRequest(background=True, priority=10)
    with pytest.raises(ValueError, match='timer_slack_ns = -1 is impossible'):
        RealtimeRequest(timer_slack_ns=-1)


def test_the_timer_slack_asked_for_is_the_one_the_kernel_reports_for_the_thread() -> None:
    """The kernel's own account (/proc/<pid>/timerslack_ns) must show what the set-up asked for, and 0
    must leave the inherited slack alone. In child processes, since it changes the thread."""
    code = '''
import sys
from pneumatic_arc.realtime import RealtimeRequest, set_up
report = set_up(RealtimeRequest(timer_slack_ns=int(sys.argv[1]), freeze_gc=False))
with open('/proc/self/timerslack_ns') as f:
    print(report.timer_slack_ns, int(f.read()), report.refused)
'''
    def run(ns: int) -> list[str]:
        out = subprocess.run([sys.executable, '-c', code, str(ns)], capture_output=True, text=True, check=True,
                             timeout=60)
        return out.stdout.strip().split(maxsplit=2)

    with open('/proc/self/timerslack_ns') as f:
        inherited = int(f.read())
    assert run(1000) == ['1000', '1000', '[]']
    assert run(0) == [str(inherited), str(inherited), '[]']


def test_background_puts_every_thread_of_the_process_on_sched_idle() -> None:
    """Linux keeps the policy per thread: a thread started before the set-up (as the DDS threads
    are) must end up on SCHED_IDLE too, and one started after inherits it. In a child process,
    since it changes the process."""
    code = '''
import os, threading, time
from pneumatic_arc.realtime import RealtimeRequest, set_up
before = threading.Thread(target=time.sleep, args=(2.0,), daemon=True)
before.start()
report = set_up(RealtimeRequest(background=True, freeze_gc=False))
after = threading.Thread(target=time.sleep, args=(2.0,), daemon=True)
after.start()
tids = [int(t) for t in os.listdir('/proc/self/task')]
print(report.scheduler, len(tids), sorted({os.sched_getscheduler(t) == os.SCHED_IDLE for t in tids}))
'''
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True, timeout=60)
    scheduler, threads, idle = out.stdout.split(maxsplit=2)
    assert scheduler == 'SCHED_IDLE'
    assert int(threads) >= 3  # the main thread, the two above (and any a library started)
    assert idle.strip() == '[True]'


def test_a_point_batch_sends_every_point_once_at_its_period_through_gaps() -> None:
    """rclpy's own type support reads the batches back: every point added, at its stamp, in order,
    with a three-value C_q point split across its array as the message says (point i at 3i..3i+2)."""
    msg_module = pytest.importorskip('pneumatic_arc_msgs.msg')
    serialization = pytest.importorskip('rclpy.serialization')
    period_ns = 1_000_000
    sent: list[bytes] = []
    batch = PointBatch('ArcState', period_ns, sent.append)
    steps = [*range(0, 13), *range(15, 27), 40]  # a gap of two periods, then one of thirteen
    added = {}
    for k in steps:
        point = (k * 1.0, k + 0.1, k + 0.2, k + 0.3, k + 0.4, k + 0.5, k + 0.6, k + 0.7, k + 0.8,
                 -k - 0.6, -k - 0.7, -k - 0.8, k * 1e-6, k % 10 * 1.0, k % 3 == 0)
        batch.add(k * period_ns, point)
        added[k] = point
    batch.flush()
    batch.flush()  # nothing held: nothing sent
    got = {}
    for data in sent:
        msg = serialization.deserialize_message(data, msg_module.ArcState)
        first = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert msg.period_ns == period_ns and 1 <= msg.count <= msg_module.ArcState.POINTS
        for i in range(msg.count):
            k = (first + i * msg.period_ns) // period_ns
            assert k not in got
            got[k] = (msg.error_pa[i], msg.q_md_kg_per_s[i], msg.q_mda_kg_per_s[i], msg.q_mds1_kg_per_s[i],
                      msg.q_mds2_kg_per_s[i], msg.d_p0_hat_pa_per_s[i], *msg.cq_charging[3 * i:3 * i + 3],
                      *msg.cq_discharging[3 * i:3 * i + 3], msg.effective_area_m2[i], msg.voltage_v[i],
                      msg.saturated[i])
    assert got == added
    # 0-9 | 10-12 (the gap) | 15-24 | 25-26 (the gap) | 40 (flushed)
    assert len(sent) == 5
    with pytest.raises(ValueError, match='holds 15 values, not 2'):
        batch.add(50 * period_ns, (1.0, 2.0))
    with pytest.raises(ValueError, match='not a batched'):
        PointBatch('ValveCommand', period_ns, sent.append)
    # the session's last step sends what is held, without a flush: 0-9 | 10-12
    ends: list[bytes] = []
    last = PointBatch('RigTruth', period_ns, ends.append, last_ns=12 * period_ns)
    for k in range(13):
        last.add(k * period_ns, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0))
    counts = [serialization.deserialize_message(d, msg_module.RigTruth).count for d in ends]
    assert counts == [10, 3]
