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
from heli_control.sim.metrics import chatter_filters, chattering_metrics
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
    assert std_i["lon"] < 0.15 * std_e["lon"] and std_i["lat"] < 0.3 * std_e["lat"]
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


@pytest.mark.parametrize("rate_hz", [1000.0, 200.0, 50.0])
def test_the_high_pass_is_scipys_butterworth(rate_hz):
    from scipy.signal import butter
    (b0, a1, a2), beta = chatter_filters(1.0 / rate_hz, 20.0, 0.05)
    b, a = butter(2, 20.0, btype="highpass", fs=rate_hz)
    np.testing.assert_allclose([b0, -2 * b0, b0, a1, a2], [*b, *a[1:]], rtol=1e-12, atol=1e-15)
    assert beta == pytest.approx(1 - np.exp(-2 / rate_hz / 0.05), rel=1e-15)
    assert chatter_filters(1 / 20.0, 20.0, 0.05)[0] == (0.0, 0.0, 0.0)   # above Nyquist


def test_the_chattering_measures_on_known_signals():
    """A 5 Hz sine plus a 100 Hz one of a third of its amplitude, sampled at 1 kHz, measured
    after the filters' transients: each measure is the sines' powers weighted by the filter's
    gain at their frequencies, which scipy.signal.freqz computes independently."""
    from scipy.signal import freqz
    h = 1e-3
    t = np.arange(0, 10.0, h)
    slow, fast = np.sin(2 * np.pi * 5 * t), np.sin(2 * np.pi * 100 * t) / 3
    u = np.zeros((len(t), 4))
    u[:, 1] = slow + fast
    u[:, 2] = slow
    m = chattering_metrics(t, u, t >= 1.0, 20.0, 0.05)
    share, std = m["control_hf_power_share"], m["control_std_about_moving_mean_rad"]
    (b0, a1, a2), beta = chatter_filters(h, 20.0, 0.05)
    freqs = [5.0, 100.0]
    _, hp = freqz([b0, -2 * b0, b0], [1, a1, a2], worN=freqs, fs=1 / h)
    _, ema = freqz([beta], [1, beta - 1], worN=freqs, fs=1 / h)
    power = np.array([0.5, 0.5 / 9])        # mean square of each sine
    assert share["lon"] == pytest.approx(power @ np.abs(hp) ** 2 / power.sum(), rel=1e-3)
    assert share["lat"] == pytest.approx(np.abs(hp[0]) ** 2, rel=1e-3)
    assert share["lon"] == pytest.approx(0.1, rel=0.05)     # the 100 Hz part's power: 1/10
    assert share["col"] is None and std["col"] == 0.0       # a constant channel
    assert std["lon"] == pytest.approx(np.sqrt(power @ np.abs(1 - ema) ** 2), rel=1e-3)
    assert std["lat"] == pytest.approx(np.sqrt(power[0]) * np.abs(1 - ema[0]), rel=1e-3)
