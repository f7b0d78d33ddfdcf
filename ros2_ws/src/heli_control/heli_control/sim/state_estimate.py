"""A run flown on the state estimate (``state_source`` estimate): the vehicle's sensors and its
EKF, sample by sample, in the offline loop.

At each control sample the sensors due sample the true state by the plant node's rule
(heli_sim.physics.sensors.sensor_state_derivative: the input flown over the period that ends
there, d(t_k, x_k), the plant's own Table 1), and the EKF (heli_control.estimation.ekf) takes
them; the observer and the controller fly on its estimate instead of the odometry. The EKF
starts at the true initial state (a vehicle on the ground knows where it stands).
"""

from __future__ import annotations

import numpy as np

from heli_control.estimation.ekf import Ekf
from heli_msgs_py.params.param_file import ParameterError
from heli_sim.physics.sensors import SensorSuite, sensor_state_derivative


def estimate_error(x_estimate: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The state estimate's error ``x_estimate - x`` (n, 12), the Euler angles' differences
    wrapped to [-pi, pi); a row without an estimate (NaN) stays NaN."""
    err = np.asarray(x_estimate, dtype=float) - x
    err[:, 6:9] = (err[:, 6:9] + np.pi) % (2.0 * np.pi) - np.pi
    return err


def estimate_errors(t: np.ndarray, x: np.ndarray, x_estimate: np.ndarray,
                    from_s: float) -> dict[str, float | int | None]:
    """The estimate's RMS errors against the truth over t >= ``from_s``: position (m), velocity
    (m/s), attitude (rad, the Euler angles' differences wrapped to [-pi, pi)) and body rates
    (rad/s), each the RMS of the vector's norm; ``estimate_samples``, how many samples they
    are over (none: the errors are None, as every metric that cannot be computed). A row of
    ``x_estimate`` all NaN is a sample without an estimate (a graph run's
    stamp the estimator's odometry/filtered did not reach the monitor for): left out."""
    x_estimate = np.asarray(x_estimate, dtype=float)
    estimated = ~np.all(np.isnan(x_estimate), axis=1)
    err = estimate_error(x_estimate, x)[(t >= from_s) & estimated]

    def rms(cols: slice) -> float | None:     # None (null): no sample to take it over
        return float(np.sqrt(np.mean(np.sum(err[:, cols] ** 2, axis=1)))) if len(err) else None
    return {"estimate_rms_position_m": rms(slice(0, 3)),
            "estimate_rms_velocity_m_s": rms(slice(3, 6)),
            "estimate_rms_attitude_rad": rms(slice(6, 9)),
            "estimate_rms_rate_rad_s": rms(slice(9, 12)),
            "estimate_samples": len(err)}


class OnboardEstimate:
    """The sensors and the EKF of one run; :meth:`at` gives the estimate at each sample."""

    def __init__(self, cfg, x0: np.ndarray) -> None:
        sensors, g = cfg.sensors, cfg.plant_params.gravity_m_s2
        if not (sensors.imu.enabled and sensors.gnss.enabled):
            raise ParameterError("parameter 'controller.state_source': estimate needs the IMU "
                                 "and the GNSS (sensors.imu.enabled, sensors.gnss.enabled)")
        self.suite = SensorSuite(sensors, cfg.control_rate_hz, g)
        self.ekf = Ekf(sensors, cfg.control_rate_hz, g, x0=np.asarray(x0, dtype=float))

    def at(self, k: int, x: np.ndarray, u_before: np.ndarray, d: np.ndarray,
           params) -> np.ndarray:
        """The estimate at sample k, after the sensors due at k (true state x, the input flown
        over the period before, d(t_k, x_k), the plant's Table 1 ``params``), predicted to t_k
        from the last IMU sample."""
        if self.suite.due(k):
            xdot = sensor_state_derivative(params, x, u_before, d)
            self.ekf.update(k, self.suite.sample(k, x, xdot))
        return self.ekf.state(k)
