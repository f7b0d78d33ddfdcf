"""``scripts/bench.sh``: speed figures measured in one run on this machine, printed as ratios.

* lockstep: the full node graph (``heli_control.tools.launch_sil --mode
  lockstep``, no recorder, no analysis) flying the slalom at the default rates;
  wall time per control step from the monitor's first to last odometry
  (start-up excluded), next to the *floor*: the same three serial hops per step
  (plant → observer → controller → plant) as a bare rclpy chain
  (heli_control.tools.rclpy_floor) with the same message types, QoS and
  executor and no computation; their ratio; and each node's CPU time per step
  (/proc/<pid>/stat), which says where the rest goes;
* offline simulator: wall time per simulated second and real-time factor, at
  1 kHz and 200 Hz control (DOBC, slalom, disturbance on);
* realtime: the graph at its default rates (200 Hz control, 1 kHz plant); CPU use
  per node (share of one core) and the loop period-error percentiles the plant
  and the controller report, each next to its *floor*: the same periodic loop
  (heli_control.tools.jitter_floor) at the same rate, with the same scheduling,
  no ROS and no work;
* Monte Carlo throughput (runs per second) of
  :func:`heli_control.campaigns.runner.run_campaign` at N = 1, 1000, 10 000 runs (DOBC
  slalom, seed/wind/mass varied, all cores).

The graphs are measured in rounds (``--rounds``): floor, graph, floor, graph, ..., floor, each
graph run against the mean of the floor runs just before and after it, and the round with the
median ratio is reported (every round is kept in the JSON). The machine is shared: another
tenant's load changes what a step costs within minutes without showing in the load average, so
each round also prints a host probe (a fixed pure-Python loop's time per iteration).

Every ROS process runs on loopback only
(:func:`heli_control.graph.processes.keep_dds_local`) on a ROS_DOMAIN_ID of the
bench's own. Not a test: nothing here passes or fails, it prints what it
measured and whether the targets below (``*_TARGET``) were met.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import contextlib
import json
import math
import os
from pathlib import Path
import platform
import subprocess
import sys
import tempfile
import threading
import time

from heli_control.sim.campaign import COMPILED_CHUNK_RUNS
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.process_memory import retain_freed_memory
from heli_control.tools.host_probe import host_line, host_state
from heli_control.tools.soak import fly_graph, pids_of

#: A compiled run of the slalom takes a tenth of a second: best of at least this many, so that
#: an undisturbed one is among them on a shared machine.
COMPILED_REPEATS = 10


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


def machine() -> dict:
    return {"python": platform.python_version(), "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            **host_state()}


# -- ROS processes -------------------------------------------------------------

#: The targets the bench reports against.
FLOOR_RATIO_TARGET = 1.5        # lockstep step cost within 1.5x of the bare round-trip floor
OFFLINE_RTF_TARGET = 300.0      # one offline run at 1 kHz at least 300x faster than real time
JITTER_P99_TARGET = 0.10        # realtime p99 period error under 10 % of the period, or
JITTER_OVER_FLOOR_TARGET = 1.5  # within 1.5x of the floor's where the floor is above 10 %
#: Which node's scheduling each realtime loop's floor gets (graph.processes.scheduling).
LOOP_EXECUTABLES = {"plant_loop": "plant", "controller_loop": "controller"}
FLOOR_DURATION_S = 5.0
RATE_TOLERANCE = 0.02           # "holds its rates": achieved within 2 % of nominal
CAMPAIGN_RUNS_PER_S_TARGET = 33.0  # 10 000 runs of the 25 s slalom in 5 minutes
FAULT_CAMPAIGN_RATIO_TARGET = 0.5  # a faulted campaign at least half the fault-free one's rate
#: The fault of the bench's faulted campaign (the catalogue's).
FAULT_CAMPAIGN_FAULT = "gust_1_cos"


class CpusKeptAwake:
    """One busy process per CPU under SCHED_IDLE while in the ``with`` block, so no CPU ever goes
    idle: what the kernel's ``idle=poll`` (or a VM guest's cpuidle-haltpoll) does.

    On a virtual machine an idle virtual CPU halts, and the host wakes it on its next timer or
    interrupt when it gets to it: a loop that sleeps to its deadline then wakes late by up to
    milliseconds (docs/performance.md gives the idle loop's floor with and without these
    processes). SCHED_IDLE runs them only when nothing else wants the
    CPU, so they take no CPU from the stack, but they burn every idle cycle of the machine:
    ``--keep-cpus-awake`` only.
    """

    def __init__(self, count: int | None = None) -> None:
        self.count = count or os.cpu_count() or 1
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> "CpusKeptAwake":
        def lowest():
            try:
                os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
            except (OSError, AttributeError):
                os.nice(19)
        for _ in range(self.count):
            self.procs.append(subprocess.Popen(
                [sys.executable, "-c", "while True: pass"], preexec_fn=lowest,
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, start_new_session=True))
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.wait()
        self.procs = []


def ros_env(offset: int) -> dict:
    """os.environ for the bench's ROS processes: loopback only, a ROS_DOMAIN_ID of the bench's
    own."""
    from heli_control.graph.processes import keep_dds_local
    env = dict(os.environ)
    keep_dds_local(env)
    # 1..100, offset from the shell's (scripts/_env.sh) or the test session's domain, as
    # tests/ros_env.py does
    base = int(os.environ.get("ROS_DOMAIN_ID") or os.getpid() % 100)
    env["ROS_DOMAIN_ID"] = str(1 + (base + offset) % 100)
    return env


def cpu_seconds(pid: int) -> float | None:
    """utime + stime of a process (/proc/<pid>/stat), or None once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            # after "pid (comm)": comm may hold spaces
            fields = fh.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class CpuSampler(threading.Thread):
    """Samples the CPU time of named processes every ``period_s``.

    Processes exit at the end of a run, so the totals are taken while they live. ``pids`` is a
    dict or a callable giving one (or None yet).
    """

    def __init__(self, pids, period_s: float = 0.1):
        super().__init__(daemon=True)
        self.pids, self.period_s = pids, period_s
        self.samples: list[tuple[float, dict[str, float]]] = []
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            pids = self.pids() if callable(self.pids) else self.pids
            if pids:
                now = time.time()
                cpu = {n: c for n, p in pids.items() if (c := cpu_seconds(p)) is not None}
                self.samples.append((now, cpu))
            self._halt.wait(self.period_s)

    def stop(self) -> None:
        self._halt.set()
        self.join()

    def rates(self, t0: float, t1: float) -> dict[str, float]:
        """CPU seconds per wall second of each process over [t0, t1], between the samples that
        bracket it (the last at or before t0, the first at or after t1; inner ones where the
        process was gone)."""
        out = {}
        names = set().union(*(c for _, c in self.samples)) if self.samples else set()
        for n in sorted(names):
            pts = [(t, c[n]) for t, c in self.samples if n in c]
            before = [p for p in pts if p[0] <= t0]
            after = [p for p in pts if p[0] >= t1]
            a = before[-1] if before else next((p for p in pts if p[0] > t0), None)
            b = after[0] if after else next((p for p in reversed(pts) if p[0] < t1), None)
            if a is not None and b is not None and b[0] > a[0]:
                out[n] = (b[1] - a[1]) / (b[0] - a[0])
        return out


