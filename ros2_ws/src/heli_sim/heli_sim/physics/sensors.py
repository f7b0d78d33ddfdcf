"""Sensor models of the helicopter: IMU, GNSS, barometer and magnetometer, each seeded.

Each model samples the true state ``x = [P V Θ Ω]`` (NED/FRD, SI) and its derivative ``ẋ``
(:func:`heli_sim.physics.model.derivatives`, whose V̇ is the world acceleration including
gravity and d_V, so the specific force is exact) at its own rate on the control
grid, and draws its noise from a stream of its own, ``default_rng([sensors.seed, stream])``:
switching one sensor on or off changes neither another sensor's draws nor the flight's. Each
sample draws once (one call of ``standard_normal``).

The noise model is Kalibr's and RotorS's, discretised at the sensor's period dt: white noise
of std ``density / sqrt(dt)`` and a bias (drift) random walk whose step has std
``random_walk * sqrt(dt)``. A bias starts at zero; a sample carries the bias of its time, then
the bias steps.

* :class:`Imu`: body rates Ω + bias + noise (rad/s) and specific force
  f = Rᵀ (V̇ - g e3) + bias + noise (m/s²), both FRD; at rest f = [0, 0, -g] FRD.
* :class:`Gnss`: the geodetic fix (latitude deg, longitude deg, altitude m; WGS-84, pymap3d)
  of the true position plus ENU noise, and the ENU velocity plus noise, delivered
  ``latency_s`` after it was measured.
* :class:`Barometer`: ISA static pressure (Pa) at the altitude plus noise plus a drift.
* :class:`Magnetometer`: the constant Earth field rotated into the body, Rᵀ m_NED (T, FRD),
  plus noise.

:class:`SensorSuite` holds the enabled ones and samples those due at a control sample k.
The models give FRD/NED values; the wire takes FLU (REP 103, ``base_link``) and ENU
(REP 105) through ``heli_msgs_py.wire.frames`` (:func:`imu_to_flu`, :func:`body_to_flu`).
The plant node publishes them (heli_sim.nodes.sensor_publishing) on ``imu/data``
(sensor_msgs/Imu), ``gnss/fix`` (sensor_msgs/NavSatFix), ``gnss/velocity``
(geometry_msgs/TwistWithCovarianceStamped), ``barometer/pressure`` (sensor_msgs/FluidPressure)
and ``magnetometer`` (sensor_msgs/MagneticField); the covariances those messages carry are
given by each model.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, fields
import math
from typing import Any, Mapping

import numpy as np
import pymap3d

from heli_msgs_py.params.param_file import ParameterError
from heli_msgs_py.wire.frames import frd_to_flu, ned_to_enu
from heli_sim.physics.model import derivatives, rotation_matrix
from heli_sim.physics.parameters import HELICOPTER, SENSORS

#: The sensors in the order the suite samples them.
SENSOR_NAMES = ("imu", "gnss", "barometer", "magnetometer")

# One stream per sensor, SeedSequence entropy [sensors.seed, stream]; the numbers are apart
# from the fault streams' (1 to 4, heli_sim.physics.faults) so equal seeds never give a sensor
# and a fault the same draws.
STREAM_IMU, STREAM_GNSS, STREAM_BAROMETER, STREAM_MAGNETOMETER = 101, 102, 103, 104

#: sensor_msgs/NavSatFix COVARIANCE_TYPE_DIAGONAL_KNOWN.
COVARIANCE_TYPE_DIAGONAL_KNOWN = 2
#: sensor_msgs/Imu: orientation_covariance[0] = -1 says the message carries no orientation.
ORIENTATION_NOT_PROVIDED = (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
#: Variance of the twist rows a GNSS receiver does not measure (the angular velocity): large,
#: so a filter fusing the message gives them no weight.
UNMEASURED_VARIANCE = 1e6

#: ISA troposphere (ICAO Doc 7488, U.S. Standard Atmosphere 1976): sea-level pressure and
#: temperature, lapse rate, standard gravity, molar mass of dry air and the gas constant the
#: standard is defined with (8.31432, not CODATA's 8.3144598: its tables, 89874.6 Pa at
#: 1000 m, are computed with this one).
ISA_P0_PA = 101325.0
ISA_T0_K = 288.15
ISA_LAPSE_K_M = 0.0065
ISA_G0_M_S2 = 9.80665
ISA_MOLAR_MASS_KG_MOL = 0.0289644
ISA_GAS_CONSTANT_J_MOL_K = 8.31432
ISA_EXPONENT = ISA_G0_M_S2 * ISA_MOLAR_MASS_KG_MOL / (ISA_GAS_CONSTANT_J_MOL_K * ISA_LAPSE_K_M)

_D = SENSORS.defaults("sensors.")
_GRAVITY = HELICOPTER["helicopter.gravity_m_s2"].default


def rate_divisor(rate_hz: float, control_rate_hz: float) -> int:
    """The number of control periods in one sensor period: a sensor samples at control samples
    only, every round(control rate / rate) of them, at least every one. Its rate is then the
    one asked when that divides the control rate (the defaults divide 1 kHz and 200 Hz), else
    the nearest the control grid allows (an IMU of 200 Hz at a 500 Hz control rate samples at
    250 Hz, at 100 Hz at 100 Hz): :func:`effective_rate_hz`."""
    return max(1, round(control_rate_hz / rate_hz))


def effective_rate_hz(rate_hz: float, control_rate_hz: float) -> float:
    """The rate a sensor asked ``rate_hz`` samples at on a ``control_rate_hz`` grid."""
    return control_rate_hz / rate_divisor(rate_hz, control_rate_hz)


def isa_pressure(altitude_m: float) -> float:
    """ISA troposphere static pressure (Pa) at ``altitude_m`` above sea level:
    p0 (1 - L h / T0)^(g0 M / (R L)); 101325 Pa at 0 m, 89874.6 Pa at 1000 m."""
    return ISA_P0_PA * (1.0 - ISA_LAPSE_K_M * altitude_m / ISA_T0_K) ** ISA_EXPONENT


def isa_altitude(pressure_pa: float) -> float:
    """The ISA troposphere altitude (m above sea level) of a static pressure: the inverse of
    :func:`isa_pressure`."""
    return ISA_T0_K / ISA_LAPSE_K_M * (1.0 - (pressure_pa / ISA_P0_PA) ** (1.0 / ISA_EXPONENT))


def _diagonal(v0: float, v1: float, v2: float) -> tuple[float, ...]:
    """A 3x3 diagonal covariance, row-major (a ROS message's float64[9])."""
    return (v0, 0.0, 0.0, 0.0, v1, 0.0, 0.0, 0.0, v2)


def body_to_flu(v_frd: np.ndarray) -> np.ndarray:
    """A body vector (rates, field) FRD → FLU, as the wire carries it (REP 103 base_link)."""
    return frd_to_flu(v_frd)


def imu_to_flu(values: np.ndarray) -> np.ndarray:
    """An :class:`Imu` sample [rates (3), specific force (3)] FRD → FLU: at rest the specific
    force is +g along FLU z (up), as REP 145 and sensor_msgs/Imu expect."""
    return np.concatenate((frd_to_flu(values[0:3]), frd_to_flu(values[3:6])))


# --- configuration -------------------------------------------------------------------------


@dataclass(frozen=True)
class ImuConfig:
    """``sensors.imu.*``."""

    enabled: bool = _D["imu.enabled"]
    rate_hz: float = _D["imu.rate_hz"]
    gyroscope_noise_density: float = _D["imu.gyroscope_noise_density"]
    gyroscope_random_walk: float = _D["imu.gyroscope_random_walk"]
    accelerometer_noise_density: float = _D["imu.accelerometer_noise_density"]
    accelerometer_random_walk: float = _D["imu.accelerometer_random_walk"]


@dataclass(frozen=True)
class GnssConfig:
    """``sensors.gnss.*``."""

    enabled: bool = _D["gnss.enabled"]
    rate_hz: float = _D["gnss.rate_hz"]
    origin: tuple[float, float, float] = _D["gnss.origin"]
    horizontal_noise_std: float = _D["gnss.horizontal_noise_std"]
    vertical_noise_std: float = _D["gnss.vertical_noise_std"]
    velocity_noise_std: float = _D["gnss.velocity_noise_std"]
    latency_s: float = _D["gnss.latency_s"]

    def __post_init__(self) -> None:
        lat, lon, _ = self.origin
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ParameterError(f"parameter 'sensors.gnss.origin': latitude must be -90 to 90 "
                                 f"and longitude -180 to 180 deg, got {lat:g}, {lon:g}")


@dataclass(frozen=True)
class BarometerConfig:
    """``sensors.barometer.*``."""

    enabled: bool = _D["barometer.enabled"]
    rate_hz: float = _D["barometer.rate_hz"]
    noise_std: float = _D["barometer.noise_std"]
    drift_random_walk: float = _D["barometer.drift_random_walk"]


@dataclass(frozen=True)
class MagnetometerConfig:
    """``sensors.magnetometer.*``."""

    enabled: bool = _D["magnetometer.enabled"]
    rate_hz: float = _D["magnetometer.rate_hz"]
    field_ned: tuple[float, float, float] = _D["magnetometer.field_ned"]
    noise_std: float = _D["magnetometer.noise_std"]


@dataclass(frozen=True)
class SensorsConfig:
    """The ``sensors.*`` parameters (:data:`~heli_sim.physics.parameters.SENSORS`)."""

    seed: int = _D["seed"]
    imu: ImuConfig = field(default_factory=ImuConfig)
    gnss: GnssConfig = field(default_factory=GnssConfig)
    barometer: BarometerConfig = field(default_factory=BarometerConfig)
    magnetometer: MagnetometerConfig = field(default_factory=MagnetometerConfig)

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> "SensorsConfig":
        """From flattened parameters (``sensors.*``; other names are ignored), each checked."""
        values = SENSORS.checked(params, "sensors.")
        seed = values.pop("seed", _D["seed"])
        groups: dict[str, dict[str, Any]] = {name: {} for name in SENSOR_NAMES}
        for key, value in values.items():
            sensor, leaf = key.split(".", 1)
            groups[sensor][leaf] = value
        kinds = {f.name: f.default_factory for f in fields(cls) if f.name != "seed"}
        return cls(seed=seed, **{n: kinds[n](**groups[n]) for n in SENSOR_NAMES})


# --- the models ----------------------------------------------------------------------------


class Imu:
    """Gyroscope and accelerometer, FRD, with white noise and bias random walks (Kalibr).

    ``sample`` gives [Ω + b_g + n_g (rad/s), f + b_a + n_a (m/s²)] with the specific force
    f = Rᵀ (V̇ - g e3): [0, 0, -g] at rest, level.
    """

    def __init__(self, cfg: ImuConfig, period_s: float, seed: int,
                 gravity_m_s2: float = _GRAVITY) -> None:
        self.period_s = period_s
        self.gravity_m_s2 = gravity_m_s2
        root = math.sqrt(period_s)
        self.gyroscope_noise_std = cfg.gyroscope_noise_density / root
        self.gyroscope_bias_step_std = cfg.gyroscope_random_walk * root
        self.accelerometer_noise_std = cfg.accelerometer_noise_density / root
        self.accelerometer_bias_step_std = cfg.accelerometer_random_walk * root
        self.gyroscope_bias = np.zeros(3)
        self.accelerometer_bias = np.zeros(3)
        self._rng = np.random.default_rng([seed, STREAM_IMU])

    def _truth(self, x: np.ndarray, xdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Ω, f = Rᵀ (V̇ - g e3)) of the state, FRD."""
        R = rotation_matrix(x[6:9])
        f = R.T @ (np.asarray(xdot[3:6], dtype=float) - np.array([0.0, 0.0, self.gravity_m_s2]))
        return np.asarray(x[9:12], dtype=float), f

    def sample(self, t: float, x: np.ndarray, xdot: np.ndarray) -> np.ndarray:
        """[rates (3) rad/s, specific force (3) m/s²], FRD, at time ``t``."""
        n = self._rng.standard_normal(12)
        omega, f = self._truth(x, xdot)
        gyro = omega + self.gyroscope_bias + self.gyroscope_noise_std * n[0:3]
        accel = f + self.accelerometer_bias + self.accelerometer_noise_std * n[3:6]
        self.gyroscope_bias = self.gyroscope_bias + self.gyroscope_bias_step_std * n[6:9]
        self.accelerometer_bias = (self.accelerometer_bias
                                   + self.accelerometer_bias_step_std * n[9:12])
        return np.concatenate((gyro, accel))

    def static_record(self, x: np.ndarray, xdot: np.ndarray, n: int) -> np.ndarray:
        """``n`` consecutive samples (n, 6) of one state, the same numbers as ``n`` calls of
        :meth:`sample` (the same draws, the same operations), computed at once."""
        draws = self._rng.standard_normal((n, 12))
        omega, f = self._truth(x, xdot)
        b_g = np.cumsum(np.vstack((self.gyroscope_bias,
                                   self.gyroscope_bias_step_std * draws[:, 6:9])), axis=0)
        b_a = np.cumsum(np.vstack((self.accelerometer_bias,
                                   self.accelerometer_bias_step_std * draws[:, 9:12])), axis=0)
        gyro = omega + b_g[:-1] + self.gyroscope_noise_std * draws[:, 0:3]
        accel = f + b_a[:-1] + self.accelerometer_noise_std * draws[:, 3:6]
        self.gyroscope_bias, self.accelerometer_bias = b_g[-1].copy(), b_a[-1].copy()
        return np.hstack((gyro, accel))

    def angular_velocity_covariance(self) -> tuple[float, ...]:
        """sensor_msgs/Imu angular_velocity_covariance: diag(density² / dt), (rad/s)²; the same
        in FRD and FLU."""
        v = self.gyroscope_noise_std ** 2
        return _diagonal(v, v, v)

    def linear_acceleration_covariance(self) -> tuple[float, ...]:
        """sensor_msgs/Imu linear_acceleration_covariance: diag(density² / dt), (m/s²)²."""
        v = self.accelerometer_noise_std ** 2
        return _diagonal(v, v, v)


class Gnss:
    """GNSS receiver: geodetic fix and ENU velocity with white noise, delivered late.

    ``sample`` gives [latitude deg, longitude deg, altitude m, v_east, v_north, v_up (m/s)]
    of the state measured ``latency_s`` earlier, or None while no fix is out yet (the first
    ``latency_s``). The fix is the true NED position through NED → ENU (frames) and
    ``pymap3d.enu2geodetic`` at ``origin`` (WGS-84), with the noise added in ENU metres.
    """

    def __init__(self, cfg: GnssConfig, period_s: float, seed: int) -> None:
        self.period_s = period_s
        self.origin = tuple(float(v) for v in cfg.origin)
        ratio = cfg.latency_s / period_s
        self.delay_samples = round(ratio)
        if abs(ratio - self.delay_samples) > 1e-9 * max(1.0, ratio):
            raise ParameterError(f"parameter 'sensors.gnss.latency_s': {cfg.latency_s:g} s must "
                                 f"be a whole number of GNSS periods ({period_s:g} s): a fix "
                                 "is measured at the GNSS samples only")
        self.noise_std = np.array([cfg.horizontal_noise_std, cfg.horizontal_noise_std,
                                   cfg.vertical_noise_std, cfg.velocity_noise_std,
                                   cfg.velocity_noise_std, cfg.velocity_noise_std])
        self._pending: deque[np.ndarray] = deque()
        self._rng = np.random.default_rng([seed, STREAM_GNSS])

    def measure(self, x: np.ndarray) -> np.ndarray:
        """The fix and velocity of state ``x`` now (one draw), without the latency."""
        n = self.noise_std * self._rng.standard_normal(6)
        east, north, up = ned_to_enu(x[0:3]) + n[0:3]
        lat, lon, alt = pymap3d.enu2geodetic(east, north, up, *self.origin)
        return np.concatenate(([lat, lon, alt], ned_to_enu(x[3:6]) + n[3:6]))

    def sample(self, t: float, x: np.ndarray, xdot: np.ndarray) -> np.ndarray | None:
        """The measurement taken ``latency_s`` before ``t`` (a ring of the pending ones)."""
        self._pending.append(self.measure(x))
        if len(self._pending) > self.delay_samples:
            return self._pending.popleft()
        return None

    def fix_to_enu(self, values: np.ndarray) -> np.ndarray:
        """The local ENU position (m) of a fix, ``pymap3d.geodetic2enu`` at the origin."""
        return np.array(pymap3d.geodetic2enu(values[0], values[1], values[2], *self.origin))

    def position_covariance(self) -> tuple[float, ...]:
        """sensor_msgs/NavSatFix position_covariance (ENU, m²), of type
        :data:`COVARIANCE_TYPE_DIAGONAL_KNOWN`."""
        h, _, v = self.noise_std[0:3] ** 2
        return _diagonal(float(h), float(h), float(v))

    def velocity_covariance(self) -> tuple[float, ...]:
        """geometry_msgs/TwistWithCovariance covariance (6x6 row-major): the ENU linear
        velocity's (m/s)², the unmeasured angular rows :data:`UNMEASURED_VARIANCE`."""
        diag = [*(float(s) ** 2 for s in self.noise_std[3:6]), *(UNMEASURED_VARIANCE,) * 3]
        return tuple(diag[i] if i == j else 0.0 for i in range(6) for j in range(6))


class Barometer:
    """Static pressure (Pa) of the ISA troposphere at the altitude, plus noise and a drift.

    The altitude is ``origin[2] - P_down`` (the GNSS origin's altitude taken as height above
    sea level); the drift is a random walk of ``drift_random_walk`` Pa/sqrt(s) from zero.
    """

    def __init__(self, cfg: BarometerConfig, period_s: float, seed: int,
                 origin_altitude_m: float = _D["gnss.origin"][2]) -> None:
        self.period_s = period_s
        self.origin_altitude_m = float(origin_altitude_m)
        self.noise_std = cfg.noise_std
        self.drift_step_std = cfg.drift_random_walk * math.sqrt(period_s)
        self.drift = 0.0
        self._rng = np.random.default_rng([seed, STREAM_BAROMETER])

    def sample(self, t: float, x: np.ndarray, xdot: np.ndarray) -> np.ndarray:
        """[pressure (Pa)] at time ``t``."""
        n = self._rng.standard_normal(2)
        p = isa_pressure(self.origin_altitude_m - float(x[2])) + self.drift + self.noise_std * n[0]
        self.drift += self.drift_step_std * float(n[1])
        return np.array([p])

    def variance(self) -> float:
        """sensor_msgs/FluidPressure variance (Pa²)."""
        return self.noise_std ** 2


class Magnetometer:
    """The Earth's field at the origin, constant in NED, rotated into the body: Rᵀ m_NED (T,
    FRD), plus white noise."""

    def __init__(self, cfg: MagnetometerConfig, period_s: float, seed: int) -> None:
        self.period_s = period_s
        self.field_ned = np.array(cfg.field_ned, dtype=float)
        self.noise_std = cfg.noise_std
        self._rng = np.random.default_rng([seed, STREAM_MAGNETOMETER])

    def sample(self, t: float, x: np.ndarray, xdot: np.ndarray) -> np.ndarray:
        """[field (3) T], FRD, at time ``t``."""
        n = self._rng.standard_normal(3)
        return rotation_matrix(x[6:9]).T @ self.field_ned + self.noise_std * n

    def covariance(self) -> tuple[float, ...]:
        """sensor_msgs/MagneticField magnetic_field_covariance (T²); the same in FRD and FLU."""
        v = self.noise_std ** 2
        return _diagonal(v, v, v)


# --- the suite -----------------------------------------------------------------------------


class SensorSuite:
    """The enabled sensors of a :class:`SensorsConfig` on the control grid.

    Each samples at the control samples k with ``k % divisor == 0`` (divisor = control rate /
    sensor rate, :func:`rate_divisor`), its period ``divisor / control_rate_hz``.
    """

    def __init__(self, cfg: SensorsConfig, control_rate_hz: float,
                 gravity_m_s2: float = _GRAVITY) -> None:
        self.control_period_s = 1.0 / control_rate_hz
        self.divisors: dict[str, int] = {}
        self.sensors: dict[str, Imu | Gnss | Barometer | Magnetometer] = {}
        for name in SENSOR_NAMES:
            sub = getattr(cfg, name)
            if not sub.enabled:
                continue
            divisor = rate_divisor(sub.rate_hz, control_rate_hz)
            period = divisor / control_rate_hz
            self.divisors[name] = divisor
            if name == "imu":
                self.sensors[name] = Imu(sub, period, cfg.seed, gravity_m_s2)
            elif name == "gnss":
                self.sensors[name] = Gnss(sub, period, cfg.seed)
            elif name == "barometer":
                self.sensors[name] = Barometer(sub, period, cfg.seed, cfg.gnss.origin[2])
            else:
                self.sensors[name] = Magnetometer(sub, period, cfg.seed)

    @property
    def rates_hz(self) -> dict[str, float]:
        """Each enabled sensor's rate on the control grid (Hz): its divisor's."""
        return {name: 1.0 / (d * self.control_period_s) for name, d in self.divisors.items()}

    def due(self, k: int) -> tuple[str, ...]:
        """The sensors that sample at control sample ``k``."""
        return tuple(n for n, d in self.divisors.items() if k % d == 0)

    def sample(self, k: int, x: np.ndarray, xdot: np.ndarray) -> dict[str, np.ndarray]:
        """name -> output of each sensor due at ``k`` (t = k x control period); a GNSS whose
        first fix is not out yet gives none."""
        t = k * self.control_period_s
        out = {}
        for name in self.due(k):
            value = self.sensors[name].sample(t, x, xdot)
            if value is not None:
                out[name] = value
        return out

    def stamp_ns(self, name: str, k: int, period_ns: int) -> int:
        """The stamp of ``name``'s output at control sample k: the time it was measured (a
        GNSS fix's, its latency earlier; ROS stamps a message with its measurement's time)."""
        if name == "gnss":
            k -= self.sensors[name].delay_samples * self.divisors[name]
        return k * period_ns


def sensor_state_derivative(params, x: np.ndarray, u_before: np.ndarray,
                            d: np.ndarray) -> np.ndarray:
    """ẋ the sensors read at sample k: eqs (12)-(15) at x_k with the input the rotor flew over
    the period that ends there (trim, zeros, at k = 0) and d(t_k, x_k); ``params``: the plant's
    own Table 1 at k. The plant node and the offline runs call this one rule."""
    return derivatives(params, x, u_before, d)


#: The width of each sensor's output (its columns after the stamp).
SENSOR_WIDTHS = {"imu": 6, "gnss": 6, "barometer": 1, "magnetometer": 3}


class SensorRecord:
    """A run's sensor outputs as arrays: name -> (m, 1 + width) rows [stamp s, values], the
    values as the models give them (IMU, magnetometer FRD; GNSS lat, lon, alt, ENU velocity;
    pressure Pa). timeseries.npz keeps them as ``sensor_<name>``."""

    def __init__(self) -> None:
        self.rows: dict[str, list[np.ndarray]] = {name: [] for name in SENSOR_NAMES}

    def add(self, suite: SensorSuite, k: int, period_ns: int,
            outputs: Mapping[str, np.ndarray]) -> None:
        for name, values in outputs.items():
            stamp_s = suite.stamp_ns(name, k, period_ns) * 1e-9
            self.rows[name].append(np.concatenate(([stamp_s], values)))

    def arrays(self) -> dict[str, np.ndarray]:
        """``sensor_<name>`` -> its rows (empty (0, 1 + width) when it gave none)."""
        return {f"sensor_{name}": (np.array(rows) if rows
                                   else np.zeros((0, 1 + SENSOR_WIDTHS[name])))
                for name, rows in self.rows.items()}
