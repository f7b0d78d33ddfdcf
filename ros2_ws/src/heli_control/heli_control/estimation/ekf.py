"""Error-state EKF of the core state from the IMU, GNSS, barometer and magnetometer.

The nominal state is the position P and velocity V (NED, m and m/s), the attitude R (body FRD →
world NED, a rotation matrix), the gyroscope and accelerometer biases b_g, b_a (FRD) and the
barometer's altitude bias b_h (m). The error state (:data:`ERROR_STATE`, 16) is
[δP δV δθ δb_g δb_a δb_h] with the attitude error in the body, R_true = R Exp(δθ).

* Propagation, at each IMU sample (strapdown, trapezoidal between the last two samples):
  ω = gyro - b_g, f = accel - b_a, R ← R Exp(ω dt), V̇ = R f + g e3, Ṗ = V. The process noise
  is continuous-time, from the Kalibr densities of ``sensors.imu`` (white noise on V̇ and θ̇,
  random walks on the biases) and the barometer drift's random walk, integrated over dt.
* GNSS: the fix through ``pymap3d.geodetic2enu`` at ``sensors.gnss.origin`` and ENU → NED
  (:mod:`heli_msgs_py.wire.frames`) measures P, the ENU velocity measures V. A fix is delivered
  ``latency_s`` after it was measured: the filter keeps each IMU step's prior (state and
  covariance) and the measurements applied there, applies the fix at the step of its stamp
  and re-propagates to now (exact, not an approximation, when the stamp falls on an IMU
  sample; otherwise at the last IMU sample before it).
* Barometer: the ISA inversion of the pressure less the origin's altitude measures
  -P_down + b_h; the drift is the random walk b_h, its noise the pressure noise through the
  local slope of the ISA.
* Magnetometer: the full field vector, Rᵀ m_NED (FRD), measures the attitude (heading and,
  with the field's dip, the tilt).

Output: :meth:`Ekf.state` at a control sample between IMU samples predicts the state from the
last IMU sample to it, that sample held (an output predictor; the filter is not changed).

Initialisation: from a given state ``x0`` (a vehicle on the ground knows where it starts),
with the standard deviations of :class:`InitialStd`; the biases start at zero. The filter's
time starts at the first IMU sample it is given.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Mapping

import numpy as np
import pymap3d

from heli_msgs_py.wire.frames import enu_to_ned, matrix_to_euler_zyx
from heli_sim.physics.model import rotation_matrix, skew
from heli_sim.physics.parameters import HELICOPTER
from heli_sim.physics.sensors import (
    ISA_EXPONENT,
    ISA_LAPSE_K_M,
    ISA_P0_PA,
    ISA_T0_K,
    SensorsConfig,
    isa_altitude,
    rate_divisor,
)

#: The error state's blocks (slices of its 16 components) in order.
ERROR_STATE = {"position": slice(0, 3), "velocity": slice(3, 6), "attitude": slice(6, 9),
               "gyroscope_bias": slice(9, 12), "accelerometer_bias": slice(12, 15),
               "barometer_bias": slice(15, 16)}
N_ERROR = 16
_P, _V, _TH = ERROR_STATE["position"], ERROR_STATE["velocity"], ERROR_STATE["attitude"]
_BG, _BA = ERROR_STATE["gyroscope_bias"], ERROR_STATE["accelerometer_bias"]
_BH = 15

#: The smallest variance a measurement is given: keeps the innovation covariance invertible
#: when a sensor is configured noiseless.
_VARIANCE_FLOOR = 1e-12
#: The magnetometer is fused in µT: its variances in T² would be near the floor above.
_TESLA_TO_MICROTESLA = 1e6

_GRAVITY = HELICOPTER["helicopter.gravity_m_s2"].default


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Exp(φ): the rotation of angle |φ| about φ (Rodrigues)."""
    angle = math.sqrt(float(phi @ phi))
    K = skew(phi)
    if angle < 1e-9:
        return np.eye(3) + K + 0.5 * K @ K
    return (np.eye(3) + math.sin(angle) / angle * K
            + (1.0 - math.cos(angle)) / angle ** 2 * K @ K)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Log(R): the rotation vector φ with Exp(φ) = R (angle below π)."""
    c = max(-1.0, min(1.0, 0.5 * (float(np.trace(R)) - 1.0)))
    angle = math.acos(c)
    w = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-9:
        return w
    return angle / math.sin(angle) * w


def isa_altitude_slope(pressure_pa: float) -> float:
    """d altitude / d pressure (m/Pa, negative) of :func:`isa_altitude` at ``pressure_pa``."""
    ratio = pressure_pa / ISA_P0_PA
    return (-ISA_T0_K / (ISA_LAPSE_K_M * ISA_EXPONENT * ISA_P0_PA)
            * ratio ** (1.0 / ISA_EXPONENT - 1.0))


@dataclass(frozen=True)
class InitialStd:
    """Standard deviations of the initial error: position m, velocity m/s, attitude rad (each
    axis), the turn-on biases (rad/s, m/s²) and the barometer's altitude offset (m; None: one
    reading's noise, as a barometer referenced on the ground at the start)."""

    position_m: float = 0.1
    velocity_m_s: float = 0.05
    attitude_rad: float = 0.01
    gyroscope_bias_rad_s: float = 0.005
    accelerometer_bias_m_s2: float = 0.05
    barometer_bias_m: float | None = None


