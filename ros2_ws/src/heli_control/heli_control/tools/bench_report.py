"""What the bench prints: each part's figures, next to its floor and its target."""

from __future__ import annotations

import os

from heli_control.tools.bench_targets import (
    FAULT_CAMPAIGN_RATIO_TARGET,
    FLOOR_RATIO_TARGET,
    JITTER_OVER_FLOOR_TARGET,
    JITTER_P99_TARGET,
    OFFLINE_RTF_TARGET,
    jitter_target_met,
)


def print_lockstep_rounds(rounds: list[dict]) -> None:
    """Each lockstep round's graph and floor step and their ratio, on one line."""
    print("  ratios by round: " + ", ".join(
        f"{r['lockstep']['step_us']:.0f} / {r['floor']['step_us']:.0f} us = "
        f"{r['ratio']:.2f}x" for r in rounds) + "; the median round:")


def print_lockstep(ls: dict | None, fl: dict | None) -> None:
    if ls:
        print(f"lockstep node graph, DOBC slalom {ls['sim_s']:g} s "
              f"at {ls['control_rate_hz']:g} Hz ({ls['steps']} steps, {ls['end_reason']}):")
        print(f"  {ls['step_us']:8.0f} us wall per control step, real-time factor {ls['rtf']:.3f} "
              f"(whole launch incl. start-up {ls['total_wall_s']:.0f} s)")
    if fl:
        print("bare rclpy floor, 3 serial hops per step "
              "(Odometry -> AccelStamped -> JointState), "
              f"{fl['steps']} steps: {fl['step_us']:8.0f} us wall per step")
        print("  CPU per step: "
              + ", ".join(f"{n} {v:.0f} us" for n, v in fl["cpu_us_per_step"].items()))
    if ls and fl:
        ratio = ls["step_us"] / fl["step_us"]
        print(f"  lockstep / floor = {ratio:.2f}x (target <= {FLOOR_RATIO_TARGET:g}x: "
              f"{'met' if ratio <= FLOOR_RATIO_TARGET else 'NOT met'})")
    if ls:
        cpu = ls["cpu_us_per_step"]
        print("  where a lockstep step goes, CPU time per step by node: "
              + ", ".join(f"{n} {v:.0f} us"
                          for n, v in sorted(cpu.items(), key=lambda kv: -kv[1]))
              + f"; sum {sum(cpu.values()):.0f} us on {os.cpu_count()} cores")


def print_lockstep_sensors(sensors: dict, rounds: list[dict] | None = None) -> None:
    """The lockstep graph with its sensors on next to the same graph with every sensor off: each
    one's step and ratio to the floor, their ratio, and the plant's CPU time per step in each."""
    print("lockstep node graph with every sensor off (sensors.<name>.enabled false, "
          "--params-file), next to the default (IMU, GNSS, barometer, magnetometer on)"
          + (", the round with the median on / off:" if rounds else ":"))
    for which in ("on", "off"):
        over = sensors[f"{which}_over_floor"]
        print(f"  sensors {which:>3}: {sensors[f'{which}_step_us']:8.0f} us wall per control step"
              + (f", {over:.2f}x the floor" if over is not None else ""))
    plant = sensors["plant_cpu_us_per_step"]
    cost = sensors["plant_cpu_on_minus_off_us"]
    print(f"  on / off = {sensors['on_over_off']:.2f}x"
          + (f"; plant CPU per step {plant['on']:.0f} us on, {plant['off']:.0f} us off "
             f"(the sensors: {cost:+.0f} us)" if cost is not None else ""))
    if rounds and len(rounds) > 1:
        print("  by round, graph / floor with the sensors on and off, and on / off: " + "; ".join(
            f"{r['ratio']:.2f}x, {r['ratio_sensors_off']:.2f}x, {r['sensors_on_over_off']:.2f}x"
            for r in rounds))


def print_offline_sensors(s: dict, duration_s: float) -> None:
    """What the sensors cost an offline run: flight and outputs with them on and off, and the
    Python loop flying on the EKF's estimate against the truth."""
    out, est = s["outputs"], s["estimate"]
    print(f"offline run with its outputs, as scripts/run_sil.sh --mode offline makes it (the "
          f"flight on the {s['engine']} loop, then write_outputs: metrics.json and "
          f"timeseries.npz, with the sensor_* columns when on), DOBC slalom {duration_s:g} s at "
          f"{s['control_rate_hz']:g} Hz, best of {len(out['on']['walls_s'])}:")
    for which in ("on", "off"):
        f = out[which]
        print(f"  sensors {which:>3}: {1e3 * f['flight_s']:7.1f} ms flight + "
              f"{1e3 * f['outputs_s']:7.1f} ms outputs = real-time factor {f['rtf']:6.1f}x "
              f"(the flight alone {f['flight_rtf']:.0f}x)")
    print(f"  on / off = {out['on_over_off']:.2f}x the wall time")
    t, e = est["truth"], est["estimate"]
    print(f"python loop flying on the EKF's estimate (state_source estimate) and on the truth, "
          f"the flight only, {duration_s:g} s, best of {len(t['walls_s'])}:")
    print(f"  truth: real-time factor {t['rtf']:.2f}x ({t['us_per_step']:.0f} us per control "
          f"step); estimate: {e['rtf']:.2f}x ({e['us_per_step']:.0f} us); estimate / truth = "
          f"{est['estimate_over_truth']:.2f}x the wall time")


