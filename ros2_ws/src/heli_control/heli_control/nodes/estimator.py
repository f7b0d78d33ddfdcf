"""``ros2 run heli_control estimator``: the EKF on the sensor topics, publishing
odometry/filtered (``controller.state_source`` estimate; lockstep and realtime)."""

from __future__ import annotations

import time

from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.node import Node

from heli_control.nodes.common import declare_run_parameters
from heli_control.nodes.sensor_join import SensorJoin
from heli_control.sim.state_estimate import OnboardEstimate
from heli_msgs_py.runtime.health import NodeHealth
from heli_msgs_py.runtime.node_runtime import run_node, wall_timer
from heli_msgs_py.runtime.vehicle_frames import vehicle_frames
from heli_msgs_py.wire import codecs, sensor_codecs, topics
from heli_sim.nodes.sensor_publishing import SENSOR_TYPES

#: The decoder of each sensor topic (heli_msgs_py.wire.sensor_codecs).
DECODERS = {topics.IMU: sensor_codecs.decode_imu, topics.GNSS_FIX: sensor_codecs.decode_navsatfix,
            topics.GNSS_VELOCITY: sensor_codecs.decode_gnss_velocity,
            topics.BAROMETER: sensor_codecs.decode_fluid_pressure,
            topics.MAGNETOMETER: sensor_codecs.decode_magnetic_field}
#: Lockstep: after this long waiting for a sample's inputs, say which are missing (s).
NAME_MISSING_AFTER_S = 2.0


class EstimatorNode(Node):
    """Subscribes the sensor topics of the enabled sensors and the plant's odometry (its header
    stamp only: the sample tick, never the true state); publishes odometry/filtered
    (nav_msgs/Odometry in the vehicle's frames) stamped t_k, one per control sample.

    Lockstep: sample k is processed once its odometry and every sensor message delivered at k
    are in (:class:`SensorJoin`): the EKF (:class:`heli_control.estimation.ekf.Ekf`, started at
    the plant's initial state) takes the outputs of k as the offline loop gives them
    (:class:`heli_control.sim.state_estimate.OnboardEstimate`), so the estimate published is
    the offline one to the last bit. Realtime: a sample is processed once complete or once a
    later sample's odometry is in, with what it has (:class:`SensorJoin`'s realtime mode); its
    diagnostics count the late messages and the incomplete samples.
    """

    def __init__(self):
        super().__init__("estimator")
        self.cfg, self.timing, _ = declare_run_parameters(self)
        self.world_frame, self.body_frame = vehicle_frames(self)
        self.onboard = OnboardEstimate(self.cfg, self.cfg.x0())
        self.period_ns = self.cfg.control_period_ns
        qos = topics.data_qos(self.timing.mode)
        self.pub = self.create_publisher(Odometry, topics.ODOMETRY_FILTERED, qos)
        self.lockstep = self.timing.mode == "lockstep"
        self.join = SensorJoin(self.onboard.suite, self.period_ns, self._on_sample,
                               realtime=not self.lockstep)
        self.create_subscription(Odometry, topics.ODOMETRY, self._on_odometry, qos, raw=True)
        for topic in self.join.sensor_of:
            self.create_subscription(SENSOR_TYPES[topic], topic,
                                     lambda msg, topic=topic: self._on_sensor(topic, msg),
                                     qos, raw=True)
        self.health = NodeHealth(self)
        self.health.set(mode=self.timing.mode, sensors=" ".join(self.onboard.suite.sensors))
        wall_timer(self, 0.5, self._check_inputs)
        self.get_logger().info(f"estimator up: mode {self.timing.mode}, "
                               f"{self.cfg.control_rate_hz:g} Hz, sensors "
                               f"{', '.join(self.onboard.suite.sensors)}")

    def _on_odometry(self, msg: bytes) -> None:
        try:
            stamp = codecs.header_stamp(msg, topics.ODOMETRY)
        except codecs.MessageError as exc:
            return self.health.reject(topics.ODOMETRY, str(exc))
        refused = self.join.tick(stamp)
        if refused:
            self.health.reject(topics.ODOMETRY, refused)

    def _on_sensor(self, topic: str, msg: bytes) -> None:
        try:
            reading = DECODERS[topic](msg)
        except codecs.MessageError as exc:
            return self.health.reject(topic, str(exc))
        refused = self.join.put(topic, reading.stamp_ns, reading.values)
        if refused:
            self.health.reject(topic, refused)

    def _on_sample(self, k: int, outputs: dict[str, np.ndarray]) -> None:
        ekf = self.onboard.ekf
        if self.onboard.suite.due(k):       # as OnboardEstimate.at
            ekf.update(k, outputs)
        if rclpy.ok():
            self.pub.publish(codecs.encode_odometry_cdr(ekf.state(k), k * self.period_ns,
                                                        self.world_frame, self.body_frame))

    def _check_inputs(self) -> None:
        """Lockstep: name the input that keeps the estimator from publishing (the observer and
        the controller only see silence). Realtime: count what came late or not at all."""
        if not self.lockstep:
            self.health.set(late_messages=self.join.late,
                            incomplete_samples=self.join.incomplete)
            return
        since = self.join.waiting_since
        if since is None or time.monotonic() - since < NAME_MISSING_AFTER_S:
            return
        missing = self.join.missing()
        if missing:
            self.get_logger().warn(f"t={self.join.next_k * self.period_ns * 1e-9:.3f} s: "
                                   f"waiting for {', '.join(missing)}",
                                   throttle_duration_sec=2.0)


def main(args=None) -> int:
    return run_node(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
