"""``ros2 run heli_control recorder``: records every topic of a run into a rosbag2 MCAP bag.

Writes ``bag_path``/metadata.yaml and ``bag_path``/<name>_0.mcap with
:class:`heli_control.recording.bag_writer.BagWriter` (what is recorded:
:mod:`heli_control.recording.topic_recording`).

Readiness: odometry is subscribed *last*, once every other topic has a publisher matched (or
after ``ready_timeout_s``), so a plant that waits for ``timing.expected_subscribers`` odometry
subscribers starts only when the recorder can see the whole run.

Crash safety: chunks of ``chunk_size`` bytes, closed early every ``flush_period_s``; after a
SIGKILL ``heli_bag repair`` recovers everything up to the last closed chunk. SIGINT/SIGTERM:
drain what is still queued, then finish the file (summary, indexes) and write metadata.yaml.
Its parameters: :mod:`heli_control.nodes.recorder_params`.
"""

from __future__ import annotations

import json
import os
import signal
import time

from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from heli_control.nodes.batch_spin import spin_in_batches
from heli_control.nodes.common import declare_run_parameters
from heli_control.nodes.recorder_params import declare_recorder_parameters
from heli_control.recording import bag_format
from heli_control.recording.topic_recording import (
    RECORDED,
    RECORDED_ESTIMATE,
    RECORDED_SERVO,
    RECORDED_TRUTH,
    RUN_PARAMS,
    TopicRecording,
    open_bag,
    recorded_sensors,
)
from heli_msgs_py.runtime import exit_status
from heli_msgs_py.runtime.node_params import current_values
from heli_msgs_py.runtime.node_runtime import StopSignals, shutdown, start_node, wall_timer
from heli_msgs_py.wire import codecs, topics
from heli_sim.physics.fault_schedule import measurement_faulted


