"""``ros2 run heli_control controller``: the DOBC (default) or BSMC (``controller_type: bsmc``).

Changing a gain (dobc.*, bsmc.*, corrections.*) rebuilds the controller at the next sample,
which resets its integrators and differentiators.
"""

from __future__ import annotations

import json
import time

from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from heli_control.control.control_step import ControlStep
from heli_control.control.step_guard import any_nonfinite
from heli_control.control.trajectories import reference_at
from heli_control.nodes.common import declare_run_parameters, state_topic
from heli_control.nodes.stamp_join import StampJoin
from heli_control.sim.config import RunConfig
from heli_msgs_py.runtime.health import ERROR, OK, WARN, NodeHealth, StampGuard
from heli_msgs_py.runtime.jitter import PeriodStats
from heli_msgs_py.runtime.node_runtime import run_node, wall_timer
from heli_msgs_py.wire import codecs, topics
from heli_sim.numerics.columns import SCALAR

#: Lockstep: wall time without a complete set of inputs before the missing one is named (s).
NAME_MISSING_AFTER_S = 2.0


class ControllerNode(Node):
    """Subscribes odometry (odometry/filtered, the estimator's, with ``controller.state_source``
    estimate), reference and (DOBC) disturbance/estimate; publishes command/actuators
    (sensor_msgs/JointState: delta_col, delta_lon, delta_lat, delta_ped, rad) stamped with the
    odometry sample it answers, the same values on command/actuators_array
    (std_msgs/Float64MultiArray), and in realtime controller/status once a second.

    Lockstep: the command for t_k is computed when odometry, reference and d̂ stamped t_k are all
    in (:class:`StampJoin`; after 2 s without one, it logs which input is missing). Realtime: on
    each odometry, with the reference sample for that time (extrapolated from the newest horizon
    if needed) and the newest d̂; an observer silent for longer than ``timing.command_timeout_s``
    means d̂ = 0 (pure backstepping), said, until its estimates come back.
    """

    def __init__(self):
        super().__init__("controller")
        self.cfg, self.timing, _ = declare_run_parameters(self, on_accept=self._on_params)
        self.dobc = self.cfg.controller == "dobc"
        self.period_ns = self.cfg.control_period_ns
        self.lockstep = self.timing.mode == "lockstep"
        qos = topics.data_qos(self.timing.mode)
        self.pub = self.create_publisher(JointState, topics.COMMAND, qos)
        self.pub_array = self.create_publisher(Float64MultiArray, topics.COMMAND_ARRAY, qos)
        self.pub_status = self.create_publisher(String, topics.CONTROLLER_STATUS,
                                                topics.STATUS_QOS)
        # the plant's odometry, or the estimator's (controller.state_source estimate)
        self.state_topic = state_topic(self.cfg)
        self.create_subscription(Odometry, self.state_topic, self._on_odometry, qos, raw=True)
        self.create_subscription(MultiDOFJointTrajectory, topics.REFERENCE, self._on_reference,
                                 qos, raw=True)
        if self.dobc:
            self.create_subscription(AccelStamped, topics.DISTURBANCE_ESTIMATE,
                                     self._on_estimate, qos, raw=True)
        # Lockstep: odometry, reference and (DOBC) d̂ of one stamp, joined.
        inputs = [self.state_topic, topics.REFERENCE] + ([topics.DISTURBANCE_ESTIMATE]
                                                        if self.dobc else [])
        self.join = StampJoin(self.period_ns, dict.fromkeys(inputs, 0), self._on_joined)
        # Realtime: the newest reference horizon and d̂.
        self.horizon: list[tuple[int, np.ndarray]] = []
        self.latest_dhat = np.zeros(6)
        self.latest_dhat_wall: float | None = None
        self.degraded = False  # realtime: observer silent, flying with d̂ = 0 (pure backstepping)
        self.health = NodeHealth(self)
        self.health.set(controller=self.cfg.controller, variant=self.cfg.variant,
                        mode=self.timing.mode)
        self._odom_guard = StampGuard()
        # the law and the rules of a step around it; a restart rejoins the reference (realtime)
        self.step = ControlStep(self.cfg, may_rejoin=not self.lockstep)
        # when each command was computed: the control loop's period statistics
        self.ticks = PeriodStats(self.period_ns * 1e-9)
        if self.lockstep:
            wall_timer(self, 0.5, self._check_inputs)
        else:
            wall_timer(self, 1.0, self._publish_status)
        self.get_logger().info(f"controller up: {self.cfg.controller} ({self.cfg.variant}), "
                               f"mode {self.timing.mode}, {self.cfg.control_rate_hz:g} Hz")

    def _on_params(self, merged: dict) -> None:
        self.cfg = RunConfig.from_parameters(merged)
        self.step.rebuild(self.cfg)
        self.get_logger().info("parameters changed: controller rebuilt from the next sample")

    def _reject(self, topic: str, exc: Exception | str) -> None:
        self.health.reject(topic, str(exc))

    def _on_reference(self, msg) -> None:
        try:
            points = codecs.decode_reference(msg)
        except codecs.MessageError as exc:
            return self._reject(topics.REFERENCE, exc)
        if self.lockstep:
            self.join.put_many(topics.REFERENCE, points)
        else:
            self.horizon = points

    def _on_estimate(self, msg) -> None:
        try:
            stamp, d = codecs.decode_disturbance(msg)
        except codecs.MessageError as exc:
            return self._reject(topics.DISTURBANCE_ESTIMATE, exc)
        if self.lockstep:
            self.join.put(topics.DISTURBANCE_ESTIMATE, stamp, d)
        else:
            self.latest_dhat = d
            self.latest_dhat_wall = time.monotonic()

    def _on_odometry(self, msg) -> None:  # raw bytes: codecs.decode_odometry_cdr
        got = self.health.accept(self.state_topic, codecs.decode_odometry_any, msg,
                                 None if self.lockstep else self._odom_guard)
        if got is None:
            return
        stamp, x = got
        if self.lockstep:
            self.join.put(self.state_topic, stamp, x)
        elif self.horizon:
            self._command(stamp, x, reference_at(self.horizon, stamp), self._realtime_estimate())

    def _on_joined(self, stamp: int, inputs: dict) -> None:
        d_hat = inputs.get(topics.DISTURBANCE_ESTIMATE)
        self._command(stamp, inputs[self.state_topic], inputs[topics.REFERENCE],
                      np.zeros(6) if d_hat is None else d_hat)

    def _realtime_estimate(self) -> np.ndarray:
        """The newest d̂, or 0 (pure backstepping) while the observer is silent; says when the
        mode changes."""
        if not self.dobc:
            return np.zeros(6)
        age = (np.inf if self.latest_dhat_wall is None
               else time.monotonic() - self.latest_dhat_wall)
        silent = age > self.timing.command_timeout_s
        if silent != self.degraded:
            self.degraded = silent
            if silent:
                self.get_logger().warn(f"observer silent ({age:.2f} s): "
                                       "flying with d_hat = 0 (backstepping only)")
                self.health.set_level(
                    WARN, "observer silent: flying with d_hat = 0 (backstepping only)")
            else:
                self.get_logger().info("observer back: using its estimates again")
                self.health.set_level(OK, "observer estimates in use")
            self.health.set(observer_silent=silent)
        return np.zeros(6) if silent else self.latest_dhat

    def _check_inputs(self) -> None:
        """Lockstep: name the input that keeps the controller from answering (the plant only
        sees silence)."""
        waiting_since = self.join.waiting_since
        if waiting_since is None or time.monotonic() - waiting_since < NAME_MISSING_AFTER_S:
            return
        missing = self.join.missing()
        if missing:
            silent = "trajectory" if topics.REFERENCE in missing else "observer"
            self.get_logger().warn(f"t={self.join.next_stamp * 1e-9:.3f} s: waiting for "
                                   f"{', '.join(missing)} ({silent} silent?)",
                                   throttle_duration_sec=2.0)

    def _command(self, stamp: int, x: np.ndarray, ref: np.ndarray, d_hat: np.ndarray) -> None:
        first = self.step.started is None
        u = self.step.compute(stamp * 1e-9, x, ref, d_hat)
        if first and self.step.started.rejoin is not None:
            started = self.step.started
            self.get_logger().warn(f"started mid-run at t={started.t_s:.3f} s "
                                   f"({started.offset_m:.2f} m from the reference): "
                                   f"rejoining it over {started.rejoin.width:.1f} s")
            self.health.set(rejoined_at_s=started.t_s)
        self.ticks.add(time.monotonic())
        if any_nonfinite(SCALAR, u.tolist()):
            # Never send a NaN to the plant: say so and stay silent (the plant holds, then trims).
            self.get_logger().error(f"t={stamp * 1e-9:.3f} s: the control law gave a non-finite "
                                    f"command {u}: not sent", throttle_duration_sec=1.0)
            self.health.set_level(ERROR, "non-finite command computed (not sent)")
            return
        if rclpy.ok():
            self.pub.publish(codecs.encode_command_cdr(u, stamp))
            self.pub_array.publish(codecs.encode_command_array_cdr(u))

    def _publish_status(self) -> None:
        if rclpy.ok():
            status = {"node": "controller", "loop": self.ticks.summary(),
                      "rejected": self.health.total_rejected, "observer_silent": self.degraded}
            self.pub_status.publish(String(data=json.dumps(status)))


def main(args=None) -> int:
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
