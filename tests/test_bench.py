"""scripts/bench.sh (heli_control.tools.bench): the measurements run and report every headline
figure.

No speed thresholds here (the machine is shared; speed goals are read from the
bench's printed ratios): these tests check that every figure is measured, is a
number, and agrees with an independent measure where one exists.
"""

from __future__ import annotations

import json
import math
import os
import time

import pytest

from heli_control.tools import (
    bench,
    bench_cpu,
    bench_cpus_awake,
    bench_measure_floors,
    bench_measure_graph,
    bench_report,
    bench_rounds,
)

HEADLINE_KEYS = ("lockstep_rtf", "lockstep_step_us", "floor_step_us", "lockstep_over_floor",
                 "offline_rtf_1khz", "campaign_runs_per_s", "realtime_jitter_p99_frac", "machine")


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def test_cpu_seconds_agrees_with_process_time():
    # /proc/<pid>/stat, read as the bench reads the nodes', against Python's own count
    # (10 ms ticks).
    before, t0 = bench_cpu.cpu_seconds(os.getpid()), time.process_time()
    end = time.perf_counter() + 0.3
    while time.perf_counter() < end:
        pass
    used = time.process_time() - t0
    assert abs((bench_cpu.cpu_seconds(os.getpid()) - before) - used) < 0.05
    assert bench_cpu.cpu_seconds(2 ** 22 + 12345) is None   # no such process: None, not an error


def test_median_round_is_a_whole_round():
    rounds = [{"ratio": r, "id": i} for i, r in enumerate([1.9, 1.2, 1.4, 3.0, 1.3])]
    assert bench_rounds.median_round(rounds, lambda r: r["ratio"]) == {"ratio": 1.4, "id": 2}
    # an even count: the lower of the two middle rounds
    assert bench_rounds.median_round(rounds[:4], lambda r: r["ratio"])["ratio"] == 1.4
    assert bench_rounds.median_round(rounds[:1], lambda r: r["ratio"])["ratio"] == 1.9


def test_floors_between_are_the_means_of_the_runs_around():
    before = {"step_us": 600.0, "steps": 300,
              "cpu_us_per_step": {"plant": 200.0, "observer": 300.0}}
    after = {"step_us": 700.0, "steps": 300,
             "cpu_us_per_step": {"plant": 260.0, "observer": 340.0}}
    f = bench_rounds.floor_between(before, after)
    assert f["step_us"] == 650.0 and f["runs_step_us"] == [600.0, 700.0]
    assert f["cpu_us_per_step"] == {"plant": 230.0, "observer": 320.0} and f["steps"] == 300
    a = {"plant_loop": {"nominal_rate_hz": 1000.0, "ticks": 5000, "jitter_p50_s": 4e-6,
                        "jitter_p99_s": 40e-6, "jitter_max_s": 300e-6, "jitter_p99_frac": 0.04}}
    b = {"plant_loop": {"nominal_rate_hz": 1000.0, "ticks": 5000, "jitter_p50_s": 6e-6,
                        "jitter_p99_s": 60e-6, "jitter_max_s": 100e-6, "jitter_p99_frac": 0.06}}
    j = bench_rounds.jitter_floor_between(a, b)["plant_loop"]
    assert j["jitter_p99_s"] == pytest.approx(50e-6)
    assert j["jitter_p99_frac"] == pytest.approx(0.05)
    assert j["jitter_max_s"] == pytest.approx(200e-6) and j["nominal_rate_hz"] == 1000.0
    assert j["runs_jitter_p99_frac"] == [0.04, 0.06]


def test_host_probe_is_the_best_time_per_iteration(monkeypatch):
    from heli_control.tools import host_probe
    # a clock that reads 30, 10 and 20 ms for the three timed loops: the best, per iteration
    readings = iter([0.0, 0.030, 1.0, 1.010, 2.0, 2.020])
    monkeypatch.setattr(host_probe.time, "perf_counter", lambda: next(readings))
    assert host_probe.host_probe_ns() == pytest.approx(
        1e9 * 0.010 / host_probe.HOST_PROBE_ITERATIONS)


