"""The fault timeline: schedule entries, the samples they switch at, what a switch keeps, and
every offline engine applying a schedule at the same samples, to the last bit."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from heli_control.sim import run_options
from heli_control.sim.batch import simulate_batch
from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import config_for, fault_config, fault_parameters
from heli_msgs_py.params.param_file import ParameterError
from heli_sim.physics.fault_catalogue import FaultWindow, parse_schedule
from heli_sim.physics.fault_schedule import (
    CLEAR,
    ONSET,
    FaultTimeline,
    command_events,
    measurement_faulted,
    sample_at,
    stamp_s,
)
from heli_sim.physics.faults import FaultConfig, FaultInjector

MS = 1_000_000            # 1 kHz, in ns
FIVE_MS = 5_000_000       # 200 Hz


# -- entries -------------------------------------------------------------------------------
def test_a_window_moves_the_faults_own_onset_and_a_gust_lasts_to_its_end():
    gust = FaultWindow.parse("gust_1_cos@10-12.5")
    assert (gust.start_s, gust.end_s) == (10.0, 12.5)
    params = dict(gust.overrides)
    assert (params["gust_start_s"], params["gust_duration_s"]) == (10.0, 2.5)
    stuck = FaultWindow.parse("lateral_cyclic_stuck@3")
    assert (stuck.start_s, stuck.end_s, dict(stuck.overrides)["actuator_stuck_at_s"]) == (
        3.0, math.inf, 3.0)
    # without @: the catalogue's own times (the gust at 8-10 s, the stuck cyclic from 10 s)
    assert (FaultWindow.parse("gust_1_cos").start_s, FaultWindow.parse("gust_1_cos").end_s) == (
        8.0, 10.0)
    assert FaultWindow.parse("lateral_cyclic_stuck").start_s == 10.0
    assert FaultWindow.parse("command_drop_20pct").start_s == 0.0
    for text in ("gust_1_cos@10-12.5", "lateral_cyclic_stuck@3", "odometry_noise@0.25-1"):
        assert FaultWindow.parse(FaultWindow.parse(text).spec()) == FaultWindow.parse(text)


@pytest.mark.parametrize("text, words", [
    ("hail@1", "unknown fault 'hail'"), ("none@1", "unknown fault 'none'"),
    ("gust_1_cos@", "is not NAME[@START[-END]]"), ("gust_1_cos@3-2", "END must be a finite"),
    ("gust_1_cos@3-3", "END must be a finite"), ("gust_1_cos@1..2", "must be numbers")])
def test_a_bad_entry_is_refused_naming_it(text, words):
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        parse_schedule(f"odometry_noise@1-2, {text}")
    with pytest.raises(ParameterError, match="parameter 'faults.schedule'"):
        FaultConfig.from_parameters({"faults.schedule": text})


def test_the_command_line_takes_repeated_entries_and_refuses_a_bad_one(capsys):
    parser = run_options.build_parser()
    args = parser.parse_args(["--fault", "gust_1_cos@10-12", "--fault", "command_drop_20pct"])
    assert fault_parameters(args.fault) == {"command_drop_rate": 0.2,
                                            "schedule": "gust_1_cos@10-12"}
    with pytest.raises(SystemExit):
        parser.parse_args(["--fault", "gust_1_cos@12-10"])
    assert "END must be a finite time after START" in capsys.readouterr().err
    # a NAME alone is the catalogue's parameters for the whole run, as before schedules
    assert fault_config("gust_step") == FaultConfig(
        gust_type="step", gust_start_s=8.0, gust_duration_s=2.0,
        gust_amplitude_m_s2=(2.0, 2.0, 0.0))


# -- the samples ---------------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 100.0), st.sampled_from([MS, FIVE_MS, 2_500_000, 3_333_333]))
def test_a_window_edge_is_the_first_sample_stamped_at_or_after_it(t, period_ns):
    k = sample_at(t, period_ns)
    assert stamp_s(k, period_ns) >= t - 1e-12
    assert k == 0 or stamp_s(k - 1, period_ns) < t - 1e-12


def test_the_timeline_switches_at_the_window_edges_later_windows_over_earlier():
    tl = FaultTimeline(FaultConfig(
        command_drop_rate=0.1,
        schedule="command_drop_20pct@1.0025-2, odometry_noise@1.5, gust_step@0-0.5"), FIVE_MS)
    assert tl.initial.command_drop_rate == 0.1 and tl.initial.gust_type == "step"
    assert [c.k for c in tl.changes] == [100, 201, 300, 400]      # 0.5, 1.0025, 1.5, 2 s
    by_k = {c.k: c.config for c in tl.changes}
    assert by_k[100].gust_type == "none" and by_k[201].command_drop_rate == 0.2
    assert by_k[300].odometry_noise_std == (0.02, 0.05, 0.005, 0.02)
    assert by_k[400].command_drop_rate == 0.1 and by_k[400].odometry_noise_std[0] == 0.02
    assert [(e.k, e.fault, e.kind) for e in tl.events] == [
        (0, "gust_step", ONSET), (100, "gust_step", CLEAR), (201, "command_drop_20pct", ONSET),
        (300, "odometry_noise", ONSET), (400, "command_drop_20pct", CLEAR)]
    assert tl.draws == (True, False, True)
    assert measurement_faulted(FaultConfig(schedule="odometry_noise@3"))
    assert not measurement_faulted(FaultConfig(schedule="gust_step@3"))


def test_a_commanded_fault_is_an_onset_a_change_or_a_clearance():
    off, on = FaultConfig(), FaultConfig(command_drop_rate=0.2)
    assert command_events(off, off, 5, MS) == []
    (onset,) = command_events(off, on, 5, MS)
    assert (onset.fault, onset.kind, onset.cause, onset.t_s) == (
        "faults.command_drop_rate", ONSET, "command", 0.005)
    assert command_events(on, FaultConfig(command_drop_rate=0.3), 6, MS)[0].kind == "change"
    assert command_events(on, off, 7, MS)[0].kind == CLEAR


# -- what a switch keeps -------------------------------------------------------------------
def test_a_noise_window_takes_the_draws_of_its_samples_as_if_it_had_always_been_on():
    noisy = FaultConfig(odometry_noise_std=(0.1, 0.2, 0.01, 0.03))
    always = FaultInjector(noisy, 0.001)
    switched = FaultInjector(FaultConfig(), 0.001, draws=(True, False, False))
    x = np.linspace(-1.0, 1.0, 12)
    for k in range(40):
        if k == 10:
            switched.reconfigure(noisy)
        if k == 30:
            switched.reconfigure(FaultConfig())
        a, b = always.measure(x), switched.measure(x)
        assert np.array_equal(b, a if 10 <= k < 30 else x), k


def test_a_delay_switched_on_holds_the_link_for_the_delay_then_delivers_late():
    inj = FaultInjector(FaultConfig(), 0.001)
    delivered = []
    for k in range(12):
        if k == 4:
            inj.reconfigure(FaultConfig(odometry_delay_s=0.003))
        delivered.append(inj.measure(np.full(12, float(k)))[0])
    # samples 4..7 deliver sample 4 (the first through the new line), then three samples late
    assert delivered == [0, 1, 2, 3, 4, 4, 4, 4, 5, 6, 7, 8]
    cmd = FaultInjector(FaultConfig(), 0.001)
    applied = []
    for k in range(8):
        if k == 3:
            cmd.reconfigure(FaultConfig(command_delay_s=0.002))
        applied.append(cmd.actuate(k * 1e-3, np.full(4, float(k)))[0])
    # the last command applied (2) holds for the two periods of the new delay
    assert applied == [0, 1, 2, 2, 2, 3, 4, 5]


def test_a_stuck_window_freezes_at_its_onset_and_the_next_window_freezes_again():
    inj = FaultInjector(FaultConfig(), 0.001)
    out = []
    for k in range(10):
        if k in (2, 6):
            inj.reconfigure(FaultConfig(actuator_stuck_channel="delta_lat",
                                        actuator_stuck_at_s=k * 1e-3))
        if k == 4:
            inj.reconfigure(FaultConfig())
        out.append(inj.actuate(k * 1e-3, np.full(4, float(k)))[2])
    assert out == [0, 1, 2, 2, 4, 5, 6, 6, 6, 6]


# -- the engines -------------------------------------------------------------------------
SCHEDULES = ("gust_1_cos@0.5-1.5 odometry_noise@0.3-0.6 odometry_delay_10ms@0.4-0.9 "
             "command_drop_20pct@0.2-1.1",
             "lateral_cyclic_stuck@0.4-0.45 mass_plus_20pct@0.5-1 servo_slow@0.6 "
             "odometry_drop_20pct@0.7-1.2 command_delay_10ms@0.8")


@pytest.mark.parametrize("schedule", SCHEDULES)
def test_every_offline_engine_applies_a_schedule_at_the_same_samples(schedule):
    cfgs = [config_for(schedule, controller, duration_s=1.5, control_rate_hz=200.0,
                       metrics_from_s=0.5, seed=seed, wire_roundtrip=False)
            for controller, seed in (("dobc", 0), ("dobc", 4))]
    batch = simulate_batch(cfgs)
    for cfg, b in zip(cfgs, batch):
        py, compiled = simulate(cfg, engine="python"), simulate(cfg, engine="compiled")
        # every onset and clearance: the run's samples are 0 .. 1.5 s, its end included
        assert len(py.fault_events) == 8
        for other in (compiled, b):
            for name in ("x", "u", "d_true", "d_hat"):
                assert np.array_equal(getattr(py, name), getattr(other, name)), (other.engine,
                                                                                 name)
            assert other.fault_events == py.fault_events
            assert (other.servo is None) == (py.servo is None)


def test_a_fault_scheduled_at_a_sample_leaves_the_run_before_it_untouched():
    clean = simulate(config_for("none", "dobc", duration_s=2.0, control_rate_hz=200.0),
                     engine="compiled")
    late = simulate(config_for("command_drop_20pct@1", "dobc", duration_s=2.0,
                               control_rate_hz=200.0), engine="compiled")
    k = 200            # 1 s at 200 Hz: the first sample whose command may be lost
    assert np.array_equal(clean.x[:k + 1], late.x[:k + 1])
    assert not np.array_equal(clean.x[k + 2:], late.x[k + 2:])
    assert late.fault_events == [{"k": k, "t_s": 1.0, "fault": "command_drop_20pct",
                                  "kind": ONSET, "cause": "schedule",
                                  "detail": "window command_drop_20pct@1: command_drop: rate 0.2"}]
    # a window open from t = 0 is the fault for the whole run
    whole = simulate(config_for("odometry_noise", "dobc", duration_s=0.5), engine="compiled")
    at_zero = simulate(config_for("odometry_noise@0", "dobc", duration_s=0.5), engine="compiled")
    assert np.array_equal(whole.x, at_zero.x) and np.array_equal(whole.u, at_zero.u)


def test_a_scheduled_gust_is_the_catalogue_gust_moved_to_its_window():
    cfg = config_for("gust_1_cos@1-1.5", "dobc", duration_s=2.0, control_rate_hz=200.0)
    run = simulate(cfg, engine="python")
    base = cfg.with_(faults=FaultConfig()).plant_config().disturbance()
    gust = np.array([run.d_true[k, :3] - base(run.t[k], run.x[k])[:3]
                     for k in range(len(run.t))])
    # (A/2)(1 - cos(2 pi (t - 1)/0.5)), A = [0, 3, 1] m/s^2: the peak at 1.25 s, zero outside
    shape = np.where((run.t >= 1.0) & (run.t < 1.5),
                     0.5 * (1 - np.cos(2 * np.pi * (run.t - 1.0) / 0.5)), 0.0)
    np.testing.assert_allclose(gust, shape[:, None] * [0.0, 3.0, 1.0], atol=1e-12)
    assert gust[250, 1] == pytest.approx(3.0, abs=1e-12)
