"""``ros2 run heli_control trajectory``: publishes the reference (trajectory_msgs/MultiDOFJointTrajectory).

The scenario (``reference.scenario``) and variant come from the parameters;
the corrected reference starts at the vehicle's state, taken from the first
odometry. Lockstep: one point stamped t_k per odometry(t_k). Realtime: at
``timing.reference_rate_hz``, a horizon of points on the control grid from the
newest odometry time, so the controller finds the sample for its own stamp.
"""

from __future__ import annotations

import rclpy
from nav_msgs.msg import Odometry
from rclpy.node import Node
from trajectory_msgs.msg import MultiDOFJointTrajectory

from heli_control.node_common import declare_run_parameters
from heli_msgs_py import codecs, topics
from heli_msgs_py.node_runtime import run_node, wall_timer


class TrajectoryNode(Node):
    def __init__(self):
        super().__init__("trajectory")
        self.cfg, self.timing, _ = declare_run_parameters(self)
        self.period_ns = self.cfg.control_period_ns
        self.lockstep = self.timing.mode == "lockstep"
        qos = topics.data_qos(self.timing.mode)
        self.pub = self.create_publisher(MultiDOFJointTrajectory, topics.REFERENCE, qos)
        self.create_subscription(Odometry, topics.ODOMETRY, self._on_odometry, qos)
        self.trajectory = None
        self.last_stamp = None
        self.rejected = 0
        if not self.lockstep:
            self.horizon = max(2, int(round(3 * self.cfg.control_rate_hz / self.timing.reference_rate_hz)))
            wall_timer(self, 1.0 / self.timing.reference_rate_hz, self._publish_horizon)
        self.get_logger().info(f"trajectory up: {self.cfg.scenario} ({self.cfg.variant}), mode {self.timing.mode}")

    def _on_odometry(self, msg: Odometry) -> None:
        try:
            stamp, x = codecs.decode_odometry(msg)
        except codecs.MessageError as exc:
            self.rejected += 1
            self.get_logger().warn(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            return
        if self.trajectory is None:
            self.trajectory = self.cfg.trajectory(x)
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return
        self.last_stamp = stamp
        if self.lockstep:
            self._publish([stamp], stamp)

    def _publish(self, stamps: list[int], header_stamp: int) -> None:
        samples = [(s, self.trajectory.sample(s * 1e-9).as_array()) for s in stamps]
        if rclpy.ok():
            self.pub.publish(codecs.encode_reference(samples, header_stamp))

    def _publish_horizon(self) -> None:
        if self.trajectory is None or self.last_stamp is None:
            return
        stamps = [self.last_stamp + i * self.period_ns for i in range(self.horizon)]
        self._publish(stamps, self.last_stamp)


def main(args=None) -> int:
    return run_node(TrajectoryNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
