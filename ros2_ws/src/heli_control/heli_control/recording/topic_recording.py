"""What the recorder records and how: the run's topics, their QoS, the per-topic bookkeeping.

:data:`RECORDED` lists every topic of a run with its QoS class; :func:`subscription_qos` gives
the recorder's deep-history subscription for a class. A :class:`TopicRecording` writes the raw
messages into a :class:`~heli_control.recording.bag_writer.BagWriter`: one channel per topic,
opened at its first message with the QoS its publishers offer, the message counts and the
periodic flush.
"""

from __future__ import annotations

import json
import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, JointState, MagneticField, NavSatFix
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from heli_control.recording import bag_format, bag_qos, bag_schemas, bag_writer
from heli_msgs_py.params.param_file import ParameterError
from heli_msgs_py.wire import topics

try:   # built into the venv by scripts/build_tf2_msgs.sh; without it the plant publishes no /tf
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None

RUN_PARAMS = "run/params"   # std_msgs/String (JSON), latched: the run's parameters

#: (relative name, type, QoS class): every topic of a run. The external setpoints ("setpoint")
#: are recorded when someone publishes them, not waited for, as they come from outside the stack.
RECORDED = [
    (topics.ODOMETRY, Odometry, "data"),
    (topics.REFERENCE, MultiDOFJointTrajectory, "data"),
    (topics.DISTURBANCE_ESTIMATE, AccelStamped, "data"),
    (topics.DISTURBANCE_TRUE, AccelStamped, "data"),
    (topics.COMMAND, JointState, "data"),
    (topics.COMMAND_ARRAY, Float64MultiArray, "data"),
    (topics.PLANT_STATUS, String, "status"),
    (topics.MONITOR_STATUS, String, "status"),
    (topics.CONTROLLER_STATUS, String, "status"),
    (topics.RUN_PROGRESS, String, "status"),
    (topics.DIAGNOSTICS, DiagnosticArray, "status"),
    (topics.FAULT_EVENTS, DiagnosticArray, "status"),
    (topics.CLOCK, Clock, "clock"),
    (RUN_PARAMS, String, "status"),
    (topics.MARKERS, MarkerArray, "data"),
    (topics.SETPOINT_STATUS, String, "status"),
    (topics.SETPOINT_POSE, PoseStamped, "setpoint"),
    (topics.SETPOINT_PATH, Path, "setpoint"),
    (topics.SETPOINT_TRAJECTORY, MultiDOFJointTrajectory, "setpoint"),
]
if TFMessage is not None:
    RECORDED.append((topics.TF, TFMessage, "tf"))
#: Recorded too when sensor faults make the odometry differ from the truth.
RECORDED_TRUTH = (topics.ODOMETRY_TRUE, Odometry, "data")
#: Recorded too when the observer and the controller fly on the estimate (the estimator's).
RECORDED_ESTIMATE = (topics.ODOMETRY_FILTERED, Odometry, "data")
#: Recorded too when the plant's servos move as servos (it publishes their positions then).
RECORDED_SERVO = (topics.SERVO_POSITIONS, JointState, "data")

#: Recorded too for each sensor the plant has on (``sensors.<name>.enabled``): its topics.
RECORDED_SENSORS = {
    "imu": [(topics.IMU, Imu, "data")],
    "gnss": [(topics.GNSS_FIX, NavSatFix, "data"),
             (topics.GNSS_VELOCITY, TwistWithCovarianceStamped, "data")],
    "barometer": [(topics.BAROMETER, FluidPressure, "data")],
    "magnetometer": [(topics.MAGNETOMETER, MagneticField, "data")],
}


def recorded_sensors(sensors) -> list[tuple[str, type, str]]:
    """The sensor topics of a ``SensorsConfig`` (heli_sim/physics/sensors.py): those of the
    enabled sensors, which the plant publishes."""
    return [entry for name, entries in RECORDED_SENSORS.items()
            if getattr(sensors, name).enabled for entry in entries]


#: Deep reader histories: the recorder must not lose a sample while it is busy.
RECORDER_DEPTH = 2000


