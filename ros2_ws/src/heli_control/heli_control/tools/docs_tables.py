"""``scripts/make_docs.sh``: the tables of README.md and docs/ computed from the current code.

A generated block of a Markdown file sits between two marker comments::

    <!-- generated: seeds (scripts/make_docs.sh) -->
    | seed | DOBC | ... |
    <!-- end generated -->

``python -m heli_control.tools.docs_tables`` computes the blocks asked for (all but
``performance`` by default), rewrites their bodies in README.md and docs/*.md and leaves
the rest of each file as it is. The runs are the studies of :mod:`heli_control.sim.studies`
and the fault catalogue of :mod:`heli_control.sim.fault_catalogue`, offline, on all cores;
``performance`` is filled from the JSON that ``scripts/bench.sh --json FILE`` writes.
``--check`` compares instead of writing and exits 1 if a block is out of date.
"""

from __future__ import annotations

import argparse
import ast
from concurrent.futures import ProcessPoolExecutor
import json
import math
import os
from pathlib import Path
import re
import sys
from typing import Callable, Iterable

import numpy as np

from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import FAULTS, config_for
from heli_control.sim.metrics import CHANNELS
from heli_control.sim.run_files import run_metrics
from heli_control.sim.studies import (
    DISCRETIZATION_RATES_HZ,
    DISCRETIZATIONS,
    PRECISION_OFFSETS_NS,
    PRECISION_SEEDS,
    SEEDS,
    jobs_for,
    run_job,
)
from heli_control.tools.parameter_files import SCHEMAS, parameter_table

REPO = Path(__file__).resolve().parents[5]
SRC = REPO / "ros2_ws" / "src"
PACKAGES = ("heli_msgs_py", "heli_sim", "heli_control")
MARKER = re.compile(r"(<!-- generated: ([\w-]+) \(scripts/make_docs\.sh\) -->\n)(.*?)"
                    r"(<!-- end generated -->)", re.S)

#: Display names of the ablation study's configurations (heli_control.sim.studies.jobs_for).
ABLATION_LABELS = {
    "paper": "paper (equations as printed)",
    "paper_no_disturbance": "paper, no disturbance",
    "paper_200hz": "paper, 200 Hz",
    "paper_100hz": "paper, 100 Hz",
    "smooth_reference_only": "smooth reference only",
    "linear_term_only": "linear term only",
    "cross_term_only": "cross-term weight only",
    "smooth_and_linear_c1": "smooth reference + linear term, c = 1",
    "all_three_k50": "all three, k = 50",
    "corrected_default": "all three (default)",
}
ABLATION_SEEDS = (0, 1, 9)
RATES_HZ = (1000.0, 500.0, 200.0, 100.0, 50.0, 20.0)
SCENARIOS = ("slalom", "hover", "step", "circle", "figure8", "waypoints")
MISSION = SRC / "heli_control" / "config" / "mission_square.yaml"
FAULT_SEED = 1


# --- formatting -------------------------------------------------------------------------------

def sig(v: float | None, digits: int = 3) -> str:
    """``v`` rounded to ``digits`` significant digits, in plain notation ("5650", "0.493")."""
    if v is None or not math.isfinite(v):
        return "n/a"
    if v == 0:
        return "0"
    places = digits - 1 - math.floor(math.log10(abs(v)))
    return f"{round(v, places):.{max(places, 0)}f}"


def length(v: float | None) -> str:
    """A position error: "0.28 mm", "10.4 mm", "0.71 m", "13.6 m"."""
    if v is None or not math.isfinite(v):
        return "n/a"
    if v < 1e-3:
        return f"{v * 1e3:.2f} mm"
    if v < 0.1:
        return f"{v * 1e3:.1f} mm"
    return f"{v:.2f} m" if v < 10 else f"{v:.1f} m"


def ending(m: dict) -> str:
    """How a run ended: "completed", "infeasible at 12.10 s", "diverged at 0.99 s"."""
    reason = m["end_reason"]
    if reason == "completed":
        return reason
    return f"{reason.split(':')[0]} at {m['t_end_s']:.2f} s"


