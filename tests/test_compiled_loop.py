"""The compiled offline loop against the Python one: the same run, to the last bit.

``compiled_loop.simulate_compiled(cfg)`` traces the core's column equations
and compiles them with the loop; it must equal ``engines.simulate(cfg)``
exactly: every series, the end sample and reason, the guard counts and the
plant's counters, for both controllers, other rates (RK4 substeps), early
ends (divergence, infeasible path), disturbance off, a heavier plant than the
model, the controller's actuator limit, the plant's actuator limits, every
fault of the catalogue, and with and without the ROS wire's frame conversions.
"""

from dataclasses import replace

import numpy as np
import pytest

from heli_control.sim.compiled_loop import simulate_compiled
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import FAULTS, config_for
from heli_control.sim.run_result import SIGNALS
from heli_sim.physics.faults import FaultConfig

BASE = RunConfig.from_files()
NOMINAL = BASE.plant_params

# The whole 25 s slalom and the long infeasible run at 200 Hz (five RK4 substeps per command:
# the plant's work of a 1 kHz run at a quarter of the Python loop's time); 1 kHz in the others.
CASES = {
    "dobc-slalom-25s-200Hz": BASE.with_(seed=0, control_rate_hz=200.0),
    "dobc-1kHz": BASE.with_(seed=2, duration_s=2.0),
    "bsmc": BASE.with_(controller="bsmc", seed=1, duration_s=4.0),
    "hover-no-disturbance": BASE.with_(scenario="hover", disturbance_enabled=False,
                                       duration_s=3.0),
    "paper-diverges": BASE.with_(variant="paper", duration_s=3.0),
    "infeasible-seed7": BASE.with_(seed=7, duration_s=13.0, control_rate_hz=200.0),
    "heavier-plant-actuator-limit": BASE.with_(seed=4, wind_scale=2.0, duration_s=4.0,
                                               actuator_limit_rad=0.08,
                                               plant_params=NOMINAL.with_mass_factor(1.2),
                                               model_params=NOMINAL),
    # the plant's command gate with its actuator limits on, tight enough to clamp lon and lat
    "plant-actuator-limits": BASE.with_(seed=4, duration_s=4.0,
                                        plant_actuator_limits_enabled=True,
                                        plant_actuator_limits_rad=(0.35, 0.02, 0.02, 0.26)),
    # the loop of the nominal runs above (cached), given a lighter plant's coefficients
    "lighter-plant": BASE.with_(seed=3, duration_s=3.0,
                                plant_params=NOMINAL.with_mass_factor(0.85),
                                model_params=NOMINAL),
    "other-gains-and-guards": BASE.with_(seed=5, duration_s=4.0, divergence_tilt_rad=1.2,
                                         dobc_gains=replace(BASE.dobc_gains, k_z=2.0,
                                                            lam_omega1=0.8, k1_68=25.0,
                                                            alpha_v=4.0)),
    "no-wire-slalom-5s": BASE.with_(seed=0, duration_s=5.0, wire_roundtrip=False),
    # the explicit discretization of the laws, observers and differentiators (the others fly
    # the default, implicit)
    "explicit-slalom-25s-200Hz": BASE.with_(seed=0, control_rate_hz=200.0,
                                            discretization="explicit"),
    "explicit-dobc-1kHz": BASE.with_(seed=2, duration_s=2.0, discretization="explicit"),
    "explicit-bsmc": BASE.with_(controller="bsmc", seed=1, duration_s=3.0,
                                discretization="explicit"),
    "no-wire-bsmc": BASE.with_(controller="bsmc", seed=1, duration_s=4.0, wire_roundtrip=False),
}


@pytest.fixture(scope="module", params=list(CASES), ids=list(CASES))
def pair(request):
    cfg = CASES[request.param]
    return request.param, simulate(cfg, engine="python"), simulate_compiled(cfg)


def test_compiled_run_equals_python_run_bit_for_bit(pair):
    name, py, jit = pair
    assert jit.end_reason == py.end_reason and jit.diverged == py.diverged
    for signal in SIGNALS:
        a, b = getattr(py, signal), getattr(jit, signal)
        assert np.shape(a) == np.shape(b), (signal, np.shape(a), np.shape(b))
        np.testing.assert_array_equal(b, a, err_msg=f"{name}: {signal}")
    assert jit.saturation_counts == py.saturation_counts
    assert jit.fault_counts == py.fault_counts
    assert jit.config == py.config


