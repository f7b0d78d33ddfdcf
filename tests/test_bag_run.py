"""A recorded lockstep run (the real node graph, recorder and analysis as run_sil.sh starts them).

One short run (DOBC slalom, 6 s at 200 Hz, so the 5 s metrics window is not
empty, the nodes' clocks on /clock: ``--use-sim-time``) is recorded to DIR/bag and
analysed by the launcher. What the nodes published is known independently: the run
monitor's timeseries.npz holds the decoded odometry, commands and disturbances by
stamp, and the plant publishes
duration * rate + 1 samples. The bag must agree with it through two readers
that share no code with the recorder (rosbags, mcap-ros2-support), the
metrics recomputed from the bag must equal metrics.json, and a recorded run
played into a fresh observer must reproduce the recorded estimates.
"""

from __future__ import annotations

from collections import Counter
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from graph_run import rosbags_messages as _rosbags_messages
from graph_run import stop
import numpy as np
import pytest
from ros_env import isolated_env

from heli_msgs_py.wire import codecs, topics

pytestmark = pytest.mark.ros  # node processes over DDS

DURATION_S = 6.0
RATE_HZ = 200.0
N_SAMPLES = int(DURATION_S * RATE_HZ) + 1
#: The player's default --pace-window: odometry messages it may have unanswered.
PACE_WINDOW = topics.LOCKSTEP_WINDOW


def _exe(pkg: str, name: str) -> list[str]:
    """The installed executable, where the launcher finds it (.venv/bin, or lib/<pkg>/ as colcon
    lays it out)."""
    from heli_control.graph.processes import node_command
    return node_command(pkg, name)


STAMPED = ("/odometry", "/command/actuators", "/disturbance/true", "/disturbance/estimate")


def _domain(offset: int) -> int:
    return 1 + (int(os.environ.get("ROS_DOMAIN_ID", "1")) + offset) % 100


def _env(offset: int) -> dict:
    return isolated_env(offset)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("recorded") / "run"
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--mode", "lockstep",
           "--duration", str(DURATION_S), "--control-rate-hz", str(RATE_HZ), "--out", str(out),
           "--use-sim-time"]
    p = subprocess.Popen(cmd, env=_env(61), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True, start_new_session=True)
    try:
        log, _ = p.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        log, _ = p.communicate()
        pytest.fail(f"recorded run did not finish:\n{log}")
    assert p.returncode == 0, log
    return {"out": out, "bag": out / "bag", "log": log,
            "metrics": json.loads((out / "metrics.json").read_text()),
            "ts": dict(np.load(out / "timeseries.npz"))}