class Nominal:
    """The nominal state: P, V (NED), R (FRD → NED), b_g, b_a (FRD) and b_h (m)."""

    __slots__ = ("p", "v", "R", "bg", "ba", "bh")

    def __init__(self, p, v, R, bg, ba, bh: float) -> None:
        self.p, self.v, self.R = np.array(p, float), np.array(v, float), np.array(R, float)
        self.bg, self.ba, self.bh = np.array(bg, float), np.array(ba, float), float(bh)

    def copy(self) -> "Nominal":
        return Nominal(self.p, self.v, self.R, self.bg, self.ba, self.bh)

    def inject(self, dx: np.ndarray) -> None:
        """Add an error-state correction (the attitude on the right: R Exp(δθ))."""
        self.p = self.p + dx[_P]
        self.v = self.v + dx[_V]
        R = self.R @ so3_exp(dx[_TH])
        self.R = R @ (1.5 * np.eye(3) - 0.5 * R.T @ R)   # back onto SO(3), to first order
        self.bg = self.bg + dx[_BG]
        self.ba = self.ba + dx[_BA]
        self.bh += float(dx[_BH])


class _Step:
    """One IMU step of the history: its sample k, the IMU sample, the prior (the state and
    covariance propagated to k, before any measurement) and the measurements applied at k."""

    __slots__ = ("k", "imu", "prior", "measurements")

    def __init__(self, k: int, imu: np.ndarray, prior: tuple[Nominal, np.ndarray]) -> None:
        self.k, self.imu, self.prior = k, imu, prior
        self.measurements: list[tuple[str, np.ndarray]] = []