def run_graph(mode: str, duration_s: float, workdir: Path, env: dict,
              extra: list[str] | None = None,
              timeout_s: float | None = None) -> tuple[dict, dict[str, float], float]:
    """Fly the node graph with heli_control.tools.launch_sil; (metrics.json, CPU share per node
    during the run, wall of the run).

    The run's window is the monitor's first to last odometry: it ends when metrics.json is
    written (its mtime) and lasts ``wall_time_s``; CPU is counted inside it only, so start-up is
    excluded.
    """
    out = workdir / mode
    sampler = CpuSampler(pids_of(out))
    options = ["--mode", mode, "--no-record", "--duration", f"{duration_s:g}", *(extra or [])]
    if timeout_s:
        options += ["--timeout", f"{timeout_s:g}"]
    t0 = time.time()
    m = fly_graph(options, out, env, workdir / f"{mode}_launcher.log", [sampler])
    end = (out / "metrics.json").stat().st_mtime
    rates = sampler.rates(end - m["wall_time_s"], end)
    return m, rates, time.time() - t0


def lockstep_figures(duration_s: float, workdir: Path) -> dict:
    m, cpu_rate, total_wall = run_graph("lockstep", duration_s, workdir, ros_env(81))
    steps = m["samples_recorded"] - 1   # round trips between the first and the last odometry
    step_us = 1e6 * m["wall_time_s"] / steps
    return {"sim_s": m["sim_time_s"], "wall_s": m["wall_time_s"], "steps": steps,
            "end_reason": m["end_reason"], "control_rate_hz": m["control_rate_hz"],
            "rtf": m["sim_time_s"] / m["wall_time_s"], "step_us": step_us,
            "total_wall_s": total_wall,
            # CPU share of one core x wall per step = CPU time per step, node by node
            "cpu_us_per_step": {n: r * step_us for n, r in cpu_rate.items()}}