def test_with_use_sim_time_the_nodes_clocks_are_the_plants(run):
    """--use-sim-time: every node's diagnostics are stamped in simulated time (its ROS clock
    follows /clock; 0 before the first), not on the host's clock (the default's)."""
    stamps: dict[str, list[float]] = {}
    for topic, _, m in _rosbags_messages(run["bag"]):
        if topic == "/diagnostics":
            for status in m.status:
                stamps.setdefault(status.name, []).append(
                    m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
    assert {"/plant", "/observer", "/controller", "/trajectory"} <= set(stamps), stamps.keys()
    for name, ts in stamps.items():
        assert 0.0 <= min(ts) and max(ts) <= DURATION_S, (name, ts)
    assert max(max(ts) for ts in stamps.values()) > 0.0   # some of them on the running clock


def _mcap_ros2_messages(mcap: Path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(ch.topic, m.log_time, d) for _, ch, m, d in reader.iter_decoded_messages()]


def _decode(topic: str, msg):
    if topic == "/odometry":
        return codecs.decode_odometry(msg)
    if topic == "/command/actuators":
        return codecs.decode_command(msg)
    return codecs.decode_disturbance(msg)


NPZ_KEY = {"/odometry": "x", "/command/actuators": "u", "/disturbance/true": "d_true",
           "/disturbance/estimate": "d_hat"}


def test_launcher_records_and_analyses_by_default(run):
    log = run["log"]
    assert f"bag: {run['bag']}" in log
    assert f"report: {run['out'] / 'analysis' / 'report.md'}" in log
    assert "figures:" in log and "fig3_position.png" in log
    assert (run["bag"] / "metadata.yaml").is_file() and (run["bag"] / "bag_0.mcap").is_file()
    assert run["metrics"]["end_reason"] == "completed"


@pytest.mark.parametrize("reader", ["rosbags", "mcap_ros2"])
def test_both_readers_agree_with_what_the_nodes_published(run, reader):
    bag = run["bag"]
    msgs = (_rosbags_messages(bag) if reader == "rosbags"
            else _mcap_ros2_messages(bag / "bag_0.mcap"))
    counts = Counter(t for t, _, _ in msgs)
    # Every topic of the run, /clock included, and the run's parameters.
    for topic in ("/odometry", "/disturbance/estimate", "/disturbance/true", "/command/actuators",
                  "/command/actuators_array"):
        assert counts[topic] == N_SAMPLES, (topic, counts)
    # The reference in chunks of 0.05 s of points (topics.lockstep_reference_chunk) covering every
    # step once.
    from heli_msgs_py.wire.topics import lockstep_reference_chunk
    chunk = lockstep_reference_chunk(int(1e9 / RATE_HZ))
    assert counts["/reference"] == -(-N_SAMPLES // chunk), counts
    ref_stamps = [s for t, _, m in msgs if t == "/reference"
                  for s, _ in codecs.decode_reference(m)]
    assert np.array_equal(np.sort(ref_stamps)[:N_SAMPLES],
                          np.arange(N_SAMPLES) * int(1e9 / RATE_HZ))
    # /clock: one per step, reliable with the data topics' depth (topics.CLOCK_QOS): all of it.
    assert counts["/clock"] == N_SAMPLES, counts
    assert (counts["/run/params"] == 1 and counts["/plant/status"] >= 2
            and counts["/monitor/status"] >= 1)
    import yaml
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert {t["topic_metadata"]["name"]: t["message_count"]
            for t in meta["topics_with_message_count"] if t["message_count"]} == dict(counts)
    ts = run["ts"]
    stamps_npz = np.round(ts["t"] * 1e9).astype(np.int64)
    for topic in STAMPED:
        dec = [_decode(topic, m) for t, _, m in msgs if t == topic]
        stamps = np.array([s for s, _ in dec])
        assert np.array_equal(stamps, np.arange(N_SAMPLES) * int(1e9 / RATE_HZ)), topic
        vals = dict(dec)
        # first and last value as the monitor decoded them from the live run
        for i in (0, -1):
            assert np.array_equal(vals[int(stamps_npz[i])], ts[NPZ_KEY[topic]][i]), (topic, i)
        # ... and every sample the monitor saw
        got = np.array([vals[int(s)] for s in stamps_npz])
        assert np.array_equal(got, ts[NPZ_KEY[topic]]), topic
    clocks = np.array([m.clock.sec * 10 ** 9 + m.clock.nanosec
                       for t, _, m in msgs if t == "/clock"])
    assert clocks[0] == 0 and clocks[-1] == (N_SAMPLES - 1) * int(1e9 / RATE_HZ)
    assert np.all(np.diff(clocks) > 0) and np.all(clocks % int(1e9 / RATE_HZ) == 0)
    params = json.loads(next(m.data for t, _, m in msgs if t == "/run/params"))
    assert (params["parameters"]["timing.control_rate_hz"] == RATE_HZ
            and params["controller"] == "dobc")


def test_the_two_readers_agree_message_for_message(run):
    a = _rosbags_messages(run["bag"])
    b = _mcap_ros2_messages(run["bag"] / "bag_0.mcap")
    assert Counter(t for t, _, _ in a) == Counter(t for t, _, _ in b)
    by_topic = lambda msgs, topic: [m for t, _, m in msgs if t == topic]  # noqa: E731
    for topic in STAMPED:
        da = [_decode(topic, m) for m in by_topic(a, topic)]
        db = [_decode(topic, m) for m in by_topic(b, topic)]
        assert [s for s, _ in da] == [s for s, _ in db]
        assert all(np.array_equal(x, y) for (_, x), (_, y) in zip(da, db)), topic


def test_bag_is_chunked_compressed_indexed_with_qos(run):
    from heli_control.recording import bag_reader, bag_writer
    summary = bag_reader.read_summary(run["bag"] / "bag_0.mcap")
    assert (summary.statistics.message_count
            == sum(summary.statistics.channel_message_counts.values()))
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 3
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    # A chunk closes after the message that crosses its size: over it by one message at most, the
    # largest being a reference chunk (lockstep_reference_chunk points, ~9 KB serialized at 1 kHz).
    from heli_msgs_py.wire.topics import lockstep_reference_chunk
    largest = len(codecs.encode_reference_cdr(
        [(k, np.zeros(12)) for k in range(lockstep_reference_chunk(int(1e9 / RATE_HZ)))], 0))
    assert (max(c.uncompressed_size for c in summary.chunk_indexes)
            <= bag_writer.DEFAULT_CHUNK_SIZE + largest + 512)
    info = bag_reader.topics_of(run["bag"])
    odom = info["/odometry"]
    assert (odom.qos and odom.qos[0]["reliability"] == "reliable"
            and odom.qos[0]["durability"] == "transient_local")
    assert info["/clock"].qos[0]["durability"] == "volatile"
    assert odom.type_hash.startswith("RIHS01_")
    with open(run["bag"] / "bag_0.mcap", "rb") as f:
        from mcap.reader import make_reader
        r = make_reader(f)
        assert r.get_header().profile == "ros2"
        assert any(m.name == "heli_sil" for m in r.iter_metadata())
        for _, ch, m in r.iter_messages(topics=["/odometry"]):
            assert m.publish_time <= m.log_time and m.sequence > 0
            break


def test_metrics_from_the_bag_equal_metrics_json(run):
    from heli_control.recording import analysis
    live = run["metrics"]
    r = analysis.load_bag(run["bag"])
    m = r.metrics
    assert live["rms_pos_error_m"] is not None
    # The plant stays within topics.LOCKSTEP_WINDOW steps of the monitor (flow control), inside
    # the readers' depth: the monitor has every sample, as the bag has.
    assert live["samples_recorded"] == m["samples_recorded"] == N_SAMPLES
    assert abs(m["rms_pos_error_m"] - live["rms_pos_error_m"]) <= 1e-9
    for k in sorted(set(live) | set(m)):
        if k in ("wall_time_s", "real_time_factor"):  # the monitor's own wall clock
            continue
        assert m.get(k) == live.get(k), k
    assert m["wall_time_s"] == pytest.approx(live["wall_time_s"], rel=0.1, abs=0.2)


def test_analysis_outputs(run):
    an = run["out"] / "analysis"
    for name in ("fig3_position.png", "fig4_euler.png", "fig5_inputs.png", "fig6_disturbance.png"):
        import matplotlib.image
        img = matplotlib.image.imread(an / name)
        assert img.shape[0] > 500 and img.shape[1] > 800 and img.std() > 0.05, name
    report = (an / "report.md").read_text()
    assert "![Figure 3: position tracking](fig3_position.png)" in report
    assert "| position RMS error (m) |" in report and "## Timing" in report
    timing = json.loads((an / "timing_dobc.json").read_text())
    odom = timing["per_topic"]["/odometry"]
    assert odom["messages"] == N_SAMPLES and odom["stamps_missing"] == 0
    assert odom["sim_rate_hz"] == pytest.approx(RATE_HZ)
    assert 0 < odom["transport_latency_ms"]["median"] < 50
    assert 0 < timing["odometry_to"]["odometry -> command/actuators"]["median"] < 200


def test_replay_into_a_fresh_observer_reproduces_the_estimates(run):
    """Open loop: the recorded odometry and commands (and /clock) drive a new observer process.

    Paced on its answers (``--pace``): unpaced at twice real time, a stall of the observer
    longer than its keep-last depth (100 samples, 0.25 s) lost a command and its estimates
    stopped there (once in ten runs); paced, a 1 s stall of the observer loses nothing. This
    test's reader keeps all it receives and does nothing else; the observer's writer keeps 100
    estimates (0.5 s at rate 1) for it.
    """
    from geometry_msgs.msg import AccelStamped
    from nav_msgs.msg import Odometry
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile

    recorded = {s: d for s, d in zip(*_recorded_estimates(run["bag"]))}
    offset = 62
    obs = subprocess.Popen([*_exe("heli_control", "observer"), "--ros-args",
                            "--params-file", str(run["out"] / "run_params.yaml")],
                           env=_env(offset), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True, start_new_session=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=_domain(offset))
    player = None
    try:
        node = rclpy.create_node("replay_check", context=ctx)
        got: dict[int, np.ndarray] = {}
        seen = {"odometry": 0, "estimates": 0}

        def on_est(msg):
            s, d = codecs.decode_disturbance(msg)
            got[s] = d
            seen["estimates"] += 1

        def on_odom(_msg):
            seen["odometry"] += 1
        keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                              reliability=topics.LOCKSTEP_QOS.reliability,
                              durability=topics.LOCKSTEP_QOS.durability)
        sub = node.create_subscription(AccelStamped, topics.DISTURBANCE_ESTIMATE, on_est,
                                       keep_all)
        node.create_subscription(Odometry, topics.ODOMETRY, on_odom, keep_all, raw=True)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + 30
        while sub.get_publisher_count() == 0:
            assert time.monotonic() < deadline, "observer's estimate publisher not discovered"
            assert obs.poll() is None, obs.stdout.read()
            ex.spin_once(timeout_sec=0.05)
        player = subprocess.Popen([*_exe("heli_control", "player"), str(run["bag"]),
                                   "--topics", "odometry", "command/actuators", "/clock",
                                   "--wait-for", "odometry", "--wait-for", "command/actuators",
                                   "--pace", "disturbance/estimate=odometry"],
                                  env=_env(offset), stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True, start_new_session=True)
        deadline = time.monotonic() + 60
        stalled = False
        while len(got) < N_SAMPLES and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
            if not stalled and len(got) >= N_SAMPLES // 3:
                # The observer stalls: the paced player goes on until the pace window's odometry
                # messages are unanswered, then holds; it still holds 1 s later (four times
                # the observer's keep-last depth at 200 Hz), and nothing is lost.
                os.kill(obs.pid, signal.SIGSTOP)
                _spin_until(ex, lambda: seen["odometry"] - seen["estimates"] >= PACE_WINDOW,
                            30.0, "the paced player reached its window")
                held_until = time.monotonic() + 1.0
                while time.monotonic() < held_until:
                    ex.spin_once(timeout_sec=0.05)
                    assert seen["odometry"] - seen["estimates"] <= PACE_WINDOW, seen
                os.kill(obs.pid, signal.SIGCONT)
                stalled = True
        out = player.communicate(timeout=30)[0]
        assert player.returncode == 0, out
        assert f"published {3 * N_SAMPLES} messages" in out, out
    finally:
        if player is not None:
            stop(player)
        stop(obs)
        rclpy.shutdown(context=ctx)
    observer_log = obs.stdout.read()
    assert len(got) == N_SAMPLES, (f"{len(got)} estimates, last at {max(got, default=None)} ns;"
                                   f" observer:\n{observer_log}\nplayer:\n{out}")
    assert sorted(got) == sorted(recorded)
    for s, d in recorded.items():
        assert np.array_equal(got[s], d), s


def _spin_until(executor, condition, timeout_s: float, what: str) -> None:
    """Spin ``executor`` until ``condition()`` holds; fail the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"not within {timeout_s:g} s: {what}"
        executor.spin_once(timeout_sec=0.05)


def _recorded_estimates(bag: Path):
    from geometry_msgs.msg import AccelStamped
    from rclpy.serialization import deserialize_message

    from heli_control.recording import bag_reader
    stamps, vals = [], []
    for _, _, m in bag_reader.iter_messages(bag, ["/disturbance/estimate"]):
        s, d = codecs.decode_disturbance(deserialize_message(m.data, AccelStamped))
        stamps.append(s)
        vals.append(d)
    return stamps, vals


@pytest.mark.parametrize("argv, status, said", [
    (["--pace", "disturbance/estimate"], 2,
     "--pace disturbance/estimate: expected REPLY=TRIGGER"),
    (["--pace", "disturbance/estimate=nothing"], 2, "nothing is not one played topic"),
    (["--pace", "odometry=odometry"], 2,
     "odometry must be one recorded topic that is not played"),
    (["--pace", "disturbance/estimate=odometry", "--pace-window", "0"], 2,
     "--pace-window 0: must be >= 1"),
    (["--topics", "nowhere"], 2, "topic(s) nowhere not in the bag"),
    (["--wait-for", "command/actuators"], 2, "--wait-for command/actuators: not a played topic"),
    # arguments that are fine, a peer that is not there: the replay failed
    (["--pace", "disturbance/estimate=odometry", "--wait-timeout", "1"], 1,
     "not matched within 1 s: /disturbance/estimate (no publisher)"),
])
def test_a_pace_the_player_cannot_keep_is_one_error_line(run, argv, status, said):
    """Bad arguments exit 2, a replay that cannot be done 1 (docs/integration.md), with one
    error line and no traceback."""
    p = subprocess.run([*_exe("heli_control", "player"), str(run["bag"]), "--topics", "odometry",
                        *argv], env=_env(63), capture_output=True, text=True, timeout=60)
    assert p.returncode == status and "Traceback" not in p.stderr, p.stderr
    assert p.stderr.strip().splitlines()[-1].startswith("player: error: "), p.stderr
    assert said in p.stderr, p.stderr
