"""A run's sensor samples: every engine gives the same, at the sensors' rates, and a noiseless
IMU reads the specific force the recorded flight had."""

from dataclasses import replace

import numpy as np
import pymap3d
import pytest

from heli_control.sim.batch import simulate_batch
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import config_for
from heli_control.sim.run_files import write_outputs
from heli_control.sim.sensor_run import sensor_columns
from heli_msgs_py.wire.frames import enu_to_ned
from heli_sim.physics.model import rotation_matrix

DURATION_S = 3.0


@pytest.fixture(scope="module")
def run():
    return simulate(RunConfig.from_files(duration_s=DURATION_S), engine="python")


def test_every_engine_gives_the_same_sensor_samples_at_their_rates(run):
    cols = sensor_columns(run)
    compiled = sensor_columns(simulate(run.config, engine="compiled"))
    assert cols.keys() == compiled.keys() == {"sensor_imu", "sensor_gnss", "sensor_barometer",
                                              "sensor_magnetometer"}
    for name in cols:
        assert np.array_equal(cols[name], compiled[name]), name
    # 3 s at 1 kHz: samples 0 .. 3000; IMU 200 Hz, barometer and magnetometer 50 Hz, GNSS
    # 10 Hz, its first fix out 0.1 s after it was taken, each row stamped when measured
    counts = {name: len(rows) for name, rows in cols.items()}
    assert counts == {"sensor_imu": 601, "sensor_barometer": 151, "sensor_magnetometer": 151,
                      "sensor_gnss": 30}
    np.testing.assert_allclose(cols["sensor_imu"][:, 0], np.arange(601) * 0.005, atol=1e-12)
    np.testing.assert_allclose(cols["sensor_gnss"][:, 0], np.arange(30) * 0.1, atol=1e-12)
    batch_cfg = run.config.with_(wire_roundtrip=False)
    batch = simulate_batch([batch_cfg])[0]
    single = simulate(batch_cfg, engine="python")
    for name, rows in sensor_columns(single).items():
        assert np.array_equal(rows, sensor_columns(batch)[name]), name


def test_a_noiseless_imu_reads_the_flights_specific_force_and_rates(run):
    quiet = replace(run.config.sensors, imu=replace(
        run.config.sensors.imu, gyroscope_noise_density=0.0, gyroscope_random_walk=0.0,
        accelerometer_noise_density=0.0, accelerometer_random_walk=0.0))
    cols = sensor_columns(replace(run, config=run.config.with_(sensors=quiet)))
    imu = cols["sensor_imu"]
    ks = np.rint(imu[:, 0] * 1000).astype(int)[1:]
    np.testing.assert_array_equal(imu[1:, 1:4], run.x[ks, 9:12])     # the body rates
    # specific force R^T (V' - g e3), V' by a central difference of the recorded velocity
    # (independent of the model's right-hand side); it mixes the two periods' inputs around
    # t_k, which differ by one control step's change of the command
    h, g = 1e-3, run.config.plant_params.gravity_m_s2
    ks = ks[(ks > 0) & (ks < len(run.t) - 1)]
    vdot = (run.x[ks + 1, 3:6] - run.x[ks - 1, 3:6]) / (2 * h)
    expected = np.array([rotation_matrix(run.x[k, 6:9]).T @ (vd - [0.0, 0.0, g])
                         for k, vd in zip(ks, vdot)])
    measured = imu[np.searchsorted(np.rint(imu[:, 0] * 1000), ks), 4:7]
    assert np.abs(measured - expected).max() < 0.01     # m/s^2, against |f| of about 10


def test_the_gnss_fix_is_the_true_position_within_its_noise(run):
    cfg = run.config.sensors.gnss
    fixes = sensor_columns(run)["sensor_gnss"]
    ks = np.rint(fixes[:, 0] * 1000).astype(int)
    enu = np.array([pymap3d.geodetic2enu(*f[1:4], *cfg.origin) for f in fixes])
    err = np.array([enu_to_ned(e) for e in enu]) - run.x[ks, 0:3]
    # 30 fixes: a std estimated within ~25 % (two sigma of 1/sqrt(2N)), mean within 3 std/sqrt(N)
    h, v = cfg.horizontal_noise_std, cfg.vertical_noise_std
    assert np.std(err[:, :2]) == pytest.approx(h, rel=0.25)
    assert np.std(err[:, 2]) == pytest.approx(v, rel=0.3)
    assert np.all(np.abs(err.mean(axis=0)) < 3 * np.array([h, h, v]) / np.sqrt(len(err)))


def test_timeseries_holds_the_sensors_and_a_run_without_them_none(tmp_path, run):
    write_outputs(run, tmp_path / "on")
    with np.load(tmp_path / "on" / "timeseries.npz") as z:
        assert np.array_equal(z["sensor_imu"], sensor_columns(run)["sensor_imu"])
        assert np.array_equal(z["u_flown"], run.u_flown)
    off = config_for("none", "dobc", duration_s=0.5)
    off = off.with_(sensors=replace(off.sensors, **{
        name: replace(getattr(off.sensors, name), enabled=False)
        for name in ("imu", "gnss", "barometer", "magnetometer")}))
    write_outputs(simulate(off, engine="python"), tmp_path / "off")
    with np.load(tmp_path / "off" / "timeseries.npz") as z:
        assert not [k for k in z.files if k.startswith("sensor_")]
