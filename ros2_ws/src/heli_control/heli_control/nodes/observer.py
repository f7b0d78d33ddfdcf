"""``ros2 run heli_control observer``: the super-twisting disturbance observers (31)-(32)."""

from __future__ import annotations

import time

from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState

from heli_control.nodes.common import declare_run_parameters, state_topic
from heli_control.nodes.stamp_join import StampJoin
from heli_msgs_py.runtime.health import NodeHealth, StampGuard
from heli_msgs_py.runtime.node_runtime import run_node
from heli_msgs_py.wire import codecs, topics
from heli_sim.physics.command_gate import CommandGate


class ObserverNode(Node):
    """Subscribes odometry (odometry/filtered, the estimator's, with ``controller.state_source``
    estimate) and command/actuators; publishes disturbance/estimate
    (geometry_msgs/AccelStamped: linear d_V in odom ENU, angular d_Ω in base_link FLU) stamped
    with the odometry sample it estimates, one per odometry sample.

    Lockstep: odometry(t_k) is processed once the command answering t_{k-1} has arrived
    (commands and odometry come from different publishers, so their order is not guaranteed;
    :class:`StampJoin`); that makes the estimates the offline loop's exactly. Realtime: each
    odometry is processed at once with the newest command.
    """

    def __init__(self):
        super().__init__("observer")
        self.cfg, self.timing, _ = declare_run_parameters(self)
        # The observer runs whatever the controller type (it is cheap and its estimate is
        # informative).
        self.observer = self.cfg.with_(controller="dobc").build_observer()
        self.period_ns = self.cfg.control_period_ns
        self.lockstep = self.timing.mode == "lockstep"
        qos = topics.data_qos(self.timing.mode)
        self.pub = self.create_publisher(AccelStamped, topics.DISTURBANCE_ESTIMATE, qos)
        # the plant's odometry, or the estimator's (controller.state_source estimate)
        self.state_topic = state_topic(self.cfg)
        self.create_subscription(Odometry, self.state_topic, self._on_odometry, qos, raw=True)
        self.create_subscription(JointState, topics.COMMAND, self._on_command, qos, raw=True)
        # Lockstep: odometry(t_k) with the command stamped t_{k-1} (none before t_1).
        self.join = StampJoin(self.period_ns, {self.state_topic: 0, topics.COMMAND: 1},
                              self._on_joined)
        self.health = NodeHealth(self)
        self._odom_guard = StampGuard()
        self._command_wall: float | None = None
        # the plant's gate, so that the model's input is what the plant flies
        self._gate = CommandGate()
        self._on_trim = False
        self.get_logger().info(f"observer up: mode {self.timing.mode}, "
                               f"{self.cfg.control_rate_hz:g} Hz")

    def _reject(self, topic: str, exc: Exception | str) -> None:
        self.health.reject(topic, str(exc))

    def _on_command(self, msg: JointState) -> None:
        try:
            stamp, u = codecs.decode_command(msg)
        except codecs.MessageError as exc:
            return self._reject(topics.COMMAND, exc)
        u, bad = self._gate.admit(u)
        if bad:  # the plant refuses it and keeps its last valid command: so does this model
            self._reject(topics.COMMAND, bad)
            if not self.lockstep:
                return
        if self.lockstep:
            self.join.put(topics.COMMAND, stamp, u)
        else:
            if self._on_trim:
                # Back from the trim fallback. While a (re)started controller's commands were
                # flying the plant but had not yet reached us (discovery takes up to seconds),
                # (31)-(32) ran on trim and took the difference for a disturbance, which takes
                # seconds to unwind (docs/faults.md). Start again from the measured state.
                self.observer.reset()
                self.get_logger().info("commands back after the trim fallback: estimate "
                                       "restarted from the measured state")
            self.observer.set_command(u)
            self._command_wall = time.monotonic()
            self._on_trim = False

    def _on_odometry(self, msg: bytes) -> None:  # raw: codecs.decode_odometry_cdr
        got = self.health.accept(self.state_topic, codecs.decode_odometry_any, msg,
                                 None if self.lockstep else self._odom_guard)
        if got is None:
            return
        stamp, x = got
        if not self.lockstep:
            self._follow_plant_fallback()
            self._estimate(stamp, x)
            return
        self.join.put(self.state_topic, stamp, x)

    def _follow_plant_fallback(self) -> None:
        """Realtime: without commands the plant holds trim after timing.fallback_after_s; so
        does the observer's model of the input. Otherwise (31)-(32) would take the missing
        command for a disturbance, and unwinding it at the rate alpha takes seconds once a
        controller is back."""
        if self._on_trim or self._command_wall is None:
            return
        if time.monotonic() - self._command_wall > self.timing.fallback_after_s:
            self.observer.set_command(np.zeros(4))
            self._on_trim = True
            self.get_logger().warn("no command: the plant holds trim, "
                                   "so does the observer's input model")

    def _on_joined(self, stamp: int, inputs: dict) -> None:
        u_previous = inputs[topics.COMMAND]
        if u_previous is not None:
            self.observer.set_command(u_previous)
        self._estimate(stamp, inputs[self.state_topic])

    def _estimate(self, stamp: int, x: np.ndarray) -> None:
        d_hat = self.observer.update(x)
        if rclpy.ok():
            self.pub.publish(codecs.encode_disturbance_cdr(d_hat, stamp))


def main(args=None) -> int:
    return run_node(ObserverNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
