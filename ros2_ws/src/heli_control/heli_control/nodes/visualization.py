"""``ros2 run heli_control visualization``: MarkerArray of the flight, for RViz and Foxglove.

On ``visualization/markers``, frame ``odom`` (ENU), stamped with the odometry
time it shows, every ``visualization.period_s`` of simulated time (counted on
odometry stamps, so lockstep and realtime alike, and a bag replays it as flown):

* ``vehicle`` — an arrow along the body x axis and a box at the vehicle's pose;
* ``flown_path`` — LINE_STRIP of the positions at the publication times
  (the newest ``visualization.max_path_points``);
* ``reference_path`` — LINE_STRIP of the reference positions, likewise;
* ``goals`` — SPHERE_LIST of the goals of the last accepted external setpoint
  (from ``setpoint/status``).

A thin node: the markers are built by :func:`marker_shapes` from plain arrays and published
as serialized bytes (:mod:`heli_msgs_py.wire.markers`): rclpy's message conversion of two
2000-point paths costs a hundred times more CPU than writing their bytes (docs/performance.md).
"""

from __future__ import annotations

from collections import deque
import json

from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.node import Node
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from heli_control.control.trajectories import reference_at
from heli_control.nodes.common import declare_run_parameters
from heli_msgs_py.params.param_file import ParameterError
from heli_msgs_py.runtime.node_runtime import run_node
from heli_msgs_py.runtime.vehicle_frames import vehicle_frames
from heli_msgs_py.wire import codecs, frames, topics
from heli_msgs_py.wire.markers import MarkerShape, marker_array, marker_array_cdr

COLORS = {"vehicle": (0.1, 0.4, 1.0, 1.0), "flown_path": (0.1, 0.8, 0.2, 1.0),
          "reference_path": (1.0, 0.2, 0.2, 0.8), "goals": (1.0, 0.85, 0.0, 0.9)}
#: The vehicle's two markers: an arrow along body x, a box (Marker type, scale m).
VEHICLE_SHAPES = ((Marker.ARROW, (1.0, 0.12, 0.12)), (Marker.CUBE, (0.6, 0.25, 0.25)))
PATH_WIDTH_M = 0.05
GOAL_DIAMETER_M = 0.3


def marker_shapes(pos_enu, quat_xyzw, flown_enu, reference_enu, goals_enu) -> list[MarkerShape]:
    """The markers of one instant (positions ENU, m)."""
    pose = (*(float(v) for v in pos_enu), *(float(c) for c in quat_xyzw))
    shapes = [MarkerShape("vehicle", mid, mtype, pose, scale, COLORS["vehicle"])
              for mid, (mtype, scale) in enumerate(VEHICLE_SHAPES)]
    for ns, pts in (("flown_path", flown_enu), ("reference_path", reference_enu)):
        if len(pts) >= 2:  # a LINE_STRIP needs two points
            shapes.append(MarkerShape(ns, 0, Marker.LINE_STRIP, scale=(PATH_WIDTH_M, 0.0, 0.0),
                                      color=COLORS[ns], points=np.asarray(pts, dtype=float)))
    if len(goals_enu):
        shapes.append(MarkerShape("goals", 0, Marker.SPHERE_LIST, scale=(GOAL_DIAMETER_M,) * 3,
                                  color=COLORS["goals"],
                                  points=np.asarray(goals_enu, dtype=float)))
    return shapes


def build_markers(stamp_ns: int, pos_enu, quat_xyzw, flown_enu, reference_enu, goals_enu,
                  frame: str = topics.WORLD_FRAME) -> MarkerArray:
    """The MarkerArray of one instant (positions ENU, m): what the node publishes, as a
    message."""
    return marker_array(marker_shapes(pos_enu, quat_xyzw, flown_enu, reference_enu, goals_enu),
                        stamp_ns, frame)