def outcome(m: dict) -> str:
    """One cell: the position RMS of a completed run, else how and when it ended."""
    return length(m["rms_pos_error_m"]) if m["end_reason"] == "completed" else ending(m)


def table(header: Iterable[str], rows: Iterable[Iterable[str]]) -> str:
    """A Markdown table; ``|`` inside a cell is escaped."""
    def line(cells):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"
    header = list(header)
    return "\n".join([line(header), "|" + "---|" * len(header), *(line(r) for r in rows)])


# --- runs ---------------------------------------------------------------------------------------

def _fault_job(job: tuple[str, dict]) -> tuple[str, dict]:
    name, kw = job
    _, fault, controller = name.split("/")
    return name, run_metrics(simulate(config_for(fault, controller, **kw)))


def _run(job: tuple[str, dict]) -> tuple[str, dict]:
    return _fault_job(job) if job[0].startswith("faults/") else run_job(job)


def run_all(jobs: list[tuple[str, dict]], workers: int, log=None) -> dict[str, dict]:
    """metrics.json content of every job, by name; the jobs spread over ``workers`` processes."""
    results: dict[str, dict] = {}
    if not jobs:
        return results
    if workers <= 1:
        mapped = map(_run, jobs)
    else:
        # Load (or compile) the compiled loops once here, so the workers only load them.
        for controller in ("dobc", "bsmc"):
            run_job(("warm-up", {"controller": controller, "duration_s": 0.1}))
        pool = ProcessPoolExecutor(workers)
        mapped = pool.map(_run, jobs)
    for i, (name, m) in enumerate(mapped, 1):
        results[name] = m
        if log:
            print(f"[{i}/{len(jobs)}] {name}: {m['end_reason']}", file=log, flush=True)
    if workers > 1:
        pool.shutdown()
    return results


def seed_jobs(seeds: Iterable[int] = SEEDS) -> list[tuple[str, dict]]:
    wanted = {f"seeds/{c}/{s}" for c in ("dobc", "bsmc") for s in seeds}
    return [j for j in jobs_for({"seeds"}) if j[0] in wanted]


def scenario_jobs() -> list[tuple[str, dict]]:
    return [(f"scenarios/{s}", {"controller": "dobc", "seed": 0, "scenario": s,
                                **({"waypoints_file": str(MISSION)} if s == "waypoints" else {})})
            for s in SCENARIOS]


def fault_jobs() -> list[tuple[str, dict]]:
    return [(f"faults/{f}/{c}", {"seed": FAULT_SEED}) for f in FAULTS for c in ("dobc", "bsmc")]


# --- the blocks ---------------------------------------------------------------------------------

def seed_rows(results: dict[str, dict], seeds: Iterable[int] = SEEDS) -> list[list[str]]:
    """One row per seed: DOBC and BSMC outcome, total variation per input, observer error."""
    rows = []
    for s in seeds:
        d, b = results[f"seeds/dobc/{s}"], results[f"seeds/bsmc/{s}"]
        tv = [f"{sig(d['control_total_variation'][c])} / {sig(b['control_total_variation'][c])}"
              for c in ("col", "lon", "lat", "ped")]
        obs = d["observer_rms_error"] or {}
        rows.append([str(s), ending(d), length(d["rms_pos_error_m"]),
                     ending(b), length(b["rms_pos_error_m"]), *tv,
                     f"{sig(obs.get('dV'), 2)} / {sig(obs.get('dOmega'), 2)}"])
    return rows


SEED_HEADER = ("seed", "DOBC", "DOBC RMS", "BSMC", "BSMC RMS", "TV col D / B", "TV lon D / B",
               "TV lat D / B", "TV ped D / B", "observer RMS d_V / d_Ω")


def seeds_block(results: dict[str, dict]) -> str:
    return table(SEED_HEADER, seed_rows(results))


