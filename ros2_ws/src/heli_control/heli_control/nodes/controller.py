"""``ros2 run heli_control controller``: the DOBC (default) or BSMC (``controller_type: bsmc``).

Subscribes odometry, reference and disturbance/estimate (DOBC), publishes
command/actuators (sensor_msgs/JointState, names delta_col, delta_lon,
delta_lat, delta_ped, rad) stamped with the odometry sample it answers, and
the same four values on command/actuators_array (std_msgs/Float64MultiArray).

Lockstep: the command for t_k is computed when odometry, reference and d̂
stamped t_k are all in (after 2 s without one, it logs which input is missing).
Realtime: on each odometry, with the reference sample for that time
(extrapolated from the newest horizon if needed) and the newest d̂; if the
observer is silent for longer than ``timing.command_timeout_s`` it flies with
d̂ = 0 (pure backstepping) and says so, and uses the estimates again when they
come back. Changing a gain (dobc.*, bsmc.*, corrections.*) rebuilds the controller
at the next sample, which resets its integrators and differentiators.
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

from heli_control.control.trajectories import ReferenceSample, Rejoin, reference_at, rejoin_width_s
from heli_control.nodes.common import declare_run_parameters
from heli_control.sim.config import RunConfig
from heli_msgs_py.runtime.health import ERROR, OK, WARN, NodeHealth, StampGuard
from heli_msgs_py.runtime.jitter import period_stats
from heli_msgs_py.runtime.node_runtime import run_node, wall_timer
from heli_msgs_py.wire import codecs, topics

#: Realtime: a first odometry later than this means the controller (re)started mid-run: it rejoins smoothly.
REJOIN_AFTER_S = 0.5


class ControllerNode(Node):
    def __init__(self):
        super().__init__("controller")
        self.cfg, self.timing, _ = declare_run_parameters(self, on_accept=self._on_params)
        self._rebuild = None
        self.controller = self.cfg.build_controller()
        self.dobc = self.cfg.controller == "dobc"
        self.period_ns = self.cfg.control_period_ns
        self.lockstep = self.timing.mode == "lockstep"
        qos = topics.data_qos(self.timing.mode)
        self.pub = self.create_publisher(JointState, topics.COMMAND, qos)
        self.pub_array = self.create_publisher(Float64MultiArray, topics.COMMAND_ARRAY, qos)
        self.pub_status = self.create_publisher(String, topics.CONTROLLER_STATUS, topics.STATUS_QOS)
        self.create_subscription(Odometry, topics.ODOMETRY, self._on_odometry, qos, raw=True)
        self.create_subscription(MultiDOFJointTrajectory, topics.REFERENCE, self._on_reference, qos, raw=True)
        if self.dobc:
            self.create_subscription(AccelStamped, topics.DISTURBANCE_ESTIMATE, self._on_estimate, qos, raw=True)
        self.odom: dict[int, np.ndarray] = {}
        self.refs: dict[int, np.ndarray] = {}
        self.dhat: dict[int, np.ndarray] = {}
        self.horizon: list[tuple[int, np.ndarray]] = []
        self.latest_dhat = np.zeros(6)
        self.latest_dhat_wall = None
        self.degraded = False  # realtime: observer silent, flying with d̂ = 0 (pure backstepping)
        self._waiting_since = None
        self.next_stamp = 0
        self.health = NodeHealth(self)
        self.health.set(controller=self.cfg.controller, variant=self.cfg.variant, mode=self.timing.mode)
        self._odom_guard = StampGuard()
        self.u_last = None
        self.rejoin: Rejoin | None = None
        self._first_sample = True
        self.ticks: list[float] = []
        if self.lockstep:
            wall_timer(self, 0.5, self._check_inputs)
        else:
            wall_timer(self, 1.0, self._publish_status)
        self.get_logger().info(f"controller up: {self.cfg.controller} ({self.cfg.variant}), mode {self.timing.mode}, "
                               f"{self.cfg.control_rate_hz:g} Hz")

    def _on_params(self, merged: dict) -> None:
        self._rebuild = RunConfig.from_parameters(merged)

    def _reject(self, topic: str, exc: Exception | str) -> None:
        self.health.reject(topic, str(exc))

    def _on_reference(self, msg) -> None:
        try:
            points = codecs.decode_reference(msg)
        except codecs.MessageError as exc:
            return self._reject(topics.REFERENCE, exc)
        if self.lockstep:
            for s, a in points:
                if s >= self.next_stamp:
                    self.refs[s] = a
            self._drain()
        else:
            self.horizon = points

    def _on_estimate(self, msg) -> None:
        try:
            stamp, d = codecs.decode_disturbance(msg)
        except codecs.MessageError as exc:
            return self._reject(topics.DISTURBANCE_ESTIMATE, exc)
        if self.lockstep:
            if stamp >= self.next_stamp:
                self.dhat[stamp] = d
            self._drain()
        else:
            self.latest_dhat = d
            self.latest_dhat_wall = time.monotonic()

    def _on_odometry(self, msg) -> None:  # raw bytes: codecs.decode_odometry_cdr
        got = self.health.accept_odometry(msg, None if self.lockstep else self._odom_guard)
        if got is None:
            return
        stamp, x = got
        if self.lockstep:
            if stamp >= self.next_stamp:
                self.odom[stamp] = x
            self._drain()
        elif self.horizon:
            self._command(stamp, x, reference_at(self.horizon, stamp), self._realtime_estimate())

    def _realtime_estimate(self) -> np.ndarray:
        """The newest d̂, or 0 (pure backstepping) while the observer is silent; says when the mode changes."""
        if not self.dobc:
            return np.zeros(6)
        age = np.inf if self.latest_dhat_wall is None else time.monotonic() - self.latest_dhat_wall
        silent = age > self.timing.command_timeout_s
        if silent != self.degraded:
            self.degraded = silent
            if silent:
                self.get_logger().warn(f"observer silent ({age:.2f} s): flying with d_hat = 0 (backstepping only)")
                self.health.set_level(WARN, "observer silent: flying with d_hat = 0 (backstepping only)")
            else:
                self.get_logger().info("observer back: using its estimates again")
                self.health.set_level(OK, "observer estimates in use")
            self.health.set(observer_silent=silent)
        return np.zeros(6) if silent else self.latest_dhat

    def _drain(self) -> None:
        s = self.next_stamp
        while s in self.odom and s in self.refs and (not self.dobc or s in self.dhat):
            self._command(s, self.odom.pop(s), self.refs.pop(s), self.dhat.pop(s) if self.dobc else np.zeros(6))
            s = self.next_stamp = s + self.period_ns
            self._waiting_since = None
        if s in self.odom and self._waiting_since is None:
            self._waiting_since = time.monotonic()

    def _check_inputs(self) -> None:
        """Lockstep: name the input that keeps the controller from answering (the plant only sees silence)."""
        if self._waiting_since is None or time.monotonic() - self._waiting_since < 2.0:
            return
        s = self.next_stamp
        missing = [name for name, have in ((topics.REFERENCE, s in self.refs),
                                           (topics.DISTURBANCE_ESTIMATE, not self.dobc or s in self.dhat)) if not have]
        if missing:
            self.get_logger().warn(f"t={s * 1e-9:.3f} s: waiting for {', '.join(missing)} "
                                   f"({'trajectory' if topics.REFERENCE in missing else 'observer'} silent?)",
                                   throttle_duration_sec=2.0)

    def _command(self, stamp: int, x: np.ndarray, ref: np.ndarray, d_hat: np.ndarray) -> None:
        if self._rebuild is not None:
            self.cfg, self._rebuild = self._rebuild, None
            self.controller = self.cfg.build_controller()
            self.get_logger().info("parameters changed: controller rebuilt")
        sample = ReferenceSample.from_array(stamp * 1e-9, ref)
        if self._first_sample:
            self._first_sample = False
            if not self.lockstep and stamp * 1e-9 > REJOIN_AFTER_S:
                width = rejoin_width_s(x, sample, self.cfg.reference_start_blend_s)
                self.rejoin = Rejoin(stamp * 1e-9, x, width)
                err = float(np.linalg.norm(x[0:3] - sample.pos))
                self.get_logger().warn(f"started mid-run at t={stamp * 1e-9:.3f} s ({err:.2f} m from the reference): "
                                       f"rejoining it over {width:.1f} s")
                self.health.set(rejoined_at_s=stamp * 1e-9)
        if self.rejoin is not None:
            sample = self.rejoin(sample)
        u = self.controller.compute(x, sample, d_hat)
        self.ticks.append(time.monotonic())
        if not np.all(np.isfinite(u)):
            # Never send a NaN to the plant: say so and stay silent (the plant holds, then trims).
            self.get_logger().error(f"t={stamp * 1e-9:.3f} s: the control law gave a non-finite command {u}: "
                                    "not sent", throttle_duration_sec=1.0)
            self.health.set_level(ERROR, "non-finite command computed (not sent)")
            return
        if rclpy.ok():
            self.pub.publish(codecs.encode_command_cdr(u, stamp))
            self.pub_array.publish(codecs.encode_command_array_cdr(u))

    def _publish_status(self) -> None:
        if rclpy.ok():
            stats = period_stats(self.ticks[-20000:], self.period_ns * 1e-9)
            self.pub_status.publish(String(data=json.dumps({"node": "controller", "loop": stats,
                                                            "rejected": self.health.total_rejected,
                                                            "observer_silent": self.degraded})))


def main(args=None) -> int:
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
