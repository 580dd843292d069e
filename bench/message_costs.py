"""`make bench`, part: what one message costs between two rclpy processes on this machine.

The floor under the graph's CPU per period (docs/graph.md, "What one period costs"): a period's
cost is mostly messages, and a message costs the publisher its publication and every receiving
process a wake-up of its middleware thread, plus one of its executor when it has a callback. Four
child processes measure it at 1 kHz with the real-time sessions' QoS (best effort), CPU time per
message from ``time.process_time`` (every thread of the process):

- ``idle``: a loop that sleeps to each 1 ms deadline in ``spin_once`` and publishes nothing (what
  the bridge's clock costs with no message);
- ``pub``: the same loop publishing one RigSample (raw CDR) a period to the two subscribers below;
- ``callback``: a subscriber called back for each message (EventsExecutor);
- ``taken``: a taken subscription (:func:`pneumatic_arc.nodes.inputs.taken_subscription`) read
  every 10 ms: the middleware's receiving thread only.

Run alone: ``python bench/message_costs.py`` (prints one line per role and the JSON).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

MESSAGES = 3000
WARM_UP = 300
"""Messages a subscriber lets pass before it starts counting CPU."""
TOPIC = 'bench/message_cost'


def child(role: str) -> dict[str, float]:
    import rclpy
    from pneumatic_arc_msgs.msg import RigSample
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    from pneumatic_arc.nodes.inputs import give_back, take_raw, taken_subscription

    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
    rclpy.init()
    node = rclpy.create_node(f'message_cost_{role}')
    if role == 'taken':
        sub = taken_subscription(node, RigSample, TOPIC, qos)
    elif role == 'callback':
        got: list[float] = [0, 0.0]

        def on_message(_data: bytes) -> None:
            got[0] += 1
            if got[0] == WARM_UP:
                got[1] = time.process_time()
        node.create_subscription(RigSample, TOPIC, on_message, qos, raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    monotonic = time.monotonic
    result: dict[str, float] = {}
    if role in ('idle', 'pub'):
        pub = node.create_publisher(RigSample, TOPIC, qos)
        data = serialize_message(RigSample())
        waited = monotonic()
        while role == 'pub' and pub.get_subscription_count() < 2 and monotonic() - waited < 20.0:
            executor.spin_once(timeout_sec=0.05)
        time.sleep(1.0)  # the subscribers' discovery settles
        cpu, start = time.process_time(), monotonic()
        for k in range(MESSAGES):
            if role == 'pub':
                pub.publish(data)
            deadline = start + (k + 1) * 1e-3
            while (remaining := deadline - monotonic()) > 0.0:
                executor.spin_once(timeout_sec=remaining)
        result = {'us_per_period': (time.process_time() - cpu) / MESSAGES * 1e6}
    else:
        count, cpu, last = 0, 0.0, monotonic()
        while monotonic() - last < (1.0 if count else 30.0):
            if role == 'callback':
                executor.spin_once(timeout_sec=0.1)
                new = int(got[0]) - count
            else:
                time.sleep(0.01)
                new = sum(1 for _ in take_raw(sub))
                if count < WARM_UP <= count + new:
                    cpu = time.process_time()
            if new:
                count += new
                last = monotonic()
        cpu = got[1] if role == 'callback' else cpu
        result = {'us_per_message': (time.process_time() - cpu) / max(1, count - WARM_UP) * 1e6, 'messages': count}
        if role == 'taken':
            give_back(node, [sub])
    node.destroy_node()
    rclpy.shutdown()
    return result


def measure() -> dict[str, float]:
    """Run the four roles (the idle loop alone, then the publisher with both subscribers)."""
    env = dict(os.environ, ROS_DOMAIN_ID='93', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    here = str(Path(__file__).resolve())

    def start(role: str) -> subprocess.Popen[str]:
        return subprocess.Popen([sys.executable, here, '--child', role], env=env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)

    def answer(proc: subprocess.Popen[str]) -> dict[str, float]:
        out, _ = proc.communicate(timeout=120)
        return json.loads(out.strip().splitlines()[-1])

    costs = {'idle_loop_us': answer(start('idle'))['us_per_period']}
    subs = [start('callback'), start('taken')]
    publish = answer(start('pub'))['us_per_period']
    callback, taken = (answer(p) for p in subs)
    costs.update(publish_us=publish - costs['idle_loop_us'], callback_us=callback['us_per_message'],
                 taken_us=taken['us_per_message'])
    return costs


def main() -> None:
    if len(sys.argv) == 3 and sys.argv[1] == '--child':
        print(json.dumps(child(sys.argv[2])))
        return
    costs = measure()
    print(f'  a 1 kHz loop sleeping to its deadlines, no message: {costs["idle_loop_us"]:5.1f} µs CPU a period')
    print(f'  one publication (raw CDR, two subscriber processes): {costs["publish_us"]:5.1f} µs in the publisher')
    print(f'  one message received with a callback:                {costs["callback_us"]:5.1f} µs in the receiver')
    print(f'  one message received by a taken subscription:        {costs["taken_us"]:5.1f} µs in the receiver')
    print(json.dumps(costs))


if __name__ == '__main__':
    main()
