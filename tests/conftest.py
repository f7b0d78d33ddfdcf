"""Session-wide test setup.

Keeps ROS 2 traffic of the test run on this host and on a DDS domain of its
own, so that concurrent test runs (or other ROS sessions) don't see each other:
the Fast DDS loopback profile (heli_msgs_py/config/fastdds_localhost.xml) with
ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT unless HELI_SIL_MULTI_HOST=1 (then
LOCALHOST). scripts/_env.sh sets the same variables; this covers running pytest
directly. Must run before rclpy is initialised, hence module level.
"""

import os
import tempfile

from heli_control.graph.processes import keep_dds_local

keep_dds_local(os.environ)
# Compiled loops (heli_sim.numerics.column_compiler) of the test run: one cache per user,
# outside the home directory.
os.environ.setdefault('HELI_KERNEL_CACHE',
                      os.path.join(tempfile.gettempdir(), f'heli_sil_test_kernels-{os.getuid()}'))
# 1..100: inside the range ROS documents as safe on Linux (0..101).
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