def test_the_cases_cover_what_they_claim(pair):
    name, py, _ = pair
    if name == "paper-diverges":
        assert py.diverged and py.t[-1] < 2.0
    elif name == "infeasible-seed7":
        assert py.end_reason.startswith("infeasible") and 11.0 < py.t[-1] < 13.0
    elif name == "heavier-plant-actuator-limit":
        assert py.saturation_counts.get("actuator", 0) > 0
    elif name == "plant-actuator-limits":
        clamped = py.fault_counts["commands_clamped"]
        assert clamped.get("delta_lon", 0) > 0 and clamped.get("delta_lat", 0) > 0
        assert py.end_reason == "completed"
    else:
        assert py.end_reason == "completed"


def test_progress_is_reported_each_simulated_second_without_changing_the_run():
    cfg = BASE.with_(seed=3, duration_s=2.0)
    seen, seen_python = [], []
    with_progress = simulate_compiled(cfg, progress=seen.append)
    plain = simulate_compiled(cfg)
    simulate(cfg, progress=seen_python.append, engine="python")
    assert seen == seen_python == [0.0, 1.0, 2.0]
    for signal in SIGNALS:
        np.testing.assert_array_equal(getattr(with_progress, signal), getattr(plain, signal))


#: Each catalogue fault 3 s at 500 Hz under seed 1, onsets moved into the run and a saturation
#: that bites in it (as tests/test_faults.py flies them in the Python loop).
FAULT_ONSETS = {"gust_start_s": 1.0, "actuator_stuck_at_s": 1.0, "actuator_saturation_rad": 0.005}


def _fault_case(fault: str, controller: str) -> RunConfig:
    cfg = config_for(fault, controller, seed=1, duration_s=3.0, control_rate_hz=500.0)
    params, _ = FAULTS[fault]
    moved = {k: v for k, v in FAULT_ONSETS.items() if k in params or k == "gust_start_s"}
    return cfg.with_(faults=replace(cfg.faults, **moved))


@pytest.mark.parametrize("fault", [f for f in FAULTS if f != "none"])
def test_every_catalogue_fault_flies_compiled_as_in_python_bit_for_bit(fault):
    cfg = _fault_case(fault, "dobc")
    py, jit = simulate(cfg, engine="python"), simulate_compiled(cfg)
    assert (jit.end_reason, jit.diverged) == (py.end_reason, py.diverged)
    for signal in SIGNALS:
        np.testing.assert_array_equal(getattr(jit, signal), getattr(py, signal),
                                      err_msg=f"{fault}: {signal}")
    assert jit.fault_counts == py.fault_counts and jit.saturation_counts == py.saturation_counts
    assert py.fault_counts["active"], fault
    if "drop" in fault:     # the drops happened, at their rate's order (20 % of 1500 samples)
        counted = py.fault_counts["odometry_dropped"] + py.fault_counts["commands_dropped"]
        assert 200 < counted < 400, py.fault_counts


def test_a_fault_with_the_bsmc_and_a_run_reduced_as_it_flies():
    from heli_control.sim.compiled_loop import fly_for_metrics
    cfg = _fault_case("command_drop_20pct", "bsmc")
    cfg = cfg.with_(faults=replace(cfg.faults, odometry_delay_s=0.01))     # and a delay
    py, jit = simulate(cfg, engine="python"), simulate_compiled(cfg)
    for signal in SIGNALS:
        np.testing.assert_array_equal(getattr(jit, signal), getattr(py, signal), err_msg=signal)
    o = fly_for_metrics(cfg)
    assert o.fault_counts == py.fault_counts and o.end_reason == py.end_reason


def test_simulate_takes_the_compiled_engine_unless_told_otherwise(monkeypatch):
    from heli_control.sim import compiled_loop, engines
    calls = []
    monkeypatch.setattr(compiled_loop, "simulate_compiled",
                        lambda *a, **k: calls.append("compiled"))
    monkeypatch.setattr(engines, "simulate_python", lambda *a, **k: calls.append("python"))
    faulty = BASE.with_(duration_s=1.0, faults=FaultConfig(odometry_drop_rate=0.1))
    simulate(BASE)
    simulate(faulty)
    simulate(BASE, engine="python")
    assert calls == ["compiled", "compiled", "python"]
    with pytest.raises(ValueError, match="engine must be one of auto, compiled, python"):
        simulate(BASE, engine="fast")


