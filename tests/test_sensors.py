"""The sensor models (heli_sim.physics.sensors): noise and random walks as configured, the
Allan deviation of a static gyroscope, the frames, the geodetic fix, the ISA pressure, the
magnetic field, the streams and the suite's schedule.

Pure and seeded. The statistical checks allow a few times the sampling uncertainty of what they
estimate (a std from N samples: relative 1/sqrt(2N); a variance: sqrt(2/N)); each record is
drawn at once (Imu.static_record) or kept short, so every test takes about a second or less.
"""

from dataclasses import replace
import math
import re

import numpy as np
import pymap3d
import pytest

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_msgs_py.params.param_file import ParameterError
from heli_msgs_py.wire.frames import ned_to_enu
from heli_sim.physics import sensors as S
from heli_sim.physics.model import HelicopterParams, derivatives, euler_rate_matrix, initial_state
from heli_sim.physics.parameters import SENSORS

CONTROL_RATE_HZ = 1000.0
G = HelicopterParams().gravity_m_s2
REST = np.zeros(12)
QUIET_IMU = S.ImuConfig(gyroscope_noise_density=0.0, gyroscope_random_walk=0.0,
                        accelerometer_noise_density=0.0, accelerometer_random_walk=0.0)
QUIET_GNSS = S.GnssConfig(horizontal_noise_std=0.0, vertical_noise_std=0.0,
                          velocity_noise_std=0.0, latency_s=0.0)


