"""The error-state EKF (heli_control.estimation.ekf) on a flown run: errors, consistency,
noiseless sensors, the GNSS latency and a gyroscope bias.

One Python-engine run of the default slalom (15 s) is flown once; its sensor outputs are drawn
from the recorded states with SensorSuite and sensor_state_derivative (the input flown over the
previous period, zeros at k = 0), as the plant node samples them. The errors are taken after a
settling time. The bounds are a little over twice what the default seed gives: the position
about a tenth of the GNSS's 1 m (horizontal) std, the velocity under the GNSS velocity's
0.1 m/s per axis, the attitude half a degree (the magnetometer's per-sample angle noise is about
half a degree, averaged by the gyroscope).
"""

from dataclasses import replace

import numpy as np
import pytest

from heli_control.estimation.ekf import ERROR_STATE, Ekf, so3_exp, so3_log
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_sim.physics import sensors as S
from heli_sim.physics.model import rotation_matrix

SETTLE_S = 3.0


@pytest.fixture(scope="module")
def flight():
    """(cfg, run, true params) of the default slalom, 15 s."""
    cfg = RunConfig.from_files(duration_s=15.0)
    run = simulate(cfg, engine="python")
    assert not run.diverged
    return cfg, run, cfg.plant_config().true_params


def sensor_outputs(flight, sensors: S.SensorsConfig) -> list[tuple[int, dict]]:
    """(k, SensorSuite.sample) at every control sample where a sensor is due."""
    cfg, run, params = flight
    suite = S.SensorSuite(sensors, cfg.control_rate_hz, params.gravity_m_s2)
    out = []
    for k in range(len(run.t)):
        if suite.due(k):
            u_before = run.u[k - 1] if k else np.zeros(4)
            xdot = S.sensor_state_derivative(params, run.x[k], u_before, run.d_true[k])
            out.append((k, suite.sample(k, run.x[k], xdot)))
    return out


def quiet(sensors: S.SensorsConfig) -> S.SensorsConfig:
    """The same sensors without noise, random walks or drift (the latency kept)."""
    return replace(
        sensors,
        imu=replace(sensors.imu, gyroscope_noise_density=0.0, gyroscope_random_walk=0.0,
                    accelerometer_noise_density=0.0, accelerometer_random_walk=0.0),
        gnss=replace(sensors.gnss, horizontal_noise_std=0.0, vertical_noise_std=0.0,
                     velocity_noise_std=0.0),
        barometer=replace(sensors.barometer, noise_std=0.0, drift_random_walk=0.0),
        magnetometer=replace(sensors.magnetometer, noise_std=0.0))


def run_filter(flight, outputs, **kwargs):
    """The filter over the outputs: (ekf, a dict of the RMS errors after SETTLE_S and the mean
    normalised estimation error squared of [P V θ])."""
    cfg, run, params = flight
    ekf = Ekf(cfg.sensors, cfg.control_rate_hz, params.gravity_m_s2, x0=run.x[0], **kwargs)
    errors, nees = [], []
    for k, values in outputs:
        ekf.update(k, values)
        if "imu" in values and k * cfg.control_period_s >= SETTLE_S:
            x_hat, truth = ekf.state(), run.x[k]
            e_att = so3_log(rotation_matrix(truth[6:9]).T @ ekf.rotation())
            e = np.concatenate((x_hat[0:6] - truth[0:6], e_att))
            errors.append(np.concatenate((e, x_hat[9:12] - truth[9:12])))
            nees.append(float(e @ np.linalg.solve(ekf.covariance()[0:9, 0:9], e)))
    errors = np.array(errors)
    rms = {name: float(np.sqrt(np.mean(np.sum(errors[:, s] ** 2, axis=1))))
           for name, s in (("position", slice(0, 3)), ("velocity", slice(3, 6)),
                           ("attitude", slice(6, 9)), ("rates", slice(9, 12)))}
    return ekf, rms, float(np.mean(nees))


@pytest.fixture(scope="module")
def noisy(flight):
    return sensor_outputs(flight, flight[0].sensors)


def test_the_estimate_beats_the_gnss_and_is_consistent(flight, noisy):
    cfg = flight[0].sensors
    ekf, rms, nees = run_filter(flight, noisy)
    assert rms["position"] < 0.25, rms                  # GNSS: 1 m, 1 m, 2 m std
    assert rms["velocity"] < 0.15, rms                  # GNSS: 0.1 m/s each axis
    assert np.degrees(rms["attitude"]) < 1.0, rms
    # Ω is the gyro less its bias: its error is the gyro's white noise, density / sqrt(dt)
    gyro_std = cfg.imu.gyroscope_noise_density / np.sqrt(1.0 / cfg.imu.rate_hz)
    assert rms["rates"] < 1.5 * np.sqrt(3) * gyro_std, rms
    assert 9 / 3 < nees < 9 * 3, nees                   # around its dimension, 9
    assert ekf.covariance().shape == (16, 16)
    assert ekf.state().shape == (12,)