def build_markers_cdr(stamp_ns: int, pos_enu, quat_xyzw, flown_enu, reference_enu, goals_enu,
                      frame: str = topics.WORLD_FRAME) -> bytes:
    """:func:`build_markers`, serialized: what the node publishes."""
    return marker_array_cdr(marker_shapes(pos_enu, quat_xyzw, flown_enu, reference_enu,
                                          goals_enu), stamp_ns, frame)


class VisualizationNode(Node):
    """Subscribes odometry, reference and setpoint/status; publishes visualization/markers
    (visualization_msgs/MarkerArray) on the odometry sample due every ``visualization.period_s``
    of simulated time."""

    def __init__(self):
        super().__init__("visualization")
        self.cfg, self.timing, _ = declare_run_parameters(self)
        self.declare_parameter("visualization.period_s", 0.1, ParameterDescriptor(
            description="simulated time between two MarkerArrays (s)", read_only=True))
        self.declare_parameter("visualization.max_path_points", 2000, ParameterDescriptor(
            description="newest points kept in each path LINE_STRIP", read_only=True))
        period = self.get_parameter("visualization.period_s").value
        keep = self.get_parameter("visualization.max_path_points").value
        if not isinstance(period, float) or not period > 0:
            raise ParameterError(f"parameter 'visualization.period_s': must be > 0, "
                                 f"got {period!r}")
        if not isinstance(keep, int) or keep < 2:
            raise ParameterError(f"parameter 'visualization.max_path_points': must be >= 2, "
                                 f"got {keep!r}")
        self.period_ns = int(round(period * 1e9))
        qos = topics.data_qos(self.timing.mode)
        self.frame, _ = vehicle_frames(self)    # the vehicle's odom (frame_prefix)
        self.pub = self.create_publisher(MarkerArray, topics.MARKERS, qos)
        self.create_subscription(Odometry, topics.ODOMETRY, self._on_odometry, qos, raw=True)
        self.create_subscription(MultiDOFJointTrajectory, topics.REFERENCE, self._on_reference,
                                 qos, raw=True)
        self.create_subscription(String, topics.SETPOINT_STATUS, self._on_status,
                                 topics.STATUS_QOS)
        self.flown: deque = deque(maxlen=keep)
        self.reference: deque = deque(maxlen=keep)
        self.latest_reference = None
        self.goals = np.zeros((0, 3))   # the planned goals, ENU (m)
        self.next_ns = 0
        self.published = 0
        self.get_logger().info(f"visualization up: markers on "
                               f"{self.resolve_topic_name(topics.MARKERS)} "
                               f"every {period:g} s (sim)")

    def _on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            samples = codecs.decode_reference(msg)
        except codecs.MessageError:
            return
        # Lockstep: a chunk ahead of the odometry; the marker takes its stamp's point.
        self.latest_reference = samples

    def _on_status(self, msg: String) -> None:
        try:
            doc = json.loads(msg.data)
        except ValueError:
            return
        if doc.get("state") != "planned":
            return
        try:
            goals = np.asarray(doc.get("goals_enu"), dtype=float)
        except (TypeError, ValueError):
            return
        if goals.ndim == 2 and goals.shape[1] == 3 and np.isfinite(goals).all():
            self.goals = goals   # (n, 3) ENU, m; anything else is not a list of goals

    def _on_odometry(self, msg: bytes) -> None:  # raw: codecs.decode_odometry_cdr
        try:
            stamp = codecs.odometry_stamp(msg)
        except codecs.MessageError:
            return
        if stamp < self.next_ns:  # most samples: only the stamp is read
            return
        try:
            _, x = codecs.decode_odometry_any(msg)
        except codecs.MessageError:
            return
        self.next_ns = stamp + self.period_ns
        pos, q, _, _ = frames.state_to_wire(x)
        self.flown.append(pos)
        if self.latest_reference is not None:
            ref = reference_at(self.latest_reference, stamp)
            self.reference.append(frames.ned_to_enu(ref[0:3]))
        if rclpy.ok():
            self.pub.publish(build_markers_cdr(stamp, pos, q, self.flown, self.reference,
                                               self.goals, self.frame))
            self.published += 1


def main(args=None) -> int:
    return run_node(VisualizationNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
