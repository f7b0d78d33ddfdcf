"""``ros2 run heli_control monitor``: the run's supervisor, writes metrics.json at the end."""

from __future__ import annotations

import json
from pathlib import Path
import time

from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from heli_control.nodes.common import declare_run_parameters
from heli_control.recording.run_record import NoCompleteSample, rebuild_run
from heli_control.recording.sample_spool import SampleSpool, Series
from heli_control.sim.run_files import write_outputs
from heli_msgs_py.runtime import exit_status
from heli_msgs_py.runtime.node_runtime import run_node, wall_timer
from heli_msgs_py.wire import codecs, topics
from heli_sim.physics.fault_schedule import measurement_faulted

#: Unmatched odometry stamps or commands kept before the run counts as incomplete (10 s at 1 kHz).
UNMATCHED_KEPT = 10_000


class _Series:
    """One per-step topic: its decoder, the decoded samples spooled, what did not decode."""

    def __init__(self, decode, width: int) -> None:
        self.decode = decode
        self.spool = SampleSpool(width)
        self.rejected = 0
        self.reason = ""

    def keep(self, msg) -> int:
        """Decode and spool ``msg``; its stamp (MessageError, counted, if it does not decode)."""
        try:
            stamp, values = self.decode(msg)
        except codecs.MessageError as exc:
            self.rejected, self.reason = self.rejected + 1, str(exc)
            raise
        self.spool.append(stamp, values)
        return stamp


class MonitorNode(Node):
    """Subscribes odometry (the truth, ground_truth/odometry, with measurement faults), commands,
    reference, the true and (DOBC) estimated disturbance, (flying on the estimate) the
    estimator's odometry/filtered, plant/status and controller/status;
    publishes monitor/status ("ready" once all its subscriptions are matched, "done" once the
    files are written) and run/progress every 10 commands (the lockstep plant's flow control).

    It is the run supervisor of ``scripts/run_sil.sh``: it keeps the per-step topics by stamp
    (decoded on arrival, spooled to disk) and when the plant reports the end writes
    ``output_dir``/metrics.json and timeseries.npz with the same keys and the same end conditions
    as the offline simulator.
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
        # The per-step series, decoded on arrival and spooled to disk in blocks: an hour-long
        # run costs the monitor no more memory than a short one.
        self.series = {
            "odometry": _Series(codecs.decode_odometry_any, 12),
            "command": _Series(codecs.decode_command, 4),
            "true disturbance": _Series(codecs.decode_disturbance, 6),
            "disturbance estimate": _Series(codecs.decode_disturbance, 6),
        }
        if self.cfg.state_source == "estimate":   # the state estimate flown: its errors
            self.series["state estimate"] = _Series(codecs.decode_odometry_any, 12)
        # Odometry stamps still waiting for their command and commands still waiting for their
        # odometry: the end waits for them. Past UNMATCHED_KEPT of either, some will never come
        # (a silent controller, dropped commands): the run is incomplete, and stays so.
        self._uncommanded: set[int] = set()
        self._commanded: set[int] = set()
        self._incomplete = False
        self.first_wall = None
        self.last_wall = None
        self.plant_final: dict | None = None
        self.controller_status: dict = {}
        # With sensor faults the odometry is what the controller sees; metrics are on the truth.
        odometry = (topics.ODOMETRY_TRUE if measurement_faulted(self.cfg.faults)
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
        if "state estimate" in self.series:
            self.subs.append(self.create_subscription(
                Odometry, topics.ODOMETRY_FILTERED, self._on_estimate, qos, raw=True))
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
    def _keep(self, what: str, msg):
        """Decode ``msg`` into its series; its stamp, or None (said) if it does not decode."""
        series = self.series[what]
        try:
            return series.keep(msg)
        except codecs.MessageError as exc:
            self.get_logger().warn(f"{what} not recorded: {exc}", throttle_duration_sec=1.0)
            return None

    def _on_odom(self, msg):
        now = time.monotonic()
        self.first_wall = self.first_wall or now
        self.last_wall = now
        s = self._keep("odometry", msg)
        if s is not None:
            self._match(s, self._commanded, self._uncommanded)

    def _on_command(self, msg):
        s = self._keep("command", msg)
        if s is None:
            return
        self._match(s, self._uncommanded, self._commanded)
        # Lockstep flow control: tell the plant how far we have received (every 10 steps).
        if s >= self._acked + 10 * self.cfg.control_period_ns and rclpy.ok():
            self._acked = s
            self.pub_progress.publish(String(data=json.dumps({"node": "monitor", "stamp_ns": s})))

    def _match(self, stamp: int, waiting: set, unmatched: set) -> None:
        """Pair ``stamp`` with its counterpart in ``waiting``, or leave it in ``unmatched``."""
        if stamp in waiting:
            waiting.discard(stamp)
            return
        unmatched.add(stamp)
        if len(unmatched) > UNMATCHED_KEPT:
            unmatched.clear()
            self._incomplete = True

    def _on_dhat(self, msg):
        self._keep("disturbance estimate", msg)

    def _on_dtrue(self, msg):
        self._keep("true disturbance", msg)

    def _on_estimate(self, msg):
        self._keep("state estimate", msg)

    def _decoded(self, what: str) -> Series:
        """The samples of one topic by stamp; how many of its messages did not decode, said."""
        series = self.series[what]
        if series.rejected:
            self.get_logger().warn(f"{series.rejected} {what} message(s) not used: "
                                   f"{series.reason}")
        return series.spool.series()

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
        complete = not self._incomplete and not self._uncommanded
        if complete or time.monotonic() - self._end_seen_at > 2.0:
            self._write()

    def on_stop(self) -> None:
        """Stopped (SIGINT, SIGTERM) before the files were written: write what was flown, up to
        the last complete sample (end reason "interrupted at t = ... s")."""
        if not self.finished:
            self._write(interrupted=True)

    def _write(self, interrupted: bool = False):
        wall = (self.last_wall - self.first_wall) if self.first_wall else 0.0
        decoded = {what: self._decoded(what) for what in self.series}
        try:
            result, extra = rebuild_run(
                self.cfg, self.timing.mode, decoded["odometry"], decoded["command"],
                decoded["true disturbance"], decoded["disturbance estimate"],
                self.plant_final, self.controller_status, wall, interrupted,
                x_estimate=decoded.get("state estimate"))
        except NoCompleteSample as exc:
            if interrupted:   # stopped before the flight: nothing is wrong
                self.get_logger().info("stopped before a complete sample: no files written")
            else:
                self.get_logger().error(f"{exc}: nothing to write")
            self.exit_code = exit_status.NOTHING_RECORDED
            self.finished, self._finished_at = True, time.monotonic()
            self.pub_status.publish(String(data=json.dumps({"state": "done"})))  # nothing more
            return
        if (self.plant_final or {}).get("state") == "timeout":
            self.exit_code = exit_status.LOCKSTEP_TIMEOUT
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
