"""Stands in for another stack's estimator (tests/test_state_estimate_graph.py): a separate
process with its own rclpy that publishes, on odometry/filtered, each odometry message of the
plant as it came (the same bytes: the same stamp, frames and state), one per control sample.

A perfect estimator, so a lockstep run flown on it through ``--no-estimator`` must fly exactly
as one flown on the truth. Runs until SIGINT or SIGTERM.

    python estimate_relay.py lockstep|realtime
"""

from __future__ import annotations

import signal
import sys

from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import ExternalShutdownException

from heli_msgs_py.wire import topics


def main() -> int:
    mode = sys.argv[1]
    rclpy.init()
    signal.signal(signal.SIGTERM, lambda *_: rclpy.try_shutdown())
    node = rclpy.create_node("other_estimator")
    qos = topics.data_qos(mode)
    pub = node.create_publisher(Odometry, topics.ODOMETRY_FILTERED, qos)
    node.create_subscription(Odometry, topics.ODOMETRY, pub.publish, qos, raw=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
