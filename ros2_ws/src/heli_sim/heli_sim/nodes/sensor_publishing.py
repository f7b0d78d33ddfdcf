"""The plant node's sensors: the suite of ``sensors.*`` sampled at the odometry samples and
published on imu/data, gnss/fix, gnss/velocity, barometer/pressure and magnetometer.

At sample k the sensors due read x_k and ẋ_k of the one rule
(:func:`heli_sim.physics.sensors.sensor_state_derivative`: the plant's own Table 1 at k, the
input the rotor flew over the period ending at t_k, d(t_k, x_k)), as the offline runs do; ẋ
is computed only at a sample where some sensor is due. Each message is stamped with its
measurement's time (:meth:`SensorSuite.stamp_ns`) and carries the vehicle's frames and the
models' covariances (:mod:`heli_msgs_py.wire.sensor_codecs`).
"""

from __future__ import annotations

from typing import Callable

from geometry_msgs.msg import TwistWithCovarianceStamped
import numpy as np
from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix

from heli_msgs_py.wire import sensor_codecs as wire
from heli_msgs_py.wire import topics
from heli_sim.physics.sensors import SensorsConfig, SensorSuite, sensor_state_derivative

#: Message type of each sensor topic.
SENSOR_TYPES = {topics.IMU: Imu, topics.GNSS_FIX: NavSatFix,
                topics.GNSS_VELOCITY: TwistWithCovarianceStamped,
                topics.BAROMETER: FluidPressure, topics.MAGNETOMETER: MagneticField}


def sensor_encoders(suite: SensorSuite, world_frame: str, body_frame: str
                    ) -> dict[str, list[tuple[str, Callable[[np.ndarray, int], bytes]]]]:
    """name -> [(topic, encode(values, stamp_ns) -> bytes)] of each sensor of ``suite``, the
    covariances its model gives fixed once."""
    out: dict[str, list] = {}
    for name, model in suite.sensors.items():
        if name == "imu":
            g, a = model.angular_velocity_covariance(), model.linear_acceleration_covariance()
            out[name] = [(topics.IMU, lambda v, s, g=g, a=a:
                          wire.encode_imu_cdr(v, s, body_frame, g, a))]
        elif name == "gnss":
            p, c = model.position_covariance(), model.velocity_covariance()
            out[name] = [(topics.GNSS_FIX, lambda v, s, p=p:
                          wire.encode_navsatfix_cdr(v[0:3], s, body_frame, p)),
                         (topics.GNSS_VELOCITY, lambda v, s, c=c:
                          wire.encode_gnss_velocity_cdr(v[3:6], s, world_frame, c))]
        elif name == "barometer":
            var = model.variance()
            out[name] = [(topics.BAROMETER, lambda v, s, var=var:
                          wire.encode_fluid_pressure_cdr(v[0], s, body_frame, var))]
        else:
            c = model.covariance()
            out[name] = [(topics.MAGNETOMETER, lambda v, s, c=c:
                          wire.encode_magnetic_field_cdr(v, s, body_frame, c))]
    return out


class SensorPublishing:
    """The plant node's sensor suite and its publishers (none when every sensor is off).

    A sensor whose rate does not divide the control rate samples at the nearest rate the
    control grid allows (heli_sim.physics.sensors.rate_divisor), which the node logs at start.
    ``node``: the plant node, its frames already read
    (``world_frame``, ``body_frame``). ``u_flown`` is the input the rotor flew over the last
    control period (zeros before the first), set by the steppers.
    """

    def __init__(self, node, cfg: SensorsConfig, control_rate_hz: float, gravity_m_s2: float,
                 period_ns: int, qos) -> None:
        self.suite = SensorSuite(cfg, control_rate_hz, gravity_m_s2)
        self.period_ns = period_ns
        self.u_flown = np.zeros(4)
        self.enabled = bool(self.suite.sensors)
        for name, rate in self.suite.rates_hz.items():
            asked = getattr(cfg, name).rate_hz
            if abs(rate - asked) > 1e-9 * asked:
                node.get_logger().warn(
                    f"sensors.{name}.rate_hz: {asked:g} Hz does not divide the control rate "
                    f"{control_rate_hz:g} Hz: it samples at {rate:g} Hz")
        self.publishers: dict[str, list] = {}
        encoders_of = sensor_encoders(self.suite, node.world_frame, node.body_frame)
        for name, encoders in encoders_of.items():
            self.publishers[name] = [
                (node.create_publisher(SENSOR_TYPES[topic], topic, qos), encode)
                for topic, encode in encoders]

    def publish(self, k: int, plant, x: np.ndarray, d: np.ndarray) -> None:
        """The sensors due at sample ``k`` of ``plant`` at state ``x`` with d(t_k, x) = ``d``:
        sampled and published (nothing is computed when none is due)."""
        if not self.enabled or not self.suite.due(k):
            return
        xdot = sensor_state_derivative(plant.params, x, self.u_flown, d)
        for name, values in self.suite.sample(k, x, xdot).items():
            stamp = self.suite.stamp_ns(name, k, self.period_ns)
            for pub, encode in self.publishers[name]:
                pub.publish(encode(values, stamp))