def test_the_soak_samples_the_host_minute_by_minute():
    """Per minute: the fastest probe and the share of the minute waited for a CPU, from the
    pressure counter's growth (µs) over the minute's first to last sample."""
    from heli_control.tools import soak
    host = soak.HostSampler()
    t0 = 100.0
    # minute 1: probes 80, 60, 70 ns, 30 s of waiting over 50 s; minute 2: one sample only
    host.samples = [(t0 + 5, 80.0, 1e6), (t0 + 30, 60.0, 16e6), (t0 + 55, 70.0, 31e6),
                    (t0 + 65, 90.0, None)]
    got = host.per_minute(t0, 3)
    assert got[0] == {"probe_ns": 60.0, "cpu_pressure": pytest.approx(30.0 / 50.0)}
    assert got[1] == {"probe_ns": 90.0, "cpu_pressure": None}
    assert got[2] == {"probe_ns": None, "cpu_pressure": None}


def test_cpus_kept_awake_are_busy_at_the_lowest_priority_and_gone_after():
    with bench_cpus_awake.CpusKeptAwake(2) as awake:
        pids = [p.pid for p in awake.procs]
        assert len(pids) == 2
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not all(bench_cpu.cpu_seconds(p) for p in pids):
            time.sleep(0.05)
        for pid in pids:
            assert os.sched_getscheduler(pid) == os.SCHED_IDLE
            assert bench_cpu.cpu_seconds(pid) > 0          # spinning, not sleeping
    assert awake.procs == []
    assert all(bench_cpu.cpu_seconds(p) is None for p in pids)   # reaped: no /proc entry


@pytest.mark.ros   # the bare rclpy chain over DDS
def test_floor_chain_round_trips(tmp_path):
    t0 = time.perf_counter()
    f = bench_measure_floors.floor_figures(steps=300, warmup=50, workdir=tmp_path, timeout_s=30.0)
    elapsed = time.perf_counter() - t0
    assert f["steps"] == 300
    assert _number(f["step_us"]) and f["step_us"] > 0
    # the timed window lies inside the call, as this test's clock measures it
    assert 0 < f["wall_s"] < elapsed
    # each of the three processes of the chain worked during the timed window
    assert set(f["cpu_us_per_step"]) == {"plant", "observer", "controller"}
    assert all(_number(v) and v > 0 for v in f["cpu_us_per_step"].values()), f


