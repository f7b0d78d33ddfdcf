"""``scripts/analyze.sh BAG [BAG2 ...] --out DIR``: metrics, figures and a report from bags
alone.

For each bag it decodes the recorded messages (the stack's own codecs on the
stack's message types), takes the run's parameters from the recorded
``run/params`` topic (else the bag's ``heli_sil`` MCAP metadata record, else
``run_params.yaml`` beside the bag), and rebuilds the run's time series the way
the run monitor does: one row per odometry stamp that has its command and true
disturbance, the controller's reference recomputed from the first state, the
same end conditions. The metrics are :func:`heli_control.sim.run_files.run_metrics`
of those series (the keys of metrics.json).

Timing, from the bag's log times (DDS reception, recorder's system clock),
publish times (DDS source timestamps, publisher's system clock) and header
stamps (simulated time):

* per topic: messages, achieved rate (wall and simulated), inter-arrival gaps
  (median, p99, max, count of gaps > 3x the median), stamps missing on the
  control grid, transport latency (log - publish time), and "stamp lag":
  log time - header stamp, relative to the first odometry sample (how far
  behind the simulated clock, aligned at t = 0, each message arrived);
* per sample: odometry(t_k) to the first message stamped t_k on each of
  reference, estimate, command: the graph's hop latencies as the recorder saw
  them.

Writes DIR/report.md, DIR/fig3_position.png ... fig6_disturbance.png (paper
Figures 3-6, one curve per bag, each fault window shaded), fig7_sensors.png (a run's sensors
against its truth) and, for runs flown on the state estimate, fig8_estimate_error.png (the
estimate's error against the truth), DIR/metrics_<label>.json and
DIR/timing_<label>.json. A run's fault windows are its metrics' ``fault_windows`` (from the
fault events the plant recorded), else those of the ``metrics.json`` beside the bag.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np

from heli_control.recording import bag_format, bag_reader, bag_schemas
from heli_control.recording.run_record import NoCompleteSample, rebuild_run
from heli_control.recording.sample_spool import Series
from heli_control.sim.config import RunConfig, default_parameter_files
from heli_control.sim.run_files import run_metrics
from heli_control.sim.run_result import RunResult
from heli_msgs_py.params.param_file import merge_parameter_files
from heli_msgs_py.wire import cdr, codecs, sensor_codecs, topics

RUN_PARAMS = "run/params"
#: Topics decoded from their serialized bytes, as the nodes' raw subscriptions read them
#: (heli_msgs_py.wire.codecs: the same values and checks as from rclpy's messages,
#: tests/test_cdr.py) rather than through rclpy's deserialisation, ~10x dearer per message.
RAW_DECODED = (topics.ODOMETRY, topics.ODOMETRY_TRUE, topics.ODOMETRY_FILTERED, topics.COMMAND,
               topics.DISTURBANCE_TRUE, topics.DISTURBANCE_ESTIMATE, topics.REFERENCE)
#: Topics whose messages are stamped with the odometry sample they answer. Not the reference:
#: it is a horizon of future points (chunks ahead in lockstep, a rolling horizon in realtime),
#: published ahead of the odometry.
ANSWERS = (topics.ODOMETRY_FILTERED, topics.DISTURBANCE_ESTIMATE, topics.COMMAND,
           topics.DISTURBANCE_TRUE)


#: The sensor topics the report draws (Figure 7), by the name of their rows in BagRun.sensors.
SENSOR_DECODERS = {topics.IMU: "imu", topics.GNSS_FIX: "gnss_fix",
                   topics.BAROMETER: "barometer", topics.MAGNETOMETER: "magnetometer"}
SENSOR_DECODE = {topics.IMU: sensor_codecs.decode_imu,
                 topics.GNSS_FIX: sensor_codecs.decode_navsatfix,
                 topics.BAROMETER: sensor_codecs.decode_fluid_pressure,
                 topics.MAGNETOMETER: sensor_codecs.decode_magnetic_field}


@dataclass
class TopicTimes:
    """Per-message times of one topic (ns): log, publish, header stamp (None where there is
    none)."""

    log: list[int] = field(default_factory=list)
    pub: list[int] = field(default_factory=list)
    stamp: list[int | None] = field(default_factory=list)


@dataclass
class BagRun:
    """One bag read back: its parameters, configuration and the run rebuilt from its messages."""

    path: Path
    label: str
    params: dict[str, Any]
    cfg: RunConfig
    mode: str
    namespace: str
    result: RunResult
    metrics: dict[str, Any]
    times: dict[str, TopicTimes]
    # (n, 12) reference as received on the wire, at result.t (NaN where missing)
    ref_rx: np.ndarray
    timing: dict[str, Any] = field(default_factory=dict)
    decode_errors: dict[str, int] = field(default_factory=dict)
    # the run's fault windows (heli_control.sim.fault_windows), shaded on the figures
    fault_windows: list[dict] = field(default_factory=list)
    # each sensor's messages: name -> rows [stamp s, values as the models give them]
    sensors: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class Analysis:
    """What :func:`analyze` wrote: the runs it read, the report, the figures, and how long it
    took."""

    runs: list[BagRun]
    report: Path
    figures: list[Path]
    seconds: float


# --------------------------------------------------------------------------
# Decoding

def _topic_name(namespace: str, rel: str) -> str:
    if rel.startswith("/"):
        return rel
    return (namespace.rstrip("/") + "/" + rel) if namespace.strip("/") else "/" + rel


def _find(available, namespace: str, rel: str) -> str | None:
    want = _topic_name(namespace, rel)
    if want in available:
        return want
    if rel == topics.CLOCK:  # remapped per vehicle by tools/launch_sil --namespace
        alt = _topic_name(namespace, "clock")
        if alt in available:
            return alt
    cands = [t for t in available if t.endswith("/" + rel.lstrip("/"))]
    return cands[0] if len(cands) == 1 else None


def _params_from(bag: Path, first_run_params: str | None) -> tuple[dict, str]:
    """(flattened parameters, namespace) of the recorded run."""
    if first_run_params:
        info = json.loads(first_run_params)
        return info["parameters"], info.get("namespace", "/")
    meta = bag_reader.run_metadata(bag)
    if "run_params" in meta:
        return json.loads(meta["run_params"]), meta.get("namespace", "/")
    side = Path(bag).parent / "run_params.yaml"
    if side.is_file():
        return merge_parameter_files([*default_parameter_files(), side]), "/"
    raise bag_format.BagError(f"{bag}: no run parameters (no run/params topic, no heli_sil "
                              f"metadata, no run_params.yaml beside it)")


def load_bag(bag: str | Path, label: str | None = None) -> BagRun:
    """Decode a bag and rebuild the run's series and metrics from its messages alone."""
    bag = Path(bag)
    info = bag_reader.topics_of(bag)
    params, namespace = _params_from(bag, _run_params_text(bag, info))
    cfg = RunConfig.from_parameters(params)
    mode = str(params.get("timing.mode", "lockstep"))
    names = {rel: _find(info, namespace, rel) for rel in
             (topics.ODOMETRY, topics.ODOMETRY_TRUE, topics.ODOMETRY_FILTERED, topics.COMMAND,
              topics.DISTURBANCE_TRUE, topics.DISTURBANCE_ESTIMATE, topics.REFERENCE,
              topics.PLANT_STATUS, topics.CONTROLLER_STATUS, topics.CLOCK, topics.TF,
              *SENSOR_DECODERS)}
    if names[topics.ODOMETRY] is None or names[topics.COMMAND] is None:
        raise bag_format.BagError(f"{bag}: no odometry/command topics "
                                  f"(it has {', '.join(sorted(info))})")
    got = _BagContents(info, names)
    for topic, _, m in bag_reader.iter_messages(bag, log_time_order=False):   # reception order
        got.take(topic, m)
    odom_log = got.times[names[topics.ODOMETRY]].log
    wall = (odom_log[-1] - odom_log[0]) * 1e-9 if len(odom_log) > 1 else 0.0
    # flown on the estimate: the estimator's odometry/filtered, its errors in the metrics
    estimated = names[topics.ODOMETRY_FILTERED] is not None or cfg.state_source == "estimate"
    try:
        result, extra = rebuild_run(
            cfg, mode, Series.from_dict(got.x, 12), Series.from_dict(got.u, 4),
            Series.from_dict(got.d_true, 6), Series.from_dict(got.d_hat, 6), got.plant_final,
            got.controller_status, wall,
            x_estimate=Series.from_dict(got.x_estimate, 12) if estimated else None)
    except NoCompleteSample as exc:
        raise bag_format.BagError(f"{exc} in {bag}") from exc
    metrics = run_metrics(result, mode)
    metrics.update(extra)
    rx = np.array([got.ref_rx.get(s, np.full(12, np.nan))
                   for s in _stamps_of(result, cfg)]).reshape(-1, 12)
    run = BagRun(bag, label or "", params, cfg, mode, namespace, result, metrics, got.times, rx,
                 decode_errors=got.errors,
                 fault_windows=metrics.get("fault_windows") or _windows_beside(bag),
                 sensors={name: np.array(rows) for name, rows in got.sensors.items() if rows})
    run.timing = timing_analysis(run, names)
    return run