class Ekf:
    """Error-state EKF of [P V Θ Ω] from :class:`~heli_sim.physics.sensors.SensorSuite`'s
    outputs (see the module's docstring).

    ``update(k, outputs)`` takes the suite's dict at control sample k; the IMU is required.
    ``compensate_latency=False`` applies a GNSS fix when it arrives, as if it were measured
    then (the simpler approximation, kept to measure what the latency costs).
    """

    def __init__(self, sensors: SensorsConfig, control_rate_hz: float,
                 gravity: float = _GRAVITY, x0: np.ndarray | None = None,
                 initial_std: InitialStd = InitialStd(), compensate_latency: bool = True) -> None:
        if not sensors.imu.enabled:
            raise ValueError("the EKF propagates with the IMU: sensors.imu.enabled must be true")
        self.cfg = sensors
        self.control_rate_hz = float(control_rate_hz)
        self.gravity = float(gravity)
        self.origin = tuple(float(v) for v in sensors.gnss.origin)
        self.field_ned = np.array(sensors.magnetometer.field_ned) * _TESLA_TO_MICROTESLA
        self.gnss_delay_k = 0
        if sensors.gnss.enabled and compensate_latency:
            divisor = rate_divisor(sensors.gnss.rate_hz, control_rate_hz)
            period = divisor / control_rate_hz
            self.gnss_delay_k = round(sensors.gnss.latency_s / period) * divisor
        imu_divisor = rate_divisor(sensors.imu.rate_hz, control_rate_hz)
        self._history_k = self.gnss_delay_k + 2 * imu_divisor
        self._process_density = self._process_noise_density()
        x0 = np.zeros(12) if x0 is None else np.asarray(x0, dtype=float)
        self.nominal = Nominal(x0[0:3], x0[3:6], rotation_matrix(x0[6:9]), np.zeros(3),
                               np.zeros(3), 0.0)
        self.P = self._initial_covariance(initial_std)
        self._history: list[_Step] = []
        self._omega = np.array(x0[9:12])

    def _process_noise_density(self) -> np.ndarray:
        """The diagonal of the continuous-time process noise (per second)."""
        imu, baro = self.cfg.imu, self.cfg.barometer
        q = np.zeros(N_ERROR)
        q[_V] = imu.accelerometer_noise_density ** 2
        q[_TH] = imu.gyroscope_noise_density ** 2
        q[_BG] = imu.gyroscope_random_walk ** 2
        q[_BA] = imu.accelerometer_random_walk ** 2
        slope = isa_altitude_slope(self._origin_pressure())
        q[_BH] = (baro.drift_random_walk * slope) ** 2 if baro.enabled else 0.0
        return q

    def _origin_pressure(self) -> float:
        """The ISA pressure at the origin's altitude (Pa)."""
        return ISA_P0_PA * (1.0 - ISA_LAPSE_K_M * self.origin[2] / ISA_T0_K) ** ISA_EXPONENT

    def _initial_covariance(self, std: InitialStd) -> np.ndarray:
        """diag of the initial error variances (:class:`InitialStd`)."""
        baro = std.barometer_bias_m
        if baro is None:
            baro = self.cfg.barometer.noise_std * abs(isa_altitude_slope(self._origin_pressure()))
        d = np.zeros(N_ERROR)
        d[_P], d[_V], d[_TH] = std.position_m ** 2, std.velocity_m_s ** 2, std.attitude_rad ** 2
        d[_BG] = std.gyroscope_bias_rad_s ** 2
        d[_BA] = std.accelerometer_bias_m_s2 ** 2
        d[_BH] = max(baro ** 2, _VARIANCE_FLOOR)
        return np.diag(d)

    # --- the interface -------------------------------------------------------------------

    def update(self, k: int, outputs: Mapping[str, np.ndarray]) -> None:
        """Take the sensor outputs of control sample ``k`` (the IMU first, then the others;
        a GNSS fix at its measurement's stamp)."""
        if "imu" in outputs:
            self._propagate_to(k, np.asarray(outputs["imu"], dtype=float))
        if not self._history:
            return                                  # nothing to correct before the first IMU
        for name in ("barometer", "magnetometer"):
            if name in outputs:
                self._apply(k, name, np.asarray(outputs[name], dtype=float))
        if "gnss" in outputs:
            self._apply(k - self.gnss_delay_k, "gnss", np.asarray(outputs["gnss"], dtype=float))

    def state(self, k: int | None = None) -> np.ndarray:
        """x̂ = [P V Θ Ω] (12,), NED/FRD: Θ the Z-Y-X Euler angles of R, Ω the last gyro sample
        less the estimated bias.

        At control sample ``k`` (None: at the last IMU sample), the state predicted from the
        last IMU sample to t_k with that sample held (:meth:`_predict_output`); the filter's
        own state is not changed. Between IMU samples this is what a vehicle's output
        predictor gives its controller; held instead, the estimate lags by up to an IMU
        period."""
        s = self.nominal
        if k is not None and self._history and k != self._history[-1].k:
            return self._predict_output(k)
        return np.concatenate((s.p, s.v, matrix_to_euler_zyx(s.R), self._omega - s.bg))

    def covariance(self) -> np.ndarray:
        """The error state's covariance (16, 16), in the order of :data:`ERROR_STATE` (the
        attitude block is that of the body rotation vector δθ, rad²)."""
        return self.P.copy()

    def rotation(self) -> np.ndarray:
        """The estimated attitude R (body FRD → world NED)."""
        return self.nominal.R.copy()

    def gyroscope_bias(self) -> np.ndarray:
        """b̂_g (rad/s, FRD)."""
        return self.nominal.bg.copy()

    def accelerometer_bias(self) -> np.ndarray:
        """b̂_a (m/s², FRD)."""
        return self.nominal.ba.copy()

    def barometer_bias(self) -> float:
        """b̂_h (m): the barometer's altitude less the true one."""
        return self.nominal.bh

    # --- propagation ---------------------------------------------------------------------

    def _propagate_to(self, k: int, imu: np.ndarray) -> None:
        """Propagate with the IMU sample of k and open its history step."""
        if self._history:
            last = self._history[-1]
            dt = (k - last.k) / self.control_rate_hz
            self.nominal, self.P = self._predict(self.nominal, self.P, last.imu, imu, dt)
        self._history.append(_Step(k, imu, (self.nominal.copy(), self.P.copy())))
        while self._history and self._history[0].k < k - self._history_k:
            self._history.pop(0)
        self._omega = imu[0:3].copy()

    def _predict_output(self, k: int) -> np.ndarray:
        """[P V Θ Ω] at sample k after the last IMU sample: the strapdown step of
        :meth:`_predict` over t_k - t_imu with the last sample's rate and specific force
        held."""
        s, last = self.nominal, self._history[-1]
        tau = (k - last.k) / self.control_rate_hz
        w = last.imu[0:3] - s.bg
        f = last.imu[3:6] - s.ba
        R1 = s.R @ so3_exp(w * tau)
        a = 0.5 * (s.R @ f + R1 @ f) + np.array([0.0, 0.0, self.gravity])
        return np.concatenate((s.p + s.v * tau + 0.5 * a * tau * tau, s.v + a * tau,
                               matrix_to_euler_zyx(R1), w))

    def _predict(self, s: Nominal, P: np.ndarray, imu0: np.ndarray, imu1: np.ndarray,
                 dt: float) -> tuple[Nominal, np.ndarray]:
        """The state and covariance one IMU step on (trapezoidal between the two samples)."""
        w = 0.5 * (imu0[0:3] + imu1[0:3]) - s.bg
        f0, f1 = imu0[3:6] - s.ba, imu1[3:6] - s.ba
        step = so3_exp(w * dt)
        R1 = s.R @ step
        a = 0.5 * (s.R @ f0 + R1 @ f1) + np.array([0.0, 0.0, self.gravity])
        out = Nominal(s.p + s.v * dt + 0.5 * a * dt * dt, s.v + a * dt,
                      R1 @ (1.5 * np.eye(3) - 0.5 * R1.T @ R1), s.bg, s.ba, s.bh)
        F = np.eye(N_ERROR)
        F[_P, _V] = np.eye(3) * dt
        F[_V, _TH] = -s.R @ skew(0.5 * (f0 + f1)) * dt
        F[_V, _BA] = -s.R * dt
        F[_TH, _TH] = step.T
        F[_TH, _BG] = -np.eye(3) * dt
        P1 = F @ P @ F.T + np.diag(self._process_density * dt)
        return out, 0.5 * (P1 + P1.T)

    # --- corrections ---------------------------------------------------------------------

    def _apply(self, k_stamp: int, name: str, z: np.ndarray) -> None:
        """Apply a measurement taken at ``k_stamp``: at the last IMU step at or before it,
        re-propagating the later steps (their IMU samples and measurements) to now. The
        history spans the GNSS latency and two IMU periods more, so a stamp older than it
        (applied at its oldest step) does not come from the suite."""
        steps = self._history
        i = len(steps) - 1
        while i > 0 and steps[i].k > k_stamp:
            i -= 1
        steps[i].measurements.append((name, z))
        if i == len(steps) - 1:
            self.nominal, self.P = self._correct(self.nominal, self.P, name, z)
            return
        s, P = steps[i].prior[0].copy(), steps[i].prior[1].copy()
        for m in steps[i].measurements:
            s, P = self._correct(s, P, *m)
        for j in range(i + 1, len(steps)):
            dt = (steps[j].k - steps[j - 1].k) / self.control_rate_hz
            s, P = self._predict(s, P, steps[j - 1].imu, steps[j].imu, dt)
            steps[j].prior = (s.copy(), P.copy())
            for m in steps[j].measurements:
                s, P = self._correct(s, P, *m)
        self.nominal, self.P = s, P

    def _correct(self, s: Nominal, P: np.ndarray, name: str,
                 z: np.ndarray) -> tuple[Nominal, np.ndarray]:
        """The Kalman update of one measurement (Joseph form), injected into the state."""
        residual, H, variances = getattr(self, f"_model_{name}")(s, z)
        S = H @ P @ H.T + np.diag(np.maximum(variances, _VARIANCE_FLOOR))
        K = np.linalg.solve(S, H @ P).T
        out = s.copy()
        out.inject(K @ residual)
        A = np.eye(N_ERROR) - K @ H
        P1 = A @ P @ A.T + K @ np.diag(np.maximum(variances, _VARIANCE_FLOOR)) @ K.T
        return out, 0.5 * (P1 + P1.T)

    def _model_gnss(self, s: Nominal, z: np.ndarray):
        """Fix and velocity: residual, H, variances."""
        g = self.cfg.gnss
        enu = pymap3d.geodetic2enu(z[0], z[1], z[2], *self.origin)
        measured = np.concatenate((enu_to_ned(np.array(enu)), enu_to_ned(z[3:6])))
        H = np.zeros((6, N_ERROR))
        H[0:3, _P] = np.eye(3)
        H[3:6, _V] = np.eye(3)
        variances = np.array([g.horizontal_noise_std, g.horizontal_noise_std,
                              g.vertical_noise_std, *(g.velocity_noise_std,) * 3]) ** 2
        return measured - np.concatenate((s.p, s.v)), H, variances

    def _model_barometer(self, s: Nominal, z: np.ndarray):
        """Altitude above the origin from the pressure: -P_down + b_h."""
        pressure = float(z[0])
        measured = isa_altitude(pressure) - self.origin[2]
        H = np.zeros((1, N_ERROR))
        H[0, 2], H[0, _BH] = -1.0, 1.0
        std = self.cfg.barometer.noise_std * abs(isa_altitude_slope(pressure))
        return np.array([measured - (-s.p[2] + s.bh)]), H, np.array([std ** 2])

    def _model_magnetometer(self, s: Nominal, z: np.ndarray):
        """The field in the body, Rᵀ m_NED (µT): H_θ = [Rᵀ m_NED]×."""
        predicted = s.R.T @ self.field_ned
        H = np.zeros((3, N_ERROR))
        H[:, _TH] = skew(predicted)
        std = self.cfg.magnetometer.noise_std * _TESLA_TO_MICROTESLA
        return z * _TESLA_TO_MICROTESLA - predicted, H, np.full(3, std ** 2)