class RecorderNode(Node):
    """Subscribes *raw* (the serialized CDR bytes as received, never re-serialised) to every
    topic of the stack (``/clock`` included) and publishes ``run/params``, a latched
    std_msgs/String with every run parameter (JSON), so a bag alone is enough to recompute the
    run's metrics; with ``flow_control`` in lockstep it publishes run/progress every 10
    commands. Odometry is subscribed last (see the module's Readiness).
    """

    def __init__(self):
        super().__init__("recorder")
        self.cfg, self.timing, names = declare_run_parameters(self)
        self.options = opts = declare_recorder_parameters(self)
        params = current_values(self, names)
        run = {"namespace": self.get_namespace(), "mode": self.timing.mode,
               "controller": self.cfg.controller, "scenario": self.cfg.scenario,
               "seed": self.cfg.seed, "variant": self.cfg.variant}
        self.run_info = {"parameters": params, **run}
        self.bag = open_bag(opts.bag_path, opts.chunk_size, opts.compression, opts.overwrite,
                            params, run)
        self.recording = TopicRecording(self.bag, self.timing.mode,
                                        self.get_publishers_info_by_topic)
        self.finished = False
        self.exit_code = 0
        self.failed: str | None = None
        self.subs = {}
        self._t0 = time.monotonic()
        self.flow_control = opts.flow_control and self.timing.mode == "lockstep"
        self._acked = -1
        self.pub_progress = (self.create_publisher(String, topics.RUN_PROGRESS,
                                                   topics.LOCKSTEP_QOS)
                             if self.flow_control else None)
        self.pub_params = self.create_publisher(String, RUN_PARAMS, topics.STATUS_QOS)
        self.pub_params.publish(String(data=json.dumps(self.run_info, sort_keys=True)))
        recorded = list(RECORDED)
        if measurement_faulted(self.cfg.faults):
            recorded.append(RECORDED_TRUTH)
        if self.cfg.plant_config().servos_on:
            recorded.append(RECORDED_SERVO)
        if self.cfg.state_source == "estimate":
            recorded.append(RECORDED_ESTIMATE)
        recorded.extend(recorded_sensors(self.cfg.sensors))
        for name, cls, kind in recorded:
            full = self.resolve_topic_name(name)
            self.recording.add(full, cls, kind)
            if name != topics.ODOMETRY:
                self._subscribe(full)
        self.odom_topic = self.resolve_topic_name(topics.ODOMETRY)
        self.command_topic = self.resolve_topic_name(topics.COMMAND)
        self._ready_timer = wall_timer(self, 0.02, self._check_ready)
        wall_timer(self, opts.flush_period_s, self._flush)
        self.get_logger().info(f"recording {len(self.recording.types)} topics to {self.bag.dir} "
                               f"(chunks of {self.bag.chunk_size} B, {self.bag.compression})")

    @property
    def count(self) -> int:
        """Messages written so far."""
        return self.recording.count

    # -- subscriptions -----------------------------------------------------
    def _subscribe(self, topic: str) -> None:
        def cb(data, info, _topic=topic):
            self.record(_topic, data, info)

        cls = self.recording.types[topic][1]
        self.subs[topic] = self.create_subscription(cls, topic, cb, self.recording.qos(topic),
                                                    raw=True)

    def _check_ready(self) -> None:
        missing = [t for t, s in self.subs.items()
                   if s.get_publisher_count() == 0 and self.recording.kind(t) != "setpoint"]
        waited = time.monotonic() - self._t0
        if missing and waited < self.options.ready_timeout_s:
            return
        self._ready_timer.cancel()
        if missing:
            self.get_logger().warn(f"no publisher after {waited:.1f} s on: {', '.join(missing)}; "
                                   "recording anyway")
        self._subscribe(self.odom_topic)
        self.get_logger().info(f"recorder ready ({waited:.2f} s): "
                               f"subscribed {self.odom_topic} last")

    def record(self, topic: str, data: bytes, info: dict) -> None:
        """One raw message of ``topic`` into the bag."""
        if self.failed or self.bag.closed:
            return
        try:
            self.recording.write(topic, data, info)
        except OSError as exc:
            self._fail(f"writing {self.bag.path} failed: {exc.strerror or exc}")
            return
        if self.pub_progress is not None and topic == self.command_topic:
            self._report_progress(data)
        kill_after = self.options.kill_after_messages
        if kill_after and self.count >= kill_after:
            os.kill(os.getpid(), signal.SIGKILL)

    def _report_progress(self, data: bytes) -> None:
        from rclpy.serialization import deserialize_message
        s = codecs.ns_from_stamp(deserialize_message(data, JointState).header.stamp)
        if s >= self._acked + 10 * self.cfg.control_period_ns:
            self._acked = s
            self.pub_progress.publish(String(data=json.dumps({"node": "recorder",
                                                              "stamp_ns": s})))

    def _flush(self) -> None:
        if self.failed or self.bag.closed:
            return
        try:
            self.recording.flush(self.options.fsync)
        except OSError as exc:
            self._fail(f"flushing {self.bag.path} failed: {exc.strerror or exc}")

    def _fail(self, reason: str) -> None:
        self.failed = reason
        self.get_logger().error(f"{reason}: recording stopped after {self.count} messages; "
                                f"'heli_bag repair {self.bag.dir}' recovers the chunks written "
                                "so far")
        self.exit_code = exit_status.FAILED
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
            doc = self.recording.close(list(self.subs),
                                       lambda topic: self.count_publishers(topic) > 0)
        except (OSError, bag_format.BagError) as exc:
            self.get_logger().error(f"finishing {self.bag.path} failed: {exc}")
            return exit_status.FAILED
        info = doc["rosbag2_bagfile_information"]
        size = self.bag.path.stat().st_size
        self.get_logger().info(f"bag written: {self.bag.dir} ({info['message_count']} messages "
                               f"on {len(info['topics_with_message_count'])} topics, "
                               f"{size / 1e6:.2f} MB)")
        return self.exit_code


def main(args=None) -> int:
    stops = StopSignals()
    node, refused = start_node(RecorderNode, args, stops)
    if node is None:
        stops.ignore_from_now()
        return refused
    code = 0
    try:
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        try:
            spin_in_batches(node, executor, stops, on_stop=lambda: node.get_logger().info(
                f"stopping on {stops.describe()}: finishing the bag"))
        except ExternalShutdownException:
            pass
        code = node.close()
    finally:
        shutdown(node)
        stops.ignore_from_now()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