@pytest.mark.ros   # the node graph (lockstep, realtime) and the bare chain over DDS
def test_bench_json_has_every_headline_key(tmp_path, capsys):
    out = tmp_path / "bench.json"
    t0 = time.perf_counter()
    code = bench.main(["--lockstep-duration", "0.5", "--floor-steps", "300",
                       "--floor-warmup", "50", "--realtime-duration", "3", "--duration", "0.5",
                       "--rounds", "2", "--repeats", "1", "--campaign-sizes", "1,2",
                       "--campaign-duration", "0.2", "--fault-campaign", "4",
                       "--jitter-floor-duration", "1",
                       "--json", str(out), "--workdir", str(tmp_path / "runs")])
    elapsed = time.perf_counter() - t0
    printed = capsys.readouterr().out
    assert code == 0, printed
    fig = json.loads(out.read_text())
    for key in HEADLINE_KEYS:
        assert fig.get(key) is not None, f"{key} missing or null"
    for key in ("lockstep_rtf", "lockstep_step_us", "floor_step_us", "lockstep_over_floor",
                "offline_rtf_1khz"):
        assert _number(fig[key]) and fig[key] > 0, key
    # 0.5 s at 1 kHz: 500 control steps between the first and the last odometry; their wall time
    # lies inside the bench's, as this test's clock measures it (start-up and discovery outside)
    assert fig["lockstep"]["steps"] == 500
    assert 500 * fig["lockstep_step_us"] * 1e-6 < elapsed
    assert 0.5 / fig["lockstep_rtf"] < elapsed
    assert set(fig["campaign_runs_per_s"]) == {"1", "2"}
    assert all(_number(v) and v > 0 for v in fig["campaign_runs_per_s"].values())
    fc = fig["fault_campaign"]
    assert fc["runs"] == 4 and set(fc["runs_per_s"]) == {"none", "gust_1_cos"}
    assert fc["ratio"] == pytest.approx(fc["runs_per_s"]["gust_1_cos"] / fc["runs_per_s"]["none"])
    assert set(fig["realtime_jitter_p99_frac"]) == {"plant_loop", "controller_loop"}
    assert all(_number(v) and v >= 0 for v in fig["realtime_jitter_p99_frac"].values())
    # each loop's floor: the idle loop at the loop's own rate for 1 s, and the ratio to it
    floors = fig["realtime"]["jitter_floor"]
    assert {n: (f["nominal_rate_hz"], f["ticks"]) for n, f in floors.items()} == {
        "plant_loop": (1000.0, 1000), "controller_loop": (200.0, 200)}
    assert set(fig["realtime_jitter_over_floor"]) == {"plant_loop", "controller_loop"}
    assert all(_number(v) and v > 0 for v in fig["realtime_jitter_over_floor"].values())
    assert "floor (the same loop idle" in printed
    for node in ("plant", "observer", "controller", "trajectory", "monitor"):
        # every node of the graph worked while measured
        assert _number(fig["realtime"]["cpu_share_per_node"][node]), node
        assert fig["realtime"]["cpu_share_per_node"][node] > 0, node
        assert _number(fig["lockstep"]["cpu_us_per_step"][node]), node
        assert fig["lockstep"]["cpu_us_per_step"][node] > 0, node
    assert len(fig["machine"]["load_average"]) == 3
    assert fig["realtime_cpus_kept_awake"] is False
    assert "lockstep / floor" in printed and "p99" in printed
    # offline: both engines at both rates, 0.5 s = 501 samples at 1 kHz, 101 at 200 Hz
    for engine in ("compiled", "python"):
        assert (fig["offline"][engine]["1000"]["steps"] == 501
                and fig["offline"][engine]["200"]["steps"] == 101)
    # each offline run's wall time (0.5 s simulated / its real-time factor) inside the bench's
    for engine in ("compiled", "python"):
        for rate in ("1000", "200"):
            assert 0.5 / fig["offline"][engine][rate]["rtf"] < elapsed, (engine, rate)
    assert "compiled / python at 1 kHz" in printed
    # two rounds each, every graph run between two floor runs (the second round starts from the
    # first one's closing floor); the headline is one of the rounds, with its own ratio
    rounds = fig["lockstep_rounds"]
    assert len(rounds) == 2
    assert rounds[0]["floor"]["runs_step_us"][1] == rounds[1]["floor"]["runs_step_us"][0]
    for r in rounds:
        assert r["floor"]["step_us"] == pytest.approx(sum(r["floor"]["runs_step_us"]) / 2)
        assert r["ratio"] == pytest.approx(r["lockstep"]["step_us"] / r["floor"]["step_us"])
        assert _number(r["host"]["probe_ns_per_iteration"])
    assert fig["lockstep_over_floor"] in [r["ratio"] for r in rounds]
    # the sensors: each round also flies the graph with every sensor off, between the same
    # floors, first in turn; the summary is one of the rounds
    for r, order in zip(rounds, (["on", "off"], ["off", "on"])):
        assert r["order"] == order and r["lockstep_sensors_off"]["steps"] == 500
        assert r["ratio_sensors_off"] == pytest.approx(
            r["lockstep_sensors_off"]["step_us"] / r["floor"]["step_us"])
    sensors = fig["lockstep_sensors"]
    assert sensors["on_over_off"] in [r["sensors_on_over_off"] for r in rounds]
    assert all(_number(v) and v > 0 for v in sensors["plant_cpu_us_per_step"].values())
    assert "sensors off:" in printed and "plant CPU per step" in printed
    # offline: the run with its outputs, sensors on and off, and the Python loop on the estimate
    off = fig["offline_sensors"]
    assert off["engine"] == "compiled"
    for which in ("on", "off"):
        assert 0.5 / off["outputs"][which]["rtf"] < elapsed, which
    assert {s: off["estimate"][s]["steps"] for s in ("truth", "estimate")} == {
        "truth": 501, "estimate": 501}
    assert "estimate / truth" in printed
    rt_rounds = fig["realtime_rounds"]
    assert len(rt_rounds) == 2
    assert (rt_rounds[0]["jitter_floor"]["plant_loop"]["runs_jitter_p99_frac"][1]
            == rt_rounds[1]["jitter_floor"]["plant_loop"]["runs_jitter_p99_frac"][0])
    for name, frac in fig["realtime_jitter_p99_frac"].items():
        assert frac in [r["loops"][name]["jitter_p99_frac"] for r in rt_rounds], name


