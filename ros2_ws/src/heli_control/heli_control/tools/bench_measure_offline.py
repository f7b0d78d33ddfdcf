"""The offline figures: the simulator's speed per engine and rate, and campaigns' throughput.

Campaigns are run as ``scripts/campaign.sh`` runs them: rows streamed to a results.csv, all cores.
"""

from __future__ import annotations

import time

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.process_memory import retain_freed_memory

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