def subscription_qos(kind: str, mode: str) -> QoSProfile:
    """Compatible with what the stack's publishers offer, with a deep history."""
    if kind == "data":
        durability = topics.data_qos(mode).durability
    elif kind == "setpoint":
        durability = topics.SETPOINT_QOS.durability
    elif kind == "status":
        durability = DurabilityPolicy.TRANSIENT_LOCAL
    else:  # /clock, /tf ("tf"): volatile, as the plant offers them
        durability = DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORDER_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def open_bag(path: str, chunk_size: int, compression: str, overwrite: bool, params: dict,
             run: dict) -> bag_writer.BagWriter:
    """Create the bag at ``path`` with the run's metadata (its parameters and ``run``, a flat
    dict of the run's identity); ParameterError if it cannot be created."""
    try:
        bag = bag_writer.BagWriter(path, chunk_size=chunk_size, compression=compression,
                                   overwrite=overwrite)
    except bag_format.BagError as exc:
        raise ParameterError(str(exc)) from exc
    try:
        bag.add_metadata(bag_format.RUN_METADATA, {
            "run_params": json.dumps(params, sort_keys=True),
            **{k: str(v) for k, v in run.items()}, "started_at_ns": str(time.time_ns())})
    except OSError as exc:
        raise ParameterError(f"cannot write {bag.path}: {exc.strerror or exc}") from exc
    return bag


class TopicRecording:
    """The topics of one recording and their channels in ``bag``.

    ``publishers_info(topic)`` is the node's ``get_publishers_info_by_topic``: the QoS each
    channel records is what its publishers offer, or what the stack offers on that topic while
    none is discovered yet. Writing and flushing raise OSError (the caller stops recording).
    """

    def __init__(self, bag: bag_writer.BagWriter, mode: str,
                 publishers_info: Callable[[str], list]) -> None:
        self.bag = bag
        self.mode = mode
        self.publishers_info = publishers_info
        #: Full topic name -> (type name, message class, QoS class).
        self.types: dict[str, tuple[str, type, str]] = {}
        #: Messages written, and since the last flush.
        self.count = 0
        self.since_flush = 0

    def add(self, topic: str, cls: type, kind: str) -> None:
        """Record ``topic`` (full name) of message class ``cls`` and QoS class ``kind``."""
        self.types[topic] = (bag_schemas.type_name_of(cls), cls, kind)

    def kind(self, topic: str) -> str:
        """The QoS class of a recorded topic."""
        return self.types[topic][2]

    def qos(self, topic: str) -> QoSProfile:
        """The recorder's subscription QoS for a recorded topic."""
        return subscription_qos(self.kind(topic), self.mode)

    def offered_qos(self, topic: str) -> list[dict]:
        """The QoS profiles the publishers of ``topic`` offer, as the bag records them."""
        try:
            infos = self.publishers_info(topic)
        except Exception:  # pragma: no cover
            infos = []
        profiles = [bag_qos.qos_to_dict(i.qos_profile) for i in infos]
        if not profiles:  # not discovered yet: what the stack offers on this topic
            kind = self.kind(topic)
            q = subscription_qos(kind, self.mode)
            q.depth = (topics.LOCKSTEP_QOS.depth if kind == "data"
                       else topics.TF_QOS.depth if kind == "tf" else 10)
            profiles = [bag_qos.qos_to_dict(q)]
        return profiles

    def write(self, topic: str, data: bytes, info: dict) -> None:
        """One raw message: log time = DDS reception time, publish time = its source timestamp
        (both system clock, ns), and the publisher's sequence number."""
        log_ns = info.get("received_timestamp") or time.time_ns()
        pub_ns = info.get("source_timestamp") or log_ns
        if topic not in self.bag.channels:
            self.bag.add_topic(topic, self.types[topic][0], self.offered_qos(topic))
        self.bag.write(topic, data, log_ns, pub_ns, info.get("publication_sequence_number") or 0)
        self.count += 1
        self.since_flush += 1

    def flush(self, fsync: bool) -> None:
        """Close the open chunk (and fsync) if anything was written since the last flush."""
        if self.since_flush == 0:
            return
        self.bag.flush(fsync=fsync)
        self.since_flush = 0

    def close(self, subscribed: list[str], has_publishers: Callable[[str], bool]) -> dict:
        """Finish the bag; the ``subscribed`` topics that had publishers but no message are
        listed with 0 messages. The bag's metadata document."""
        for topic in subscribed:
            if topic not in self.bag.channels and has_publishers(topic):
                self.bag.add_topic(topic, self.types[topic][0], self.offered_qos(topic))
        return self.bag.close()