def floor_figures(steps: int, warmup: int, workdir: Path, timeout_s: float = 30.0) -> dict:
    """The bare rclpy round-trip chain (heli_control.tools.rclpy_floor): wall and CPU time per
    step."""
    from heli_control.graph.processes import (
        DEFAULT_RT_PRIORITY,
        realtime_priority_allowed,
        scheduling,
        stop_all,
    )
    env = ros_env(83)
    # The same scheduling as the graph's chain (plant, observer, controller: SCHED_FIFO where
    # permitted), so the ratio compares like with like.
    prio = realtime_priority_allowed(DEFAULT_RT_PRIORITY)
    out = workdir / "floor"
    out.mkdir(parents=True, exist_ok=True)
    result = out / "result.json"
    result.unlink(missing_ok=True)
    base = [sys.executable, "-m", "heli_control.tools.rclpy_floor", "--role"]
    procs: dict[str, subprocess.Popen] = {}
    # A copy taken in one step (the sampler's thread reads while this one starts the roles).
    sampler = CpuSampler(lambda: {n: p.pid for n, p in list(procs.items())})
    sampler.start()
    try:
        for role, more in (("observer", []), ("controller", []),
                           ("plant", ["--steps", str(steps), "--warmup", str(warmup),
                                      "--result", str(result), "--timeout", f"{timeout_s:g}"])):
            log = open(out / f"{role}.log", "w")
            procs[role] = subprocess.Popen([*base, role, *more], env=env, stdout=log,
                                           stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                           start_new_session=True,
                                           preexec_fn=scheduling(role, "lockstep", prio))
        try:
            code = procs["plant"].wait(timeout=timeout_s + 60.0 + steps * 0.05)
        except subprocess.TimeoutExpired:
            code = None
    finally:
        sampler.stop()
        stop_all(procs, grace_s=3.0)
    if code != 0 or not result.exists():
        raise RuntimeError(f"floor chain failed (plant role exit code {code}); see {out}")
    r = json.loads(result.read_text())
    cpu_rate = sampler.rates(*r["window_time_s"])
    return {"steps": r["steps"], "warmup": r["warmup"], "wall_s": r["wall_s"],
            "step_us": r["step_us"],
            "cpu_us_per_step": {n: v * r["step_us"] for n, v in cpu_rate.items()},
            "sched_fifo_priority": prio}


def realtime_figures(duration_s: float, workdir: Path) -> dict:
    m, cpu_rate, total_wall = run_graph("realtime", duration_s, workdir, ros_env(85))
    loops = {name: m.get(name) for name in ("plant_loop", "controller_loop")}
    return {"sim_s": m["sim_time_s"], "wall_s": m["wall_time_s"], "end_reason": m["end_reason"],
            "control_rate_hz": m["control_rate_hz"], "total_wall_s": total_wall,
            "cpu_share_per_node": cpu_rate, "loops": loops,
            "odometry_to_command_latency_s": m.get("odometry_to_command_latency_s"),
            "stale_ticks": (m.get("plant_end") or {}).get("stale_ticks")}


def realtime_loop_rates() -> dict[str, float]:
    """The realtime loops' nominal rates (Hz) at the default parameters: the plant's integration
    clock and the control rate (heli_msgs_py/config/realtime.yaml over timing.yaml)."""
    from heli_msgs_py.params.stack_files import REALTIME_FILE, yaml_defaults
    from heli_msgs_py.params.timing import TimingConfig
    rt = yaml_defaults(*REALTIME_FILE, "timing.")
    return {"plant_loop": float(rt.get("plant_rate_hz", TimingConfig.plant_rate_hz)),
            "controller_loop": float(rt.get("control_rate_hz", TimingConfig.control_rate_hz))}


