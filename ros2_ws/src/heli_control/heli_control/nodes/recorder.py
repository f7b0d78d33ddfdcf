"""``ros2 run heli_control recorder``: records every topic of a run into a rosbag2 MCAP bag.

Subscribes *raw* (the serialized CDR bytes as received, never re-serialised)
to every topic of the stack (:mod:`heli_msgs_py.wire.topics`, ``/clock`` included)
plus ``run/params``, a latched std_msgs/String this node publishes with every
run parameter (JSON), so a bag alone is enough to recompute the run's metrics.
Writes ``bag_path``/metadata.yaml and ``bag_path``/<name>_0.mcap with
:class:`heli_control.recording.bag_io.BagWriter`: log time = DDS reception time,
publish time = DDS source timestamp (both system clock, ns), the publisher's
sequence number, and per topic the QoS its publishers offer.

Readiness: odometry is subscribed *last*, once every other topic has a
publisher matched (or after ``ready_timeout_s``), so a plant that waits for
``timing.expected_subscribers`` odometry subscribers starts only when the
recorder can see the whole run.

Crash safety: chunks of ``chunk_size`` bytes, closed early every
``flush_period_s``; after a SIGKILL ``heli_bag repair`` recovers everything up
to the last closed chunk. SIGINT/SIGTERM: drain what is still queued, then
finish the file (summary, indexes) and write metadata.yaml.

``flow_control`` (off by default): in lockstep, report progress on
``run/progress`` as the monitor does, so the plant never runs more than
``topics.LOCKSTEP_WINDOW`` steps ahead of the recorder. Not needed for
completeness (the recorder's readers keep 2000 samples per topic), and with it
a dead recorder stalls the run.

``fault.kill_after_messages`` (tests only): SIGKILL itself after writing that
many messages, to measure what a crash loses.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from heli_control.nodes.common import declare_run_parameters
from heli_control.recording import bag_io
from heli_msgs_py.params.param_file import ParameterError
from heli_msgs_py.runtime.node_params import current_values
from heli_msgs_py.runtime.node_runtime import shutdown, wall_timer
from heli_msgs_py.wire import codecs, topics

RUN_PARAMS = "run/params"   # std_msgs/String (JSON), latched: the run's parameters

#: (relative name, type, QoS class): every topic of a run.
RECORDED = [
    (topics.ODOMETRY, Odometry, "data"),
    (topics.REFERENCE, MultiDOFJointTrajectory, "data"),
    (topics.DISTURBANCE_ESTIMATE, AccelStamped, "data"),
    (topics.DISTURBANCE_TRUE, AccelStamped, "data"),
    (topics.COMMAND, JointState, "data"),
    (topics.COMMAND_ARRAY, Float64MultiArray, "data"),
    (topics.PLANT_STATUS, String, "status"),
    (topics.MONITOR_STATUS, String, "status"),
    (topics.CONTROLLER_STATUS, String, "status"),
    (topics.RUN_PROGRESS, String, "status"),
    (topics.DIAGNOSTICS, DiagnosticArray, "status"),
    (topics.CLOCK, Clock, "clock"),
    (RUN_PARAMS, String, "status"),
    # issue 7: markers and setpoint decisions; external setpoints ("setpoint": recorded when someone
    # publishes them, not waited for, as they come from outside the stack)
    (topics.MARKERS, MarkerArray, "data"),
    (topics.SETPOINT_STATUS, String, "status"),
    (topics.SETPOINT_POSE, PoseStamped, "setpoint"),
    (topics.SETPOINT_PATH, Path, "setpoint"),
    (topics.SETPOINT_TRAJECTORY, MultiDOFJointTrajectory, "setpoint"),
]

#: Deep reader histories: the recorder must not lose a sample while it is busy.
RECORDER_DEPTH = 2000
#: Pause between batches (s): a few ms of messages per batch, far below RECORDER_DEPTH.
BATCH_PAUSE_S = 0.002


def subscription_qos(kind: str, mode: str) -> QoSProfile:
    """Compatible with what the stack's publishers offer, with a deep history."""
    if kind == "data":
        durability = topics.data_qos(mode).durability
    elif kind == "setpoint":
        durability = topics.SETPOINT_QOS.durability
    elif kind == "status":
        durability = DurabilityPolicy.TRANSIENT_LOCAL
    else:  # /clock: the plant's default publisher QoS
        durability = DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORDER_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


