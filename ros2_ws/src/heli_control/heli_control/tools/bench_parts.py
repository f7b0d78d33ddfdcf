"""The bench's parts, run in turn: each measured, printed and put into the figures.

The lockstep graph against its rclpy floor (with its sensors on and off), the offline simulator
(and what the sensors cost it), the realtime graph's loops against their floors and the Monte
Carlo campaigns (or, instead of them all, the soak). A part whose ROS run fails says so on
stderr and the others are still measured.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import contextlib
import os
from pathlib import Path
import sys

from heli_control.sim.campaign import COMPILED_CHUNK_RUNS
from heli_control.tools.bench_cpus_awake import CpusKeptAwake
from heli_control.tools.bench_measure_floors import floor_figures
from heli_control.tools.bench_measure_graph import lockstep_figures, ros_env, sensors_off_file
from heli_control.tools.bench_measure_offline import (
    FAULT_CAMPAIGN_FAULT,
    campaign_figures,
    fault_campaign_rate,
    offline_figures,
    offline_repeats,
    sensor_offline_figures,
)
from heli_control.tools.bench_report import (
    print_campaigns,
    print_fault_campaign_ratio,
    print_lockstep,
    print_lockstep_rounds,
    print_lockstep_sensors,
    print_offline,
    print_offline_sensors,
    print_realtime,
    print_realtime_rounds,
)
from heli_control.tools.bench_rounds import (
    lockstep_rounds,
    median_round,
    realtime_rounds,
    realtime_summary,
    sensor_summary,
)


def measure(args, workdir: Path, figures: dict) -> int:
    """Every figure asked for, into ``figures``; 1 if a ROS run failed (the others are still
    measured)."""
    code = measure_lockstep(args, workdir, figures)
    if not args.skip_offline:
        measure_offline(args, workdir, figures)
    figures.setdefault("offline_rtf_1khz", None)
    figures.setdefault("offline_sensors", None)
    code = measure_realtime(args, workdir, figures) or code
    sizes = [int(v) for v in args.campaign_sizes.split(",") if v]
    if sizes:
        measure_campaigns(sizes, args.campaign_duration, figures)
    figures.setdefault("campaign_runs_per_s", None)
    if args.fault_campaign > 0:
        measure_fault_campaign(args.fault_campaign, args.campaign_duration, figures)
    figures.setdefault("fault_campaign", None)
    return code


def measure_soak(duration_s: float, workdir: Path, figures: dict) -> int:
    """The soak, into ``figures["soak"]``; 1 if the run failed."""
    from heli_control.tools import soak
    print(f"soak: the realtime graph for {duration_s:g} s (hover, recorded), RSS every "
          f"{soak.RSS_PERIOD_S:g} s:", flush=True)
    try:
        figures["soak"] = soak.soak_figures(duration_s, workdir, ros_env(87))
    except RuntimeError as exc:
        print(f"soak: {exc}", file=sys.stderr)
        return 1
    figures["soak_targets_met"] = soak.targets_met(figures["soak"])
    soak.print_soak(figures["soak"])
    return 0


def measure_lockstep(args, workdir: Path, figures: dict) -> int:
    """The lockstep graph against its rclpy floor, into ``figures``; with the sensor comparison,
    the graph with every sensor off beside it; 1 if a run failed."""
    code = 0
    ls = fl = sensors = rounds = None
    off_file = sensors_off_file(workdir) if args.sensor_comparison else None
    # --rounds rounds, each graph run between two floor runs; the headline is the round with the
    # median ratio, and every round is kept in the JSON. On a shared machine the host's own load
    # moves both within minutes: a ratio to a floor measured at once says what the stack adds,
    # and the median says it without picking the luckiest run.
    if args.lockstep_duration > 0 and args.floor_steps > 0:
        print(f"lockstep graph and its floor, {args.rounds} rounds"
              + (", the graph with its sensors on and with them off between the same floors"
                 if off_file else "") + ":")
        try:
            rounds = figures["lockstep_rounds"] = lockstep_rounds(args, workdir, off_file)
            mid = median_round(rounds, lambda r: r["ratio"])
            ls, fl = figures["lockstep"], figures["floor"] = mid["lockstep"], mid["floor"]
            print_lockstep_rounds(rounds)
            if off_file:
                s_mid = median_round(rounds, lambda r: r["sensors_on_over_off"])
                sensors = sensor_summary(s_mid["lockstep"], s_mid["lockstep_sensors_off"],
                                         s_mid["floor"])
        except RuntimeError as exc:
            print(f"lockstep: {exc}", file=sys.stderr)
            code = 1
    else:
        try:
            if args.lockstep_duration > 0:
                ls = figures["lockstep"] = lockstep_figures(args.lockstep_duration, workdir)
            if args.floor_steps > 0:
                fl = figures["floor"] = floor_figures(args.floor_steps, args.floor_warmup,
                                                      workdir)
            if ls and off_file:
                off = lockstep_figures(args.lockstep_duration, workdir, (off_file,),
                                       "lockstep_sensors_off")
                sensors = sensor_summary(ls, off, fl)
        except RuntimeError as exc:
            print(f"lockstep or floor: {exc}", file=sys.stderr)
            code = 1
    print_lockstep(ls, fl)
    if sensors:
        print_lockstep_sensors(sensors, rounds)
    figures["lockstep_rtf"] = ls["rtf"] if ls else None
    figures["lockstep_step_us"] = ls["step_us"] if ls else None
    figures["floor_step_us"] = fl["step_us"] if fl else None
    figures["lockstep_over_floor"] = ls["step_us"] / fl["step_us"] if ls and fl else None
    figures["lockstep_sensors"] = sensors
    return code


def measure_offline(args, workdir: Path, figures: dict) -> None:
    """The offline loops' speed (compiled and Python, two rates), into ``figures``; with the
    sensor comparison, what the sensors cost an offline run (its outputs with them on and off,
    the Python loop on the estimate and on the truth)."""
    print(f"offline simulator, DOBC slalom {args.duration:g} s, best of "
          f"{offline_repeats('compiled', args.repeats)} (compiled) and "
          f"{offline_repeats('python', args.repeats)} (python):")
    # In a process of its own: it keeps freed memory (as an engine process does), which
    # would otherwise stay in this one and count in the campaigns' peak memory below.
    with ProcessPoolExecutor(1) as pool:
        off = pool.submit(offline_figures, args.duration, args.repeats).result()
        print_offline(off)
        sensors = (pool.submit(sensor_offline_figures, args.duration, args.repeats,
                               sensors_off_file(workdir)).result()
                   if args.sensor_comparison else None)
    if sensors:
        print_offline_sensors(sensors, args.duration)
    figures["offline"] = off
    figures["offline_rtf_1khz"] = off["compiled"]["1000"]["rtf"]     # simulate()'s default engine
    figures["offline_rtf_1khz_python"] = off["python"]["1000"]["rtf"]
    figures["offline_sensors"] = sensors


def measure_realtime(args, workdir: Path, figures: dict) -> int:
    """The realtime graph's loops against their floors, into ``figures``; 1 if a run failed."""
    code, rt = 0, None
    if args.realtime_duration > 0:
        awake = CpusKeptAwake() if args.keep_cpus_awake else contextlib.nullcontext()
        figures["realtime_cpus_kept_awake"] = args.keep_cpus_awake
        print(f"realtime graph and its loops' floors, {args.rounds} rounds"
              + (", every CPU kept awake (SCHED_IDLE busy processes)"
                 if args.keep_cpus_awake else "") + ":")
        try:
            with awake:
                rounds = figures["realtime_rounds"] = realtime_rounds(args, workdir)
            rt = figures["realtime"] = realtime_summary(rounds)
            print_realtime_rounds(rounds, rt)
            print_realtime(rt)
        except RuntimeError as exc:
            print(f"realtime: {exc}", file=sys.stderr)
            code = 1
    figures["realtime_jitter_p99_frac"] = (
        {n: st["jitter_p99_frac"] for n, st in rt["loops"].items()
         if st and "jitter_p99_frac" in st}
        if rt else None)
    figures["realtime_jitter_floor_p99_frac"] = (
        {n: f["jitter_p99_frac"] for n, f in rt["jitter_floor"].items()} if rt else None)
    figures["realtime_jitter_over_floor"] = (
        {n: rt["loops"][n]["jitter_p99_s"] / f["jitter_p99_s"]
         for n, f in rt["jitter_floor"].items()
         if rt["loops"].get(n) and f["jitter_p99_s"] > 0} if rt else None)
    return code


