"""``ros2 run heli_control trajectory``: publishes the reference, flies external setpoints."""

from __future__ import annotations

import json
import math

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
import rclpy
from rclpy.node import Node
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from heli_control.control.setpoint_planner import SetpointPlanner, Waypoint
from heli_control.nodes.common import declare_run_parameters
from heli_msgs_py.runtime.health import NodeHealth
from heli_msgs_py.runtime.node_runtime import run_node, wall_timer
from heli_msgs_py.runtime.vehicle_frames import vehicle_frames
from heli_msgs_py.wire import codecs, frames, setpoint_codecs, topics

DECODERS = {"pose": setpoint_codecs.decode_pose_setpoint,
            "path": setpoint_codecs.decode_path_setpoint,
            "trajectory": setpoint_codecs.decode_trajectory_setpoint}
SETPOINT_TOPICS = (("pose", PoseStamped, topics.SETPOINT_POSE),
                   ("path", Path, topics.SETPOINT_PATH),
                   ("trajectory", MultiDOFJointTrajectory, topics.SETPOINT_TRAJECTORY))


class TrajectoryNode(Node):
    """Subscribes odometry and the external setpoints; publishes reference
    (trajectory_msgs/MultiDOFJointTrajectory) and setpoint/status (JSON, every decision).

    The scenario (``reference.scenario``) and variant come from the parameters; the corrected
    reference starts at the vehicle's state, taken from the first odometry. Lockstep: chunks of
    ``topics.LOCKSTEP_REFERENCE_CHUNK_S`` (0.05 s) of points on the control grid, each published
    one chunk ahead (the message stamped with the time of its first point): one reference message
    per 50 steps at 1 kHz instead of one per step, the controller buffering by stamp. Realtime:
    at ``timing.reference_rate_hz``, a horizon of points on the control grid from the newest
    odometry time, so the controller finds the sample for its own stamp.

    External setpoints (another stack flies the vehicle): ``command/pose``
    (geometry_msgs/PoseStamped), ``command/path`` (nav_msgs/Path) and ``command/trajectory``
    (trajectory_msgs/MultiDOFJointTrajectory), frame ``odom``. A valid one replaces the running
    reference by a plan of :mod:`heli_control.control.setpoint_planner` from the running
    reference's state at the newest odometry time: in lockstep it is applied at the first stamp
    not yet published, at the next odometry sample (so a run is deterministic given the step at
    which the setpoint arrived; the plan starts 0.05-0.1 s later), in realtime at once. A refused
    setpoint (unknown frame, NaN, ...) is logged (throttled) with the reason and the count. The
    built-in scenario flies until the first setpoint (``reference.scenario: external`` holds the
    start point).
    """

    def __init__(self):
        super().__init__("trajectory")
        self.cfg, self.timing, _ = declare_run_parameters(self)
        self.period_ns = self.cfg.control_period_ns
        self.lockstep = self.timing.mode == "lockstep"
        qos = topics.data_qos(self.timing.mode)
        self.frame, _ = vehicle_frames(self)    # the vehicle's odom (frame_prefix)
        self.pub = self.create_publisher(MultiDOFJointTrajectory, topics.REFERENCE, qos)
        self.pub_status = self.create_publisher(String, topics.SETPOINT_STATUS,
                                                topics.STATUS_QOS)
        self.create_subscription(Odometry, topics.ODOMETRY, self._on_odometry, qos, raw=True)
        for kind, cls, name in SETPOINT_TOPICS:
            self.create_subscription(cls, name, lambda msg, k=kind: self._on_setpoint(k, msg),
                                     topics.SETPOINT_QOS)
        self.planner: SetpointPlanner | None = None
        self.last_stamp = None
        self.health = NodeHealth(self)
        self.accepted = 0
        self.refused = 0
        # (kind, stamp ns, [SetpointPoint]) waiting for the next odometry sample
        self.pending = None
        self.published_until = 0      # lockstep: the reference is published for stamps below this
        self.end_ns = int(round(self.timing.duration_s * 1e9))
        # Realtime: points per published horizon (three publication periods).
        self.horizon = max(2, int(round(3 * self.cfg.control_rate_hz
                                        / self.timing.reference_rate_hz)))
        if not self.lockstep:
            wall_timer(self, 1.0 / self.timing.reference_rate_hz, self._publish_horizon)
        self._status({"state": "scenario", "scenario": self.cfg.scenario})
        setpoint_topics = ", ".join(self.resolve_topic_name(n) for _, _, n in SETPOINT_TOPICS)
        self.get_logger().info(f"trajectory up: {self.cfg.scenario} ({self.cfg.variant}), "
                               f"mode {self.timing.mode}; setpoints on {setpoint_topics}")

    @property
    def trajectory(self):
        """The running reference (None before the first odometry)."""
        return None if self.planner is None else self.planner.current

    def _on_odometry(self, msg: bytes) -> None:  # raw: codecs.decode_odometry_cdr
        if self.planner is None:
            got = self.health.accept(topics.ODOMETRY, codecs.decode_odometry_any, msg)
            if got is None:
                return
            stamp, x = got
            self.planner = SetpointPlanner(self.cfg.setpoint_limits, self.cfg.trajectory(x))
        else:
            # After the first sample only the time matters (the plan starts from the running
            # reference).
            try:
                stamp = codecs.odometry_stamp(msg)
            except codecs.MessageError as exc:
                self.health.reject(topics.ODOMETRY, str(exc))
                return
        if self.last_stamp is not None and stamp <= self.last_stamp:
            return
        self.last_stamp = stamp
        if self.lockstep:
            if self.pending is not None:
                # What is published stays as it was.
                self._apply(max(stamp, self.published_until))
            self._publish_ahead(stamp)
        elif self.pending is not None:
            self._apply(stamp)

    # -- external setpoints ------------------------------------------------
    def _on_setpoint(self, kind: str, msg) -> None:
        try:
            stamp, points = DECODERS[kind](msg)
        except codecs.MessageError as exc:
            self.refused += 1
            self.health.reject(f"setpoint/{kind}", str(exc))
            self._status({"state": "refused", "kind": kind, "reason": str(exc)})
            return
        self.pending = (kind, stamp, points if isinstance(points, list) else [points])
        if not self.lockstep and self.planner is not None and self.last_stamp is not None:
            self._apply(self.last_stamp)  # realtime: from the newest odometry time, now

    def _apply(self, t_ns: int) -> None:
        kind, stamp, points = self.pending
        self.pending = None
        t0 = t_ns * 1e-9
        # A timed trajectory's time_from_start counts from its stamp, or from now if that is
        # past (or zero).
        origin = max(stamp * 1e-9, t0)
        previous = self.planner.current
        try:
            plan = self.planner.replan(t0, [Waypoint(*p) for p in points], origin)
            checked = (*plan.arrival_times, plan.t_start)
            if not np.all(np.isfinite([plan.derivatives(t) for t in checked])):
                raise ValueError("the plan is not finite")
        except ValueError as exc:
            self.planner.current = previous
            self.refused += 1
            self.get_logger().warn(f"{kind} setpoint refused ({self.refused} so far): {exc}")
            self._status({"state": "refused", "kind": kind, "reason": str(exc)})
            return
        self.accepted += 1
        goals = [[float(v) for v in frames.ned_to_enu(np.array(p.pos))] for p in points]
        yaws = [None if p.yaw is None else frames.yaw_ned_to_enu(p.yaw) for p in points]
        self._status({"state": "planned", "kind": kind, "applied_at_s": t0,
                      "time_origin_s": origin, "arrival_s": plan.arrival_times,
                      "goals_enu": goals, "goal_yaw_enu": yaws,
                      "within_limits": plan.within_limits})
        note = ("" if plan.within_limits
                else " (start state beyond the limits: the plan exceeds them)")
        self.get_logger().info(f"{kind} setpoint accepted at t={t0:.3f} s: {len(points)} goal(s), "
                               f"arrival at t={plan.t_end:.3f} s{note}")

    def _status(self, doc: dict) -> None:
        doc = {**doc, "accepted": self.accepted, "refused": self.refused}
        if rclpy.ok():
            text = json.dumps(doc, allow_nan=False, default=_jsonable)
            self.pub_status.publish(String(data=text))

    # -- reference -----------------------------------------------------------
    def _publish(self, stamps: list[int], header_stamp: int) -> None:
        samples = [(s, self.planner.sample(s * 1e-9).as_array()) for s in stamps]
        if rclpy.ok():
            self.pub.publish(codecs.encode_reference_cdr(samples, header_stamp, self.frame))

    def _publish_ahead(self, stamp: int) -> None:
        """Lockstep: keep the reference published one chunk beyond the chunk of ``stamp``."""
        chunk = topics.lockstep_reference_chunk(self.period_ns) * self.period_ns
        while self.published_until <= min(stamp + chunk, self.end_ns):
            first = self.published_until
            # Stamped at its first point (time_from_start 0), as a trajectory message starts at
            # its header.
            self._publish(list(range(first, first + chunk, self.period_ns)), first)
            self.published_until = first + chunk

    def _publish_horizon(self) -> None:
        if self.planner is None or self.last_stamp is None:
            return
        stamps = [self.last_stamp + i * self.period_ns for i in range(self.horizon)]
        self._publish(stamps, self.last_stamp)


def _jsonable(v):
    f = float(v)
    return f if math.isfinite(f) else None


def main(args=None) -> int:
    return run_node(TrajectoryNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