def ablation_block(results: dict[str, dict]) -> str:
    names = list(dict.fromkeys(k.split("/")[1] for k in results if k.startswith("ablation/")))
    rows = [[ABLATION_LABELS.get(n, n), *(outcome(results[f"ablation/{n}/{s}"])
                                          for s in ABLATION_SEEDS)] for n in names]
    return table(["configuration", *(f"seed {s}" for s in ABLATION_SEEDS)], rows)


def start_block(results: dict[str, dict]) -> str:
    rows = []
    for name, label in (("paper", "paper"), ("corrected_default", "corrected (default)")):
        v = results[f"ablation/{name}/0"]["virtual_at_t0"]
        m = results[f"ablation/{name}/0"]
        rows.append([label, f"[{v[0]:.2f}, {v[1]:.2f}]", f"[{v[2]:.1f}, {v[3]:.1f}]",
                     ending(m), length(m["rms_pos_error_vs_paper_m"])])
    return table(["variant", "R_1d(0) (68)", "Ω_1d(0) (73), rad/s", "run",
                  "RMS against raw (95) after 5 s"], rows)


def infeasible_block(results: dict[str, dict]) -> str:
    rows = [[str(s), f"{m['t_end_s']:.2f} s",
             re.sub(r" at t=[\d.]+ s", "", m["end_reason"].split(": ", 1)[1])]
            for s in SEEDS for m in [results[f"seeds/dobc/{s}"]]
            if m["end_reason"].startswith("infeasible")]
    return table(["seed", "ends at", "why (the run's end_reason)"], rows)


CROSS_TERM_RATES_HZ = (500.0, 200.0, 100.0, 50.0)


def cross_term_jobs() -> list[tuple[str, dict]]:
    jobs = [(f"cross/{r:g}/{s}", {"controller": "dobc", "seed": s, "control_rate_hz": r,
                                  "corrections": {"cross_term_scale": 1.0}})
            for r in CROSS_TERM_RATES_HZ for s in ABLATION_SEEDS]
    wanted = {f"rates/{r:g}/{s}" for r in CROSS_TERM_RATES_HZ for s in ABLATION_SEEDS}
    return jobs + [j for j in jobs_for({"rates"}) if j[0] in wanted]


def cross_term_block(results: dict[str, dict]) -> str:
    rows = []
    for r in CROSS_TERM_RATES_HZ:
        for label, key in (("c = 1", "cross"), ("c = 0.2 (default)", "rates")):
            rows.append([f"{label}, {r:g} Hz",
                         *(outcome(results[f"{key}/{r:g}/{s}"]) for s in ABLATION_SEEDS)])
    return table(["cross-term weight, control rate", *(f"seed {s}" for s in ABLATION_SEEDS)],
                 rows)


def rates_block(results: dict[str, dict]) -> str:
    rows = []
    for rate in RATES_HZ:
        key = "seeds/dobc/{}" if rate == 1000.0 else f"rates/{rate:g}/{{}}"
        rows.append([f"{rate:g} Hz", *(outcome(results[key.format(s)]) for s in SEEDS)])
    return table(["rate", *(f"seed {s}" for s in SEEDS)], rows)


def scenarios_block(results: dict[str, dict]) -> str:
    ms = [results[f"scenarios/{s}"] for s in SCENARIOS]
    return table(["", *SCENARIOS],
                 [["end", *(ending(m) for m in ms)],
                  ["position RMS", *(length(m["rms_pos_error_m"]) for m in ms)],
                  ["max position error", *(length(m["max_pos_error_m"]) for m in ms)]])