def measure_campaigns(sizes: list[int], duration_s: float, figures: dict) -> None:
    """Campaigns of each size, their rate and memory, into ``figures``."""
    print(f"Monte Carlo campaign, DOBC slalom {duration_s:g} s at 1 kHz, "
          f"{os.cpu_count()} cores (the compiled loop run by run, {COMPILED_CHUNK_RUNS} "
          f"runs per chunk, rows streamed to results.csv):")
    camp = campaign_figures(sizes, duration_s)
    print_campaigns(camp, sizes)
    figures["campaign"] = camp
    figures["campaign_runs_per_s"] = {n: f["runs_per_s"] for n, f in camp.items()}


def measure_fault_campaign(runs: int, duration_s: float, figures: dict) -> None:
    """The same campaign (``--vary seed,wind``, DOBC) without and with the catalogue's
    FAULT_CAMPAIGN_FAULT, on the compiled engine: each one's rate and their ratio."""
    print(f"Monte Carlo campaign with a fault, {runs} runs of the DOBC slalom {duration_s:g} s, "
          f"--vary seed,wind, without and with {FAULT_CAMPAIGN_FAULT}:")
    rates = {}
    for fault in ("none", FAULT_CAMPAIGN_FAULT):
        rates[fault] = fault_campaign_rate(runs, duration_s, fault)
        print(f"  {fault:>12}: {rates[fault]:7.2f} runs/s")
    ratio = rates[FAULT_CAMPAIGN_FAULT] / rates["none"]
    print_fault_campaign_ratio(ratio)
    figures["fault_campaign"] = {"runs": runs, "fault": FAULT_CAMPAIGN_FAULT,
                                 "runs_per_s": rates, "ratio": ratio}
