"""``ros2 run heli_control monitor``: the run's supervisor, writes metrics.json at the end."""

from __future__ import annotations

import json
from pathlib import Path
import time

from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from heli_control.nodes.common import declare_run_parameters
from heli_control.recording.run_record import NoCompleteSample, rebuild_run
from heli_control.sim.run_files import write_outputs
from heli_msgs_py.runtime.node_runtime import run_node, wall_timer
from heli_msgs_py.wire import codecs, topics


class MonitorNode(Node):
    """Subscribes odometry (the truth, ground_truth/odometry, with measurement faults), commands,
    reference, the true and (DOBC) estimated disturbance, plant/status and controller/status;
    publishes monitor/status ("ready" once all its subscriptions are matched, "done" once the
    files are written) and run/progress every 10 commands (the lockstep plant's flow control).

    It is the run supervisor of ``scripts/run_sil.sh``: it keeps the per-step topics by stamp,
    and when the plant reports the end writes ``output_dir``/metrics.json and timeseries.npz with
    the same keys and the same end conditions as the offline simulator.
    """

    def __init__(self):
        super().__init__("monitor")
        self.cfg, self.timing, _ = declare_run_parameters(self)
        self.declare_parameter("output_dir", "", ParameterDescriptor(
            description="directory for metrics.json and timeseries.npz (required)",
            read_only=True))
        out = self.get_parameter("output_dir").value
        if not out:
            from heli_msgs_py.params.param_file import ParameterError
            raise ParameterError("parameter 'output_dir': required (where metrics.json goes)")
        self.out = Path(out)
        qos = topics.data_qos(self.timing.mode)
        self.x: dict[int, np.ndarray] = {}
        self.u: dict[int, np.ndarray] = {}
        self.d_hat: dict[int, np.ndarray] = {}
        self.d_true: dict[int, np.ndarray] = {}
        self.first_wall = None
        self.last_wall = None
        self.plant_final: dict | None = None
        self.controller_status: dict = {}
        # With sensor faults the odometry is what the controller sees; metrics are on the truth.
        odometry = (topics.ODOMETRY_TRUE if self.cfg.faults.affects_measurement
                    else topics.ODOMETRY)
        self.subs = [
            self.create_subscription(Odometry, odometry, self._on_odom, qos, raw=True),
            self.create_subscription(JointState, topics.COMMAND, self._on_command, qos, raw=True),
            self.create_subscription(AccelStamped, topics.DISTURBANCE_TRUE, self._on_dtrue, qos,
                                     raw=True),
            # matched for readiness only: the metrics' reference is the scenario's (rebuild_run)
            self.create_subscription(MultiDOFJointTrajectory, topics.REFERENCE,
                                     lambda msg: None, qos, raw=True),
        ]
        if self.cfg.controller == "dobc":
            self.subs.append(self.create_subscription(
                AccelStamped, topics.DISTURBANCE_ESTIMATE, self._on_dhat, qos, raw=True))
        self.create_subscription(String, topics.PLANT_STATUS, self._on_plant_status,
                                 topics.STATUS_QOS)
        self.create_subscription(String, topics.CONTROLLER_STATUS, self._on_controller_status,
                                 topics.STATUS_QOS)
        self.pub_status = self.create_publisher(String, topics.MONITOR_STATUS, topics.STATUS_QOS)
        self.pub_progress = self.create_publisher(String, topics.RUN_PROGRESS,
                                                  topics.LOCKSTEP_QOS)
        self._acked = -1
        self.ready = False
        self.finished = False
        self.exit_code = 0
        self._end_seen_at: float | None = None
        self._finished_at: float | None = None
        wall_timer(self, 0.05, self._tick)
        self.get_logger().info(f"monitor up: mode {self.timing.mode}; metrics to {self.out}")

    # -- recording ---------------------------------------------------------
    # The per-step topics are kept as received (raw bytes by stamp) and decoded once, at the end:
    # the monitor reads nothing of them during the run but their stamps, and decoding four
    # messages per lockstep step would be most of its CPU time.
    def _keep(self, into: dict, msg, what: str):
        """Store ``msg`` by its header stamp; the stamp, or None (said) if it has none."""
        try:
            s = codecs.header_stamp(msg, what)
        except codecs.MessageError as exc:
            self.get_logger().warn(f"{what} not recorded: {exc}", throttle_duration_sec=1.0)
            return None
        into[s] = msg
        return s

    def _on_odom(self, msg):
        now = time.monotonic()
        self.first_wall = self.first_wall or now
        self.last_wall = now
        self._keep(self.x, msg, "odometry")

    def _on_command(self, msg):
        s = self._keep(self.u, msg, "command")
        # Lockstep flow control: tell the plant how far we have received (every 10 steps).
        if s is not None and s >= self._acked + 10 * self.cfg.control_period_ns and rclpy.ok():
            self._acked = s
            self.pub_progress.publish(String(data=json.dumps({"node": "monitor", "stamp_ns": s})))

    def _on_dhat(self, msg):
        self._keep(self.d_hat, msg, "disturbance estimate")

    def _on_dtrue(self, msg):
        self._keep(self.d_true, msg, "true disturbance")

    def _decoded(self, raw: dict, decode, what: str) -> dict:
        """{stamp: value} of the messages kept raw; the undecodable ones are left out (said)."""
        out, bad, reason = {}, 0, ""
        for s, msg in raw.items():
            try:
                stamp, v = decode(msg)
            except codecs.MessageError as exc:
                bad, reason = bad + 1, str(exc)
                continue
            out[stamp] = v
        if bad:
            self.get_logger().warn(f"{bad} {what} message(s) not used: {reason}")
        return out

    def _on_plant_status(self, msg):
        info = json.loads(msg.data)
        if info.get("state") in topics.PLANT_FINAL_STATES:
            self.plant_final = info

    def _on_controller_status(self, msg):
        self.controller_status = json.loads(msg.data)

    # -- supervision -------------------------------------------------------
    def _tick(self):
        if not self.ready and all(s.get_publisher_count() > 0 for s in self.subs):
            self.ready = True
            self.pub_status.publish(String(data=json.dumps({"state": "ready"})))
            self.get_logger().info("monitor ready: all topics matched")
        if self.plant_final is None or self.finished:
            return
        if self._end_seen_at is None:
            self._end_seen_at = time.monotonic()
        # Give in-flight messages a moment: every odometry should have its command.
        complete = all(s in self.u for s in self.x)
        if complete or time.monotonic() - self._end_seen_at > 2.0:
            self._write()

    def _write(self):
        wall = (self.last_wall - self.first_wall) if self.first_wall else 0.0
        try:
            result, extra = rebuild_run(
                self.cfg, self.timing.mode,
                self._decoded(self.x, codecs.decode_odometry_any, "odometry"),
                self._decoded(self.u, codecs.decode_command, "command"),
                self._decoded(self.d_true, codecs.decode_disturbance, "true disturbance"),
                self._decoded(self.d_hat, codecs.decode_disturbance, "disturbance estimate"),
                self.plant_final, self.controller_status, wall)
        except NoCompleteSample as exc:
            self.get_logger().error(f"{exc}: nothing to write")
            self.exit_code, self.finished, self._finished_at = 4, True, time.monotonic()
            return
        if (self.plant_final or {}).get("state") == "timeout":
            self.exit_code = 3
        m = write_outputs(result, self.out, self.timing.mode, extra)
        self.get_logger().info(f"{m['end_reason']}: position RMS {m['rms_pos_error_m']} m; "
                               f"wrote {self.out / 'metrics.json'}")
        self.pub_status.publish(String(data=json.dumps({"state": "done"})))
        self._finished_at = time.monotonic()
        self.finished = True

    def ready_to_exit(self) -> bool:
        """Linger a moment after the end so the plant receives "done"."""
        return self.finished and time.monotonic() - self._finished_at > 0.3


def main(args=None) -> int:
    return run_node(MonitorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
