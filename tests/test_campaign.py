"""Monte Carlo campaign: the draws, the table against single runs, the outputs, the Dask path."""

import csv
import json

import numpy as np
import pytest

from heli_control.campaigns.runner import run_campaign
from heli_control.sim.campaign import MASS_RANGE, WIND_RANGE, draws, run_chunk
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.run_files import run_metrics
from heli_control.tools.campaign import main
from heli_msgs_py.params.param_file import ParameterError


def test_draws_ranges_and_switches():
    rows = draws(200, ["seed", "wind", "mass"], campaign_seed=3)
    assert [r["seed"] for r in rows] == list(range(200))
    w = np.array([r["wind_scale"] for r in rows])
    m = np.array([r["mass_factor"] for r in rows])
    assert WIND_RANGE[0] <= w.min() < w.max() <= WIND_RANGE[1] and w.std() > 0.3
    assert MASS_RANGE[0] <= m.min() < m.max() <= MASS_RANGE[1]
    fixed = draws(5, ["wind"])
    assert all(r["seed"] == 0 and r["mass_factor"] == 1.0 for r in fixed)
    with pytest.raises(ParameterError, match="unknown"):
        draws(3, ["gusts"])
    with pytest.raises(ParameterError, match="runs"):
        draws(0, ["seed"])


#: Table rows of three drawn runs (seed, wind, mass), 2 s at 200 Hz, metrics from 1 s (a
#: window that is not empty; 200 Hz keeps the Python reference runs short).
TABLE_BASE = RunConfig.from_files(duration_s=2.0, control_rate_hz=200.0, wire_roundtrip=False,
                                  metrics_from_s=1.0)
TABLE_ROWS = draws(3, ["seed", "wind", "mass"], campaign_seed=1)


@pytest.fixture(scope="module")
def single_runs() -> dict:
    """The metrics of each table row flown alone by the Python loop, per controller."""
    nom = TABLE_BASE.plant_params
    return {controller: [run_metrics(simulate(TABLE_BASE.with_(
        controller=controller, seed=r["seed"], wind_scale=r["wind_scale"],
        plant_params=nom.with_mass_factor(r["mass_factor"]), model_params=nom),
        engine="python")) for r in TABLE_ROWS] for controller in ("dobc", "bsmc")}


# the vectorised chunk / the compiled loop, one run at a time
@pytest.mark.parametrize("engine", ["batch", "compiled"])
def test_table_rows_equal_single_runs(engine, single_runs):
    for controller, singles in single_runs.items():
        table = run_chunk(TABLE_BASE, controller, TABLE_ROWS, engine)
        for t, m in zip(table, singles, strict=True):
            assert t["end_reason"] == m["end_reason"]
            assert t["rms_pos_error_m"] == pytest.approx(m["rms_pos_error_m"], rel=1e-9)
            assert t["tv_lon"] == pytest.approx(m["control_total_variation"]["lon"], rel=1e-9)
            assert t["hf_share_lon"] == pytest.approx(m["control_hf_power_share"]["lon"],
                                                      rel=1e-9)
            assert t["std_about_mean_lat"] == pytest.approx(
                m["control_std_about_moving_mean_rad"]["lat"], rel=1e-9)


def test_a_fault_flies_every_draw_and_its_rows_say_so():
    """A chunk flown with the catalogue's gust_step (from 8 s) equals the Python loop's faulted
    runs, and differs from the fault-free chunk; a campaign with --fault none --fault
    gust_1_cos flies every draw twice and its summary keeps them apart."""
    from heli_control.sim.fault_catalogue import fault_config
    base = TABLE_BASE.with_(duration_s=9.0)
    gusty = run_chunk(base, "dobc", TABLE_ROWS, "compiled", "gust_step")
    calm = run_chunk(base, "dobc", TABLE_ROWS, "compiled")
    nom = base.plant_params
    for t, c, r in zip(gusty, calm, TABLE_ROWS, strict=True):
        faulted = run_metrics(simulate(base.with_(
            seed=r["seed"], wind_scale=r["wind_scale"], faults=fault_config("gust_step"),
            plant_params=nom.with_mass_factor(r["mass_factor"]), model_params=nom),
            engine="python"))
        assert (t["fault"], c["fault"]) == ("gust_step", "none")
        assert t["rms_pos_error_m"] == pytest.approx(faulted["rms_pos_error_m"], rel=1e-9)
        # the gust's second (8-9 s) doubles the largest error of the run (1.9-2.5x here)
        assert t["max_pos_error_m"] > 1.5 * c["max_pos_error_m"]
    result = run_campaign(2, ["dobc"], ["seed"], workers=1, progress=False,
                          faults=("none", "gust_1_cos"), base=TABLE_BASE)
    assert set(result.summary) == {"dobc", "dobc+gust_1_cos"} and result.runs == 4
    with pytest.raises(ParameterError, match="--fault: unknown fault 'hail'"):
        run_campaign(1, ["dobc"], ["seed"], faults=("hail",))


def test_a_measurement_fault_starts_each_runs_reference_where_the_python_loop_does():
    """With a biased odometry the corrected reference starts at the measured state: a chunk's
    rows equal the Python loop's runs (which the batch and the compiled loop match)."""
    from heli_control.sim.fault_catalogue import fault_config
    base = TABLE_BASE.with_(duration_s=6.0)
    rows = run_chunk(base, "dobc", TABLE_ROWS[:2], "compiled", "odometry_bias")
    nom = base.plant_params
    for t, r in zip(rows, TABLE_ROWS[:2], strict=True):
        single = run_metrics(simulate(base.with_(
            seed=r["seed"], wind_scale=r["wind_scale"], faults=fault_config("odometry_bias"),
            plant_params=nom.with_mass_factor(r["mass_factor"]), model_params=nom,
            wire_roundtrip=False), engine="python"))
        assert t["rms_pos_error_m"] == pytest.approx(single["rms_pos_error_m"], rel=1e-12)
        assert t["max_pos_error_m"] == single["max_pos_error_m"]