def test_soak_slope_is_least_squares_after_the_settling_and_minutes_are_whole():
    from heli_control.tools import soak
    t0 = 1000.0
    # 10 minutes, a sample every 2 s: 50 MB, +0.2 MB/min, and a start-up jump in the first minute
    samples = [(t0 + t, int(50e6 + 0.2e6 * t / 60.0 + (30e6 if t < 60 else 0)))
               for t in range(0, 600, 2)]
    r = soak.rss_slope_mb_per_min(samples, t0, t0 + 600)
    assert r["slope_mb_per_min"] == pytest.approx(0.2, rel=1e-6)
    assert r["samples"] == 270 and r["rss_first_mb"] == pytest.approx(50.2, abs=1e-6)
    windows = [{"length_s": 60.0, "jitter_p99_s": 1e-4, "jitter_p99_frac": 0.1},
               {"length_s": 60.0, "jitter_p99_s": 1.2e-4, "jitter_p99_frac": 0.12},
               {"length_s": 5.0, "jitter_p99_s": 9e-4, "jitter_p99_frac": 0.9}]
    got = soak.loop_minutes({"per_minute": windows})
    # the final, cut-short window is not "the last minute"
    assert got["last_over_first"] == pytest.approx(1.2) and got["minutes"] == 3
    assert soak.loop_minutes({"per_minute": windows[:1]})["last_over_first"] == 1.0
    figures = {"rss": {"plant": r}, "loops": {"plant_loop": got}, "bag": {"readable": True}}
    assert soak.targets_met(figures) == {"rss_slope": True, "loop_tails": True,
                                         "bag_readable": True}
    figures["rss"]["monitor"] = {"slope_mb_per_min": 0.6}
    assert not soak.targets_met(figures)["rss_slope"]


@pytest.mark.ros   # the realtime graph over DDS, recorded
def test_soak_reports_every_node_each_loop_and_reads_the_bag(tmp_path):
    """12 s of the soak, at 100 Hz without the visualization or the disturbance (what a busy
    machine flies reliably, as the realtime tests of tests/test_fault_injection.py): every node's
    memory, each loop's minutes, the bag read back."""
    from heli_control.tools import soak
    fig = soak.soak_figures(12.0, tmp_path, bench_measure_graph.ros_env(88),
                            ("--control-rate-hz", "100", "--no-visualization",
                             "--no-disturbance"))
    assert fig["end_reason"] == "completed", fig["end_reason"]
    nodes = {"plant", "observer", "trajectory", "controller", "monitor", "recorder"}
    assert set(fig["rss"]) == nodes, fig["rss"]
    for name in nodes:
        r = fig["rss"][name]
        assert _number(r["slope_mb_per_min"]) and 20 < r["rss_last_mb"] < 1000, (name, r)
        assert len(fig["rss_samples"][name]) >= 5, name     # every 2 s
    for name in ("plant_loop", "controller_loop"):
        lp = fig["loops"][name]
        assert lp["minutes"] == 1 and _number(lp["first_p99_frac"]), (name, lp)
    # the host beside each loop minute: a probe in tens to hundreds of ns per iteration
    (minute,) = fig["host_per_minute"]
    assert 1.0 < minute["probe_ns"] < 1e4, minute
    bag = fig["bag"]
    assert bag["readable"], bag
    # 12 s of odometry at 100 Hz, from t = 0 (the plant waits for the recorder to start)
    assert bag["counts"]["/odometry"] == 1201, bag["counts"]
    met = soak.targets_met(fig)
    assert set(met) == {"rss_slope", "loop_tails", "bag_readable"} and met["bag_readable"]


