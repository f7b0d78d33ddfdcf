"""Session-wide test setup.

Keeps ROS 2 traffic of the test run on this host and on a DDS domain of its
own, so that concurrent test runs (or other ROS sessions) don't see each other.
scripts/_env.sh sets the same variables; this covers running pytest directly.
Must run before rclpy is imported/initialised, hence module level.
"""

import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
# 1..100: inside the range ROS documents as safe on Linux (0..101).
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
