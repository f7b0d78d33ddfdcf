"""Stands in for another ROS stack (tests/test_external_setpoints.py): a separate process with its
own rclpy.

Waits until the vehicle flies (odometry arriving, the trajectory node subscribed), publishes a
geometry_msgs/PoseStamped on command/pose, waits until the trajectory node has planned it and the
vehicle is within tol_m of the goal settle_s after the planned arrival, then publishes a
nav_msgs/Path on command/path and waits for its last goal likewise. Also publishes one setpoint in
an unknown frame, which must be refused. Prints one JSON line with what it saw; exit code 0 when
both goals were reached.

    python external_stack.py '<json: {"pose": [e, n, u, yaw], "path": [[e, n, u, yaw], ...],
                                      "tol_m": 0.1, "settle_s": 1}>'
"""

from __future__ import annotations

import json
import math
import sys
import time

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

WALL_LIMIT_S = 90.0


def pose_msg(e, n, u, yaw, frame="odom") -> PoseStamped:
    m = PoseStamped()
    m.header.frame_id = frame
    m.pose.position.x, m.pose.position.y, m.pose.position.z = float(e), float(n), float(u)
    m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return m


def main() -> int:
    spec = json.loads(sys.argv[1])
    tol = float(spec["tol_m"])
    settle = float(spec.get("settle_s", 0.0))   # hold the goal this long after the planned arrival
    rclpy.init()
    node = rclpy.create_node("other_stack")
    # What another stack would use: default QoS (reliable, volatile); status is latched.
    pub_pose = node.create_publisher(PoseStamped, "command/pose", 10)
    pub_path = node.create_publisher(Path, "command/path", 10)
    state = {"t": None, "pos": None, "status": []}

    def on_odom(msg):
        state["t"] = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        p = msg.pose.pose.position
        state["pos"] = (p.x, p.y, p.z)

    def on_clock(msg):
        # Odometry is subscribed only once the plant flies: before, the plant counts its odometry
        # subscribers to know the graph is complete, and this process is not part of the graph.
        if "odom_sub" not in state and msg.clock.sec + msg.clock.nanosec * 1e-9 > 0.2:
            state["odom_sub"] = node.create_subscription(Odometry, "odometry", on_odom, QoSProfile(
                depth=10, reliability=ReliabilityPolicy.RELIABLE))

    node.create_subscription(Clock, "/clock", on_clock,
                             QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(String, "setpoint/status",
                             lambda m: state["status"].append(json.loads(m.data)),
                             QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    deadline = time.monotonic() + WALL_LIMIT_S
    report = {"goals": []}

    def spin_until(cond, what):
        while not cond():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out waiting for {what}; last t={state['t']}")
            rclpy.spin_once(node, timeout_sec=0.01)

    def planned(kind, after):
        return [s for s in state["status"][after:]
                if s.get("state") == "planned" and s.get("kind") == kind]

    def fly(kind, publish, goal):
        n0 = len(state["status"])
        publish()
        report.setdefault("published_at_s", {})[kind] = state["t"]
        spin_until(lambda: planned(kind, n0), f"the {kind} setpoint to be planned")
        plan = planned(kind, n0)[0]
        arrival = plan["arrival_s"][-1]

        def reached():
            if state["t"] is None or state["t"] < arrival + settle or state["pos"] is None:
                return False
            return math.dist(state["pos"], goal[:3]) < tol
        spin_until(reached, f"the vehicle at {goal[:3]} (planned arrival {arrival:.2f} s)")
        report["goals"].append({"kind": kind, "goal": goal, "applied_at_s": plan["applied_at_s"],
                                "arrival_s": arrival, "reached_at_s": state["t"],
                                "pos": state["pos"]})

    try:
        spin_until(lambda: (state["t"] is not None
                            and state["t"] > float(spec.get("start_after_s", 0.5))
                            and pub_pose.get_subscription_count() >= 1
                            and pub_path.get_subscription_count() >= 1),
                   "the vehicle to fly")
        n0 = len(state["status"])
        # Unknown frame: must be refused. Our side matching first does not mean the trajectory
        # node's reader has matched too (volatile QoS: a sample sent before is lost), so it is sent
        # again until refused; a refusal changes nothing, and once one came back the node's reader
        # of command/pose is matched.
        last_sent = 0.0

        def refused():
            nonlocal last_sent
            if time.monotonic() - last_sent > 0.5:
                pub_pose.publish(pose_msg(*spec["pose"], frame="map"))
                last_sent = time.monotonic()
            return any(s.get("state") == "refused" for s in state["status"][n0:])
        spin_until(refused, "the refusal")
        report["refused"] = [s for s in state["status"][n0:] if s.get("state") == "refused"][0]
        fly("pose", lambda: pub_pose.publish(pose_msg(*spec["pose"])), spec["pose"])

        def send_path():
            path = Path()
            path.header.frame_id = "odom"
            path.poses = [pose_msg(*p) for p in spec["path"]]
            pub_path.publish(path)
        fly("path", send_path, spec["path"][-1])
        code = 0
    except TimeoutError as exc:
        report["error"] = str(exc)
        code = 1
    print(json.dumps(report), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