def _median(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def discretization_block(results: dict[str, dict]) -> str:
    """Explicit against implicit, per control rate, over seeds 0-9 (the flyable ones for the
    errors: those that complete)."""
    rows = []
    for rate in DISCRETIZATION_RATES_HZ:
        for disc in DISCRETIZATIONS:
            ms = [results[f"discretization/{disc}/{rate:g}/{s}"] for s in SEEDS]
            done = [m for m in ms if m["end_reason"] == "completed"]
            rms = [m["rms_pos_error_m"] for m in done]
            hf = [_median(m["control_hf_power_share"][c] for m in done) for c in CHANNELS]
            tv = [_median(m["control_total_variation"][c] for m in done) for c in CHANNELS]
            obs = [_median((m["observer_rms_error"] or {}).get(k) for m in done)
                   for k in ("dV", "dOmega")]
            rows.append([f"{rate:g} Hz", disc, f"{len(done)}/{len(ms)}",
                         f"{length(_median(rms))} ({length(min(rms))}-{length(max(rms))})"
                         if rms else "n/a",
                         length(max(m["max_pos_error_m"] for m in done)) if done else "n/a",
                         " / ".join(f"{100 * v:.1f}" if v is not None else "n/a" for v in hf),
                         " / ".join(sig(v) for v in tv),
                         f"{sig(obs[0], 2)} / {sig(obs[1], 2)}"])
    return table(["rate", "discretization", "completed", "RMS median (range)",
                  "worst max error", "power above 20 Hz, % col / lon / lat / ped",
                  "TV col / lon / lat / ped (rad)", "observer RMS d_V / d_Ω"], rows)


def precision_block(results: dict[str, dict]) -> str:
    """A run's position RMS at 1 kHz, and its range when the control period moves by up to
    3 ns (3e-6 of it)."""
    rows = []
    for s in PRECISION_SEEDS:
        row = [str(s)]
        for disc in DISCRETIZATIONS:
            rms = [results[f"precision/{disc}/{s}/{k}"]["rms_pos_error_m"]
                   for k in PRECISION_OFFSETS_NS]
            row += [length(rms[PRECISION_OFFSETS_NS.index(0)]),
                    f"{length(min(rms))}-{length(max(rms))}"]
        rows.append(row)
    return table(["seed", "explicit, 1 ms", "explicit, 1 ms ± 3 ns", "implicit, 1 ms",
                  "implicit, 1 ms ± 3 ns"], rows)


def precision_brief_block(results: dict[str, dict]) -> str:
    """Seed 0's line of :func:`precision_block`, as a sentence."""
    def spread(disc):
        rms = [results[f"precision/{disc}/0/{k}"]["rms_pos_error_m"] for k in PRECISION_OFFSETS_NS]
        return (length(rms[PRECISION_OFFSETS_NS.index(0)]),
                f"{length(min(rms))}-{length(max(rms))}")
    (imp, imp_range), (exp, exp_range) = spread("implicit"), spread("explicit")
    return (f"Seed 0 at 1 kHz: {imp} ({imp_range} when the control period moves by up to 3 ns), "
            f"against the explicit loops' {exp} ({exp_range}).")


def faults_block(results: dict[str, dict]) -> str:
    rows = []
    for fault, (_, what) in FAULTS.items():
        d, b = results[f"faults/{fault}/dobc"], results[f"faults/{fault}/bsmc"]
        rows.append([f"`{fault}`", what, length(d["rms_pos_error_m"]), ending(d),
                     length(b["rms_pos_error_m"]), ending(b)])
    return table(["fault", "what the stack does", "DOBC RMS", "DOBC end", "BSMC RMS", "BSMC end"],
                 rows)


class _PerformanceRows:
    """The rows of the performance table: what, measured, target, whether it was met."""

    def __init__(self) -> None:
        self.rows: list[list[str]] = []

    def row(self, what: str, measured: str, target: str = "", met: bool | None = None) -> None:
        self.rows.append([what, measured, target, "" if met is None else ("yes" if met else "no")])


def _lockstep_rows(bench: dict, row, targets) -> None:
    """The lockstep graph's step, its bare rclpy floor's, and their ratio."""
    ls, fl = bench.get("lockstep"), bench.get("floor")
    if ls:
        row(f"lockstep node graph, {ls['sim_s']:g} s slalom at {ls['control_rate_hz']:g} Hz",
            f"{ls['step_us']:.0f} µs per step, real-time factor {ls['rtf']:.2f}")
    if fl:
        row("bare rclpy floor, the same 3 hops per step", f"{fl['step_us']:.0f} µs per step")
    if ls and fl:
        ratio = ls["step_us"] / fl["step_us"]
        rounds = bench.get("lockstep_rounds") or []
        row("lockstep / floor", f"{ratio:.2f}x" + (
            f", the median of {len(rounds)} rounds ("
            + ", ".join(f"{r['ratio']:.2f}" for r in rounds) + ")" if len(rounds) > 1 else ""),
            f"≤ {targets.FLOOR_RATIO_TARGET:g}x", ratio <= targets.FLOOR_RATIO_TARGET)


def _offline_rows(bench: dict, row, targets) -> None:
    """Each offline loop's step at each control rate (the target: the compiled one at 1 kHz)."""
    for engine, by_rate in ((e, (bench.get("offline") or {}).get(e, {}))
                            for e in ("compiled", "python")):
        for rate, f in by_rate.items():
            first = engine == "compiled" and rate == "1000"
            row(f"offline, {engine} loop, {rate} Hz control",
                f"{sig(f['us_per_step'])} µs per step, real-time factor {sig(f['rtf'])}x",
                f"≥ {targets.OFFLINE_RTF_TARGET:g}x real time" if first else "",
                f["rtf"] >= targets.OFFLINE_RTF_TARGET if first else None)


def _sensor_rows(bench: dict, row, targets) -> None:
    """The sensors' cost: the lockstep graph with them on and off, the offline run with its
    outputs on and off, the Python loop on the estimate and on the truth (when measured)."""
    ls = bench.get("lockstep_sensors")
    if ls:
        row("lockstep graph, every sensor off",
            f"{ls['off_step_us']:.0f} µs per step"
            + (f", {ls['off_over_floor']:.2f}x the floor" if ls["off_over_floor"] else "")
            + f"; sensors on / off {ls['on_over_off']:.2f}x"
            + (f", the plant's CPU per step {ls['plant_cpu_us_per_step']['on']:.0f} µs on, "
               f"{ls['plant_cpu_us_per_step']['off']:.0f} µs off"
               if ls["plant_cpu_on_minus_off_us"] is not None else ""))
    off = bench.get("offline_sensors")
    if off:
        out, est = off["outputs"], off["estimate"]
        row(f"offline run with its outputs (run_sil.sh --mode offline, {off['engine']} loop)",
            f"real-time factor {sig(out['on']['rtf'])}x sensors on, {sig(out['off']['rtf'])}x "
            f"off (the flight alone {sig(out['on']['flight_rtf'])}x)")
        row("offline, python loop on the EKF's estimate",
            f"real-time factor {sig(est['estimate']['rtf'])}x, {sig(est['truth']['rtf'])}x on "
            f"the truth ({est['estimate_over_truth']:.2f}x the wall time)")


def _realtime_rows(bench: dict, row, targets) -> None:
    """The realtime loops' rates and period errors against their floors, and the latency."""
    rt = bench.get("realtime") or {}
    floors = rt.get("jitter_floor") or {}
    if rt and bench.get("realtime_cpus_kept_awake"):
        row("realtime rounds (graphs and floors) with every CPU kept awake",
            "--keep-cpus-awake: a SCHED_IDLE busy process per CPU")
    for name, st in (rt.get("loops") or {}).items():
        if not st or "jitter_p99_frac" not in st:
            continue
        floor = floors.get(name)
        by_round = [r["loops"][name]["jitter_p99_frac"] for r in bench.get("realtime_rounds", [])
                    if (r["loops"].get(name) or {}).get("jitter_p99_frac") is not None]
        row(f"realtime {name.replace('_', ' ')}",
            f"{st['achieved_rate_hz']:.1f} of {st['nominal_rate_hz']:g} Hz, "
            f"period error p99 {100 * st['jitter_p99_frac']:.1f} % of the period"
            + (f", {st['jitter_p99_s'] / floor['jitter_p99_s']:.1f}x its floor" if floor else "")
            + (f"; the median of {len(by_round)} rounds ("
               + ", ".join(f"{100 * v:.1f}" for v in by_round) + " %)"
               if len(by_round) > 1 else ""),
            f"rate held, p99 < {100 * targets.JITTER_P99_TARGET:g} % "
            f"(or ≤ {targets.JITTER_OVER_FLOOR_TARGET:g}x a floor above it)",
            targets.jitter_target_met(st, floor))
        if floor:
            row(f"its floor: the same loop idle at {st['nominal_rate_hz']:g} Hz, no ROS",
                f"period error p99 {100 * floor['jitter_p99_frac']:.1f} % of the period")
    lat = rt.get("odometry_to_command_latency_s") or {}
    if lat.get("count"):
        row("realtime odometry → command latency",
            f"p50 {1e3 * lat['p50_s']:.2f} ms, p99 {1e3 * lat['p99_s']:.2f} ms")


def _campaign_rows(bench: dict, row, targets) -> None:
    """Each campaign size's wall time, throughput and peak memory (the target: N = 10 000)."""
    for n, f in (bench.get("campaign") or {}).items():
        row(f"Monte Carlo campaign of the slalom, N = {n} runs",
            f"{f['wall_s']:.1f} s wall, {f['runs_per_s']:.1f} runs/s"
            + (f", peak RSS {f['peak_rss_mib']['main']:.0f} MiB main, "
               f"{f['peak_rss_mib']['worker']:.0f} MiB largest worker"
               if f.get("peak_rss_mib") else ""),
            *((f"≥ {targets.CAMPAIGN_RUNS_PER_S_TARGET:g} runs/s",
               f["runs_per_s"] >= targets.CAMPAIGN_RUNS_PER_S_TARGET)
              if n == "10000" else ("", None)))


def _machine_note(mach: dict) -> str:
    """The line under the table: the machine, its load and host probe at the start and end."""
    load = " ".join(f"{v:.1f}" for v in mach["load_average"])
    end = " ".join(f"{v:.1f}" for v in mach.get("load_average_end", []))
    probe = [f"{v:.0f}" for v in (mach.get("probe_ns_per_iteration"),
                                   mach.get("probe_ns_per_iteration_end")) if v]
    return (f"Machine: {mach['cpus']} cores ({mach['processor']}, Python {mach['python']}), "
            f"load average {load} at the start" + (f", {end} at the end" if end else "")
            + (f"; host probe {' and '.join(probe)} ns per Python loop iteration"
               if probe else "") + ".")


def performance_block(bench: dict) -> str:
    """The figures of one ``scripts/bench.sh --json`` run as one table."""
    from heli_control.tools import bench_targets as targets  # stated in the table
    rows = _PerformanceRows()
    for part in (_lockstep_rows, _offline_rows, _sensor_rows, _realtime_rows, _campaign_rows):
        part(bench, rows.row, targets)
    return (table(["what", "measured", "target", "met"], rows.rows) + "\n\n"
            + _machine_note(bench["machine"]))


def _summary(doc: str | None) -> str:
    """The first paragraph of a docstring, as Markdown on one line."""
    para = (doc or "").strip().split("\n\n")[0]
    text = " ".join(para.split())
    text = re.sub(r":(?:mod|func|class|meth|data|attr):`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


def module_rows(package: str) -> list[list[str]]:
    """One row per module of ``package`` but ``__init__``: a link to it, its summary."""
    root = SRC / package / package
    rows = []
    for path in sorted(root.rglob("*.py"), key=lambda p: (len(p.relative_to(root).parts), p)):
        if path.name == "__init__.py":
            continue
        rel = path.relative_to(root).as_posix()
        doc = ast.get_docstring(ast.parse(path.read_text()))
        link = os.path.relpath(path, REPO / "docs")
        rows.append([f"[`{rel}`]({link})", _summary(doc)])
    return rows


def modules_block(package: str) -> str:
    return table(["module", "what it is"], module_rows(package))


# --- what each block needs ---------------------------------------------------------------------

#: block name -> (jobs it needs, how it is written from the results)
def exit_status_block() -> str:
    """Every executable's exit statuses (heli_msgs_py.runtime.exit_status)."""
    from heli_msgs_py.runtime import exit_status
    return table(("executable", "status", "when"),
                 [[f"`{exe}`" if "," not in exe else ", ".join(f"`{e.strip()}`"
                                                              for e in exe.split(",")),
                   str(code), when] for exe, code, when in exit_status.rows()])


BLOCKS: dict[str, tuple[Callable[[], list], Callable[[dict], str]]] = {
    "seeds": (seed_jobs, seeds_block),
    "ablation": (lambda: jobs_for({"ablation"}), ablation_block),
    "start": (lambda: [j for j in jobs_for({"ablation"}) if j[0] in
                       ("ablation/paper/0", "ablation/corrected_default/0")], start_block),
    "infeasible": (seed_jobs, infeasible_block),
    "cross-term": (cross_term_jobs, cross_term_block),
    "rates": (lambda: seed_jobs() + jobs_for({"rates"}), rates_block),
    "scenarios": (scenario_jobs, scenarios_block),
    "faults": (fault_jobs, faults_block),
    "discretization": (lambda: jobs_for({"discretization"}), discretization_block),
    "precision": (lambda: jobs_for({"precision"}), precision_block),
    "precision-brief": (lambda: jobs_for({"precision"}), precision_brief_block),
    **{f"modules-{p}": (list, lambda _r, p=p: modules_block(p)) for p in PACKAGES},
    "exit-statuses": (list, lambda _r: exit_status_block()),
    **{f"parameters-{name.removesuffix('.yaml')}": (list, lambda _r, k=(package, name):
                                                     parameter_table(SCHEMAS[k][0]))
       for package, name in SCHEMAS},
}


def markdown_files() -> list[Path]:
    return [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def generated_blocks(text: str) -> dict[str, str]:
    """Block name -> its current body, for every generated block of ``text``."""
    return {m.group(2): m.group(3) for m in MARKER.finditer(text)}


def rewrite(text: str, bodies: dict[str, str]) -> str:
    """``text`` with the body of each generated block named in ``bodies`` replaced."""
    def sub(m: re.Match) -> str:
        name = m.group(2)
        if name not in bodies:
            return m.group(0)
        return m.group(1) + bodies[name].rstrip("\n") + "\n" + m.group(4)
    return MARKER.sub(sub, text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="scripts/make_docs.sh",
                                 description=__doc__.splitlines()[0].split(": ", 1)[1])
    ap.add_argument("--only", default="", help="comma list of blocks (default: all but "
                    "performance): " + ", ".join([*BLOCKS, "performance"]))
    ap.add_argument("--bench-json", type=Path, help="fill the performance block from this "
                    "scripts/bench.sh --json FILE")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--check", action="store_true",
                    help="compare only: exit 1 if a block differs from what the code gives now")
    args = ap.parse_args(argv)
    names = [n for n in args.only.split(",") if n] or list(BLOCKS)
    if args.bench_json and "performance" not in names:
        names.append("performance")
    unknown = [n for n in names if n not in BLOCKS and n != "performance"]
    if unknown or ("performance" in names and not args.bench_json):
        print(f"unknown block(s) {unknown}" if unknown else "performance needs --bench-json FILE",
              file=sys.stderr)
        return 2
    jobs = {name: kw for n in names if n in BLOCKS for name, kw in BLOCKS[n][0]()}
    results = run_all(list(jobs.items()), args.workers, log=sys.stderr)
    bodies = {n: BLOCKS[n][1](results) for n in names if n in BLOCKS}
    if "performance" in names:
        bodies["performance"] = performance_block(json.loads(args.bench_json.read_text()))
    found, stale = set(), []
    for path in markdown_files():
        text = path.read_text()
        blocks = generated_blocks(text)
        found |= blocks.keys()
        new = rewrite(text, bodies)
        if new != text:
            stale += [f"{path.relative_to(REPO)}: {n}" for n in blocks
                      if n in bodies and blocks[n].rstrip("\n") != bodies[n].rstrip("\n")]
            if not args.check:
                path.write_text(new)
    for n in sorted(bodies.keys() - found):
        print(f"no block named {n!r} in README.md or docs/*.md", file=sys.stderr)
    verb = "out of date" if args.check else "rewritten"
    print("\n".join(f"{verb}: {s}" for s in stale) or "every block is up to date")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
