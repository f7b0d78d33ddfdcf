"""Numerical chattering of the inputs, measured, and its cure: the implicit discretization.

Seed 0, the 25 s slalom, the corrected DOBC, on the compiled engine (the Python loop's bits:
tests/test_compiled_loop.py), metrics after t = 5 s. The bounds are the study's
(docs/paper-study.md): at 1 kHz the explicit loops put most of δ_lon's power above 20 Hz, the
implicit ones under 5 %; at 200 Hz the explicit δ_lon alternates from sample to sample
(period 2), the implicit one does not; the implicit run tracks no worse than 1.5x the
explicit one at every rate.
"""

import numpy as np
import pytest

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.metrics import chattering_metrics
from heli_control.sim.run_files import run_metrics

RATES_HZ = (1000.0, 500.0, 200.0, 100.0, 50.0)


@pytest.fixture(scope="module")
def runs():
    out = {}
    for rate in RATES_HZ:
        for disc in ("explicit", "implicit"):
            res = simulate(RunConfig(seed=0, control_rate_hz=rate, discretization=disc),
                           engine="compiled")
            out[rate, disc] = (res, run_metrics(res))
    return out


def _lag1_of_increments(res, channel=1, from_s=5.0):
    du = np.diff(res.u[res.t >= from_s, channel])
    return float(np.corrcoef(du[:-1], du[1:])[0, 1])


def test_at_1khz_the_implicit_inputs_keep_under_5_percent_of_their_power_above_20hz(runs):
    explicit, implicit = runs[1000.0, "explicit"][1], runs[1000.0, "implicit"][1]
    hf_e, hf_i = explicit["control_hf_power_share"], implicit["control_hf_power_share"]
    assert hf_e["lon"] > 0.5 and hf_e["lat"] > 0.2        # the explicit limit cycle
    assert hf_i["lon"] < 0.05 and hf_i["lat"] < 0.05
    std_e = explicit["control_std_about_moving_mean_rad"]
    std_i = implicit["control_std_about_moving_mean_rad"]
    assert std_i["lon"] < 0.1 * std_e["lon"] and std_i["lat"] < 0.1 * std_e["lat"]
    tv_e, tv_i = explicit["control_total_variation"], implicit["control_total_variation"]
    assert tv_i["lon"] < 0.1 * tv_e["lon"]


def test_at_200hz_the_implicit_input_no_longer_alternates_sample_to_sample(runs):
    assert _lag1_of_increments(runs[200.0, "explicit"][0]) < -0.9
    assert _lag1_of_increments(runs[200.0, "implicit"][0]) > 0.0


@pytest.mark.parametrize("rate", RATES_HZ)
def test_the_implicit_run_tracks_no_worse_than_1_5_times_the_explicit_one(runs, rate):
    explicit, implicit = runs[rate, "explicit"][1], runs[rate, "implicit"][1]
    assert explicit["end_reason"] == implicit["end_reason"] == "completed"
    assert implicit["rms_pos_error_m"] <= 1.5 * explicit["rms_pos_error_m"]


def test_the_chattering_measures_on_known_signals():
    """A 5 Hz sine plus a 100 Hz one of a third of its amplitude, sampled at 1 kHz: a ninth of
    the power is above 20 Hz; about a 50 ms moving mean (five periods of 100 Hz, a quarter of
    the 5 Hz one) what is left is the 100 Hz part and a slice of the 5 Hz one."""
    t = np.arange(0, 10.0, 1e-3)
    slow, fast = np.sin(2 * np.pi * 5 * t), np.sin(2 * np.pi * 100 * t) / 3
    u = np.zeros((len(t), 4))
    u[:, 1] = slow + fast
    u[:, 2] = slow
    m = chattering_metrics(t, u, 20.0, 0.05)
    share, std = m["control_hf_power_share"], m["control_std_about_moving_mean_rad"]
    assert share["lon"] == pytest.approx(1 / 10, rel=1e-6)   # (1/3)² / (1 + (1/3)²)
    assert share["lat"] == pytest.approx(0.0, abs=1e-12)
    assert share["col"] is None and std["col"] == 0.0        # a constant channel
    # the boxcar's response at 5 Hz over 50 ms: sinc(0.25); the 100 Hz part averages to 0
    gain = np.sinc(5 * 0.05)
    want_lat = (1 - gain) / np.sqrt(2)
    assert std["lat"] == pytest.approx(want_lat, rel=0.02)
    assert std["lon"] == pytest.approx(np.hypot(want_lat, 1 / 3 / np.sqrt(2)), rel=0.02)
