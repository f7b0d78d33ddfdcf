"""Per-window fault metrics (heli_control.sim.fault_windows): on a synthetic series against an
independent sample-by-sample computation, in metrics.json of a real offline run with a
scheduled gust, and shaded on Figures 3-6 of that run's report."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from heli_control.sim.fault_catalogue import config_for
from heli_control.sim.fault_windows import fault_windows, pair_windows, recovery_time
from heli_control.sim.metrics import row_distances

PERIOD = 0.01


def _event(t, fault, kind, cause="schedule"):
    return {"k": int(round(t / PERIOD)), "t_s": t, "fault": fault, "kind": kind,
            "cause": cause, "detail": ""}


def _series():
    """20 s at 100 Hz: 0.01 m before the fault, a 0.5 m square pulse with a 0.8 m spike in
    [8, 10), then 0.01 m plus an exponential decay from 0.3 m with time constant 0.5 s."""
    t = np.arange(2001) * PERIOD
    e = np.full_like(t, 0.01)
    e[(t >= 8 - 1e-9) & (t < 10 - 1e-9)] = 0.5
    e[int(round(9.0 / PERIOD))] = 0.8
    after = t >= 10 - 1e-9
    e[after] = 0.01 + 0.3 * np.exp(-(t[after] - 10.0) / 0.5)
    return t, e


def _independent(t, e, start, end, metrics_from_s, hold=1.0):
    """Window metrics by loops over the samples, from the definitions in words."""
    inside = [v for ti, v in zip(t, e) if ti >= start - 1e-9 and (end is None or ti < end - 1e-9)]
    lo = metrics_from_s if start > metrics_from_s else 0.0
    pre = [v for ti, v in zip(t, e) if lo - 1e-9 <= ti < start - 1e-9]
    pre_rms = math.sqrt(sum(v * v for v in pre) / len(pre)) if pre else None
    rec = None
    if end is not None and pre_rms is not None:
        for j, tj in enumerate(t):
            if tj < end - 1e-9:
                continue
            held = [e[i] for i in range(j, len(t)) if t[i] < tj + hold - 1e-9]
            if all(v <= 2 * pre_rms for v in held):
                rec = tj - end
                break
    return {"rms": math.sqrt(sum(v * v for v in inside) / len(inside)), "max": max(inside),
            "pre": pre_rms, "rec": rec}


def test_synthetic_window_rms_max_and_recovery():
    t, e = _series()
    events = [_event(8.0, "gust_step", "onset"), _event(10.0, "gust_step", "clear")]
    (w,) = fault_windows(events, t, e, metrics_from_s=5.0)
    want = _independent(t, e, 8.0, 10.0, 5.0)
    assert (w["fault"], w["cause"], w["start_s"], w["end_s"]) == ("gust_step", "schedule",
                                                                   8.0, 10.0)
    assert w["rms_pos_error_m"] == pytest.approx(want["rms"], rel=1e-12)
    # 199 samples at 0.5 m and one at 0.8 m
    assert w["rms_pos_error_m"] == pytest.approx(math.sqrt((199 * 0.25 + 0.64) / 200))
    assert w["max_pos_error_m"] == 0.8
    assert w["pre_fault_rms_pos_error_m"] == pytest.approx(0.01) == pytest.approx(want["pre"])
    # within 2 x 0.01 m once 0.3 exp(-s/0.5) <= 0.01, s >= 0.5 ln 30: the first sample after
    assert want["rec"] == pytest.approx(math.ceil(0.5 * math.log(30) / PERIOD) * PERIOD)
    assert w["recovery_s"] == pytest.approx(want["rec"], abs=1e-9)


def test_recovery_waits_out_the_hold_and_ends_with_the_run():
    t, e = _series()
    # a blip late in the decay: the recovery starts after it
    e2 = e.copy()
    e2[int(round(12.5 / PERIOD))] = 0.05
    got = recovery_time(t, e2, 10.0, 0.02)
    assert got == pytest.approx(2.51, abs=1e-9)
    assert got == pytest.approx(_independent(t, e2, 8.0, 10.0, 5.0)["rec"], abs=1e-9)
    # within only over the last 0.5 s of the run: recovered (the hold is cut by the run's end)
    e3 = np.full_like(t, 1.0)
    e3[t >= 19.5 - 1e-9] = 0.0
    assert recovery_time(t, e3, 10.0, 0.02) == pytest.approx(9.5, abs=1e-9)
    # never within: None; within at the window's end: 0
    assert recovery_time(t, np.ones_like(t), 10.0, 0.02) is None
    assert recovery_time(t, np.zeros_like(t), 10.0, 0.02) == 0.0


def test_windows_pair_and_open_ones_last_to_the_end():
    t, e = _series()
    events = [_event(1.0, "a", "onset"), _event(2.0, "b", "onset"), _event(3.0, "a", "clear"),
              _event(8.0, "faults.command_drop_rate", "onset", "command"),
              _event(9.0, "faults.command_delay_s", "change", "command"),
              _event(12.0, "faults.command_drop_rate,faults.command_delay_s", "clear", "command"),
              _event(15.0, "faults.gust_type", "change", "command")]
    got = [(w["fault"], w["cause"], w["start_s"], w["end_s"]) for w in pair_windows(events)]
    assert got == [("a", "schedule", 1.0, 3.0), ("b", "schedule", 2.0, None),
                   ("faults.command_drop_rate", "command", 8.0, 12.0),
                   ("faults.gust_type", "command", 15.0, None)]
    ws = fault_windows(events, t, e, metrics_from_s=5.0)
    assert ws[0]["pre_fault_rms_pos_error_m"] == pytest.approx(0.01)   # from t = 0
    assert ws[1]["recovery_s"] is None and ws[1]["max_pos_error_m"] == 0.8
    assert ws[2]["max_pos_error_m"] == 0.8 and ws[2]["recovery_s"] is not None
    assert fault_windows([_event(0.0, "a", "onset"), _event(1.0, "a", "clear")], t, e)[0][
        "pre_fault_rms_pos_error_m"] is None


@pytest.fixture(scope="module")
def gust_run(tmp_path_factory):
    from heli_control.sim.engines import simulate
    from heli_control.sim.run_files import write_outputs
    cfg = config_for("gust_1_cos@10-12", "dobc", seed=0, duration_s=16.0)
    res = simulate(cfg)
    out = tmp_path_factory.mktemp("gust")
    write_outputs(res, out)
    return res, out


def test_metrics_json_lists_the_gust_window(gust_run):
    res, out = gust_run
    m = json.loads((out / "metrics.json").read_text())
    (w,) = m["fault_windows"]
    assert (w["fault"], w["cause"], w["start_s"], w["end_s"]) == ("gust_1_cos", "schedule",
                                                                   10.0, 12.0)
    e = row_distances(res.x, res.ref, 0)
    want = _independent(res.t, e, 10.0, 12.0, res.config.metrics_from_s)
    assert w["rms_pos_error_m"] == pytest.approx(want["rms"], rel=1e-9)
    assert w["max_pos_error_m"] == pytest.approx(want["max"], rel=1e-12)
    assert w["pre_fault_rms_pos_error_m"] == pytest.approx(want["pre"], rel=1e-9)
    # the gust lifts the error far above its level before it
    assert w["max_pos_error_m"] > 10 * w["pre_fault_rms_pos_error_m"]
    assert w["rms_pos_error_m"] > 10 * w["pre_fault_rms_pos_error_m"]
    # 16 s: the error is not back within 2x the pre-fault RMS by the end of the run
    assert want["rec"] is None and w["recovery_s"] is None
    # 25 s: it is; the recovery to the sample, as computed independently
    from heli_control.sim.engines import simulate
    from heli_control.sim.run_files import run_metrics
    long = simulate(res.config.with_(duration_s=25.0))
    (w25,) = run_metrics(long)["fault_windows"]
    want25 = _independent(long.t, row_distances(long.x, long.ref, 0), 10.0, 12.0,
                          res.config.metrics_from_s)
    assert want25["rec"] is not None and 1.0 < want25["rec"] < 13.0
    assert w25["recovery_s"] == pytest.approx(want25["rec"], abs=1e-9)


def test_no_events_no_windows():
    from heli_control.sim.engines import simulate
    from heli_control.sim.run_files import run_metrics
    m = run_metrics(simulate(config_for("none", "dobc", seed=0, duration_s=1.0)))
    assert m["fault_events"] == [] and "fault_windows" not in m


def test_report_shades_the_window_on_figures_3_to_6(gust_run):
    from test_analysis import write_bag

    from heli_control.recording import analysis, figures
    from heli_control.sim.config import default_parameter_files
    from heli_msgs_py.params.param_file import merge_parameter_files
    res, out = gust_run
    params = merge_parameter_files(default_parameter_files())
    params.update({"controller_type": "dobc", "timing.duration_s": 16.0,
                   "faults.schedule": "gust_1_cos@10-12"})
    write_bag(res, params, out / "bag")
    rep = analysis.analyze([out / "bag"], out / "analysis")
    assert [w["fault"] for w in rep.runs[0].fault_windows] == ["gust_1_cos"]
    assert "## Fault windows" in rep.report.read_text()
    for f in rep.figures:
        axes = figures.DRAWN[f.name]["axes"]
        time_axes = axes[0::2] if f.name == "fig5_inputs.png" else axes   # not the spectra
        assert all(a["fault_spans"] == 1 for a in time_axes), (f.name, axes)
        if f.name == "fig5_inputs.png":
            assert all(a["fault_spans"] == 0 for a in axes[1::2])
        assert "fault: gust_1_cos" in axes[0]["legend"]
        assert sum("fault: gust_1_cos" in a["legend"] for a in axes) == 1