class RecorderNode(Node):
    def __init__(self):
        super().__init__("recorder")
        self.cfg, self.timing, names = declare_run_parameters(self)
        ro = ParameterDescriptor(read_only=True)
        self.declare_parameter("bag_path", "", ParameterDescriptor(
            description="bag directory to create (required)", read_only=True))
        self.declare_parameter("chunk_size", bag_io.DEFAULT_CHUNK_SIZE, ParameterDescriptor(
            description="uncompressed bytes per MCAP chunk (what a crash can lose)", read_only=True))
        self.declare_parameter("compression", "zstd", ParameterDescriptor(
            description="chunk compression: zstd | lz4 | none", read_only=True))
        self.declare_parameter("flush_period_s", 0.25, ParameterDescriptor(
            description="close the open chunk and hand it to the kernel at least this often (s)", read_only=True))
        self.declare_parameter("fsync", True, ParameterDescriptor(
            description="fsync the bag at every periodic flush", read_only=True))
        self.declare_parameter("overwrite", False, ParameterDescriptor(
            description="replace an existing bag at bag_path", read_only=True))
        self.declare_parameter("ready_timeout_s", 5.0, ParameterDescriptor(
            description="subscribe odometry after this long even if some topic has no publisher (s)",
            read_only=True))
        self.declare_parameter("flow_control", False, ParameterDescriptor(
            description="lockstep: report progress on run/progress so the plant never runs more than "
                        "topics.LOCKSTEP_WINDOW steps ahead of the recorder (then a dead recorder stalls the run)",
            read_only=True))
        self.declare_parameter("fault.kill_after_messages", 0, ro)
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        path = g("bag_path")
        if not path:
            raise ParameterError("parameter 'bag_path': required (the bag directory to create)")
        if not g("flush_period_s") > 0:
            raise ParameterError("parameter 'flush_period_s': must be > 0")
        self.fsync = bool(g("fsync"))
        self.kill_after = int(g("fault.kill_after_messages"))
        self.ready_timeout_s = float(g("ready_timeout_s"))
        try:
            self.bag = bag_io.BagWriter(path, chunk_size=int(g("chunk_size")), compression=str(g("compression")),
                                        overwrite=bool(g("overwrite")))
        except bag_io.BagError as exc:
            raise ParameterError(str(exc)) from exc
        params = current_values(self, names)
        self.run_info = {"parameters": params, "namespace": self.get_namespace(), "mode": self.timing.mode,
                         "controller": self.cfg.controller, "scenario": self.cfg.scenario, "seed": self.cfg.seed,
                         "variant": self.cfg.variant}
        info_json = json.dumps(self.run_info, sort_keys=True)
        try:
            self.bag.add_metadata(bag_io.RUN_METADATA, {
                "run_params": json.dumps(params, sort_keys=True), "namespace": self.get_namespace(),
                "mode": self.timing.mode, "controller": self.cfg.controller, "scenario": self.cfg.scenario,
                "seed": str(self.cfg.seed), "variant": self.cfg.variant,
                "started_at_ns": str(time.time_ns())})
        except OSError as exc:
            raise ParameterError(f"cannot write {self.bag.path}: {exc.strerror or exc}") from exc
        self.finished = False
        self.exit_code = 0
        self.count = 0
        self._since_flush = 0
        self.failed: str | None = None
        self.types = {}
        self.subs = {}
        self._t0 = time.monotonic()
        self.flow_control = bool(g("flow_control")) and self.timing.mode == "lockstep"
        self._acked = -1
        self.pub_progress = None
        if self.flow_control:
            self.pub_progress = self.create_publisher(String, topics.RUN_PROGRESS, topics.LOCKSTEP_QOS)
        self.pub_params = self.create_publisher(String, RUN_PARAMS, topics.STATUS_QOS)
        self.pub_params.publish(String(data=info_json))
        recorded = list(RECORDED)
        if self.cfg.faults.affects_measurement:
            recorded.append((topics.ODOMETRY_TRUE, Odometry, "data"))
        for name, cls, kind in recorded:
            full = self.resolve_topic_name(name)
            self.types[full] = (bag_io.type_name_of(cls), cls, kind)
            if name != topics.ODOMETRY:
                self._subscribe(full)
        self.odom_topic = self.resolve_topic_name(topics.ODOMETRY)
        self.command_topic = self.resolve_topic_name(topics.COMMAND)
        self._ready_timer = wall_timer(self, 0.02, self._check_ready)
        wall_timer(self, float(g("flush_period_s")), self._flush)
        self.get_logger().info(f"recording {len(self.types)} topics to {self.bag.dir} "
                               f"(chunks of {self.bag.chunk_size} B, {self.bag.compression})")

    # -- subscriptions -----------------------------------------------------
    def _subscribe(self, topic: str) -> None:
        msgtype, cls, kind = self.types[topic]

        def cb(data, info, _topic=topic):
            self._on_message(_topic, data, info)

        self.subs[topic] = self.create_subscription(cls, topic, cb, subscription_qos(kind, self.timing.mode),
                                                    raw=True)

    def _check_ready(self) -> None:
        missing = [t for t, s in self.subs.items() if s.get_publisher_count() == 0 and self.types[t][2] != "setpoint"]
        waited = time.monotonic() - self._t0
        if missing and waited < self.ready_timeout_s:
            return
        self._ready_timer.cancel()
        if missing:
            self.get_logger().warn(f"no publisher after {waited:.1f} s on: {', '.join(missing)}; recording anyway")
        self._subscribe(self.odom_topic)
        self.get_logger().info(f"recorder ready ({waited:.2f} s): subscribed {self.odom_topic} last")

    def _offered_qos(self, topic: str) -> list[dict]:
        try:
            infos = self.get_publishers_info_by_topic(topic)
        except Exception:  # pragma: no cover
            infos = []
        profiles = [bag_io.qos_to_dict(i.qos_profile) for i in infos]
        if not profiles:  # not discovered yet: what the stack offers on this topic
            msgtype, cls, kind = self.types[topic]
            q = subscription_qos(kind, self.timing.mode)
            q.depth = topics.LOCKSTEP_QOS.depth if kind == "data" else 10
            profiles = [bag_io.qos_to_dict(q)]
        return profiles

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        if self.failed or self.bag.closed:
            return
        log_ns = info.get("received_timestamp") or time.time_ns()
        pub_ns = info.get("source_timestamp") or log_ns
        try:
            if topic not in self.bag.channels:
                self.bag.add_topic(topic, self.types[topic][0], self._offered_qos(topic))
            self.bag.write(topic, data, log_ns, pub_ns, info.get("publication_sequence_number") or 0)
        except OSError as exc:
            self._fail(f"writing {self.bag.path} failed: {exc.strerror or exc}")
            return
        self.count += 1
        self._since_flush += 1
        if self.pub_progress is not None and topic == self.command_topic:
            self._report_progress(data)
        if self.kill_after and self.count >= self.kill_after:
            os.kill(os.getpid(), signal.SIGKILL)

    def _report_progress(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message
        s = codecs.ns_from_stamp(deserialize_message(data, JointState).header.stamp)
        if s >= self._acked + 10 * self.cfg.control_period_ns:
            self._acked = s
            self.pub_progress.publish(String(data=json.dumps({"node": "recorder", "stamp_ns": s})))

    def take_all(self, limit: int = 20000) -> int:
        """Take every message waiting in the subscriptions' queues (a batch costs one pass, not one
        executor wake-up per message); the number taken."""
        n = 0
        for topic, sub in list(self.subs.items()):
            while n < limit and not self.finished:
                try:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, True)
                except InvalidHandle:
                    break
                if got is None:
                    break
                self._on_message(topic, got[0], got[1])
                n += 1
        return n

    def _flush(self) -> None:
        if self._since_flush == 0 or self.failed or self.bag.closed:
            return
        try:
            self.bag.flush(fsync=self.fsync)
            self._since_flush = 0
        except OSError as exc:
            self._fail(f"flushing {self.bag.path} failed: {exc.strerror or exc}")

    def _fail(self, reason: str) -> None:
        self.failed = reason
        self.get_logger().error(f"{reason}: recording stopped after {self.count} messages; "
                                f"'heli_bag repair {self.bag.dir}' recovers the chunks written so far")
        self.exit_code = 1
        self.finished = True

    # -- end ---------------------------------------------------------------
    def close(self) -> int:
        """Finish the bag (summary, indexes, metadata.yaml); the exit code."""
        if self.bag.closed:
            return self.exit_code
        if self.failed:
            self.bag.closed = True
            return self.exit_code
        try:
            for topic in self.subs:  # topics that had publishers but no message: listed with 0 messages
                if topic not in self.bag.channels and self.count_publishers(topic) > 0:
                    self.bag.add_topic(topic, self.types[topic][0], self._offered_qos(topic))
            doc = self.bag.close()
        except (OSError, bag_io.BagError) as exc:
            self.get_logger().error(f"finishing {self.bag.path} failed: {exc}")
            return 1
        info = doc["rosbag2_bagfile_information"]
        size = self.bag.path.stat().st_size
        self.get_logger().info(f"bag written: {self.bag.dir} ({info['message_count']} messages on "
                               f"{len(info['topics_with_message_count'])} topics, {size / 1e6:.2f} MB)")
        return self.exit_code


def main(args=None) -> int:
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stops = []
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda signum, frame: stops.append(signum))
    node = None
    code = 0
    try:
        try:
            node = RecorderNode()
        except ParameterError as exc:
            print(f"recorder: error: {exc}", file=sys.stderr)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            # Block in the executor while idle (timers, the first message of a burst), then take
            # whole batches; a short pause lets a batch build up (the readers keep 2000 each).
            while rclpy.ok() and not stops and not node.finished:
                if node.take_all():
                    executor.spin_once(timeout_sec=0.0)
                    time.sleep(BATCH_PAUSE_S)
                else:
                    executor.spin_once(timeout_sec=0.05)
            # Stopped: take what is still queued (the run has ended; the
            # queues empty in milliseconds), then finish the file.
            last, quiet_since, deadline = node.count, time.monotonic(), time.monotonic() + 5.0
            while rclpy.ok() and not node.finished and len(stops) < 2 and time.monotonic() < deadline:
                if not node.take_all():
                    executor.spin_once(timeout_sec=0.02)
                now = time.monotonic()
                if node.count != last:
                    last, quiet_since = node.count, now
                elif now - quiet_since > 0.3:
                    break
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        code = node.close()
    finally:
        shutdown(node)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
