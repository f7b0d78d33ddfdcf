"""The state estimate's errors of a run flown on it (``state_source`` estimate), offline and in
the node graph: estimate_errors leaves out the samples without an estimate and says how many it
is over; the monitor and the bag analysis rebuild x_estimate from odometry/filtered, so a
lockstep run's metrics.json, timeseries.npz and its bag's analysis give the offline run's errors;
Figure 8 draws the error over time."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from types import SimpleNamespace

from graph_run import assert_no_orphans, finish
import numpy as np
import pytest
from ros_env import isolated_env

from heli_control.recording.run_record import rebuild_run
from heli_control.recording.sample_spool import Series
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.run_files import run_metrics, write_outputs
from heli_control.sim.state_estimate import estimate_errors

#: Past the metrics' start (RunConfig.metrics_from_s, 5 s): a second of samples in the
#: metrics' window, at the 200 Hz of tests/test_state_estimate_graph.py.
DURATION_S, RATE_HZ = 6.0, 200.0
ESTIMATE_KEYS = ("estimate_rms_position_m", "estimate_rms_velocity_m_s",
                 "estimate_rms_attitude_rad", "estimate_rms_rate_rad_s")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def offline():
    return simulate(RunConfig.from_files(duration_s=DURATION_S, control_rate_hz=RATE_HZ,
                                         state_source="estimate"), engine="python")


def _reference_errors(t, x, x_estimate, from_s) -> dict:
    """estimate_errors computed sample by sample, in plain Python."""
    sums, n = [0.0] * 4, 0
    for k in range(len(t)):
        if t[k] < from_s or all(math.isnan(v) for v in x_estimate[k]):
            continue
        n += 1
        for g in range(4):
            for j in range(3 * g, 3 * g + 3):
                e = float(x_estimate[k, j] - x[k, j])
                if g == 2:     # Euler angles: the difference wrapped to [-pi, pi)
                    e = (e + math.pi) % (2.0 * math.pi) - math.pi
                sums[g] += e * e
    return {**{key: math.sqrt(s / n) for key, s in zip(ESTIMATE_KEYS, sums)},
            "estimate_samples": n}


def test_the_errors_leave_out_the_samples_without_an_estimate(offline):
    x_est = offline.x_estimate.copy()
    rng = np.random.default_rng(5)
    missing = rng.choice(len(x_est), size=len(x_est) // 4, replace=False)
    x_est[missing] = np.nan
    # a yaw estimate a turn off the truth: wrapped, no error
    x_est[10, 8] += 2.0 * np.pi
    for from_s in (0.0, 3.0):
        got = estimate_errors(offline.t, offline.x, x_est, from_s)
        want = _reference_errors(offline.t, offline.x, x_est, from_s)
        assert got["estimate_samples"] == want["estimate_samples"]
        assert got["estimate_samples"] == np.count_nonzero(
            (offline.t >= from_s) & ~np.isin(np.arange(len(x_est)), missing))
        for key in ESTIMATE_KEYS:
            assert got[key] == pytest.approx(want[key], rel=1e-12), key
    # without missing samples, every sample of the window counts
    full = estimate_errors(offline.t, offline.x, offline.x_estimate, 3.0)
    assert full["estimate_samples"] == np.count_nonzero(offline.t >= 3.0)
    # a window without a sample: nothing to take an RMS over, null as every such metric
    empty = estimate_errors(offline.t, offline.x, offline.x_estimate, offline.t[-1] + 1.0)
    assert empty == {**dict.fromkeys(ESTIMATE_KEYS), "estimate_samples": 0}


def _series(t: np.ndarray, values: np.ndarray, period_ns: int) -> Series:
    return Series(np.round(t * 1e9 / period_ns).astype(np.int64) * period_ns, values)


def test_rebuild_run_puts_the_estimate_at_the_runs_stamps(offline):
    """The run rebuilt from its samples by stamp (as the monitor and the bag analysis do) has
    x_estimate at its stamps, NaN where a stamp had none, and the offline run's errors over the
    samples that had one."""
    cfg, period = offline.config, offline.config.control_period_ns
    keep = np.ones(len(offline.t), bool)
    keep[1050:1080] = False           # estimates that did not arrive (in the metrics' window)
    est = _series(offline.t[keep], offline.x_estimate[keep], period)
    args = [_series(offline.t, v, period) for v in (offline.x, offline.u, offline.d_true,
                                                    offline.d_hat)]
    result, _ = rebuild_run(cfg, "lockstep", *args, {"state": "done"}, {}, 1.0,
                            x_estimate=est)
    assert np.array_equal(result.x_estimate[keep], offline.x_estimate[keep])
    assert np.isnan(result.x_estimate[~keep]).all()
    m = run_metrics(result, "lockstep")
    window = offline.t >= cfg.metrics_from_s
    assert m["estimate_samples"] == np.count_nonzero(keep & window) == 171
    dropped = offline.x_estimate.copy()
    dropped[~keep] = np.nan
    want = estimate_errors(offline.t, offline.x, dropped, cfg.metrics_from_s)
    assert {k: m[k] for k in want} == want
    # no estimate given: none in the result, no estimate keys in the metrics
    plain, _ = rebuild_run(cfg, "lockstep", *args, {"state": "done"}, {}, 1.0)
    assert plain.x_estimate is None and "estimate_samples" not in run_metrics(plain)


def test_figure_8_draws_the_estimates_error_with_the_fault_windows(offline, tmp_path):
    from heli_control.recording import figures
    x_est = offline.x_estimate.copy()
    x_est[100:120] = np.nan
    run = SimpleNamespace(label="dobc", result=SimpleNamespace(
        t=offline.t, x=offline.x, x_estimate=x_est),
        fault_windows=[{"fault": "gnss_outage", "start_s": 0.5, "end_s": 1.0}])
    truth = SimpleNamespace(label="truth", result=SimpleNamespace(
        t=offline.t, x=offline.x, x_estimate=None), fault_windows=[])
    path = figures.fig8_estimate_error([truth, run], tmp_path)
    assert path.name == "fig8_estimate_error.png"
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    drawn = figures.DRAWN[path.name]
    assert drawn["title"].startswith("Figure 8")
    axes = drawn["axes"]
    assert len(axes) == 12
    assert [a["ylabel"] for a in axes[6:9]] == ["error roll φ [deg]", "error pitch θ [deg]",
                                                "error yaw ψ [deg]"]
    # the run with an estimate only, each axis its fault window shaded
    assert all(a["lines"] == 1 and a["fault_spans"] == 1 for a in axes)
    assert axes[0]["legend"] == ["dobc", "fault: gnss_outage"]


@pytest.mark.ros
@pytest.mark.timeout(600)
def test_a_recorded_lockstep_run_on_the_estimate_has_the_offline_errors(offline, tmp_path):
    from heli_control.recording import analysis
    out = tmp_path / "ls"
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--mode", "lockstep",
           "--out", str(out), "--no-analysis", "--state-source", "estimate",
           "--duration", str(DURATION_S), "--control-rate-hz", str(RATE_HZ)]
    text = finish(subprocess.Popen(cmd, env=isolated_env(88), stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True,
                                   start_new_session=True), 300)
    off = write_outputs(offline, tmp_path / "offline")
    graph = json.loads((out / "metrics.json").read_text())
    assert graph["end_reason"] == "completed", text
    assert graph["estimate_samples"] == off["estimate_samples"] == np.count_nonzero(
        offline.t >= offline.config.metrics_from_s)
    ts = np.load(out / "timeseries.npz")
    assert ts["x_estimate"].shape == offline.x_estimate.shape
    # the estimate and the truth each cross the wire as Odometry: position and rates exactly,
    # the attitude through its quaternion and the velocity through the body frame, to round-off
    assert np.max(np.abs(ts["x_estimate"] - offline.x_estimate)) < 1e-9
    exact = [0, 1, 2, 9, 10, 11]
    assert np.array_equal(ts["x_estimate"][:, exact], offline.x_estimate[:, exact])
    _assert_errors_equal(graph, off)
    report = analysis.analyze([out / "bag"], tmp_path / "analysis")
    bag = report.runs[0].metrics
    assert bag["estimate_samples"] == off["estimate_samples"]
    _assert_errors_equal(bag, off)
    assert np.array_equal(report.runs[0].result.x_estimate, ts["x_estimate"])
    fig8 = tmp_path / "analysis" / "fig8_estimate_error.png"
    assert fig8 in report.figures and fig8.read_bytes()[:8] == PNG_SIGNATURE
    text = report.report.read_text()
    assert "Figure 8" in text and "state estimate RMS error, position (m)" in text
    # the estimator's hop, from the plant's odometry to odometry/filtered, before the observer's
    hops = report.runs[0].timing["odometry_to"]
    estimator = hops["odometry -> odometry/filtered"]["median"]
    assert 0 < estimator < hops["odometry -> command/actuators"]["median"]
    assert_no_orphans(out)


def _assert_errors_equal(got: dict, want: dict) -> None:
    """The estimate's RMS errors: position and rates to the bit (they cross the wire exactly),
    velocity and attitude to the wire's round-off (their rotation through the attitude and
    the quaternion round trip, a few 1e-16 per sample)."""
    for key in ("estimate_rms_position_m", "estimate_rms_rate_rad_s"):
        assert got[key] == want[key], key
    for key in ("estimate_rms_velocity_m_s", "estimate_rms_attitude_rad"):
        assert got[key] == pytest.approx(want[key], rel=0.0, abs=1e-12), key
        assert got[key] > 0.0