def test_cli_writes_table_summary_and_plot(tmp_path, capsys, monkeypatch):
    from heli_control.sim import campaign
    monkeypatch.setattr(campaign, "COMPILED_CHUNK_RUNS", 2)     # several chunks per controller
    assert main(["--runs", "5", "--duration", "6", "--workers", "2", "--out", str(tmp_path),
                 "--no-progress"]) == 0
    with open(tmp_path / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    # streamed as the chunks finished, written in run order
    assert [(r["controller"], int(r["run"])) for r in rows] == [
        (c, i) for c in ("dobc", "bsmc") for i in range(5)]
    assert all(float(r["rms_pos_error_m"]) > 0 for r in rows)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["summary"]["dobc"]["runs"] == 5 and s["runs_per_s"] > 0
    # the summary is the table's: recomputed here from results.csv
    dobc = np.array([float(r["rms_pos_error_m"]) for r in rows if r["controller"] == "dobc"])
    assert s["summary"]["dobc"]["rms_pos_error_m"]["p50"] == float(np.percentile(dobc, 50))
    assert s["summary"]["dobc"]["completed"] == sum(
        r["end_reason"] == "completed" for r in rows if r["controller"] == "dobc")
    # MiB (not KiB): a Python process with numpy is > 20 MiB, a campaign this small < 2 GiB
    assert 20 < s["peak_rss_mib"]["main"] < 2048
    assert 20 < s["peak_rss_mib"]["worker"] < 2048
    assert (tmp_path / "errors.png").stat().st_size > 10_000
    out = capsys.readouterr().out
    assert "10 runs in " in out and "peak RSS" in out


def test_rows_pass_on_in_job_order_whatever_the_completion_order():
    from heli_control.campaigns.executors import InJobOrder
    got = []
    ordered = InJobOrder(got.append)
    ordered.put(2, ["c1", "c2"])
    ordered.put(1, ["b"])
    assert got == [] and len(ordered.waiting) == 2      # job 0 not in yet: nothing passes
    ordered.put(0, ["a"])
    assert got == ["a", "b", "c1", "c2"] and not ordered.waiting
    ordered.put(3, ["d"])
    assert got[-1] == "d"


def test_cli_rejects_bad_input(tmp_path, capsys):
    assert main(["--runs", "2", "--controller", "pid", "--out", str(tmp_path)]) == 2
    assert "unknown 'pid'" in capsys.readouterr().err


def test_dask_local_cluster_gives_the_same_table():
    """--scheduler local: the chunks go through a Dask LocalCluster of two worker processes; rows
    and summary equal those of the same campaign run in this process."""
    kw = dict(runs=3, controllers=["dobc", "bsmc"], vary=["seed", "wind", "mass"],
              duration_s=2.0, progress=False, campaign_seed=4)
    via_dask = run_campaign(scheduler="local", workers=2, **kw)
    local = run_campaign(workers=1, **kw)       # in this process
    assert len(via_dask.rows) == 6 and via_dask.rows == local.rows
    assert via_dask.summary == local.summary
    # the Dask workers report their memory with their rows: MiB of a Python process with numpy
    assert 20 < via_dask.peak_rss_mib["worker"] < 2048


def test_a_scheduler_without_workers_is_reported_and_given_up(tmp_path, capsys):
    import time

    import distributed
    with distributed.LocalCluster(n_workers=0, host="127.0.0.1", dashboard_address=None,
                                  processes=True) as cluster:
        address = cluster.scheduler_address
        t0 = time.monotonic()
        code = main(["--runs", "2", "--duration", "1", "--scheduler", address,
                     "--worker-timeout", "2", "--out", str(tmp_path), "--no-progress"])
        waited = time.monotonic() - t0
    err = capsys.readouterr().err
    assert code == 1, err
    assert f"waiting up to 2 s for workers at {address}" in err
    assert f"error: --scheduler {address}: no worker joined {address} within 2 s" in err
    assert 2.0 <= waited < 12.0, waited   # gave up after the timeout, not hung
    assert not (tmp_path / "results.csv").exists()


def test_an_unreachable_scheduler_is_one_error_line(tmp_path, capsys):
    from ros_env import free_port
    address = f"tcp://127.0.0.1:{free_port()}"
    code = main(["--runs", "2", "--duration", "1", "--scheduler", address,
                 "--worker-timeout", "1", "--out", str(tmp_path), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert err.startswith(f"error: --scheduler {address}: cannot connect within 1 s"), err
    assert len(err.strip().splitlines()) == 1, err


def test_api_campaign_equals_the_command_line(tmp_path):
    from heli_control.api import campaign
    assert main(["--runs", "3", "--duration", "6", "--vary", "seed,wind", "--workers", "1",
                 "--out", str(tmp_path / "cli"), "--no-progress"]) == 0
    with open(tmp_path / "cli" / "results.csv") as fh:
        cli = list(csv.DictReader(fh))
    api = campaign(runs=3, duration_s=6.0, vary=("seed", "wind"), workers=1, progress=False).rows
    assert len(api) == len(cli) == 6
    for a, c in zip(api, cli):
        assert ((a["controller"], str(a["seed"]), a["end_reason"])
                == (c["controller"], c["seed"], c["end_reason"]))
        assert float(c["rms_pos_error_m"]) == pytest.approx(a["rms_pos_error_m"], rel=1e-9)
        assert float(c["wind_scale"]) == pytest.approx(a["wind_scale"], rel=1e-12)
