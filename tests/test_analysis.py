"""The bag analysis (heli_control.recording.analysis, figures) on bags written from offline runs.

Two offline closed-loop runs (DOBC and BSMC, the paper's comparison) are
written as bags the way the node graph would publish them (the stack's codecs,
serialized CDR, the run's parameters on run/params); the analysis must
recompute the offline run's metrics from the bags alone and draw Figures 3-6
with one curve per bag, labelled axes with units and legends.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from heli_control.recording import analysis, bag_qos, bag_writer
from heli_control.sim.config import RunConfig, default_parameter_files
from heli_control.sim.engines import simulate
from heli_control.sim.run_files import run_metrics
from heli_msgs_py.params.param_file import merge_parameter_files
from heli_msgs_py.wire import codecs, topics

RATE_HZ = 200.0
DURATION_S = 6.0
T0 = 1_700_000_000_000_000_000


def _params(controller: str) -> dict:
    p = merge_parameter_files(default_parameter_files())
    p.update({"controller_type": controller, "timing.duration_s": DURATION_S,
              "timing.control_rate_hz": RATE_HZ})
    return p


def _plant_fault_report(result) -> dict:
    """What the plant node adds to its final status (heli_sim.nodes.plant._fault_report)."""
    f = result.fault_counts
    return {"faults": f["active"], "odometry_dropped": f["odometry_dropped"],
            "commands_dropped": f["commands_dropped"], "commands_clamped": f["commands_clamped"],
            "rejected_commands": f["rejected_commands"]}


def write_bag(result, params: dict, bag: Path) -> None:
    """The messages the node graph publishes for ``result``, into a bag (log time = 1 ms after the
    stamp)."""
    q = [bag_qos.qos_to_dict(topics.LOCKSTEP_QOS)]
    w = bag_writer.BagWriter(bag)
    types = {"/odometry": "nav_msgs/msg/Odometry",
             "/disturbance/true": "geometry_msgs/msg/AccelStamped",
             "/disturbance/estimate": "geometry_msgs/msg/AccelStamped",
             "/reference": "trajectory_msgs/msg/MultiDOFJointTrajectory",
             "/command/actuators": "sensor_msgs/msg/JointState",
             "/clock": "rosgraph_msgs/msg/Clock", "/run/params": "std_msgs/msg/String",
             "/plant/status": "std_msgs/msg/String"}
    for t, ty in types.items():
        w.add_topic(t, ty, q)
    run_params = {"parameters": params, "namespace": "/"}
    w.write("/run/params", serialize_message(String(data=json.dumps(run_params))), T0)
    period = result.config.control_period_ns
    for k in range(len(result.t)):
        s = k * period
        log = T0 + s + 1_000_000
        w.write("/clock", serialize_message(codecs.encode_clock(s)), log)
        w.write("/odometry", serialize_message(codecs.encode_odometry(result.x[k], s)),
                log + 10_000)
        w.write("/disturbance/true",
                serialize_message(codecs.encode_disturbance(result.d_true[k], s)), log + 20_000)
        w.write("/reference",
                serialize_message(codecs.encode_reference([(s, result.ref[k])], s)), log + 30_000)
        w.write("/disturbance/estimate",
                serialize_message(codecs.encode_disturbance(result.d_hat[k], s)), log + 40_000)
        w.write("/command/actuators", serialize_message(codecs.encode_command(result.u[k], s)),
                log + 50_000)
    status = {"state": "done", "reason": "completed", **_plant_fault_report(result)}
    w.write("/plant/status", serialize_message(String(data=json.dumps(status))),
            T0 + len(result.t) * period + 2_000_000)
    w.close()


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("analysis")
    out = {}
    for c in ("dobc", "bsmc"):
        params = _params(c)
        res = simulate(RunConfig.from_parameters(params))
        write_bag(res, params, d / c / "bag")
        out[c] = (res, d / c / "bag")
    return out


@pytest.fixture(scope="module")
def analysed(bags, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return analysis.analyze([bags["dobc"][1], bags["bsmc"][1]], out), out


@pytest.mark.parametrize("controller", ["dobc", "bsmc"])
def test_metrics_from_bag_equal_the_offline_run(bags, controller):
    res, bag = bags[controller]
    want = run_metrics(res, "lockstep")
    got = analysis.load_bag(bag).metrics
    assert want["rms_pos_error_m"] is not None
    assert got["rms_pos_error_m"] == pytest.approx(want["rms_pos_error_m"], abs=1e-9)
    assert got["samples_recorded"] == len(res.t) == int(DURATION_S * RATE_HZ) + 1
    for k, v in want.items():
        if k in ("wall_time_s", "real_time_factor", "saturation_counts"):  # not on the wire
            continue
        if k == "engine":   # what ran the loop: the node graph, against the offline loop
            assert got[k] == "graph" and v in ("compiled", "python")
            continue
        if isinstance(v, dict) and v:
            for kk, vv in v.items():
                assert got[k][kk] == pytest.approx(vv, abs=1e-9), (k, kk)
        elif isinstance(v, float):
            assert got[k] == pytest.approx(v, abs=1e-9), k
        else:
            assert got[k] == v, k


def test_figures_one_curve_per_bag_with_units_and_legends(analysed):
    from heli_control.recording import figures  # (matplotlib: not at collection)
    res, out = analysed
    assert [f.name for f in res.figures] == ["fig3_position.png", "fig4_euler.png",
                                             "fig5_inputs.png", "fig6_disturbance.png"]
    for f in res.figures:
        assert f.is_file() and f.stat().st_size > 20_000
        drawn = figures.DRAWN[f.name]
        for ax in drawn["axes"]:
            assert "[" in ax["ylabel"] and ax["ylabel"].endswith("]"), (f.name, ax)
            joined = " ".join(ax["legend"])
            # (the offline BSMC has no observer: Figure 6 draws the DOBC's estimate only)
            assert "dobc" in joined and ("bsmc" in joined) != (f.name == "fig6_disturbance.png"), (
                f.name, ax["legend"])
        assert drawn["axes"][-1]["xlabel"] == ("frequency f [Hz]" if f.name == "fig5_inputs.png"
                                               else "time t [s]")
    fig3 = figures.DRAWN["fig3_position.png"]["axes"]
    assert [a["ylabel"] for a in fig3] == ["x (north) [m]", "y (east) [m]", "z (down) [m]"]
    assert all("reference" in a["legend"] and "eq. (95)" in a["legend"] for a in fig3)
    fig5 = figures.DRAWN["fig5_inputs.png"]["axes"]
    assert [a["ylabel"] for a in fig5[1::2]] == [
        "|δ_col(f)| [rad]", "|δ_lon(f)| [rad]", "|δ_lat(f)| [rad]", "|δ_ped(f)| [rad]"]
    assert all("20 Hz (chattering above)" in a["legend"] for a in fig5[1::2])
    fig6 = figures.DRAWN["fig6_disturbance.png"]["axes"]
    # each component: the DOBC's estimate over the truth, then the estimate's error
    signal = [a for i, a in enumerate(fig6) if (i // 2) % 2 == 0]
    error = [a for i, a in enumerate(fig6) if (i // 2) % 2 == 1]
    assert all(a["legend"] == ["estimated (dobc)", "true (dobc)"] for a in signal)
    assert all(a["legend"] == ["estimated - true (dobc)"] for a in error)


def test_report_has_metrics_table_figures_and_timing(analysed, bags):
    res, out = analysed
    text = res.report.read_text()
    assert "| metric | dobc | bsmc |" in text
    for f in res.figures:
        assert f"]({f.name})" in text
    rms = {r.label: r.metrics["rms_pos_error_m"] for r in res.runs}
    assert f"| position RMS error (m) | {rms['dobc']:.4g} | {rms['bsmc']:.4g} |" in text
    timing = json.loads((out / "timing_dobc.json").read_text())
    odom = timing["per_topic"]["/odometry"]
    assert odom["messages"] == len(bags["dobc"][0].t) and odom["stamps_missing"] == 0
    assert (odom["rate_hz"] == pytest.approx(RATE_HZ)
            and odom["sim_rate_hz"] == pytest.approx(RATE_HZ))
    assert odom["transport_latency_ms"]["max"] == 0.0
    assert odom["stamp_lag_ms"]["max"] == pytest.approx(0.0, abs=1e-6)
    hop = timing["odometry_to"]["odometry -> command/actuators"]
    assert hop["median"] == pytest.approx(0.04) and hop["max"] == pytest.approx(0.04)


def test_analyze_sh_cli(bags, tmp_path, capsys):
    from heli_control.tools.heli_analyze import main
    repo = Path(__file__).resolve().parents[1]
    out = subprocess.run(["bash", str(repo / "scripts" / "analyze.sh"), str(bags["dobc"][1]),
                          "--out", str(tmp_path / "a"), "--labels", "DOBC"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "report:" in out.stderr and (tmp_path / "a" / "report.md").is_file()
    assert (tmp_path / "a" / "metrics_DOBC.json").is_file()
    # (python -m heli_control.tools.heli_analyze exits with what main returns)
    assert main([str(tmp_path / "nope"), "--out", str(tmp_path / "b")]) == 1
    assert "no bag at" in capsys.readouterr().err


def test_params_fall_back_to_run_params_yaml(bags, tmp_path):
    """A bag without run/params (e.g. recorded by ros2 bag) uses run_params.yaml beside it."""
    import shutil

    import yaml
    res, bag = bags["dobc"]
    src = tmp_path / "run"
    shutil.copytree(bag, src / "bag")
    with open(src / "bag" / "bag_0.mcap", "rb") as f:
        from mcap.reader import make_reader
        msgs = [(ch.topic, sc.name, m)
                for sc, ch, m in make_reader(f).iter_messages(log_time_order=False)]
    shutil.rmtree(src / "bag")
    w = bag_writer.BagWriter(src / "bag")
    q = [bag_qos.qos_to_dict(topics.LOCKSTEP_QOS)]
    for topic, ty, m in msgs:
        if topic == "/run/params":
            continue
        w.add_topic(topic, ty, q)
        w.write(topic, m.data, m.log_time, m.publish_time)
    w.close()
    (src / "run_params.yaml").write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "controller_type": "dobc",
        "timing": {"duration_s": DURATION_S, "control_rate_hz": RATE_HZ}}}}))
    got = analysis.load_bag(src / "bag").metrics
    assert got["rms_pos_error_m"] == pytest.approx(run_metrics(res)["rms_pos_error_m"], abs=1e-9)
    assert np.isfinite(got["rms_pos_error_m"])
