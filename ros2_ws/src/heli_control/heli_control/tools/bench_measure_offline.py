"""The offline figures: the simulator's speed per engine and rate, and campaigns' throughput.

Campaigns are run as ``scripts/campaign.sh`` runs them: rows streamed to a results.csv, all cores.
"""

from __future__ import annotations

from pathlib import Path
import time

from heli_control.sim.config import RunConfig, default_parameter_files
from heli_control.sim.engines import simulate
from heli_control.sim.process_memory import retain_freed_memory
from heli_control.sim.run_files import write_outputs
from heli_control.sim.run_options import DEFAULT_ENGINE

#: A compiled run of the slalom takes a tenth of a second: best of at least this many, so that
#: an undisturbed one is among them on a shared machine.
COMPILED_REPEATS = 10
#: The fault of the bench's faulted campaign (the catalogue's).
FAULT_CAMPAIGN_FAULT = "gust_1_cos"


def offline_repeats(engine: str, repeats: int) -> int:
    """How many runs ``offline_figures`` takes the best of, per engine."""
    return max(repeats, COMPILED_REPEATS) if engine == "compiled" else repeats


def offline_figures(duration_s: float, repeats: int) -> dict:
    """Wall time of ``simulate`` (the default configuration, wire round trip included) per engine
    and rate, best of ``offline_repeats``; every run's wall time is kept; the compiled engine's
    first call in this process (module load or compile) apart. The process keeps freed memory
    from here on, as a campaign's workers do (process_memory)."""
    retain_freed_memory()
    out: dict = {}
    cfg0 = RunConfig.from_files(seed=0, duration_s=duration_s)
    t0 = time.perf_counter()
    simulate(cfg0, engine="compiled")  # traces, loads (or compiles) the module, and runs once
    out["compiled_first_call_s"] = time.perf_counter() - t0
    for engine in ("compiled", "python"):
        for rate in (1000.0, 200.0):
            walls = []
            for _ in range(offline_repeats(engine, repeats)):
                cfg = cfg0.with_(control_rate_hz=rate)
                t0 = time.perf_counter()
                res = simulate(cfg, engine=engine)
                walls.append(time.perf_counter() - t0)
            wall = min(walls)
            sim = float(res.t[-1])
            out.setdefault(engine, {})[f"{rate:g}"] = {
                "sim_s": sim, "wall_s": wall, "wall_per_sim_s": wall / sim, "rtf": sim / wall,
                "steps": len(res.t), "us_per_step": 1e6 * wall / len(res.t), "walls_s": walls}
    return out


def _flight_and_outputs(cfg: RunConfig, engine: str, out: Path) -> tuple[float, float, float]:
    """One offline run as ``scripts/run_sil.sh --mode offline`` makes it: (simulated s, wall of
    ``simulate``, wall of ``write_outputs`` into ``out``)."""
    t0 = time.perf_counter()
    res = simulate(cfg, engine=engine)
    t1 = time.perf_counter()
    write_outputs(res, out)
    return float(res.t[-1]), t1 - t0, time.perf_counter() - t1


def _best(runs: list[tuple[float, float, float]]) -> dict:
    """The run with the least total wall (flight + outputs) of ``runs`` (each as
    :func:`_flight_and_outputs` gives it), every run's walls kept."""
    sim, flight, outputs = min(runs, key=lambda r: r[1] + r[2])
    wall = flight + outputs
    return {"sim_s": sim, "flight_s": flight, "outputs_s": outputs, "wall_s": wall,
            "rtf": sim / wall, "flight_rtf": sim / flight,
            "walls_s": [r[1] + r[2] for r in runs]}