@pytest.fixture(scope="module")
def noiseless(flight):
    return sensor_outputs(flight, quiet(flight[0].sensors))


def test_noiseless_sensors_give_an_error_near_zero(flight, noiseless):
    _, rms, _ = run_filter(flight, noiseless)
    assert rms["position"] < 2e-3 and rms["velocity"] < 5e-3, rms
    assert np.degrees(rms["attitude"]) < 0.02, rms


def test_the_gnss_latency_is_compensated(flight, noiseless):
    """With exact sensors a fix applied when it arrives (0.1 s late) is off by the distance
    flown meanwhile; applied at its stamp it is not."""
    _, late, _ = run_filter(flight, noiseless, compensate_latency=False)
    _, stamped, _ = run_filter(flight, noiseless)
    assert late["position"] > 0.3, late
    assert stamped["position"] < 0.02 * late["position"], (stamped, late)


def test_a_gyroscope_bias_is_estimated(flight, noisy):
    bias = np.array([0.004, -0.006, 0.005])             # about the initial std, 0.005 rad/s
    biased = [(k, {n: (v + np.r_[bias, 0.0, 0.0, 0.0] if n == "imu" else v)
                   for n, v in values.items()}) for k, values in noisy]
    ekf, rms, _ = run_filter(flight, biased)
    assert np.all(np.abs(ekf.gyroscope_bias() - bias) < 1e-3), ekf.gyroscope_bias()
    std = np.sqrt(np.diag(ekf.covariance())[ERROR_STATE["gyroscope_bias"]])
    assert np.all(std < 1e-3), std
    assert np.degrees(rms["attitude"]) < 1.0, rms


def test_the_isa_inversion_and_the_rotation_maps():
    for h in (0.0, 488.0, 1000.0, 3000.0):
        assert S.isa_altitude(S.isa_pressure(h)) == pytest.approx(h, abs=1e-6)
    phi = np.array([0.3, -0.2, 0.5])
    assert np.allclose(so3_log(so3_exp(phi)), phi, atol=1e-12)
    assert np.allclose(so3_exp(phi) @ so3_exp(phi).T, np.eye(3), atol=1e-12)


def test_the_filter_needs_the_imu():
    with pytest.raises(ValueError, match="imu"):
        Ekf(S.SensorsConfig(imu=S.ImuConfig(enabled=False)), 1000.0)


@pytest.mark.parametrize("rate, force", [
    (np.array([0.3, -0.2, 0.5]), None),                   # turning in place: attitude exact
    (np.zeros(3), np.array([1.0, 0.5, -11.81])),           # not turning: accelerating, exact
])
def test_between_imu_samples_the_estimate_is_predicted_to_the_sample(rate, force):
    """Noiseless IMU samples of a constant body rate (specific force: gravity's reaction,
    rotated) or of a constant specific force (level, not turning): the strapdown step is exact
    for both, so the estimate at every control sample, between the IMU's too, is the motion's
    closed form; held, it would lag by up to an IMU period."""
    g = 9.81
    sensors = quiet(RunConfig.from_files().sensors)
    control_hz, n = 1000.0, 200                         # IMU at 200 Hz: every 5th sample
    divisor = S.rate_divisor(sensors.imu.rate_hz, control_hz)
    ekf = Ekf(sensors, control_hz, g, x0=np.concatenate((np.zeros(6), np.zeros(3), rate)))
    theta0, v0 = np.zeros(3), np.array([2.0, -1.0, 0.5])
    ekf.nominal.v = v0.copy()
    for k in range(n):
        t = k / control_hz
        R = rotation_matrix(theta0) @ so3_exp(rate * t)
        f = R.T @ np.array([0.0, 0.0, -g]) if force is None else force
        if k % divisor == 0:
            ekf.update(k, {"imu": np.concatenate((rate, f))})
        x_hat = ekf.state(k)
        if force is None:
            assert np.max(np.abs(so3_log(rotation_matrix(x_hat[6:9]).T @ R))) < 1e-9, k
            # the specific force held over tau turns with the body: V is off by about
            # g |w| tau^2 / 2, second order in the time since the IMU sample
            tau = (k % divisor) / control_hz
            bound = 0.5 * g * np.linalg.norm(rate) * tau * tau
            assert np.linalg.norm(x_hat[3:6] - v0) <= bound + 1e-12, k
        else:
            a = rotation_matrix(theta0) @ force + np.array([0.0, 0.0, g])
            assert np.max(np.abs(x_hat[0:3] - (v0 * t + 0.5 * a * t * t))) < 1e-9, k
            assert np.max(np.abs(x_hat[3:6] - (v0 + a * t))) < 1e-9, k
        assert np.array_equal(x_hat[9:12], rate), k
        if k % divisor == 0:        # at an IMU sample: the filter's own state
            assert np.array_equal(x_hat, ekf.state()), k