def print_offline(off: dict) -> None:
    """The offline loops' speed per engine and rate, and the compiled one's against its target."""
    for engine in ("compiled", "python"):
        for rate, f in off[engine].items():
            print(f"  {engine:>8} loop, {rate:>5} Hz control: "
                  f"{f['wall_per_sim_s'] * 1e3:7.1f} ms wall per simulated s "
                  f"(real-time factor {f['rtf']:6.1f}x, "
                  f"{f['us_per_step']:6.1f} us per control step)")
    c, p = off["compiled"]["1000"], off["python"]["1000"]
    print(f"  compiled / python at 1 kHz: {p['wall_s'] / c['wall_s']:.0f}x faster, "
          f"the same numbers (tests/test_compiled_loop.py); first run in this process "
          f"(with loading or compiling the module): "
          f"{off['compiled_first_call_s']:.2f} s; target >= {OFFLINE_RTF_TARGET:g}x real "
          f"time: {'met' if c['rtf'] >= OFFLINE_RTF_TARGET else 'NOT met'}")


def print_realtime_rounds(rounds: list[dict], rt: dict) -> None:
    """Each realtime loop's p99 round by round, next to its floor's."""
    for name in rt["loops"]:
        print(f"  {name} p99 by round: " + ", ".join(
            f"{100 * r['loops'][name]['jitter_p99_frac']:.1f} % (floor "
            f"{100 * r['jitter_floor'][name]['jitter_p99_frac']:.1f} %)"
            for r in rounds if r["loops"].get(name) and name in r["jitter_floor"]))
    print("  the median round of each loop:")


def print_realtime(rt: dict) -> None:
    print(f"realtime node graph, {rt['sim_s']:g} s at {rt['control_rate_hz']:g} Hz control "
          f"({rt['end_reason']}): simulated time / wall time {rt['sim_s'] / rt['wall_s']:.3f} "
          f"(the plant catches up missed ticks)")
    print("  CPU use per node (share of one core): "
          + ", ".join(f"{n} {100 * v:.0f} %"
                      for n, v in sorted(rt["cpu_share_per_node"].items(),
                                         key=lambda kv: -kv[1])))
    floors = rt.get("jitter_floor") or {}
    for name, st in rt["loops"].items():
        if not st or "jitter_p99_s" not in st:
            print(f"  {name}: no statistics reported")
            continue
        period = 1.0 / st["nominal_rate_hz"]
        floor = floors.get(name)
        print(f"  {name}: timer ticks at {st['achieved_rate_hz']:.1f} of "
              f"{st['nominal_rate_hz']:g} Hz, period error "
              f"p50 {1e6 * st['jitter_p50_s']:.0f} us, p99 {1e6 * st['jitter_p99_s']:.0f} us "
              f"({100 * st['jitter_p99_s'] / period:.1f} % of the period), "
              f"max {1e6 * st['jitter_max_s']:.0f} us")
        if floor:
            print(f"    floor (the same loop idle, same scheduling): p50 "
                  f"{1e6 * floor['jitter_p50_s']:.0f} us, p99 {1e6 * floor['jitter_p99_s']:.0f} us"
                  f" ({100 * floor['jitter_p99_frac']:.1f} %), max "
                  f"{1e6 * floor['jitter_max_s']:.0f} us; loop / floor at p99 "
                  f"{st['jitter_p99_s'] / floor['jitter_p99_s']:.2f}x")
        print(f"    target: rate held, p99 < {100 * JITTER_P99_TARGET:g} % of the period or "
              f"within {JITTER_OVER_FLOOR_TARGET:g}x of a floor above that: "
              f"{'met' if jitter_target_met(st, floor) else 'NOT met'}")
    lat = rt.get("odometry_to_command_latency_s") or {}
    if lat.get("count"):
        print(f"  odometry -> command latency: p50 {1e3 * lat['p50_s']:.2f} ms, "
              f"p99 {1e3 * lat['p99_s']:.2f} ms, "
              f"max {1e3 * lat['max_s']:.2f} ms ({lat['count']} commands)")


def print_campaigns(camp: dict, sizes: list[int]) -> None:
    """Each campaign size's wall time, rate (against the first size's) and peak memory."""
    for n, f in camp.items():
        rss = f["peak_rss_mib"]
        print(f"  N = {n:>5}: {f['wall_s']:7.1f} s wall, {f['runs_per_s']:7.2f} runs/s "
              f"({f['runs_per_s'] / camp[str(sizes[0])]['runs_per_s']:.1f}x "
              f"the N = {sizes[0]} rate); peak RSS {rss['main']:.0f} MiB main, "
              f"{rss['worker']:.0f} MiB largest worker")


def print_fault_campaign_ratio(ratio: float) -> None:
    """The faulted campaign's rate over the fault-free one's, against its target."""
    print(f"  with / without: {ratio:.2f}x (target >= {FAULT_CAMPAIGN_RATIO_TARGET:g}x: "
          f"{'met' if ratio >= FAULT_CAMPAIGN_RATIO_TARGET else 'NOT met'})")