def test_one_module_serves_every_gain_rate_and_mass():
    from heli_control.sim import compiled_loop

    def build(cfg):     # traced anew each time: the same text gives the same module
        compiled_loop._CACHE.clear()
        return compiled_loop.build(cfg)

    same = [BASE, CASES["dobc-slalom-25s-200Hz"], CASES["other-gains-and-guards"],
            BASE.with_(plant_params=NOMINAL.with_mass_factor(1.3))]
    assert len({id(build(c).module) for c in same}) == 1
    # the paper variant flies explicit: the explicit runs' module
    assert build(CASES["paper-diverges"]).module is build(CASES["explicit-dobc-1kHz"]).module
    # the plant's Table 1 reaches the cached loop as its input p_plant
    heavy = BASE.with_(plant_params=NOMINAL.with_mass_factor(1.3), model_params=NOMINAL)
    np.testing.assert_array_equal(compiled_loop.build(heavy).p_plant,
                                  build(heavy).p_plant)
    assert not np.array_equal(compiled_loop.build(heavy).p_plant, build(BASE).p_plant)
    # the structure decides: another law (BSMC), an extra guard (actuator limit) or the other
    # discretization is another module
    others = [CASES["bsmc"], CASES["heavier-plant-actuator-limit"], CASES["explicit-dobc-1kHz"]]
    assert len({id(build(c).module) for c in others + same[:1]}) == 4


def _agree(streamed, recorded, rel, path="metrics"):
    """Same keys; None where None; equal to ``rel`` (0: exactly)."""
    if isinstance(recorded, dict):
        assert streamed.keys() == recorded.keys(), path
        for k in recorded:
            _agree(streamed[k], recorded[k], rel, f"{path}.{k}")
    elif recorded is None or streamed is None:
        assert streamed is None and recorded is None, (path, streamed, recorded)
    elif rel == 0:
        assert streamed == recorded, (path, streamed, recorded)
    else:
        assert streamed == pytest.approx(recorded, rel=rel), path


def test_a_run_reduced_as_it_flies_gives_the_recorded_runs_metrics(pair):
    """fly_for_metrics (a campaign's run: no time series kept) against compute_metrics of the
    Python loop's recorded run: the end, the maxima and the final error exactly; the sums of the
    RMS errors and of the total variation, taken in time order instead of numpy's pairwise
    order, within the bound of a sum of n positive terms (n x 2^-52, n samples); the chattering
    measures, whose power about the mean is a difference of such sums, within 1e-10 (scipy's
    filters against the same recurrences in time order)."""
    from heli_control.sim.compiled_loop import fly_for_metrics
    from heli_control.sim.metrics import compute_metrics
    name, py, _ = pair
    cfg = CASES[name]
    o = fly_for_metrics(cfg)
    assert (o.end_reason, o.diverged, o.t_end_s) == (py.end_reason, py.diverged, py.t[-1])
    assert o.saturation_counts == py.saturation_counts and o.fault_counts == py.fault_counts
    m = compute_metrics(py.t, py.x, py.u, py.ref, py.ref_paper, py.d_true,
                        py.d_hat if cfg.controller == "dobc" else None,
                        metrics_from_s=cfg.metrics_from_s, chatter_cutoff_hz=cfg.chatter_cutoff_hz,
                        chatter_window_s=cfg.chatter_window_s)
    assert o.metrics.keys() == m.keys()
    summed = ("rms_pos_error_m", "rms_pos_error_vs_paper_m", "rms_yaw_error_rad",
              "control_total_variation", "observer_rms_error")
    chatter = ("control_hf_power_share", "control_std_about_moving_mean_rad")
    for k in m:
        _agree(o.metrics[k], m[k], 1e-10 if k in chatter else
               len(py.t) * 2.0 ** -52 if k in summed else 0, k)
    if name == "paper-diverges":   # ended before the window (t >= 5 s): no RMS, as recorded
        assert m["rms_pos_error_m"] is None and m["max_pos_error_m"] is None
