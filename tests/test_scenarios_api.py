"""More scenarios (step, circle, figure-eight, waypoints) and the Python API."""

import math
from pathlib import Path
import re

import numpy as np
import pytest

from heli_control.api import run
from heli_control.control import trajectories as T
from heli_msgs_py.params.param_file import ParameterError

REPO = Path(__file__).resolve().parents[1]
MISSION = REPO / "ros2_ws/src/heli_control/config/mission_square.yaml"


def _check_c4(traj, times, h=1e-5):
    """Analytic derivatives k+1 equal the central difference of derivative k, at every given
    time."""
    for t in times:
        d_lo, d_hi = traj.derivatives(t - h), traj.derivatives(t + h)
        fd = (d_hi[:-1] - d_lo[:-1]) / (2 * h)
        mid = traj.derivatives(t)[1:]
        # (at a blend edge the 5th derivative jumps: the difference of the 4th is O(h) there)
        assert np.allclose(fd, mid, rtol=1e-4, atol=1e-3 * max(1.0, np.abs(mid).max())), t
        # and no jump across t
        assert np.allclose(d_lo, d_hi, atol=1e-3 * max(1.0, np.abs(d_hi).max())), t


def test_circle_is_a_circle():
    c = T.circle(center=(1.0, 2.0, -3.0), radius_m=4.0, period_s=10.0)
    for t in np.linspace(0, 10, 23):
        d = c.derivatives(t)
        assert math.hypot(d[0, 0] - 1.0, d[0, 1] - 2.0) == pytest.approx(4.0)
        assert math.hypot(d[1, 0], d[1, 1]) == pytest.approx(4.0 * 2 * math.pi / 10.0)  # v = R ω
        assert d[0, 2] == -3.0


def test_figure_eight_crosses_its_centre_twice_per_period():
    f = T.figure_eight(size_m=6.0, period_s=20.0)
    for t in (0.0, 10.0, 20.0):
        assert np.allclose(f.derivatives(t)[0, :2], [0.0, 0.0], atol=1e-12)
    assert f.derivatives(5.0)[0, 0] == pytest.approx(6.0)


def test_waypoints_arrive_on_time_and_are_c4():
    pts = [(2.0, 0, 0, 0, 0), (6.0, 4, -2, -1, 0.5), (9.0, 4, 3, -1, 0.0)]
    w = T.waypoints(pts)
    for t, *p in pts:
        d = w.derivatives(t)
        assert np.allclose(d[0], p) and np.allclose(d[1:], 0.0, atol=1e-12)  # there, at rest
    _check_c4(w, [2.0, 3.3, 4.0, 6.0, 7.5, 9.0])
    with pytest.raises(ValueError, match="increasing"):
        T.waypoints([(2.0, 0, 0, 0, 0), (1.0, 1, 1, 1, 0)])


def test_start_blend_of_new_scenarios_starts_at_rest_at_the_vehicle():
    start = np.array([8.0, 2.0, 1.0, 0.2])
    for traj in (T.circle(start=start), T.figure_eight(start=start), T.step(start=start)):
        d = traj.derivatives(0.0)
        assert np.allclose(d[0], start) and np.allclose(d[1:], 0.0)
        _check_c4(traj, [0.5, 2.0, 3.9])


@pytest.mark.parametrize("scenario", ["step", "circle", "figure8", "waypoints"])
def test_each_scenario_flies_with_the_dobc(scenario):
    extra = {"waypoints_file": str(MISSION)} if scenario == "waypoints" else {}
    r = run(scenario=scenario, seed=0, duration_s=7.0, **extra)
    assert r.metrics["end_reason"] == "completed"
    assert r.metrics["rms_pos_error_m"] < 0.01


def test_waypoints_file_errors_name_the_problem(tmp_path):
    bad = tmp_path / "m.yaml"
    bad.write_text("waypoints: [[1.0, 0, 0, 0]]\n")
    with pytest.raises(ParameterError, match="waypoints\\[0\\]"):
        run(scenario="waypoints", waypoints_file=str(bad), duration_s=1.0)
    with pytest.raises(ParameterError, match="required"):
        run(scenario="waypoints", duration_s=1.0)


def test_api_equals_the_command_line(tmp_path):
    import json

    from heli_control.tools.offline_sim import main
    assert main(["--seed", "2", "--duration", "3", "--out", str(tmp_path / "cli"), "--quiet"]) == 0
    cli = json.loads((tmp_path / "cli" / "metrics.json").read_text())
    api = run(seed=2, duration_s=3.0)
    ts = np.load(tmp_path / "cli" / "timeseries.npz")
    assert np.array_equal(ts["x"], api.result.x)
    for k in ("end_reason", "max_abs_roll_rad", "control_total_variation", "final_pos_error_m"):
        assert cli[k] == api.metrics[k]


def test_readme_python_example_runs_as_written(tmp_path, monkeypatch):
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    example = next(b for b in blocks if "heli_control.api" in b)
    monkeypatch.chdir(tmp_path)
    exec(compile(example, "README example", "exec"), {})
    assert (tmp_path / "runs" / "api-circle" / "metrics.json").exists()