def test_the_sensor_comparison_is_on_unless_skipped():
    parser = bench.build_parser()
    assert parser.parse_args([]).sensor_comparison is True
    assert parser.parse_args(["--no-sensor-comparison"]).sensor_comparison is False
    assert "--no-sensor-comparison" in parser.format_help()


def test_the_sensors_off_file_turns_every_sensor_off(tmp_path):
    """The file the graph takes as --params-file: after the stack's files, no sensor is left
    (offline, RunConfig reads it as run_sil.sh --mode offline --params-file does)."""
    from heli_control.sim.config import RunConfig, default_parameter_files
    from heli_sim.physics.sensors import SENSOR_NAMES, SensorSuite
    path = bench_measure_graph.sensors_off_file(tmp_path)
    assert path.parent == tmp_path
    on = RunConfig.from_files()
    off = RunConfig.from_files([*default_parameter_files(), path])

    def suite(cfg):
        return SensorSuite(cfg.sensors, cfg.control_rate_hz, cfg.plant_params.gravity_m_s2)
    assert set(suite(on).sensors) == set(SENSOR_NAMES)     # on by default
    assert not suite(off).sensors
    assert off.with_(sensors=on.sensors) == on              # nothing else changed


def _graph_run(step_us: float, plant_us: float) -> dict:
    return {"step_us": step_us, "cpu_us_per_step": {"plant": plant_us, "observer": 300.0}}


def test_lockstep_rounds_fly_the_sensors_on_and_off_between_the_same_floors(monkeypatch,
                                                                            tmp_path):
    """floor, on, off, floor, off, on, floor: both graph runs of a round against the mean of its
    two floors, the order turned round by round."""
    floors = iter([600.0, 700.0, 800.0])
    flown = []

    def lockstep(duration_s, workdir, params_files=(), name="lockstep"):
        flown.append("off" if params_files else "on")
        return _graph_run(1300.0 if params_files else 1400.0, 400.0)
    monkeypatch.setattr(bench_rounds, "floor_figures", lambda *a: _graph_run(next(floors), 1.0))
    monkeypatch.setattr(bench_rounds, "lockstep_figures", lockstep)
    monkeypatch.setattr(bench_rounds, "host_state",
                        lambda: {"load_average": [0.0, 0.0, 0.0], "probe_ns_per_iteration": 50.0})
    args = bench.build_parser().parse_args(["--rounds", "2", "--lockstep-duration", "1"])
    rounds = bench_rounds.lockstep_rounds(args, tmp_path, tmp_path / "sensors_off.yaml")
    assert flown == ["on", "off", "off", "on"]
    assert [r["order"] for r in rounds] == [["on", "off"], ["off", "on"]]
    assert [r["floor"]["runs_step_us"] for r in rounds] == [[600.0, 700.0], [700.0, 800.0]]
    r = rounds[0]
    assert r["ratio"] == pytest.approx(1400.0 / 650.0)
    assert r["ratio_sensors_off"] == pytest.approx(1300.0 / 650.0)
    assert r["sensors_on_over_off"] == pytest.approx(1400.0 / 1300.0)
    # without the comparison: the graph once per round, the rounds as before
    floors = iter([600.0, 700.0])
    flown.clear()
    args = bench.build_parser().parse_args(["--rounds", "1", "--no-sensor-comparison"])
    (r,) = bench_rounds.lockstep_rounds(args, tmp_path)
    assert flown == ["on"] and "lockstep_sensors_off" not in r and "order" not in r