def _windows_beside(bag: Path) -> list[dict]:
    """The ``fault_windows`` of the metrics.json beside the bag (a run directory's), for a bag
    whose plant recorded no fault events; [] if there is none."""
    side = Path(bag).parent / "metrics.json"
    try:
        windows = json.loads(side.read_text()).get("fault_windows") or []
    except (OSError, ValueError, AttributeError):
        return []
    return [w for w in windows if isinstance(w, dict) and "start_s" in w and "fault" in w]


def _run_params_text(bag: Path, info: dict) -> str | None:
    """The run/params message of a bag (it says the namespace), or None."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String
    rp_topic = next((t for t in info if t.endswith("/" + RUN_PARAMS)), None)
    if rp_topic:
        for _, _, m in bag_reader.iter_messages(bag, [rp_topic]):
            return deserialize_message(m.data, String).data
    return None


class _BagContents:
    """What a bag's messages say, taken one at a time: each series by stamp, the plant's final
    status, the controller's last status, every topic's times and the messages not used."""

    def __init__(self, info: dict, names: dict) -> None:
        self.names = names
        self.by_topic = {v: k for k, v in names.items() if v is not None}
        self.classes = {t: bag_schemas.message_class(ti.msgtype) for t, ti in info.items()}
        self.x: dict[int, np.ndarray] = {}
        self.u: dict[int, np.ndarray] = {}
        self.d_true: dict[int, np.ndarray] = {}
        self.d_hat: dict[int, np.ndarray] = {}
        self.x_estimate: dict[int, np.ndarray] = {}
        self.ref_rx: dict[int, np.ndarray] = {}
        self.plant_final = None
        self.controller_status: dict = {}
        self.sensors: dict[str, list[np.ndarray]] = {n: [] for n in SENSOR_DECODERS.values()}
        self.times: dict[str, TopicTimes] = {t: TopicTimes() for t in info}
        self.errors: dict[str, int] = {}
        # counted, not decoded: /tf is one transform per odometry sample (tests/test_tf.py)
        self.timing_only = {t for t, ti in info.items() if ti.msgtype in (
            "std_msgs/msg/Float64MultiArray", "tf2_msgs/msg/TFMessage")}

    def take(self, topic: str, m) -> None:
        """One message of the bag (an MCAP message on ``topic``)."""
        from rclpy.serialization import deserialize_message
        tt = self.times[topic]
        tt.log.append(m.log_time)
        tt.pub.append(m.publish_time)
        if topic in self.timing_only:
            tt.stamp.append(None)
            return
        rel = self.by_topic.get(topic)
        if rel in RAW_DECODED and m.data[:4] == cdr.ENCAPSULATION:
            msg = m.data            # plain little-endian CDR: read directly
        else:
            msg = deserialize_message(m.data, self.classes[topic])
        stamp = None
        try:
            stamp = self._decode(rel, msg)
        except (codecs.MessageError, ValueError) as exc:
            self.errors[topic] = self.errors.get(topic, 0) + 1
            if self.errors[topic] == 1:
                print(f"warning: {topic}: message not used: {exc}", file=sys.stderr)
        tt.stamp.append(stamp)

    def _decode(self, rel: str | None, msg) -> int | None:
        """Keep what ``msg`` (on the stack's topic ``rel``) says; its stamp, or None."""
        if rel in (topics.ODOMETRY, topics.ODOMETRY_TRUE):
            stamp, v = codecs.decode_odometry_any(msg)
            # With sensor faults the bag has the truth too: metrics on it, not on what the
            # sensors gave.
            if rel == topics.ODOMETRY_TRUE or self.names[topics.ODOMETRY_TRUE] is None:
                self.x[stamp] = v
            return stamp
        if rel == topics.ODOMETRY_FILTERED:
            stamp, v = codecs.decode_odometry_any(msg)
            self.x_estimate[stamp] = v
            return stamp
        if rel == topics.COMMAND:
            stamp, v = codecs.decode_command(msg)
            self.u[stamp] = v
            return stamp
        if rel in (topics.DISTURBANCE_TRUE, topics.DISTURBANCE_ESTIMATE):
            stamp, v = codecs.decode_disturbance(msg)
            (self.d_true if rel == topics.DISTURBANCE_TRUE else self.d_hat)[stamp] = v
            return stamp
        if rel == topics.REFERENCE:
            stamp = codecs.header_stamp(msg, "reference")
            for s, a in codecs.decode_reference(msg):
                self.ref_rx.setdefault(s, a)
            return stamp
        if rel == topics.CLOCK:
            return codecs.ns_from_stamp(msg.clock)
        if rel in SENSOR_DECODERS:
            reading = SENSOR_DECODE[rel](msg)
            self.sensors[SENSOR_DECODERS[rel]].append(
                np.concatenate(([reading.stamp_ns * 1e-9], reading.values)))
            return reading.stamp_ns
        if rel == topics.PLANT_STATUS:
            st = json.loads(msg.data)
            if st.get("state") in topics.PLANT_FINAL_STATES:
                self.plant_final = st
            return None
        if rel == topics.CONTROLLER_STATUS:
            self.controller_status = json.loads(msg.data)
            return None
        return codecs.ns_from_stamp(msg.header.stamp) if hasattr(msg, "header") else None


def _stamps_of(result: RunResult, cfg: RunConfig) -> list[int]:
    period = cfg.control_period_ns
    return [int(round(t * 1e9 / period)) * period for t in result.t]


# --------------------------------------------------------------------------
# Timing

def _stats_ms(v: np.ndarray) -> dict | None:
    if v.size == 0:
        return None
    return {"median": float(np.median(v)), "p99": float(np.percentile(v, 99)),
            "max": float(np.max(v)), "mean": float(np.mean(v))}


def timing_analysis(run: BagRun, names: dict[str, str | None]) -> dict[str, Any]:
    """The run's timing (timing_<label>.json): per topic, per hop from the odometry, the /tf
    count and the real-time factor."""
    odom = names.get(topics.ODOMETRY)
    ot = run.times[odom]
    offset, odom_log = _odometry_log_times(ot)
    per_topic = {topic: _topic_timing(tt, run.cfg.control_period_ns,
                                      topic == names.get(topics.REFERENCE), offset)
                 for topic, tt in sorted(run.times.items())}
    out = {"per_topic": per_topic, "odometry_to": _hop_latencies(run, names, odom_log)}
    tf = names.get(topics.TF)
    if tf is not None:
        n_tf, n_odom = len(run.times[tf].log), len(ot.log)
        out["tf"] = {"messages": n_tf, "odometry_messages": n_odom,
                     "one_per_odometry": n_tf == n_odom}
    if len(ot.log) > 1 and len(run.result.t) > 1:
        wall = (max(ot.log) - min(ot.log)) * 1e-9
        out["real_time_factor"] = (float(run.result.t[-1] - run.result.t[0]) / wall
                                   if wall > 0 else None)
    return out


def _odometry_log_times(ot: TopicTimes) -> tuple[int | None, dict[int, int]]:
    """(log time - stamp of the earliest odometry stamp, or None without stamps; the first log
    time of each odometry stamp)."""
    o_st = [(s, lg) for s, lg in zip(ot.stamp, ot.log) if s is not None]
    offset = min(o_st)[1] - min(o_st)[0] if o_st else None
    odom_log = {}
    for s, lg in o_st:
        odom_log.setdefault(s, lg)
    return offset, odom_log


def _topic_timing(tt: TopicTimes, period: int, horizon: bool,
                  offset: int | None) -> dict[str, Any]:
    """One topic's messages, rates, gaps, missing stamps, transport latency and stamp lag
    (``horizon``: the reference, whose stamps are not one per control period)."""
    log = np.asarray(tt.log, dtype=np.int64)
    order = np.argsort(log, kind="stable")
    log = log[order]
    pub = np.asarray(tt.pub, dtype=np.int64)[order]
    d: dict[str, Any] = {"messages": int(log.size)}
    if log.size > 1:
        span = (log[-1] - log[0]) * 1e-9
        gaps = np.diff(log) * 1e-6
        med = float(np.median(gaps))
        d.update({"wall_span_s": span,
                  "rate_hz": (log.size - 1) / span if span > 0 else None,
                  "gap_ms": _stats_ms(gaps),
                  "gaps_over_3x_median": int(np.sum(gaps > 3 * med)) if med > 0 else 0})
    d["transport_latency_ms"] = _stats_ms((log - pub) * 1e-6)
    st = np.array([s for s in tt.stamp if s is not None], dtype=np.int64)
    if st.size > 1:
        sst = np.unique(st)
        sim_span = (sst[-1] - sst[0]) * 1e-9
        d["sim_span_s"] = sim_span
        d["sim_rate_hz"] = (sst.size - 1) / sim_span if sim_span > 0 else None
        on_grid = bool(np.all(sst % period == 0))
        if on_grid and not horizon:
            d["stamps_missing"] = int((sst[-1] - sst[0]) // period + 1 - sst.size)
        lg_st = np.array([lg for s, lg in zip(tt.stamp, tt.log) if s is not None],
                         dtype=np.int64)
        if offset is not None:
            d["stamp_lag_ms"] = _stats_ms((lg_st - st - offset) * 1e-6)
    return d


def _hop_latencies(run: BagRun, names: dict[str, str | None],
                   odom_log: dict[int, int]) -> dict[str, dict | None]:
    """Per answering topic: odometry(t_k) to its first message stamped t_k (ms)."""
    hops = {}
    for rel in ANSWERS:
        t = names.get(rel)
        if t is None or t == names.get(topics.ODOMETRY):
            continue
        tt = run.times[t]
        # first arrival per stamp (a realtime horizon repeats its stamp)
        first: dict[int, int] = {}
        for s, lg in zip(tt.stamp, tt.log):
            if s is not None and s in odom_log and (s not in first or lg < first[s]):
                first[s] = lg
        lat = [lg - odom_log[s] for s, lg in first.items()]
        hops[f"odometry -> {rel}"] = _stats_ms(np.asarray(lat, dtype=float) * 1e-6)
    return hops


# --------------------------------------------------------------------------
# Report

#: The state estimate's errors: rows of the report's metrics for a run flown on the estimate.
_ESTIMATE_ROWS = (
    ("estimate_rms_position_m", "state estimate RMS error, position (m)"),
    ("estimate_rms_velocity_m_s", "state estimate RMS error, velocity (m/s)"),
    ("estimate_rms_attitude_rad", "state estimate RMS error, attitude (rad)"),
    ("estimate_rms_rate_rad_s", "state estimate RMS error, body rates (rad/s)"),
    ("estimate_samples", "samples with a state estimate"),
)

_METRIC_ROWS = [
    ("rms_pos_error_m", "position RMS error (m)"),
    ("rms_pos_error_vs_paper_m", "position RMS error vs eq. (95) (m)"),
    ("max_pos_error_m", "max position error (m)"),
    ("final_pos_error_m", "final position error (m)"),
    ("rms_yaw_error_rad", "yaw RMS error (rad)"),
    ("max_abs_roll_rad", "max \\|roll\\| (rad)"),
    ("max_abs_pitch_rad", "max \\|pitch\\| (rad)"),
    ("control_total_variation.col", "total variation δ_col (rad)"),
    ("control_total_variation.lon", "total variation δ_lon (rad)"),
    ("control_total_variation.lat", "total variation δ_lat (rad)"),
    ("control_total_variation.ped", "total variation δ_ped (rad)"),
    ("max_abs_control.col", "max \\|δ_col\\| (rad)"),
    ("max_abs_control.lon", "max \\|δ_lon\\| (rad)"),
    ("max_abs_control.lat", "max \\|δ_lat\\| (rad)"),
    ("max_abs_control.ped", "max \\|δ_ped\\| (rad)"),
    *((f"control_hf_power_share.{c}", f"power share above the chattering cutoff, δ_{c}")
      for c in ("col", "lon", "lat", "ped")),
    *((f"control_std_about_moving_mean_rad.{c}", f"RMS about the moving mean, δ_{c} (rad)")
      for c in ("col", "lon", "lat", "ped")),
    ("observer_rms_error.dV", "observer RMS error d_V (m/s²)"),
    ("observer_rms_error.dOmega", "observer RMS error d_Ω (rad/s²)"),
    *_ESTIMATE_ROWS,
    ("t_end_s", "simulated time (s)"),
    ("samples_recorded", "samples"),
    ("real_time_factor", "real-time factor (bag)"),
]


def _get(d: dict, dotted: str):
    for k in dotted.split("."):
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _stat(d: dict | None, key: str = "median") -> str:
    return "n/a" if not d else f"{d[key]:.3g}"


def write_report(runs: list[BagRun], out: Path, figures: list[Path], seconds: float) -> Path:
    """OUT/report.md: the bags, the faults injected, the metrics, the figures and the timing."""
    lines = ["# Run analysis", "",
             f"Computed from the bag(s) alone by `scripts/analyze.sh` ({seconds:.1f} s). "
             "Frames and units are the paper's: NED world, FRD body, SI units, angles in rad "
             "(figures in degrees where marked).", "",
             "| bag | controller | variant | mode | scenario | seed | end |",
             "|---|---|---|---|---|---|---|"]
    for r in runs:
        m = r.metrics
        lines.append(f"| {r.label} (`{r.path}`) | {m['controller']} | {m['variant']} "
                     f"| {m['mode']} | {m['scenario']} | {m['seed']} | {m['end_reason']} |")
    lines += _faults_section(runs)
    lines += _windows_section(runs)
    lines += _metrics_section(runs)
    lines += _figures_section(figures)
    lines += ["## Timing", "",
              "Log time = DDS reception at the recorder, publish time = DDS source timestamp "
              "(same host clock); stamps are simulated time. *Stamp lag*: log time − header "
              "stamp, aligned at the first odometry sample (in lockstep it grows with the "
              "real-time factor). Gaps and latencies in ms (median / p99 / max).", ""]
    for r in runs:
        lines += _timing_section(r)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _faults_section(runs: list[BagRun]) -> list[str]:
    """The report's table of the faults injected (none: no section)."""
    faulty = [r for r in runs if (r.metrics.get("faults") or {}).get("active")]
    if not faulty:
        return []
    # What was injected (heli_sim/physics/faults.py), as the plant reported it in the bag.
    lines = ["", "## Faults injected", "",
             "| bag | fault | what | odometry dropped | commands dropped | "
             "commands clamped |", "|---|---|---|---|---|---|"]
    for r in faulty:
        f = r.metrics["faults"]
        for name, what in f["active"].items():
            lines.append(f"| {r.label} | {name} | {what} | {f.get('odometry_dropped')} | "
                         f"{f.get('commands_dropped')} | {f.get('commands_clamped') or '-'} |")
    return lines


def _windows_section(runs: list[BagRun]) -> list[str]:
    """The report's table of the fault windows (shaded on the figures; none: no section)."""
    if not any(r.fault_windows for r in runs):
        return []
    lines = ["", "## Fault windows", "",
             "Position error |P - P_ref| over each window [start, end); recovery: from the "
             "window's end until the error stays within 2x the pre-fault RMS for 1 s.", "",
             "| bag | fault | cause | start (s) | end (s) | RMS (m) | max (m) "
             "| pre-fault RMS (m) | recovery (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        for w in r.fault_windows:
            lines.append(f"| {r.label} | {w['fault']} | {w.get('cause')} | {_fmt(w['start_s'])} "
                         f"| {'open' if w.get('end_s') is None else _fmt(w['end_s'])} "
                         f"| {_fmt(w.get('rms_pos_error_m'))} "
                         f"| {_fmt(w.get('max_pos_error_m'))} "
                         f"| {_fmt(w.get('pre_fault_rms_pos_error_m'))} "
                         f"| {_fmt(w.get('recovery_s'))} |")
    return lines


def _metrics_section(runs: list[BagRun]) -> list[str]:
    """The report's table of the metrics, one column per bag."""
    lines = ["", "## Metrics", "", f"Errors over t ≥ {runs[0].cfg.metrics_from_s:g} s "
             "(the keys of metrics.json; per bag also in `metrics_<label>.json`).", "",
             "| metric | " + " | ".join(r.label for r in runs) + " |",
             "|---|" + "---|" * len(runs)]
    estimated = any("estimate_samples" in r.metrics for r in runs)
    for key, desc in _METRIC_ROWS:
        if not estimated and (key, desc) in _ESTIMATE_ROWS:
            continue
        vals = [(r.timing.get("real_time_factor") if key == "real_time_factor"
                 else _get(r.metrics, key))
                for r in runs]
        lines.append(f"| {desc} | " + " | ".join(_fmt(v) for v in vals) + " |")
    return lines


def _figures_section(figures: list[Path]) -> list[str]:
    """The report's figures, each under its caption."""
    lines = ["", "## Figures", ""]
    captions = {"fig3": "Figure 3: position tracking", "fig4": "Figure 4: Euler angles",
                "fig5": "Figure 5: control inputs and their spectra",
                "fig6": "Figure 6: estimated and true disturbances",
                "fig7": "Figure 7: the sensors against the truth",
                "fig8": "Figure 8: the state estimate's error against the truth"}
    for f in figures:
        cap = captions.get(f.name[:4], f.stem)
        lines += [f"### {cap}", "", f"![{cap}]({f.name})", ""]
    return lines


def _timing_section(r: BagRun) -> list[str]:
    """One bag's timing in the report: per topic, per hop, and the messages not used."""
    tm = r.timing
    tf = tm.get("tf")
    tf_line = (f" /tf: {tf['messages']} transforms for {tf['odometry_messages']} odometry "
               f"samples ({'one each' if tf['one_per_odometry'] else 'MISMATCH'})."
               if tf else "")
    lines = [f"### {r.label}", "",
             f"Real-time factor {_fmt(tm.get('real_time_factor'))}.{tf_line}", "",
             "| topic | msgs | rate (Hz, wall) | rate (Hz, sim) | gap ms med/p99/max "
             "| gaps > 3×med | stamps missing | transport ms med/p99/max "
             "| stamp lag ms med/max |",
             "|---|---|---|---|---|---|---|---|---|"]
    for t, d in tm["per_topic"].items():
        g, tl, sl = d.get("gap_ms"), d.get("transport_latency_ms"), d.get("stamp_lag_ms")
        lines.append(
            f"| `{t}` | {d['messages']} | {_fmt(d.get('rate_hz'))} "
            f"| {_fmt(d.get('sim_rate_hz'))} "
            f"| {_stat(g)} / {_stat(g, 'p99')} / {_stat(g, 'max')} "
            f"| {d.get('gaps_over_3x_median', 'n/a')} "
            f"| {d.get('stamps_missing', 'n/a')} "
            f"| {_stat(tl)} / {_stat(tl, 'p99')} / {_stat(tl, 'max')} "
            f"| {_stat(sl)} / {_stat(sl, 'max')} |")
    lines += ["", "| hop (same stamp) | median ms | p99 ms | max ms |", "|---|---|---|---|"]
    for hop, s in tm["odometry_to"].items():
        lines.append(f"| {hop} | {_stat(s)} | {_stat(s, 'p99')} | {_stat(s, 'max')} |")
    if r.decode_errors:
        lines += ["", "Messages that could not be used: " +
                  ", ".join(f"`{t}` {n}" for t, n in r.decode_errors.items())]
    lines.append("")
    return lines


def _labels(bags: list[Path], runs_meta: list[dict], given: list[str] | None) -> list[str]:
    if given:
        if len(given) != len(bags):
            raise bag_format.BagError(f"{len(given)} label(s) for {len(bags)} bag(s)")
        return given
    labels = [m.get("controller", "run") for m in runs_meta]
    if len(set(labels)) < len(labels):
        labels = [f"{lab}-{i + 1}" for i, lab in enumerate(labels)]
    return labels


def analyze(bags: list[str | Path], out: str | Path,
            labels: list[str] | None = None) -> Analysis:
    from heli_control.recording import figures as figs

    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [load_bag(b) for b in bags]
    for r, lab in zip(runs, _labels([Path(b) for b in bags], [r.metrics for r in runs], labels)):
        r.label = lab
    for r in runs:
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in r.label)
        (out / f"metrics_{safe}.json").write_text(json.dumps(r.metrics, indent=2, sort_keys=True))
        (out / f"timing_{safe}.json").write_text(json.dumps(r.timing, indent=2, sort_keys=True))
    figures = figs.draw_all(runs, out, runs[0].cfg.chatter_cutoff_hz)
    seconds = time.perf_counter() - t0
    report = write_report(runs, out, figures, seconds)
    return Analysis(runs, report, figures, seconds)
