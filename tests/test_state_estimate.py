"""Flying on the state estimate: the DOBC flies the slalom on the EKF's estimate from the
sensors, the estimate is the EKF's of the run's own sensor samples, and whatever cannot fly it
says so."""

import json

import numpy as np
import pytest

from heli_control.estimation.ekf import Ekf
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.run_files import write_outputs
from heli_control.sim.sensor_run import sensor_columns
from heli_msgs_py.params.param_file import ParameterError

DURATION_S = 10.0


@pytest.fixture(scope="module")
def run():
    return simulate(RunConfig.from_files(duration_s=DURATION_S, state_source="estimate"))


def test_the_dobc_flies_the_slalom_on_the_estimate(run, tmp_path):
    assert run.end_reason == "completed" and run.engine == "python"
    m = write_outputs(run, tmp_path)
    # this seed's 10 s: 0.090 m tracking, the estimate 0.080 m, 0.087 m/s, 0.012 rad off the
    # truth (the GNSS's 1 m noise smoothed by the IMU); bounds at about two and a half times
    assert m["rms_pos_error_m"] < 0.25
    assert m["estimate_rms_position_m"] < 0.2 and m["estimate_rms_velocity_m_s"] < 0.22
    assert m["estimate_rms_attitude_rad"] < 0.03 and m["state_source"] == "estimate"
    # far from the truth's 0.2 mm: the estimate, not the odometry, is what it flew on
    truth = simulate(run.config.with_(state_source="truth"))
    assert m["rms_pos_error_m"] > 100 * np.sqrt(np.mean(np.sum(
        (truth.x[truth.t >= 5, 0:3] - truth.ref[truth.t >= 5, 0:3]) ** 2, axis=1)))
    assert json.loads((tmp_path / "metrics.json").read_text())["estimate_rms_position_m"] == (
        m["estimate_rms_position_m"])


def test_the_estimate_is_the_ekf_of_the_runs_own_sensor_samples(run):
    """The recorded sensor samples (timeseries.npz's, drawn again after the run by the rule
    the loop flew with) fed to a fresh EKF give the estimate flown, to the last bit."""
    cfg = run.config
    cols = sensor_columns(run)
    period = cfg.control_period_s
    by_k: dict[int, dict] = {}
    latency_k = int(round(cfg.sensors.gnss.latency_s / period))
    for name, rows in cols.items():
        sensor = name[len("sensor_"):]
        for row in rows:
            k = int(round(row[0] / period)) + (latency_k if sensor == "gnss" else 0)
            by_k.setdefault(k, {})[sensor] = row[1:]
    ekf = Ekf(cfg.sensors, cfg.control_rate_hz, cfg.plant_params.gravity_m_s2, x0=run.x[0])
    for k in range(len(run.t)):
        if k in by_k:
            ekf.update(k, {n: by_k[k][n] for n in ("imu", "barometer", "magnetometer", "gnss")
                           if n in by_k[k]})
        assert np.array_equal(ekf.state(k), run.x_estimate[k]), k


def test_what_cannot_fly_on_the_estimate_says_so():
    cfg = RunConfig.from_files(duration_s=0.1, state_source="estimate")
    with pytest.raises(ParameterError, match="estimate flies on the Python loop"):
        simulate(cfg, engine="compiled")
    gnss_off = cfg.with_(sensors=cfg.sensors.__class__(
        seed=0, imu=cfg.sensors.imu, gnss=cfg.sensors.gnss.__class__(enabled=False)))
    with pytest.raises(ParameterError, match="needs the IMU and the GNSS"):
        simulate(gnss_off)
