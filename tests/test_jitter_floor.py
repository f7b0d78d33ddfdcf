"""The realtime loops' timing floor (heli_control.tools.jitter_floor) and the bench's jitter
target, without ROS."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from heli_control.tools import bench_targets, jitter_floor
from heli_control.tools.jitter_floor import measure


def test_the_floor_is_the_idle_loop_at_its_rate():
    st = measure(200.0, 0.5)
    assert st["ticks"] == 100 and st["nominal_rate_hz"] == 200.0
    # The figures themselves depend on the machine's load (the bench reports them; not
    # asserted here): only that they are the statistics of that many periods.
    assert st["achieved_rate_hz"] > 0
    assert 0 <= st["jitter_p50_s"] <= st["jitter_p99_s"] <= st["jitter_max_s"]
    assert st["jitter_p99_frac"] == pytest.approx(st["jitter_p99_s"] * 200.0, rel=1e-12)


class _LateToReturn(jitter_floor.PeriodicLoop):
    """A loop whose starter is descheduled for 20 periods after starting it (a busy machine)."""

    def start(self, t0=None):
        out = super().start(t0)
        time.sleep(20 * self.period_s)
        return out


class _FailingAtTick3(jitter_floor.PeriodicLoop):
    """A loop whose third tick raises."""

    def __init__(self, period_s, callback, name):
        def failing(now):
            if self.stats.ticks == 3:
                raise OSError("tick 3 failed")
            return callback(now)
        super().__init__(period_s, failing, name)


def test_the_floor_survives_a_late_starter_and_reports_a_failing_loop(monkeypatch):
    # The loop's first ticks come before measure() has its loop back from start(): they must
    # find it all the same (they once met an unassigned name, and the loop died after one tick).
    monkeypatch.setattr(jitter_floor, "PeriodicLoop", _LateToReturn)
    assert measure(1000.0, 0.1)["ticks"] == 100
    # A loop that dies is reported with its error at once, not after the time limit.
    monkeypatch.setattr(jitter_floor, "PeriodicLoop", _FailingAtTick3)
    t0 = time.monotonic()
    with pytest.raises(RuntimeError, match=r"made 3 of 100 ticks \(OSError\('tick 3 failed'\)\)"):
        measure(1000.0, 0.1)
    assert time.monotonic() - t0 < 1.0


def test_the_command_prints_one_json_line_or_one_error():
    ok = subprocess.run([sys.executable, "-m", "heli_control.tools.jitter_floor", "--rate-hz",
                         "1000", "--duration", "0.2"], capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert json.loads(ok.stdout)["ticks"] == 200
    bad = subprocess.run([sys.executable, "-m", "heli_control.tools.jitter_floor", "--rate-hz",
                          "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--rate-hz and --duration must be > 0" in bad.stderr


def _loop(rate_hz: float, p99_frac: float, achieved_frac: float = 1.0) -> dict:
    return {"nominal_rate_hz": rate_hz, "achieved_rate_hz": rate_hz * achieved_frac,
            "jitter_p99_frac": p99_frac, "jitter_p99_s": p99_frac / rate_hz}


@pytest.mark.parametrize("loop, floor, met", [
    (_loop(1000, 0.05), None, True),                       # under 10 %: met, floor or not
    (_loop(1000, 0.05, achieved_frac=0.9), None, False),   # the rate not held
    (_loop(1000, 0.15), None, False),                      # over 10 %, no floor to excuse it
    (_loop(1000, 0.15), _loop(1000, 0.05), False),         # the floor is under 10 %: no excuse
    (_loop(1000, 0.15), _loop(1000, 0.12), True),          # 1.25x a floor above 10 %
    (_loop(1000, 0.20), _loop(1000, 0.12), False),         # 1.67x: too far above the floor
])
def test_the_jitter_target(loop, floor, met):
    assert bench_targets.jitter_target_met(loop, floor) is met