def jitter_floor_figures(rates_hz: dict[str, float],
                         duration_s: float = FLOOR_DURATION_S) -> dict:
    """Per realtime loop, the period statistics of an idle PeriodicLoop at its nominal rate,
    in a process scheduled as the loop's node is (SCHED_FIFO where permitted)."""
    from heli_control.graph.processes import (
        DEFAULT_RT_PRIORITY,
        realtime_priority_allowed,
        scheduling,
    )
    prio = realtime_priority_allowed(DEFAULT_RT_PRIORITY)
    out = {}
    for name, rate_hz in rates_hz.items():
        cmd = [sys.executable, "-m", "heli_control.tools.jitter_floor",
               "--rate-hz", f"{rate_hz:g}", "--duration", f"{duration_s:g}"]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=duration_s * 3 + 30,
                           preexec_fn=scheduling(LOOP_EXECUTABLES[name], "realtime", prio))
        if r.returncode != 0:
            raise RuntimeError(f"jitter floor at {rate_hz:g} Hz: {r.stderr.strip()}")
        out[name] = {**json.loads(r.stdout), "sched_fifo_priority": prio}
    return out


def jitter_target_met(st: dict, floor: dict | None) -> bool:
    """Rate held and p99 < JITTER_P99_TARGET of the period, or within JITTER_OVER_FLOOR_TARGET
    of the floor where the floor's own p99 is above that."""
    held = abs(st["achieved_rate_hz"] / st["nominal_rate_hz"] - 1.0) <= RATE_TOLERANCE
    if st["jitter_p99_frac"] < JITTER_P99_TARGET:
        return held
    return (held and floor is not None and floor["jitter_p99_frac"] >= JITTER_P99_TARGET
            and st["jitter_p99_s"] <= JITTER_OVER_FLOOR_TARGET * floor["jitter_p99_s"])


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


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="scripts/bench.sh",
        description="Benchmarks (printed as ratios; not a test). Default run: about 10 minutes "
                    "on 2 idle cores (3 rounds of each graph, then the 10 000-run campaign); "
                    "shorter: --lockstep-duration 5 --campaign-sizes 1,100 --duration 5 "
                    "--rounds 1 --repeats 1.")
    ap.add_argument("--duration", type=float, default=25.0,
                    help="simulated seconds per offline run")
    ap.add_argument("--rounds", type=int, default=3,
                    help="rounds of the lockstep graph and of the realtime graph, each run "
                         "between two runs of its floor; the median round is reported")
    ap.add_argument("--repeats", type=int, default=2,
                    help="best of N: offline Python runs; compiled offline runs: best of at "
                         f"least {COMPILED_REPEATS}")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    ap.add_argument("--campaign-sizes", default="1,1000,10000",
                    help="Monte Carlo N values ('' to skip)")
    ap.add_argument("--campaign-duration", type=float, default=25.0,
                    help="simulated seconds per campaign run")
    ap.add_argument("--fault-campaign", type=int, default=1000, metavar="N",
                    help=f"runs of the campaign flown with and without {FAULT_CAMPAIGN_FAULT} "
                         "(--vary seed,wind), their rates compared (0 to skip)")
    ap.add_argument("--lockstep-duration", type=float, default=25.0,
                    help="simulated seconds of the lockstep graph run (1 kHz: 1000 steps per s; "
                         "0 to skip)")
    ap.add_argument("--floor-steps", type=int, default=5000,
                    help="timed round trips of the rclpy floor (0 to skip)")
    ap.add_argument("--floor-warmup", type=int, default=500,
                    help="untimed round trips before them")
    ap.add_argument("--realtime-duration", type=float, default=10.0,
                    help="seconds of the realtime graph run (0 to skip)")
    ap.add_argument("--jitter-floor-duration", type=float, default=FLOOR_DURATION_S,
                    help="seconds of each realtime loop's floor (the idle loop)")
    ap.add_argument("--keep-cpus-awake", action="store_true",
                    help="during the realtime rounds (floors and graphs), one busy process per "
                         "CPU at the lowest priority (SCHED_IDLE), so no CPU halts when idle: "
                         "on a virtual machine, a halted CPU's wake-up is what the idle loop's "
                         "floor is made of (burns the machine's idle time; off by default)")
    ap.add_argument("--soak", type=float, default=0.0, metavar="SECONDS",
                    help="instead of the figures above: fly the realtime graph (hover, "
                         "recorded) this long and report each node's RSS slope, each loop's "
                         "p99 in its first and last minute and whether the bag reads back "
                         "(heli_control.tools.soak; 1800 for the documented 30-minute soak)")
    ap.add_argument("--skip-offline", action="store_true",
                    help="do not measure the offline simulator")
    ap.add_argument("--workdir", metavar="DIR",
                    help="where the runs and their logs go (default: a temporary directory, "
                         "removed at the end)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    for name in ("duration", "campaign_duration", "lockstep_duration", "realtime_duration",
                 "jitter_floor_duration", "soak"):
        if getattr(args, name) < 0:
            print(f"error: --{name.replace('_', '-')} must be >= 0", file=sys.stderr)
            return 2
    if args.rounds < 1 or args.repeats < 1 or args.floor_steps < 0 or args.floor_warmup < 0:
        print("error: --rounds and --repeats must be >= 1, --floor-steps and --floor-warmup "
              ">= 0", file=sys.stderr)
        return 2
    figures: dict = {"machine": machine()}
    print(f"machine: {figures['machine']['cpus']} cores, {host_line(figures['machine'])} at "
          "start (shared with other jobs: timings are noisy, read the ratios)")
    with tempfile.TemporaryDirectory(prefix="heli_bench_") as tmp:
        workdir = Path(args.workdir).resolve() if args.workdir else Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        code = (measure_soak(args.soak, workdir, figures) if args.soak > 0
                else measure(args, workdir, figures))
    end = host_state()
    figures["machine"]["load_average_end"] = end["load_average"]
    figures["machine"]["probe_ns_per_iteration_end"] = end["probe_ns_per_iteration"]
    print(f"machine at the end: {host_line(end)}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(figures, fh, indent=2)
        print(f"wrote {args.json}")
    return code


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


def lockstep_rounds(args, workdir: Path) -> list[dict]:
    """Floor, graph, floor, graph, ..., floor: each graph run between two floor runs, so that
    its ratio compares it with what rclpy cost on this machine at that moment."""
    rounds = []
    before = floor_figures(args.floor_steps, args.floor_warmup, workdir)
    for i in range(args.rounds):
        host = host_state()
        print(f"  lockstep round {i + 1} of {args.rounds}: {host_line(host)}", flush=True)
        ls = lockstep_figures(args.lockstep_duration, workdir)
        after = floor_figures(args.floor_steps, args.floor_warmup, workdir)
        fl = floor_between(before, after)
        rounds.append({"lockstep": ls, "floor": fl, "ratio": ls["step_us"] / fl["step_us"],
                       "host": host})
        before = after
    return rounds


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


def measure(args, workdir: Path, figures: dict) -> int:
    """Every figure asked for, into ``figures``; 1 if a ROS run failed (the others are still
    measured)."""
    code = measure_lockstep(args, workdir, figures)
    if not args.skip_offline:
        measure_offline(args, figures)
    figures.setdefault("offline_rtf_1khz", None)
    code = measure_realtime(args, workdir, figures) or code
    sizes = [int(v) for v in args.campaign_sizes.split(",") if v]
    if sizes:
        measure_campaigns(sizes, args.campaign_duration, figures)
    figures.setdefault("campaign_runs_per_s", None)
    if args.fault_campaign > 0:
        measure_fault_campaign(args.fault_campaign, args.campaign_duration, figures)
    figures.setdefault("fault_campaign", None)
    return code


def measure_lockstep(args, workdir: Path, figures: dict) -> int:
    """The lockstep graph against its rclpy floor, into ``figures``; 1 if a run failed."""
    code = 0
    ls = fl = None
    # --rounds rounds, each graph run between two floor runs; the headline is the round with the
    # median ratio, and every round is kept in the JSON. On a shared machine the host's own load
    # moves both within minutes: a ratio to a floor measured at once says what the stack adds,
    # and the median says it without picking the luckiest run.
    if args.lockstep_duration > 0 and args.floor_steps > 0:
        print(f"lockstep graph and its floor, {args.rounds} rounds:")
        try:
            rounds = figures["lockstep_rounds"] = lockstep_rounds(args, workdir)
            mid = median_round(rounds, lambda r: r["ratio"])
            ls, fl = figures["lockstep"], figures["floor"] = mid["lockstep"], mid["floor"]
            print("  ratios by round: " + ", ".join(
                f"{r['lockstep']['step_us']:.0f} / {r['floor']['step_us']:.0f} us = "
                f"{r['ratio']:.2f}x" for r in rounds) + "; the median round:")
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
        except RuntimeError as exc:
            print(f"lockstep or floor: {exc}", file=sys.stderr)
            code = 1
    print_lockstep(ls, fl)
    figures["lockstep_rtf"] = ls["rtf"] if ls else None
    figures["lockstep_step_us"] = ls["step_us"] if ls else None
    figures["floor_step_us"] = fl["step_us"] if fl else None
    figures["lockstep_over_floor"] = ls["step_us"] / fl["step_us"] if ls and fl else None
    return code


def measure_offline(args, figures: dict) -> None:
    """The offline loops' speed (compiled and Python, two rates), into ``figures``."""
    print(f"offline simulator, DOBC slalom {args.duration:g} s, best of "
          f"{offline_repeats('compiled', args.repeats)} (compiled) and "
          f"{offline_repeats('python', args.repeats)} (python):")
    # In a process of its own: it keeps freed memory (as an engine process does), which
    # would otherwise stay in this one and count in the campaigns' peak memory below.
    with ProcessPoolExecutor(1) as pool:
        off = pool.submit(offline_figures, args.duration, args.repeats).result()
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
    figures["offline"] = off
    figures["offline_rtf_1khz"] = c["rtf"]     # simulate()'s default engine
    figures["offline_rtf_1khz_python"] = p["rtf"]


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
            for name in rt["loops"]:
                print(f"  {name} p99 by round: " + ", ".join(
                    f"{100 * r['loops'][name]['jitter_p99_frac']:.1f} % (floor "
                    f"{100 * r['jitter_floor'][name]['jitter_p99_frac']:.1f} %)"
                    for r in rounds if r["loops"].get(name) and name in r["jitter_floor"]))
            print("  the median round of each loop:")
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
    for n, f in camp.items():
        rss = f["peak_rss_mib"]
        print(f"  N = {n:>5}: {f['wall_s']:7.1f} s wall, {f['runs_per_s']:7.2f} runs/s "
              f"({f['runs_per_s'] / camp[str(sizes[0])]['runs_per_s']:.1f}x "
              f"the N = {sizes[0]} rate); peak RSS {rss['main']:.0f} MiB main, "
              f"{rss['worker']:.0f} MiB largest worker")
    figures["campaign"] = camp
    figures["campaign_runs_per_s"] = {n: f["runs_per_s"] for n, f in camp.items()}


def measure_fault_campaign(runs: int, duration_s: float, figures: dict) -> None:
    """The same campaign (``--vary seed,wind``, DOBC) without and with the catalogue's
    FAULT_CAMPAIGN_FAULT, on the compiled engine: each one's rate and their ratio."""
    import tempfile

    from heli_control.campaigns.runner import run_campaign
    print(f"Monte Carlo campaign with a fault, {runs} runs of the DOBC slalom {duration_s:g} s, "
          f"--vary seed,wind, without and with {FAULT_CAMPAIGN_FAULT}:")
    rates = {}
    for fault in ("none", FAULT_CAMPAIGN_FAULT):
        with tempfile.TemporaryDirectory(prefix="heli_bench_campaign_") as tmp:
            t0 = time.perf_counter()
            res = run_campaign(runs, ["dobc"], ["seed", "wind"], duration_s=duration_s,
                               progress=False, out=tmp, faults=(fault,))
            rates[fault] = res.runs / (time.perf_counter() - t0)
        print(f"  {fault:>12}: {rates[fault]:7.2f} runs/s")
    ratio = rates[FAULT_CAMPAIGN_FAULT] / rates["none"]
    print(f"  with / without: {ratio:.2f}x (target >= {FAULT_CAMPAIGN_RATIO_TARGET:g}x: "
          f"{'met' if ratio >= FAULT_CAMPAIGN_RATIO_TARGET else 'NOT met'})")
    figures["fault_campaign"] = {"runs": runs, "fault": FAULT_CAMPAIGN_FAULT,
                                 "runs_per_s": rates, "ratio": ratio}


if __name__ == "__main__":
    sys.exit(main())