def test_the_sensor_summary_and_its_report(capsys):
    on, off = _graph_run(1200.0, 450.0), _graph_run(1000.0, 400.0)
    s = bench_rounds.sensor_summary(on, off, {"step_us": 500.0})
    assert s["on_over_floor"] == 2.4 and s["off_over_floor"] == 2.0
    assert s["on_over_off"] == pytest.approx(1.2)
    assert s["plant_cpu_us_per_step"] == {"on": 450.0, "off": 400.0}
    assert s["plant_cpu_on_minus_off_us"] == 50.0
    rounds = [{"ratio": 2.4, "ratio_sensors_off": 2.0, "sensors_on_over_off": 1.2},
              {"ratio": 2.2, "ratio_sensors_off": 2.1, "sensors_on_over_off": 1.05}]
    bench_report.print_lockstep_sensors(s, rounds)
    printed = capsys.readouterr().out
    assert "sensors  on:     1200 us wall per control step, 2.40x the floor" in printed
    assert "sensors off:     1000 us wall per control step, 2.00x the floor" in printed
    assert "on / off = 1.20x; plant CPU per step 450 us on, 400 us off (the sensors: +50 us)" \
        in printed
    assert "on / off: 2.40x, 2.00x, 1.20x; 2.20x, 2.10x, 1.05x" in printed
    # no floor (--floor-steps 0): the steps and their ratio only
    bench_report.print_lockstep_sensors(bench_rounds.sensor_summary(on, off))
    printed = capsys.readouterr().out
    assert "the floor" not in printed and "on / off = 1.20x" in printed


def test_the_offline_sensor_report(capsys):
    def run(flight_s, outputs_s):
        return {"sim_s": 10.0, "flight_s": flight_s, "outputs_s": outputs_s,
                "wall_s": flight_s + outputs_s, "rtf": 10.0 / (flight_s + outputs_s),
                "flight_rtf": 10.0 / flight_s, "walls_s": [flight_s + outputs_s] * 10}
    figures = {"engine": "compiled", "control_rate_hz": 1000.0,
               "outputs": {"on": run(0.02, 0.23), "off": run(0.02, 0.08), "on_over_off": 2.5},
               "estimate": {"truth": {"rtf": 4.0, "us_per_step": 250.0, "walls_s": [2.5, 2.6]},
                            "estimate": {"rtf": 2.0, "us_per_step": 500.0,
                                         "walls_s": [5.0, 5.1]},
                            "estimate_over_truth": 2.0}}
    bench_report.print_offline_sensors(figures, 10.0)
    printed = capsys.readouterr().out
    assert "scripts/run_sil.sh --mode offline" in printed and "best of 10:" in printed
    assert ("sensors  on:    20.0 ms flight +   230.0 ms outputs = real-time factor   40.0x "
            "(the flight alone 500x)") in printed
    assert "real-time factor  100.0x" in printed and "on / off = 2.50x the wall time" in printed
    assert "best of 2:" in printed
    assert ("truth: real-time factor 4.00x (250 us per control step); estimate: 2.00x (500 us); "
            "estimate / truth = 2.00x the wall time") in printed


def test_the_performance_table_has_the_sensors_rows_when_measured():
    from heli_control.tools.docs_tables import performance_block
    on, off = _graph_run(1200.0, 450.0), _graph_run(1000.0, 400.0)
    est = {"truth": {"rtf": 4.0}, "estimate": {"rtf": 2.0}, "estimate_over_truth": 2.0}
    fig = {"machine": {"cpus": 2, "processor": "x86_64", "python": "3.11",
                       "load_average": [1.0, 1.0, 1.0]},
           "lockstep_sensors": bench_rounds.sensor_summary(on, off, {"step_us": 500.0}),
           "offline_sensors": {"engine": "compiled", "estimate": est, "outputs": {
               "on": {"rtf": 40.0, "flight_rtf": 500.0}, "off": {"rtf": 100.0}}}}
    text = performance_block(fig)
    assert ("| lockstep graph, every sensor off | 1000 µs per step, 2.00x the floor; sensors "
            "on / off 1.20x, the plant's CPU per step 450 µs on, 400 µs off |") in text
    assert "real-time factor 40.0x sensors on, 100x off (the flight alone 500x)" in text
    assert "real-time factor 2.00x, 4.00x on the truth (2.00x the wall time)" in text
    # a bench run without the comparison: no such rows
    assert "sensor" not in performance_block({"machine": fig["machine"]})
