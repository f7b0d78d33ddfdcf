"""The README's "Results in brief", each claim flown again with the compiled loop: the literal
variant diverges at every rate, on every seed tried; the DOBC beats the BSMC on every flyable seed
on tracking and on the total variation of every input; seeds 7 and 8 end infeasible and the other
eight need less than 56 degrees of thrust tilt; the DOBC holds every flyable seed down to 50 Hz.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.run_files import run_metrics

SEEDS = range(10)
INFEASIBLE = (7, 8)
FLYABLE = [s for s in SEEDS if s not in INFEASIBLE]
CHANNELS = ("col", "lon", "lat", "ped")


def _metrics(**overrides) -> dict:
    return run_metrics(simulate(RunConfig.from_files(**overrides)))


@pytest.mark.parametrize("rate_hz", [1000.0, 200.0, 100.0])
@pytest.mark.parametrize("seed,disturbance", [(0, True), (1, True), (9, True), (0, False)])
def test_the_literal_variant_tips_over_within_1_5_s(rate_hz, seed, disturbance):
    """As printed, the DOBC tips past 85 degrees within 1.5 s (measured 1.41 s at 1 kHz on seed 0),
    with or without the disturbance."""
    r = simulate(RunConfig.from_files(variant="paper", seed=seed, control_rate_hz=rate_hz,
                                      disturbance_enabled=disturbance, duration_s=3.0))
    assert r.diverged and r.t[-1] < 1.5, r.end_reason
    assert "85" in r.end_reason, r.end_reason


def test_the_literal_start_demands_what_the_paper_study_says():
    """At t = 0 the literal (73) asks for Omega_1d = [-4.6, 97.6] rad/s (docs/paper-study.md)."""
    r = simulate(RunConfig.from_files(variant="paper", seed=0, duration_s=0.01))
    np.testing.assert_allclose(r.virtual[0, 2:4], [-4.6, 97.6], atol=0.05)


@pytest.fixture(scope="module")
def seeds():
    """Seeds 0-9, DOBC and BSMC, the 25 s slalom at 1 kHz: metrics by (controller, seed)."""
    return {(c, s): _metrics(controller=c, seed=s) for c in ("dobc", "bsmc") for s in SEEDS}


def test_seeds_7_and_8_end_infeasible_for_both_controllers(seeds):
    for s in SEEDS:
        for c in ("dobc", "bsmc"):
            reason = seeds[c, s]["end_reason"]
            if s in INFEASIBLE:
                # the verdict belongs to the path, so the DOBC (which tracks it) reaches it;
                # the BSMC diverges before (seed 7 at 11.45 s, seed 8 at 10.45 s; measured)
                want = "infeasible: " if c == "dobc" else "diverged: "
                assert reason.startswith(want), (c, s, reason)
            else:
                assert reason == "completed", (c, s, reason)


def test_the_dobc_beats_the_bsmc_on_every_flyable_seed(seeds):
    """Tracking (millimetres against tenths of a metre) and the total variation of every input."""
    for s in FLYABLE:
        d, b = seeds["dobc", s], seeds["bsmc", s]
        assert d["rms_pos_error_m"] < 0.003, (s, d["rms_pos_error_m"])   # measured <= 1.5 mm
        assert b["rms_pos_error_m"] > 0.1, (s, b["rms_pos_error_m"])     # measured >= 0.13 m
        for ch in CHANNELS:
            assert d["control_total_variation"][ch] < b["control_total_variation"][ch], (s, ch)


def _max_required_tilt_deg(seed: int) -> float:
    """The largest thrust tilt the slalom needs under ``seed``'s disturbance, along the path
    (d at the reference's position, velocity and heading, level), from (13) by hand: the
    specific thrust is a = P''_d - g e3 - d_V."""
    cfg = RunConfig.from_files(seed=seed)
    traj, d = cfg.trajectory(), cfg.plant_config().build().disturbance
    g = cfg.plant_params.gravity_m_s2
    worst = 0.0
    for t in np.arange(0.0, cfg.duration_s, 0.01):
        ref = traj.sample(float(t))
        x = np.zeros(12)
        x[0:3], x[3:6], x[8] = ref.pos, ref.vel, ref.yaw
        a = np.asarray(ref.acc) - np.array([0.0, 0.0, g]) - d(float(t), x)[:3]
        # T < 0 (up): the body z axis is -a/|a|, its angle to the vertical the tilt
        tilt = math.degrees(math.acos(-a[2] / np.linalg.norm(a)))
        worst = max(worst, tilt)
    return worst


def test_the_flyable_seeds_need_less_than_56_degrees_of_tilt():
    tilts = {s: _max_required_tilt_deg(s) for s in SEEDS}
    for s in FLYABLE:
        assert tilts[s] < 56.0, (s, tilts[s])
    for s in INFEASIBLE:
        assert tilts[s] > 80.0, (s, tilts[s])     # the simulator's feasibility limit


#: The largest RMS position error over the flyable seeds at each control rate (measured: 1.5 mm
#: at 500 Hz, 2.0 mm at 200 Hz, 3.7 mm at 100 Hz, 8.6 mm at 50 Hz, all seed 2), three times over.
RMS_BOUND_M = {500.0: 0.0046, 200.0: 0.006, 100.0: 0.011, 50.0: 0.026}


@pytest.mark.parametrize("rate_hz", list(RMS_BOUND_M))
def test_the_dobc_holds_every_flyable_seed_down_to_50_hz(rate_hz):
    """docs/paper-study.md's rates table: every flyable seed completed, within three times the
    largest RMS error measured at that rate."""
    for s in FLYABLE:
        m = _metrics(seed=s, control_rate_hz=rate_hz)
        assert m["end_reason"] == "completed", (rate_hz, s, m["end_reason"])
        assert m["rms_pos_error_m"] < RMS_BOUND_M[rate_hz], (rate_hz, s, m["rms_pos_error_m"])
