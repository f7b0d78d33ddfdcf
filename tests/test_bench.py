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

from heli_control.tools import bench

#: The bench runs the node graph (lockstep, realtime, the bare chain) over DDS.
pytestmark = pytest.mark.ros

HEADLINE_KEYS = ("lockstep_rtf", "lockstep_step_us", "floor_step_us", "lockstep_over_floor",
                 "offline_rtf_1khz", "campaign_runs_per_s", "realtime_jitter_p99_frac", "machine")


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def test_cpu_seconds_agrees_with_process_time():
    # /proc/<pid>/stat, read as the bench reads the nodes', against Python's own count
    # (10 ms ticks).
    before, t0 = bench.cpu_seconds(os.getpid()), time.process_time()
    end = time.perf_counter() + 0.3
    while time.perf_counter() < end:
        pass
    used = time.process_time() - t0
    assert abs((bench.cpu_seconds(os.getpid()) - before) - used) < 0.05
    assert bench.cpu_seconds(2 ** 22 + 12345) is None   # no such process: None, not an error


def test_floor_chain_round_trips(tmp_path):
    t0 = time.perf_counter()
    f = bench.floor_figures(steps=300, warmup=50, workdir=tmp_path, timeout_s=30.0)
    elapsed = time.perf_counter() - t0
    assert f["steps"] == 300
    assert _number(f["step_us"]) and f["step_us"] > 0
    # the timed window lies inside the call, as this test's clock measures it
    assert 0 < f["wall_s"] < elapsed
    # each of the three processes of the chain worked during the timed window
    assert set(f["cpu_us_per_step"]) == {"plant", "observer", "controller"}
    assert all(_number(v) and v > 0 for v in f["cpu_us_per_step"].values()), f


def test_bench_json_has_every_headline_key(tmp_path, capsys):
    out = tmp_path / "bench.json"
    t0 = time.perf_counter()
    code = bench.main(["--lockstep-duration", "0.5", "--floor-steps", "300",
                       "--floor-warmup", "50", "--realtime-duration", "3", "--duration", "0.5",
                       "--repeats", "1", "--campaign-sizes", "1,2", "--campaign-duration", "0.2",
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
