"""The floor of the lockstep benchmark: a bare rclpy round-trip chain, one process per role.

Lockstep's serial path per control step is plant → observer → controller → plant
(odometry, then disturbance/estimate, then command/actuators; the trajectory's
reference runs beside the observer, not after it): three hops. This chain has
the same three hops, the same message types (nav_msgs/Odometry,
geometry_msgs/AccelStamped, sensor_msgs/JointState), the same QoS
(topics.LOCKSTEP_QOS), the same executor and spin loop (node_runtime.run_node),
and does no computation: each relay copies the stamp into a message built once
at start and publishes it. The wall time per step of this chain is what rclpy and
DDS cost on this machine before any of our code runs.

    python -m heli_control.tools.rclpy_floor --role plant --steps N --result FILE
    python -m heli_control.tools.rclpy_floor --role observer
    python -m heli_control.tools.rclpy_floor --role controller

(each optionally followed by ``--ros-args ...``).

The plant role times ``--steps`` round trips after ``--warmup`` (discovery and the
first deliveries are not counted) and writes FILE (JSON: steps, wall_s, step_us,
the wall-clock window as time.time(), its own CPU s) and exits; it gives up
(exit code 3) after ``--timeout`` s without traffic, so it never hangs. The
relays spin until SIGINT (heli_control.tools.bench_measure_floors stops them with
heli_control.graph.processes.stop_all, the graph's own stop).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState

from heli_msgs_py.runtime.node_runtime import run_node, wall_timer
from heli_msgs_py.wire import codecs, topics

ODOMETRY = "bench_floor/odometry"
ESTIMATE = "bench_floor/estimate"
COMMAND = "bench_floor/command"
PERIOD_NS = 1_000_000   # stamps as the lockstep graph's at 1 kHz (only their identity matters)


class FloorPlant(Node):
    """Publishes odometry k, waits for the command stamped k, publishes odometry k+1."""

    def __init__(self, steps: int, warmup: int, result: str, timeout_s: float):
        super().__init__("floor_plant")
        self.steps, self.warmup, self.result, self.timeout_s = steps, warmup, result, timeout_s
        self.pub = self.create_publisher(Odometry, ODOMETRY, topics.LOCKSTEP_QOS)
        self.sub = self.create_subscription(JointState, COMMAND, self._on_command,
                                            topics.LOCKSTEP_QOS)
        self.msg = Odometry()
        self.msg.header.frame_id = topics.WORLD_FRAME
        self.msg.child_frame_id = topics.BODY_FRAME
        self.k = 0
        self.started = False
        self.finished = False
        self.exit_code = 0
        self._last_traffic = time.monotonic()
        self._t0 = self._cpu0 = self._wall0 = None
        wall_timer(self, 0.01, self._tick)

    def _publish(self) -> None:
        self.msg.header.stamp = codecs.stamp_from_ns(self.k * PERIOD_NS)
        self.pub.publish(self.msg)

    def _tick(self) -> None:
        if self.finished:
            return
        if not self.started:
            # Our two ends matched; the observer→controller link is covered by transient-local
            # and the warm-up.
            if self.pub.get_subscription_count() >= 1 and self.sub.get_publisher_count() >= 1:
                self.started = True
                self._last_traffic = time.monotonic()
                self._publish()
            elif time.monotonic() - self._last_traffic > self.timeout_s:
                self._fail("the relays (observer, controller roles) never matched")
        elif time.monotonic() - self._last_traffic > self.timeout_s:
            self._fail(f"no command for step {self.k} within {self.timeout_s:g} s")

    def _fail(self, why: str) -> None:
        print(f"rclpy_floor: {why}", file=sys.stderr)
        self.exit_code, self.finished = 3, True

    def _on_command(self, msg: JointState) -> None:
        if self.finished or codecs.ns_from_stamp(msg.header.stamp) != self.k * PERIOD_NS:
            return  # a transient-local replay of an old step
        self._last_traffic = time.monotonic()
        if self.k == self.warmup:
            self._t0, self._cpu0, self._wall0 = (time.perf_counter(), time.process_time(),
                                                 time.time())
        elif self.k == self.warmup + self.steps:
            wall = time.perf_counter() - self._t0
            doc = {"steps": self.steps, "warmup": self.warmup, "wall_s": wall,
                   "step_us": 1e6 * wall / self.steps,
                   "window_time_s": [self._wall0, time.time()],
                   "plant_cpu_s": time.process_time() - self._cpu0}
            with open(self.result, "w") as fh:
                json.dump(doc, fh)
            self.finished = True
            return
        self.k += 1
        self._publish()


class FloorRelay(Node):
    """Receives one message type, publishes the next one of the chain with the same stamp."""

    def __init__(self, name: str, in_type, in_topic: str, out_msg, out_topic: str):
        super().__init__(name)
        self.out = out_msg
        self.pub = self.create_publisher(type(out_msg), out_topic, topics.LOCKSTEP_QOS)
        self.create_subscription(in_type, in_topic, self._on_msg, topics.LOCKSTEP_QOS)
        self.next_ns = 0

    def _on_msg(self, msg) -> None:
        stamp = codecs.ns_from_stamp(msg.header.stamp)
        if stamp < self.next_ns:
            return  # replayed (transient-local): the graph's nodes drop these too
        self.next_ns = stamp + PERIOD_NS
        self.out.header.stamp = msg.header.stamp
        self.pub.publish(self.out)


def observer_relay() -> FloorRelay:
    out = AccelStamped()
    out.header.frame_id = topics.WORLD_FRAME
    return FloorRelay("floor_observer", Odometry, ODOMETRY, out, ESTIMATE)


def controller_relay() -> FloorRelay:
    # names and 4 positions, as the controller sends
    out = codecs.encode_command([0.0, 0.0, 0.0, 0.0], 0)
    return FloorRelay("floor_controller", AccelStamped, ESTIMATE, out, COMMAND)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m heli_control.tools.rclpy_floor",
        description="One role of the bare rclpy round-trip chain (benchmark floor).")
    p.add_argument("--role", choices=["plant", "observer", "controller"], required=True)
    p.add_argument("--steps", type=int, default=2000, help="timed round trips (plant role)")
    p.add_argument("--warmup", type=int, default=200,
                   help="round trips before timing starts (plant role)")
    p.add_argument("--result", help="JSON file for the plant role's timing (required for it)")
    p.add_argument("--timeout", type=float, default=30.0,
                   help="plant role: give up after this long without traffic (s)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ours = argv[:argv.index("--ros-args")] if "--ros-args" in argv else argv
    args = build_parser().parse_args(ours)
    if args.role == "plant":
        if not args.result:
            print("error: --result FILE is required for --role plant", file=sys.stderr)
            return 2
        if args.steps < 1 or args.warmup < 0:
            print("error: --steps must be >= 1 and --warmup >= 0", file=sys.stderr)
            return 2
        factory = lambda: FloorPlant(args.steps, args.warmup, args.result, args.timeout)  # noqa: E731
    else:
        factory = observer_relay if args.role == "observer" else controller_relay
    return run_node(factory, ["rclpy_floor", *argv])


if __name__ == "__main__":
    raise SystemExit(main())
