"""The bench's rounds: floor, graph, floor, ..., graph, floor, and the round with the median.

Each graph run is taken against the mean of the floor runs just before and after it; a lockstep
round may fly the graph with its sensors on and off between the same two floors.
"""

from __future__ import annotations

import math
from pathlib import Path

from heli_control.tools.bench_measure_floors import floor_figures, jitter_floor_figures
from heli_control.tools.bench_measure_graph import (
    lockstep_figures,
    realtime_figures,
    realtime_loop_rates,
)
from heli_control.tools.host_probe import host_line, host_state


def median_round(rounds: list[dict], key) -> dict:
    """The round whose ``key(round)`` is the median (the lower of the two middle ones for an
    even count): a whole round's figures, not a mix of rounds."""
    return sorted(rounds, key=key)[(len(rounds) - 1) // 2]


def floor_between(before: dict, after: dict) -> dict:
    """The rclpy floor around one graph run: the mean of the runs just before and after it."""
    cpu = {n: (before["cpu_us_per_step"].get(n, 0.0) + after["cpu_us_per_step"].get(n, 0.0)) / 2
           for n in before["cpu_us_per_step"]}
    return {**before, "step_us": (before["step_us"] + after["step_us"]) / 2,
            "runs_step_us": [before["step_us"], after["step_us"]], "cpu_us_per_step": cpu}


def jitter_floor_between(before: dict, after: dict) -> dict:
    """Each loop's jitter floor around one realtime run: the mean of the floors just before and
    after it, per statistic."""
    out = {}
    for name in before.keys() & after.keys():
        a, b = before[name], after[name]
        out[name] = {**a, **{k: (a[k] + b[k]) / 2 for k in a
                             if k.startswith("jitter_") and k in b}}
        out[name]["runs_jitter_p99_frac"] = [a["jitter_p99_frac"], b["jitter_p99_frac"]]
    return out


def lockstep_rounds(args, workdir: Path, sensors_off: Path | None = None) -> list[dict]:
    """Floor, graph, floor, graph, ..., floor: each graph run between two floor runs, so that
    its ratio compares it with what rclpy cost on this machine at that moment.

    With ``sensors_off`` (a parameter file turning every sensor off), each round flies the
    graph twice between its two floors, with the sensors on (the default) and off, in turn
    first (on, off in the first round, off, on in the second, ...), both against the same
    floors."""
    rounds = []
    before = floor_figures(args.floor_steps, args.floor_warmup, workdir)
    for i in range(args.rounds):
        host = host_state()
        print(f"  lockstep round {i + 1} of {args.rounds}: {host_line(host)}", flush=True)
        order = ["on"] if sensors_off is None else ["on", "off"][::1 if i % 2 == 0 else -1]
        runs = {}
        for which in order:
            runs[which] = (lockstep_figures(args.lockstep_duration, workdir) if which == "on"
                           else lockstep_figures(args.lockstep_duration, workdir,
                                                 (sensors_off,), "lockstep_sensors_off"))
        after = floor_figures(args.floor_steps, args.floor_warmup, workdir)
        fl = floor_between(before, after)
        ls = runs["on"]
        r = {"lockstep": ls, "floor": fl, "ratio": ls["step_us"] / fl["step_us"], "host": host}
        if "off" in runs:
            off = runs["off"]
            r.update(lockstep_sensors_off=off, ratio_sensors_off=off["step_us"] / fl["step_us"],
                     sensors_on_over_off=ls["step_us"] / off["step_us"], order=order)
        rounds.append(r)
        before = after
    return rounds


def sensor_summary(on: dict, off: dict, floor: dict | None = None) -> dict:
    """The lockstep graph with its sensors on against the same graph with them off: each one's
    step, its ratio to ``floor`` (None without one), their ratio, and the plant's CPU time per
    step in each (what the sensors cost in the plant)."""
    plant_on = on["cpu_us_per_step"].get("plant")
    plant_off = off["cpu_us_per_step"].get("plant")
    return {"on_step_us": on["step_us"], "off_step_us": off["step_us"],
            "on_over_floor": on["step_us"] / floor["step_us"] if floor else None,
            "off_over_floor": off["step_us"] / floor["step_us"] if floor else None,
            "on_over_off": on["step_us"] / off["step_us"],
            "plant_cpu_us_per_step": {"on": plant_on, "off": plant_off},
            "plant_cpu_on_minus_off_us": (plant_on - plant_off
                                          if plant_on is not None and plant_off is not None
                                          else None),
            "cpu_us_per_step": {"on": on["cpu_us_per_step"], "off": off["cpu_us_per_step"]}}


def realtime_rounds(args, workdir: Path) -> list[dict]:
    """Jitter floor, realtime graph, jitter floor, ...: each realtime run between two floors."""
    def floors():
        return jitter_floor_figures(realtime_loop_rates(), args.jitter_floor_duration)
    rounds = []
    before = floors()
    for i in range(args.rounds):
        host = host_state()
        print(f"  realtime round {i + 1} of {args.rounds}: {host_line(host)}", flush=True)
        rt = realtime_figures(args.realtime_duration, workdir)
        rt["host"] = host
        after = floors()
        rt["jitter_floor"] = jitter_floor_between(before, after)
        rounds.append(rt)
        before = after
    return rounds


def realtime_summary(rounds: list[dict]) -> dict:
    """Per loop, the figures of the round with the median p99 (and its floor); CPU per node and
    the latency of the round with the median controller p99."""
    def p99(name):
        return lambda r: (r["loops"].get(name) or {}).get("jitter_p99_s", math.inf)
    ctrl = median_round(rounds, p99("controller_loop"))
    out = {**ctrl, "loops": {}, "jitter_floor": {}, "rounds": len(rounds)}
    for name in ctrl["loops"]:
        r = median_round(rounds, p99(name))
        out["loops"][name] = r["loops"][name]
        if name in r["jitter_floor"]:
            out["jitter_floor"][name] = r["jitter_floor"][name]
    return out