def _state(position=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
           rates=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.array([*position, *velocity, *euler, *rates], dtype=float)


def _std_within(measured: float, configured: float, n: int, sigmas: float = 4.0) -> bool:
    return abs(measured / configured - 1.0) < sigmas / math.sqrt(2 * n)


def overlapping_adev(rate: np.ndarray, dt: float, tau: float) -> float:
    """Overlapping Allan deviation of a rate record (n,) at averaging time ``tau``."""
    m = int(round(tau / dt))
    theta = np.concatenate(([0.0], np.cumsum(rate) * dt))
    d = theta[2 * m:] - 2.0 * theta[m:-m] + theta[:-2 * m]
    return math.sqrt(np.mean(d ** 2) / (2.0 * tau ** 2))


# --- parameters ------------------------------------------------------------------------------


def test_the_defaults_are_the_schemas_and_parameters_are_checked():
    cfg = S.SensorsConfig()
    assert cfg == S.SensorsConfig.from_parameters({})
    assert cfg.imu.gyroscope_noise_density == (
        SENSORS["sensors.imu.gyroscope_noise_density"].default)
    assert (cfg.imu.rate_hz, cfg.gnss.rate_hz, cfg.barometer.rate_hz,
            cfg.magnetometer.rate_hz) == (200.0, 10.0, 50.0, 50.0)
    got = S.SensorsConfig.from_parameters({"sensors.seed": 7, "sensors.imu.rate_hz": 100,
                                           "sensors.gnss.enabled": False, "timing.mode": "x"})
    assert (got.seed, got.imu.rate_hz, got.gnss.enabled) == (7, 100.0, False)
    with pytest.raises(ParameterError, match="sensors.imu.rate_hz"):
        S.SensorsConfig.from_parameters({"sensors.imu.rate_hz": -1.0})
    with pytest.raises(ParameterError, match="unknown parameter.*imu.typo"):
        S.SensorsConfig.from_parameters({"sensors.imu.typo": 1.0})
    with pytest.raises(ParameterError, match="latitude"):
        S.SensorsConfig.from_parameters({"sensors.gnss.origin": [95.0, 0.0, 0.0]})


@pytest.mark.parametrize("p", [p for p in SENSORS if p.allowed is not None],
                         ids=lambda p: p.name)
def test_a_value_outside_a_range_is_refused_in_its_words(p):
    bad = float(p.allowed.maximum) * 2 + 1
    value = [bad, *p.default[1:]] if isinstance(p.default, tuple) else (
        int(bad) if p.allowed.integer else bad)
    name = f"{p.name}[0]" if isinstance(p.default, tuple) else p.name
    with pytest.raises(ParameterError, match=rf"parameter '{re.escape(name)}': must be "):
        S.SensorsConfig.from_parameters({p.name: value})


def test_a_rate_is_the_nearest_the_control_grid_allows():
    assert [S.rate_divisor(r, CONTROL_RATE_HZ) for r in (1000.0, 200.0, 50.0, 10.0, 0.5)] == [
        1, 5, 20, 100, 2000]
    # 300 Hz: every 3 samples (333 Hz); faster than the control rate: every sample
    assert [S.rate_divisor(r, CONTROL_RATE_HZ) for r in (300.0, 2000.0, 3.0)] == [3, 1, 333]
    assert S.effective_rate_hz(200.0, 500.0) == 250.0 and S.effective_rate_hz(200.0, 100.0) == 100
    cfg = replace(S.SensorsConfig(), barometer=S.BarometerConfig(rate_hz=300.0))
    suite = S.SensorSuite(cfg, CONTROL_RATE_HZ)
    assert suite.rates_hz["barometer"] == pytest.approx(1000.0 / 3, rel=1e-12)
    assert suite.due(3) == ("barometer",) and suite.due(5) == ("imu",)
    # the noise is the density over the period it samples at
    assert suite.sensors["barometer"].period_s == pytest.approx(0.003, rel=1e-12)
    cfg = replace(S.SensorsConfig(), gnss=S.GnssConfig(latency_s=0.15))
    with pytest.raises(ParameterError, match="whole number of GNSS periods"):
        S.SensorSuite(cfg, CONTROL_RATE_HZ)


# --- the suite and the streams ---------------------------------------------------------------


def test_the_suite_samples_each_sensor_at_its_divisor():
    suite = S.SensorSuite(S.SensorsConfig(), CONTROL_RATE_HZ)
    assert suite.divisors == {"imu": 5, "gnss": 100, "barometer": 20, "magnetometer": 20}
    assert suite.due(0) == S.SENSOR_NAMES
    assert suite.due(5) == ("imu",) and suite.due(7) == ()
    assert suite.due(20) == ("imu", "barometer", "magnetometer")
    # the first fix is delivered one latency (0.1 s, one GNSS period) after it was measured
    assert set(suite.sample(0, REST, REST)) == {"imu", "barometer", "magnetometer"}
    assert set(suite.sample(100, REST, REST)) == set(S.SENSOR_NAMES)
    off = S.SensorsConfig(imu=S.ImuConfig(enabled=False), gnss=S.GnssConfig(enabled=False))
    assert S.SensorSuite(off, CONTROL_RATE_HZ).due(0) == ("barometer", "magnetometer")


def test_each_sensor_draws_from_its_own_stream():
    def imu_record(cfg):
        suite = S.SensorSuite(cfg, CONTROL_RATE_HZ)
        return np.array([suite.sample(k, REST, REST)["imu"] for k in range(0, 500, 5)])
    every = imu_record(S.SensorsConfig())
    alone = imu_record(S.SensorsConfig(gnss=S.GnssConfig(enabled=False),
                                       barometer=S.BarometerConfig(enabled=False),
                                       magnetometer=S.MagnetometerConfig(enabled=False)))
    assert np.array_equal(every, alone)
    assert not np.array_equal(every, imu_record(S.SensorsConfig(seed=1)))


def test_a_static_record_is_the_samples_one_by_one():
    x = _state(euler=(0.1, -0.2, 0.3), rates=(0.01, 0.02, -0.03))
    xdot = np.arange(12.0)
    one = S.Imu(S.ImuConfig(), 0.005, 3)
    loop = np.array([one.sample(0.0, x, xdot) for _ in range(200)])
    block = S.Imu(S.ImuConfig(), 0.005, 3)
    assert np.array_equal(block.static_record(x, xdot, 200), loop)
    assert np.array_equal(block.gyroscope_bias, one.gyroscope_bias)
    assert np.array_equal(block.accelerometer_bias, one.accelerometer_bias)


# --- IMU -------------------------------------------------------------------------------------


def test_imu_white_noise_std_is_density_over_root_period():
    cfg = S.ImuConfig(gyroscope_random_walk=0.0, accelerometer_random_walk=0.0)
    dt, n = 1.0 / cfg.rate_hz, 100_000
    imu = S.Imu(cfg, dt, 0)
    rec = imu.static_record(REST, REST, n)
    gyro_std, accel_std = rec[:, 0:3].std(axis=0), (rec[:, 3:6] - [0.0, 0.0, -G]).std(axis=0)
    for std in gyro_std:
        assert _std_within(std, cfg.gyroscope_noise_density / math.sqrt(dt), n)
    for std in accel_std:
        assert _std_within(std, cfg.accelerometer_noise_density / math.sqrt(dt), n)
    assert np.allclose(rec[:, 0:3].mean(axis=0), 0.0, atol=5 * imu.gyroscope_noise_std
                       / math.sqrt(n))


@pytest.mark.parametrize("sensor", ["gyroscope", "accelerometer"])
def test_imu_bias_variance_grows_as_random_walk_squared_times_time(sensor):
    other = "accelerometer" if sensor == "gyroscope" else "gyroscope"
    cfg = replace(QUIET_IMU, **{f"{sensor}_random_walk": getattr(S.ImuConfig(),
                                                                  f"{sensor}_random_walk")})
    walk = getattr(cfg, f"{sensor}_random_walk")
    dt, runs, steps = 1.0 / cfg.rate_hz, 400, 2000                # T up to 10 s
    cols = slice(0, 3) if sensor == "gyroscope" else slice(3, 6)
    bias = np.stack([S.Imu(cfg, dt, seed).static_record(REST, REST, steps)[:, cols]
                     for seed in range(runs)])
    bias -= np.zeros(3) if sensor == "gyroscope" else [0.0, 0.0, -G]   # minus the truth
    assert getattr(cfg, f"{other}_random_walk") == 0.0
    for k in (200, 1000, 1999):                                   # T = 1, 5, 9.995 s
        var = float(np.mean(bias[:, k, :] ** 2))
        n = runs * 3
        assert abs(var / (walk ** 2 * k * dt) - 1.0) < 4 * math.sqrt(2.0 / n), (k, var)


def test_static_gyro_allan_deviation():
    """White noise: density/sqrt(tau) at short tau; the random walk lifts it at long tau
    (sigma^2 = N^2 / tau + K^2 tau / 3)."""
    cfg = S.ImuConfig()
    dt = 1.0 / cfg.rate_hz
    rec = S.Imu(cfg, dt, 0).static_record(REST, REST, int(3600 / dt))
    n_d, k_w = cfg.gyroscope_noise_density, cfg.gyroscope_random_walk
    for tau, rel in ((1.0, 0.05), (100.0, 0.35)):
        adev = np.mean([overlapping_adev(rec[:, i], dt, tau) for i in range(3)])
        model = math.sqrt(n_d ** 2 / tau + k_w ** 2 * tau / 3.0)
        assert abs(adev / model - 1.0) < rel, (tau, adev, model)
        if tau == 1.0:
            assert abs(adev / (n_d / math.sqrt(tau)) - 1.0) < rel
        else:
            assert adev > 3.0 * n_d / math.sqrt(tau)


def test_at_rest_the_specific_force_is_minus_g_frd_and_up_in_flu():
    imu = S.Imu(QUIET_IMU, 0.005, 0)
    for yaw in (0.0, 1.0, -2.5):
        values = imu.sample(0.0, _state(position=(3.0, -4.0, -10.0), euler=(0.0, 0.0, yaw)), REST)
        assert np.allclose(values, [0.0, 0.0, 0.0, 0.0, 0.0, -G], atol=1e-12)
        assert np.allclose(S.imu_to_flu(values), [0.0, 0.0, 0.0, 0.0, 0.0, G], atol=1e-12)
    # in flight without disturbance the specific force is the thrust along body z, eq. (13)
    params = HelicopterParams()
    x = _state(euler=(0.3, -0.2, 1.1), velocity=(1.0, 2.0, -0.5), rates=(0.2, -0.1, 0.3))
    u = np.array([0.07, 0.01, -0.02, 0.03])
    xdot = derivatives(params, x, u, np.zeros(6))
    thrust = -G + params.z_w * x[5] + params.z_col * u[0]
    assert np.allclose(imu.sample(0.0, x, xdot)[3:6], [0.0, 0.0, thrust], atol=1e-12)
    assert np.allclose(imu.sample(0.0, x, xdot)[0:3], x[9:12], atol=0.0)


def test_integrating_the_noiseless_gyro_reproduces_the_plants_attitude():
    run = simulate(RunConfig(duration_s=3.0), engine="python")
    assert not run.diverged
    params, step = run.config.plant_params, 5                     # the IMU at 200 Hz
    imu = S.Imu(QUIET_IMU, step / CONTROL_RATE_HZ, 0)
    ks = range(0, len(run.t), step)
    gyro = np.array([imu.sample(run.t[k], run.x[k],
                                derivatives(params, run.x[k], run.u[k], run.d_true[k]))[0:3]
                     for k in ks])
    dt = step / CONTROL_RATE_HZ
    theta = run.x[0, 6:9].copy()
    worst = 0.0
    for i in range(len(gyro) - 1):                                # RK4, rates linear in between
        w0, w1 = gyro[i], gyro[i + 1]
        wm = 0.5 * (w0 + w1)
        k1 = euler_rate_matrix(theta) @ w0
        k2 = euler_rate_matrix(theta + 0.5 * dt * k1) @ wm
        k3 = euler_rate_matrix(theta + 0.5 * dt * k2) @ wm
        k4 = euler_rate_matrix(theta + dt * k3) @ w1
        theta = theta + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        worst = max(worst, float(np.max(np.abs(theta - run.x[ks[i + 1], 6:9]))))
    assert np.ptp(run.x[:, 6:9], axis=0).max() > 0.05             # the attitude moved
    assert worst < 2e-4, worst


def test_imu_covariances_are_the_white_noise_variances():
    cfg = S.ImuConfig()
    imu = S.Imu(cfg, 0.005, 0)
    gyro = np.array(imu.angular_velocity_covariance()).reshape(3, 3)
    accel = np.array(imu.linear_acceleration_covariance()).reshape(3, 3)
    assert np.allclose(gyro, np.eye(3) * cfg.gyroscope_noise_density ** 2 / 0.005, rtol=1e-12)
    assert np.allclose(accel, np.eye(3) * cfg.accelerometer_noise_density ** 2 / 0.005,
                       rtol=1e-12)
    assert S.ORIENTATION_NOT_PROVIDED[0] == -1.0


# --- GNSS ------------------------------------------------------------------------------------


def test_a_gnss_fix_comes_back_to_the_local_enu_within_a_millimetre():
    gnss = S.Gnss(QUIET_GNSS, 0.1, 0)
    for pos in ((0.0, 0.0, 0.0), (8.0, 2.0, 1.0), (500.0, -300.0, -120.0), (-2e3, 1e3, -50.0)):
        x = _state(position=pos, velocity=(1.0, -2.0, 0.5))
        fix = gnss.sample(0.0, x, REST)
        assert np.max(np.abs(gnss.fix_to_enu(fix) - ned_to_enu(np.array(pos)))) < 1e-3
        assert np.allclose(fix[3:6], [-2.0, 1.0, -0.5], atol=0.0)
        assert np.allclose(pymap3d.geodetic2enu(*fix[0:3], *gnss.origin),
                           ned_to_enu(np.array(pos)), atol=1e-3)
    at_origin = gnss.sample(0.0, REST, REST)
    assert np.allclose(at_origin[0:3], S.GnssConfig().origin, atol=1e-9)


def test_gnss_noise_and_latency():
    cfg = S.GnssConfig(latency_s=0.2)
    gnss, n = S.Gnss(cfg, 0.1, 0), 4000
    assert gnss.delay_samples == 2
    x = _state(position=(10.0, 20.0, -30.0), velocity=(1.0, 2.0, 3.0))
    out = [gnss.sample(0.1 * k, x, REST) for k in range(n + 2)]
    assert out[0] is None and out[1] is None
    fixes = np.array(out[2:])
    enu = np.array(pymap3d.geodetic2enu(fixes[:, 0], fixes[:, 1], fixes[:, 2], *gnss.origin)).T
    err = enu - ned_to_enu(x[0:3])
    for axis, std in enumerate((cfg.horizontal_noise_std, cfg.horizontal_noise_std,
                                cfg.vertical_noise_std)):
        assert _std_within(err[:, axis].std(), std, n)
    for std in (fixes[:, 3:6] - ned_to_enu(x[3:6])).std(axis=0):
        assert _std_within(std, cfg.velocity_noise_std, n)
    # a fix delivered at k is the measurement taken two GNSS periods earlier
    late, now = S.Gnss(cfg, 0.1, 5), S.Gnss(replace(cfg, latency_s=0.0), 0.1, 5)
    path = [_state(position=(float(k), 0.0, 0.0)) for k in range(6)]
    delivered = [late.sample(0.1 * k, p, REST) for k, p in enumerate(path)]
    measured = [now.sample(0.1 * k, p, REST) for k, p in enumerate(path)]
    assert delivered[:2] == [None, None]
    assert all(np.array_equal(d, m) for d, m in zip(delivered[2:], measured[:-2]))


def test_gnss_covariances():
    gnss = S.Gnss(S.GnssConfig(), 0.1, 0)
    assert gnss.position_covariance() == (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 4.0)
    assert S.COVARIANCE_TYPE_DIAGONAL_KNOWN == 2
    cov = np.array(gnss.velocity_covariance()).reshape(6, 6)
    assert np.allclose(np.diag(cov), [0.01] * 3 + [S.UNMEASURED_VARIANCE] * 3)
    assert np.count_nonzero(cov - np.diag(np.diag(cov))) == 0


# --- barometer -------------------------------------------------------------------------------


def test_isa_pressure():
    assert S.isa_pressure(0.0) == 101325.0
    assert abs(S.isa_pressure(1000.0) - 89874.6) < 0.05
    assert abs(S.ISA_EXPONENT - 5.25588) < 1e-5
    quiet = S.Barometer(S.BarometerConfig(noise_std=0.0, drift_random_walk=0.0), 0.02, 0,
                        origin_altitude_m=488.0)
    # 12 m above the origin (P_down = -12)
    assert quiet.sample(0.0, _state(position=(0.0, 0.0, -12.0)), REST)[0] == S.isa_pressure(500.0)


def test_barometer_noise_and_drift():
    cfg = S.BarometerConfig(drift_random_walk=0.0)
    baro, n = S.Barometer(cfg, 0.02, 0), 20_000
    p = np.array([baro.sample(0.0, REST, REST)[0] for _ in range(n)])
    assert _std_within(p.std(), cfg.noise_std, n)
    walk = S.BarometerConfig().drift_random_walk
    drifting = S.BarometerConfig(noise_std=0.0, drift_random_walk=walk)
    runs, steps = 300, 250                                         # T = 5 s at 50 Hz
    ends = []
    for seed in range(runs):
        b = S.Barometer(drifting, 0.02, seed)
        for _ in range(steps):
            b.sample(0.0, REST, REST)
        ends.append(b.drift)
    var = float(np.mean(np.square(ends)))
    assert abs(var / (walk ** 2 * steps * 0.02) - 1.0) < 4 * math.sqrt(2.0 / runs)


# --- magnetometer ----------------------------------------------------------------------------


def test_magnetometer_is_the_ned_field_in_the_body():
    cfg = S.MagnetometerConfig(noise_std=0.0)
    mag, m = S.Magnetometer(cfg, 0.02, 0), np.array(cfg.field_ned)
    assert np.array_equal(mag.sample(0.0, REST, REST), m)
    assert np.allclose(S.body_to_flu(mag.sample(0.0, REST, REST)), [m[0], -m[1], -m[2]])
    east = mag.sample(0.0, _state(euler=(0.0, 0.0, math.pi / 2)), REST)
    assert np.allclose(east, [m[1], -m[0], m[2]], atol=1e-20)
    noisy = S.Magnetometer(S.MagnetometerConfig(), 0.02, 0)
    n = 20_000
    rec = np.array([noisy.sample(0.0, REST, REST) for _ in range(n)]) - m
    for std in rec.std(axis=0):
        assert _std_within(std, S.MagnetometerConfig().noise_std, n)
    assert np.allclose(np.diag(np.reshape(noisy.covariance(), (3, 3))),
                       S.MagnetometerConfig().noise_std ** 2)


def test_the_model_starts_at_rest_where_the_imu_reads_minus_g():
    x = initial_state()
    values = S.Imu(QUIET_IMU, 0.005, 0).sample(0.0, x, REST)
    assert np.allclose(values[3:6], [0.0, 0.0, -G], atol=1e-12)