def sensor_offline_figures(duration_s: float, repeats: int, sensors_off: Path) -> dict:
    """What the sensors cost an offline run (DOBC slalom at the default rate, seed 0).

    ``outputs``: ``scripts/run_sil.sh --mode offline`` on its default engine, the flight and
    ``write_outputs`` (metrics.json, and timeseries.npz with the ``sensor_*`` columns sampled
    from the recorded truth), with the sensors on (the stack's files) and off (``sensors_off``
    after them, as ``--params-file`` takes it), interleaved, best of ``offline_repeats``.
    ``estimate``: the Python loop flying on the truth and on the EKF's estimate
    (``state_source`` estimate), the flight only, interleaved, best of ``repeats``. The process
    keeps freed memory (process_memory), as :func:`offline_figures`' does."""
    import tempfile
    retain_freed_memory()
    on = RunConfig.from_files(seed=0, duration_s=duration_s)
    off = RunConfig.from_files([*default_parameter_files(), sensors_off], seed=0,
                               duration_s=duration_s)
    runs: dict[str, list] = {"on": [], "off": []}
    with tempfile.TemporaryDirectory(prefix="heli_bench_offline_") as tmp:
        first = simulate(on, engine=DEFAULT_ENGINE)        # loads (or compiles) the module
        write_outputs(first, Path(tmp) / "first")
        for _ in range(offline_repeats(first.engine, repeats)):
            for which, cfg in (("on", on), ("off", off)):
                runs[which].append(_flight_and_outputs(cfg, DEFAULT_ENGINE, Path(tmp) / which))
    outputs = {which: _best(r) for which, r in runs.items()}
    walls: dict[str, list[float]] = {"truth": [], "estimate": []}
    ends: dict[str, tuple[float, int]] = {}      # simulated s, samples
    for source in walls:     # untimed: a first call's imports and cold code stay out
        simulate(on.with_(state_source=source, duration_s=min(duration_s, 0.5)),
                 engine="python")
    for _ in range(repeats):
        for source in walls:
            t0 = time.perf_counter()
            res = simulate(on.with_(state_source=source), engine="python")
            walls[source].append(time.perf_counter() - t0)
            ends[source] = float(res.t[-1]), len(res.t)
    estimate = {source: {"sim_s": ends[source][0], "wall_s": min(w),
                         "rtf": ends[source][0] / min(w), "steps": ends[source][1],
                         "us_per_step": 1e6 * min(w) / ends[source][1], "walls_s": w}
                for source, w in walls.items()}
    outputs["on_over_off"] = outputs["on"]["wall_s"] / outputs["off"]["wall_s"]
    return {"engine": first.engine, "control_rate_hz": on.control_rate_hz, "outputs": outputs,
            "estimate": {**estimate,
                         "estimate_over_truth": (estimate["estimate"]["wall_s"]
                                                 / estimate["truth"]["wall_s"])}}


def campaign_figures(sizes: list[int], duration_s: float) -> dict:
    """Each campaign size run as ``scripts/campaign.sh`` runs it: rows streamed to a
    results.csv (in a temporary directory), all cores."""
    import tempfile

    from heli_control.campaigns.runner import run_campaign
    out: dict = {}
    for n in sizes:
        with tempfile.TemporaryDirectory(prefix="heli_bench_campaign_") as tmp:
            t0 = time.perf_counter()
            res = run_campaign(n, ["dobc"], ["seed", "wind", "mass"], duration_s=duration_s,
                               progress=False, out=tmp)
            wall = time.perf_counter() - t0
        out[str(n)] = {"runs": res.runs, "wall_s": wall, "runs_per_s": res.runs / wall,
                       "completed": res.summary["dobc"]["completed"],
                       "peak_rss_mib": res.peak_rss_mib}
    return out


def fault_campaign_rate(runs: int, duration_s: float, fault: str) -> float:
    """Runs per second of the campaign ``--vary seed,wind`` (DOBC) flown with ``fault`` ("none":
    without), rows streamed to a results.csv (in a temporary directory), all cores."""
    import tempfile

    from heli_control.campaigns.runner import run_campaign
    with tempfile.TemporaryDirectory(prefix="heli_bench_campaign_") as tmp:
        t0 = time.perf_counter()
        res = run_campaign(runs, ["dobc"], ["seed", "wind"], duration_s=duration_s,
                           progress=False, out=tmp, faults=(fault,))
        return res.runs / (time.perf_counter() - t0)
