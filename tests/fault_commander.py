"""Commands faults to a flying plant (tests/test_fault_events.py): a separate process with its own
rclpy, as ``ros2 param set /plant ...`` would be.

Each step is sent with SetParameters once the plant's odometry has reached the step's ``at_s``;
the plant's events (the latched ``events`` topic) are collected until ``events`` of them have
arrived (or ``timeout_s``). Prints one JSON line: each step's result (successful, reason, the
odometry stamp it was sent at) and the events received.

    python fault_commander.py '<json: {"steps": [{"at_s": 0.5, "set": {"faults.x": 0.2}}],
                                       "events": 1, "timeout_s": 60}>'
"""

from __future__ import annotations

import json
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from heli_msgs_py.wire import codecs, topics


def main() -> int:
    spec = json.loads(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node("fault_commander")
    newest = {"stamp_ns": -1}
    events: list[dict] = []

    def on_odom(msg):
        newest["stamp_ns"] = max(newest["stamp_ns"], codecs.odometry_stamp(msg))

    def on_events(msg):
        events.extend(codecs.decode_fault_events(msg)[1])

    node.create_subscription(Odometry, topics.ODOMETRY, on_odom,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.VOLATILE))
    node.create_subscription(DiagnosticArray, topics.FAULT_EVENTS, on_events, topics.EVENTS_QOS)
    client = node.create_client(SetParameters, "/plant/set_parameters")
    deadline = time.monotonic() + float(spec.get("timeout_s", 60))
    out = {"steps": [], "events": events}
    try:
        if not client.wait_for_service(timeout_sec=max(1.0, deadline - time.monotonic())):
            out["error"] = "no /plant/set_parameters"
            return 1
        for step in spec["steps"]:
            while newest["stamp_ns"] < step["at_s"] * 1e9 and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.01)
            req = SetParameters.Request(parameters=[
                Parameter(k, value=v).to_parameter_msg() for k, v in step["set"].items()])
            sent_at = newest["stamp_ns"]
            future = client.call_async(req)
            rclpy.spin_until_future_complete(node, future,
                                             timeout_sec=max(0.1, deadline - time.monotonic()))
            results = future.result().results if future.result() is not None else []
            ok = bool(results) and all(r.successful for r in results)
            out["steps"].append({"sent_at_ns": sent_at, "successful": ok,
                                 "reasons": [r.reason for r in results]})
        while len(events) < int(spec.get("events", 0)) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        print(json.dumps(out), flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
