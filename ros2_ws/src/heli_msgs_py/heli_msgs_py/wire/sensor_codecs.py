"""numpy ↔ the sensor messages: sensor_msgs/Imu, NavSatFix, FluidPressure, MagneticField and
geometry_msgs/TwistWithCovarianceStamped (the GNSS velocity).

The values are the sensor models' (heli_sim/physics/sensors.py): body vectors FRD, the GNSS
fix geodetic and its velocity ENU. The wire carries them as REP 145 and the message
definitions say: the IMU and the magnetometer in ``base_link`` FLU (the IMU's specific force
+g up at rest, ``orientation_covariance[0] = -1``: no orientation), the fix in ``base_link``
(the antenna at the body origin) with its ENU covariance of type DIAGONAL_KNOWN, the velocity
ENU in ``odom``. FRD ↔ FLU is a sign change of y and z, so a round trip gives the model's
values exactly. The covariances are the models' (given by the caller).

The encoders write the serialized form (plain little-endian CDR, :mod:`heli_msgs_py.wire.cdr`,
the bytes rclpy's serialisation gives: tests/test_sensor_topics.py compares them); the
decoders take those bytes or a message object (rclpy's, or rosbags'), check it and give a
:class:`SensorReading`, or raise :class:`~heli_msgs_py.wire.codecs.MessageError`.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from heli_msgs_py.wire import cdr
from heli_msgs_py.wire.codecs import MessageError, ns_from_stamp
from heli_msgs_py.wire.frames import flu_to_frd, frd_to_flu

#: sensor_msgs/NavSatStatus STATUS_FIX and SERVICE_GPS.
STATUS_FIX = 0
SERVICE_GPS = 1
#: sensor_msgs/NavSatFix COVARIANCE_TYPE_DIAGONAL_KNOWN.
COVARIANCE_TYPE_DIAGONAL_KNOWN = 2
#: sensor_msgs/Imu orientation_covariance when the message carries no orientation (REP 145).
ORIENTATION_NOT_PROVIDED = (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
#: The orientation field of an IMU message without orientation: rclpy's default quaternion.
_NO_ORIENTATION = (0.0, 0.0, 0.0, 1.0)


class SensorReading(NamedTuple):
    """A decoded sensor message: its stamp (ns), frame, the values in the model's convention
    and its other fields by name (covariances, status)."""

    stamp_ns: int
    frame_id: str
    values: np.ndarray
    fields: dict[str, Any]


def _header(stamp_ns: int, frame: str) -> cdr.Writer:
    w = cdr.Writer()
    w.time(stamp_ns)
    w.string(frame)
    return w


def _checked(what: str, values) -> np.ndarray:
    if not all(map(math.isfinite, values)):
        raise MessageError(f"{what} has a non-finite value: {list(values)}")
    return np.array(values, dtype=float)


def _nine(cov) -> list[float]:
    cov = [float(c) for c in cov]
    if len(cov) != 9:
        raise ValueError(f"a 3x3 covariance has 9 elements, got {len(cov)}")
    return cov


def _reader(data, what: str):
    """A CDR reader of ``data`` at its header: (reader, stamp ns, frame_id)."""
    try:
        r = cdr.Reader(data, what)
        return r, r.time(), r.string()
    except cdr.CdrError as exc:
        raise MessageError(str(exc)) from None


def _read(read):
    """``read()``, its CdrError (truncated bytes) as a MessageError."""
    try:
        return read()
    except cdr.CdrError as exc:
        raise MessageError(str(exc)) from None


def _raw(msg) -> bool:
    return isinstance(msg, (bytes, bytearray, memoryview))


def _xyz(v) -> tuple[float, float, float]:
    return (float(v.x), float(v.y), float(v.z))


# --- IMU ----------------------------------------------------------------------------------
def encode_imu_cdr(values_frd, stamp_ns: int, frame: str, angular_velocity_covariance,
                   linear_acceleration_covariance) -> bytes:
    """An IMU sample [rates (3) rad/s, specific force (3) m/s²] FRD → serialized
    sensor_msgs/Imu in ``frame`` (FLU), without orientation."""
    w = _header(stamp_ns, frame)
    gyro = frd_to_flu(values_frd[0:3]).tolist()
    accel = frd_to_flu(values_frd[3:6]).tolist()
    w.doubles((*_NO_ORIENTATION, *ORIENTATION_NOT_PROVIDED, *gyro,
               *_nine(angular_velocity_covariance), *accel,
               *_nine(linear_acceleration_covariance)))
    return w.bytes()


def decode_imu(msg) -> SensorReading:
    """sensor_msgs/Imu (bytes or message) → values [rates, specific force] FRD; fields
    orientation, orientation_covariance, angular_velocity_covariance,
    linear_acceleration_covariance."""
    if _raw(msg):
        r, stamp, frame = _reader(msg, "imu")
        d = _read(lambda: r.doubles(37))
        q, q_cov, gyro, g_cov, acc, a_cov = d[0:4], d[4:13], d[13:16], d[16:25], d[25:28], d[28:]
    else:
        stamp, frame = ns_from_stamp(msg.header.stamp), msg.header.frame_id
        o = msg.orientation
        q = (o.x, o.y, o.z, o.w)
        q_cov, g_cov, a_cov = (msg.orientation_covariance, msg.angular_velocity_covariance,
                               msg.linear_acceleration_covariance)
        gyro, acc = _xyz(msg.angular_velocity), _xyz(msg.linear_acceleration)
    flu = _checked("imu angular velocity and linear acceleration", (*gyro, *acc))
    values = np.concatenate((flu_to_frd(flu[0:3]), flu_to_frd(flu[3:6])))
    return SensorReading(stamp, frame, values, {
        "orientation": tuple(float(c) for c in q),
        "orientation_covariance": tuple(float(c) for c in q_cov),
        "angular_velocity_covariance": tuple(float(c) for c in g_cov),
        "linear_acceleration_covariance": tuple(float(c) for c in a_cov)})


# --- GNSS ---------------------------------------------------------------------------------
def encode_navsatfix_cdr(fix, stamp_ns: int, frame: str, position_covariance) -> bytes:
    """A GNSS fix [latitude deg, longitude deg, altitude m] → serialized sensor_msgs/NavSatFix
    (STATUS_FIX, SERVICE_GPS), its ENU covariance DIAGONAL_KNOWN."""
    w = _header(stamp_ns, frame)
    w.octet(STATUS_FIX)
    w.u16(SERVICE_GPS)
    w.doubles((float(fix[0]), float(fix[1]), float(fix[2]), *_nine(position_covariance)))
    w.octet(COVARIANCE_TYPE_DIAGONAL_KNOWN)
    return w.bytes()


def decode_navsatfix(msg) -> SensorReading:
    """sensor_msgs/NavSatFix → values [latitude, longitude, altitude]; fields status,
    service, position_covariance, position_covariance_type."""
    if _raw(msg):
        r, stamp, frame = _reader(msg, "gnss fix")
        status, service, d, kind = _read(lambda: (r.i8(), r.u16(), r.doubles(12), r.u8()))
        fix, cov = d[0:3], d[3:12]
    else:
        stamp, frame = ns_from_stamp(msg.header.stamp), msg.header.frame_id
        status, service = msg.status.status, msg.status.service
        fix, cov = (msg.latitude, msg.longitude, msg.altitude), msg.position_covariance
        kind = msg.position_covariance_type
    return SensorReading(stamp, frame, _checked("gnss fix", fix), {
        "status": int(status), "service": int(service),
        "position_covariance": tuple(float(c) for c in cov),
        "position_covariance_type": int(kind)})


def encode_gnss_velocity_cdr(velocity_enu, stamp_ns: int, frame: str, covariance) -> bytes:
    """A GNSS velocity [v_east, v_north, v_up] → serialized
    geometry_msgs/TwistWithCovarianceStamped in ``frame`` (ENU), angular zero, the 6x6
    ``covariance``."""
    cov = [float(c) for c in covariance]
    if len(cov) != 36:
        raise ValueError(f"a 6x6 covariance has 36 elements, got {len(cov)}")
    w = _header(stamp_ns, frame)
    w.doubles((float(velocity_enu[0]), float(velocity_enu[1]), float(velocity_enu[2]),
               0.0, 0.0, 0.0, *cov))
    return w.bytes()


def decode_gnss_velocity(msg) -> SensorReading:
    """geometry_msgs/TwistWithCovarianceStamped → values [v_east, v_north, v_up]; fields
    angular, covariance."""
    if _raw(msg):
        r, stamp, frame = _reader(msg, "gnss velocity")
        d = _read(lambda: r.doubles(42))
        lin, ang, cov = d[0:3], d[3:6], d[6:42]
    else:
        stamp, frame = ns_from_stamp(msg.header.stamp), msg.header.frame_id
        lin, ang = _xyz(msg.twist.twist.linear), _xyz(msg.twist.twist.angular)
        cov = msg.twist.covariance
    return SensorReading(stamp, frame, _checked("gnss velocity", lin), {
        "angular": tuple(float(c) for c in ang), "covariance": tuple(float(c) for c in cov)})


# --- barometer ----------------------------------------------------------------------------
def encode_fluid_pressure_cdr(pressure_pa: float, stamp_ns: int, frame: str,
                              variance: float) -> bytes:
    """A pressure (Pa) → serialized sensor_msgs/FluidPressure."""
    w = _header(stamp_ns, frame)
    w.doubles((float(pressure_pa), float(variance)))
    return w.bytes()


def decode_fluid_pressure(msg) -> SensorReading:
    """sensor_msgs/FluidPressure → values [pressure Pa]; fields variance."""
    if _raw(msg):
        r, stamp, frame = _reader(msg, "barometer")
        p, var = _read(lambda: r.doubles(2))
    else:
        stamp, frame = ns_from_stamp(msg.header.stamp), msg.header.frame_id
        p, var = msg.fluid_pressure, msg.variance
    return SensorReading(stamp, frame, _checked("barometer pressure", (p,)),
                         {"variance": float(var)})


# --- magnetometer -------------------------------------------------------------------------
def encode_magnetic_field_cdr(field_frd, stamp_ns: int, frame: str, covariance) -> bytes:
    """A field [T (3)] FRD → serialized sensor_msgs/MagneticField in ``frame`` (FLU)."""
    w = _header(stamp_ns, frame)
    w.doubles((*frd_to_flu(field_frd[0:3]).tolist(), *_nine(covariance)))
    return w.bytes()


def decode_magnetic_field(msg) -> SensorReading:
    """sensor_msgs/MagneticField → values [field (3) T] FRD; fields
    magnetic_field_covariance."""
    if _raw(msg):
        r, stamp, frame = _reader(msg, "magnetometer")
        d = _read(lambda: r.doubles(12))
        b, cov = d[0:3], d[3:12]
    else:
        stamp, frame = ns_from_stamp(msg.header.stamp), msg.header.frame_id
        b, cov = _xyz(msg.magnetic_field), msg.magnetic_field_covariance
    return SensorReading(stamp, frame, flu_to_frd(_checked("magnetic field", b)),
                         {"magnetic_field_covariance": tuple(float(c) for c in cov)})
