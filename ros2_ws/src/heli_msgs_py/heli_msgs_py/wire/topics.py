"""Topic names (all relative, so ``-r __ns:=/heli1`` moves a whole vehicle), frames and QoS.

A topic's comment says its message type, its publisher and its subscribers.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: nav_msgs/Odometry, plant → all (with ``controller.state_source`` estimate: the estimator, the
#: trajectory and the monitor).
ODOMETRY = "odometry"
#: nav_msgs/Odometry, estimator → observer and controller (``controller.state_source`` estimate):
#: the EKF's estimate of each control sample, stamped with it.
ODOMETRY_FILTERED = "odometry/filtered"
#: nav_msgs/Odometry, plant → monitor/analysis (only when sensor faults are on).
ODOMETRY_TRUE = "ground_truth/odometry"
#: trajectory_msgs/MultiDOFJointTrajectory, trajectory → controller.
REFERENCE = "reference"
#: geometry_msgs/AccelStamped, observer → controller.
DISTURBANCE_ESTIMATE = "disturbance/estimate"
#: geometry_msgs/AccelStamped, plant → analysis.
DISTURBANCE_TRUE = "disturbance/true"
#: sensor_msgs/JointState (stamped, named), controller → plant.
COMMAND = "command/actuators"
#: sensor_msgs/JointState (stamped as the odometry sample, named as the command), plant →
#: recorder: the servos' positions reached (only with servo dynamics on).
SERVO_POSITIONS = "servo/positions"
# Sensors (heli_sim/physics/sensors.py), plant → estimator/recorder, data QoS of the mode, each
# stamped with its measurement's time, in the vehicle's frames (heli_msgs_py.wire.sensor_codecs):
#: sensor_msgs/Imu in base_link (REP 145: FLU, +g up at rest, no orientation).
IMU = "imu/data"
#: sensor_msgs/NavSatFix (WGS-84, ENU covariance), frame base_link (the antenna at its origin).
GNSS_FIX = "gnss/fix"
#: geometry_msgs/TwistWithCovarianceStamped: the GNSS velocity, ENU, in odom.
GNSS_VELOCITY = "gnss/velocity"
#: sensor_msgs/FluidPressure (Pa) in base_link.
BAROMETER = "barometer/pressure"
#: sensor_msgs/MagneticField (T) in base_link (FLU).
MAGNETOMETER = "magnetometer"
#: The sensor topics of each sensor of the suite (SENSOR_NAMES order).
SENSOR_TOPICS = {"imu": (IMU,), "gnss": (GNSS_FIX, GNSS_VELOCITY), "barometer": (BAROMETER,),
                 "magnetometer": (MAGNETOMETER,)}
#: std_msgs/Float64MultiArray (the design card's form).
COMMAND_ARRAY = "command/actuators_array"
#: std_msgs/String (JSON), plant → run supervisor.
PLANT_STATUS = "plant/status"
#: plant/status "state" values that end a run (the plant says why in "reason").
PLANT_FINAL_STATES = ("done", "lost", "timeout", "error")
#: std_msgs/String (JSON), run monitor → plant.
MONITOR_STATUS = "monitor/status"
#: std_msgs/String (JSON), controller loop statistics.
CONTROLLER_STATUS = "controller/status"
#: diagnostic_msgs/DiagnosticArray, every node: rejections, modes, faults.
DIAGNOSTICS = "diagnostics"
#: diagnostic_msgs/DiagnosticArray, plant → recorder/anyone (latched, EVENTS_QOS): the fault
#: events, one message per sample that has some, stamped with the sample's stamp.
FAULT_EVENTS = "events"
#: std_msgs/String (JSON), recording consumers → plant (lockstep flow control).
RUN_PROGRESS = "run/progress"
# External setpoints (REP 147 names; another stack → trajectory node), frame ``odom`` (ENU):
#: geometry_msgs/PoseStamped: go there, stop.
SETPOINT_POSE = "command/pose"
#: nav_msgs/Path: visit the poses in order, stopping at each.
SETPOINT_PATH = "command/path"
#: trajectory_msgs/MultiDOFJointTrajectory: timed points.
SETPOINT_TRAJECTORY = "command/trajectory"
#: std_msgs/String (JSON), trajectory node: accepted/refused, plan.
SETPOINT_STATUS = "setpoint/status"
#: visualization_msgs/MarkerArray in ``odom``: vehicle, paths.
MARKERS = "visualization/markers"
#: rosgraph_msgs/Clock (absolute: the ROS time source).
CLOCK = "/clock"
#: tf2_msgs/TFMessage, plant → all: odom → base_link per odometry sample (absolute, as tf2
#: expects; namespaced vehicles tell their frames apart by the plant's ``frame_prefix``).
TF = "/tf"

WORLD_FRAME = "odom"        # REP 105, ENU
BODY_FRAME = "base_link"    # REP 103, FLU


def prefixed_frame(prefix: str, frame: str) -> str:
    """``frame`` under a vehicle's tf prefix: ("heli1/", "odom") and ("heli1", "odom") →
    "heli1/odom"; "" leaves it as it is."""
    prefix = prefix.strip("/")
    return f"{prefix}/{frame}" if prefix else frame

#: Lockstep flow control: the plant stays at most this many steps ahead of the
#: slowest recording consumer (monitor, recorder), well inside the history depth
#: of LOCKSTEP_QOS, so nothing is overwritten before it was received.
LOCKSTEP_WINDOW = 50
#: Lockstep reference: each MultiDOFJointTrajectory message holds this much simulated time (one
#: point per control step), published one chunk ahead of the plant: at most two messages in flight
#: (inside LOCKSTEP_QOS's depth), and an external setpoint takes effect within two chunks (0.1 s).
LOCKSTEP_REFERENCE_CHUNK_S = 0.05


def lockstep_reference_chunk(period_ns: int) -> int:
    """Points per lockstep reference message at control period ``period_ns``.

    50 at 1 kHz, 10 at 200 Hz.
    """
    return max(1, int(round(LOCKSTEP_REFERENCE_CHUNK_S * 1e9 / period_ns)))


#: Lockstep traffic: nothing may be lost, so reliable with a deep history, and
#: transient-local so a subscription matched late (discovery can take seconds)
#: still receives what was published before it matched.
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Realtime traffic: reliable, only the newest samples matter.
REALTIME_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
#: /clock: volatile (a late joiner wants the time now, not the past), deep enough for a
#: recorder's bursts.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: /tf: what tf2's TransformBroadcaster offers (tf2_ros/qos.hpp DynamicBroadcasterQoS).
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
#: Status messages: late joiners get the last one.
STATUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Fault events: every one of a run kept for a late joiner (and re-latched by ``ros2 bag play``).
EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: External setpoints: reliable and volatile, the default QoS of rclpy/rclcpp publishers and of
#: ``ros2 topic pub`` (a volatile subscription also matches transient-local publishers).
SETPOINT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)


def data_qos(mode: str) -> QoSProfile:
    """The QoS of a mode's data topics (odometry, sensors, ...): lockstep's keeps every sample
    for the recording, realtime's the newest."""
    return LOCKSTEP_QOS if mode == "lockstep" else REALTIME_QOS
