"""The Foxglove bridge (``heli_control foxglove_bridge``): a run seen live over the Foxglove
WebSocket protocol, by a client in a separate process.

The client (this file run as a script: ``python tests/test_foxglove_bridge.py client ...``)
speaks the protocol with the ``websockets`` package: it offers the subprotocols
``foxglove.sdk.v1`` (what foxglove-sdk's server accepts) and ``foxglove.websocket.v1`` (the same
protocol under its older name), reads the ``serverInfo`` and ``advertise`` JSON ops, sends
``{"op": "subscribe", "subscriptions": [{"id": N, "channelId": C}]}`` for the topics it is told
to and keeps every binary message (opcode 0x01, subscription id u32 LE, log time u64 LE,
payload) until the server closes the connection; then it writes what it saw as JSON. (So the
tests import ROS and the stack inside their bodies: the client needs only ``websockets``.)

* A short lockstep run through ``scripts/run_sil.sh --foxglove``: the URL printed, every topic
  of the run advertised with the bags' schema, the odometry received as the plant published it
  (from the initial state P0 on, each message equal to the monitor's record at its stamp), the
  bridge's sockets on loopback only, a clean stop.
* A realtime run with ``--foxglove``: the odometry arrives as the monitor recorded it.
* The bridge started by hand: a second bridge on the same port fails in one line; a topic is
  subscribed while a viewer watches it (each new first viewer gets the latched message); the
  bytes forwarded are the bytes published; ``topics:=stack`` leaves other topics out; SIGTERM
  stops it cleanly.
* The option, the QoS choice and the launcher's report, without a graph.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import os
from pathlib import Path
import re
import signal
import struct
import subprocess
import sys
import threading
import time

import pytest

REPO = Path(__file__).resolve().parents[1]
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


# --- the client (a separate process) ------------------------------------------------------------

async def _client(url: str, wanted: list[str], timeout_s: float) -> dict:
    import websockets
    deadline = time.monotonic() + timeout_s
    seen: dict = {"server": None, "channels": {}, "messages": {t: [] for t in wanted},
                  "subprotocol": None, "closed": False}
    while True:  # the bridge may not listen yet
        try:
            ws = await websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.1)
    seen["subprotocol"] = ws.subprotocol
    topic_of: dict[int, str] = {}
    async with ws:
        while time.monotonic() < deadline:
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=0.5)
            except asyncio.TimeoutError:
                continue
            except websockets.ConnectionClosed:
                seen["closed"] = True
                break
            if isinstance(msg, str):
                op = json.loads(msg)
                if op["op"] == "serverInfo":
                    seen["server"] = op
                elif op["op"] == "advertise":
                    subscribe = []
                    for channel in op["channels"]:
                        seen["channels"][channel["topic"]] = channel
                        if channel["topic"] in wanted:
                            sid = len(topic_of) + 1
                            topic_of[sid] = channel["topic"]
                            subscribe.append({"id": sid, "channelId": channel["id"]})
                    if subscribe:
                        await ws.send(json.dumps({"op": "subscribe",
                                                  "subscriptions": subscribe}))
                        print("subscribed", *(topic_of[s["id"]] for s in subscribe), flush=True)
            elif msg[0] == 0x01:
                sid, log_time = struct.unpack_from("<IQ", msg, 1)
                received = seen["messages"][topic_of[sid]]
                received.append([log_time, base64.b64encode(msg[13:]).decode()])
                if len(received) == 1:
                    print("received", topic_of[sid], flush=True)
    return seen


def client_main(argv: list[str]) -> int:
    """``client URL OUT.json TOPIC...``: watch until the server closes; what was seen to OUT."""
    p = argparse.ArgumentParser()
    p.add_argument("url")
    p.add_argument("out")
    p.add_argument("topics", nargs="*")
    p.add_argument("--timeout", type=float, default=240.0)
    a = p.parse_args(argv)
    seen = asyncio.run(_client(a.url, a.topics, a.timeout))
    Path(a.out).write_text(json.dumps(seen))
    return 0


# --- helpers ------------------------------------------------------------------------------------

class _Output:
    """A process's merged stdout/stderr, read line by line in a thread."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.proc, self.lines = proc, []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def text(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, pattern: str, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.lines):
                m = re.search(pattern, line)
                if m:
                    return m
            assert self.proc.poll() is None or self.thread.is_alive(), self.text
            time.sleep(0.05)
        raise AssertionError(f"no line matching {pattern!r} in {timeout} s:\n{self.text}")

    def finish(self, timeout: float) -> str:
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
            raise AssertionError(f"did not finish in {timeout} s:\n{self.text}") from None
        self.thread.join(10)
        return self.text


def _popen(cmd: list[str], env: dict) -> subprocess.Popen:
    return subprocess.Popen([str(c) for c in cmd], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _start_client(url: str, out: Path, *topics: str, env: dict) -> _Output:
    return _Output(_popen([sys.executable, __file__, "client", url, out, *topics], env))


def _seen(client: _Output, out: Path, timeout: float = 60.0) -> dict:
    text = client.finish(timeout)
    assert client.proc.returncode == 0, text
    return json.loads(out.read_text())


def _payloads(seen: dict, topic: str) -> list[tuple[int, bytes]]:
    return [(t, base64.b64decode(b)) for t, b in seen["messages"][topic]]


def _bridge_sockets(pgid: int) -> list:
    from test_dds_exposure import _group_pids, bound_sockets
    return [s for pid in _group_pids(pgid) for s in bound_sockets(pid)]


def _odometry(seen: dict) -> list[tuple[int, int, object]]:
    """(log time, stamp ns, NED state) of every odometry message received, decoded with the
    stack's codec."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    from heli_msgs_py.wire import codecs
    out = []
    for log_time, data in _payloads(seen, "/odometry"):
        stamp, x = codecs.decode_odometry(deserialize_message(data, Odometry))
        out.append((log_time, stamp, x))
    return out


def _as_recorded(out: Path, odometry: list) -> tuple[int, int]:
    """Check each received state equals the monitor's record at its stamp. (How many were
    compared, how many the monitor recorded between the first and last stamp received.)"""
    import numpy as np
    ts = np.load(out / "timeseries.npz")
    row = {int(round(t * 1e9)): i for i, t in enumerate(ts["t"])}
    compared = 0
    for _, stamp, x in odometry:
        if stamp in row:
            np.testing.assert_allclose(x, ts["x"][row[stamp]], rtol=0, atol=1e-12,
                                       err_msg=f"stamp {stamp}")
            compared += 1
    first, last = odometry[0][1], odometry[-1][1]
    return compared, sum(first <= s <= last for s in row)


def _check_channels(seen: dict) -> None:
    """Every topic of the run is advertised with the schema a bag carries for it."""
    from heli_control.recording import bag_schemas
    from heli_control.recording.topic_recording import RECORDED
    for name, cls, _ in RECORDED:
        topic, msgtype = "/" + name.lstrip("/"), bag_schemas.type_name_of(cls)
        channel = seen["channels"].get(topic)
        assert channel is not None, f"{topic} not advertised: {sorted(seen['channels'])}"
        assert (channel["encoding"], channel["schemaName"], channel["schemaEncoding"]) == (
            "cdr", msgtype, "ros2msg"), channel
        assert channel["schema"] == bag_schemas.message_definition(msgtype), topic


# --- a run with --foxglove ----------------------------------------------------------------------

@pytest.mark.ros
def test_lockstep_run_is_live_on_foxglove(tmp_path):
    from graph_run import assert_no_orphans
    from nav_msgs.msg import Odometry
    import numpy as np
    from rclpy.serialization import deserialize_message
    from ros_env import free_port, isolated_env
    from test_dds_exposure import exposed
    from test_external_setpoints import LAYOUT, _layout_paths
    env = isolated_env(85)
    out, result, port = tmp_path / "run", tmp_path / "seen.json", free_port()
    url = f"ws://127.0.0.1:{port}"
    t0 = time.time_ns()
    # --wait-for-viewer: the plant starts once the bridge subscribes odometry for the client
    run = _Output(_popen([REPO / "scripts" / "run_sil.sh", "--mode", "lockstep", "--duration",
                          "2", "--foxglove", port, "--wait-for-viewer", "--no-record",
                          "--no-analysis", "--out", out], env))
    client = None
    try:
        # Connecting while the graph starts, to see (nearly) all of the run.
        client = _start_client(url, result, "/odometry", "/plant/status", env=env)
        run.wait_for(rf"^Foxglove: {re.escape(url)}$", 120)
        pids_file = out / "pids.json"
        deadline = time.monotonic() + 60
        while not pids_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        bridge = json.loads(pids_file.read_text())["foxglove_bridge"]
        socks = _bridge_sockets(bridge)
        text = run.finish(240)
    finally:
        for p in (run, client):
            if p is not None and p.proc.poll() is None:
                os.killpg(p.proc.pid, signal.SIGKILL)
    t1 = time.time_ns()
    assert run.proc.returncode == 0, text
    assert json.loads((out / "metrics.json").read_text())["end_reason"] == "completed", text

    # Listening on loopback only: the WebSocket port and the DDS sockets alike.
    listening = [s for s in socks if s[0].startswith("tcp") and s[2] == port]
    assert listening, f"the bridge's TCP port {port} not among its sockets: {socks}"
    assert any(s[0].startswith("udp") for s in socks), socks
    assert not exposed(socks), f"bridge sockets off loopback: {exposed(socks)}"

    seen = _seen(client, result)
    assert seen["closed"], "the bridge did not close the connection when stopped"
    assert seen["subprotocol"] in SUBPROTOCOLS
    assert seen["server"]["name"] == "heli_sil"
    _check_channels(seen)
    # The layout's topics are all there: with the bags' schemas, its message paths resolve live
    # as tests/test_external_setpoints.py checks them on a bag.
    layout = {path.partition(".")[0] for path in _layout_paths(json.loads(LAYOUT.read_text()))}
    assert layout and not layout - set(seen["channels"]), layout - set(seen["channels"])
    odometry = _odometry(seen)
    assert len(odometry) >= 100, f"{len(odometry)} odometry messages"
    log_times = [t for t, _, _ in odometry]
    assert log_times == sorted(log_times) and t0 <= log_times[0] and log_times[-1] <= t1
    stamps = [s for _, s, _ in odometry]
    assert stamps == sorted(set(stamps)), "odometry out of order or repeated"
    # Each one as the plant published it. (Usually every step; a niced viewer on a loaded
    # machine may skip some, by design.)
    compared, recorded = _as_recorded(out, odometry)
    assert compared == len(odometry) and recorded >= compared, (compared, recorded)
    # The run waited for the viewer: its first sample, t = 0, is the first one received. On the
    # wire in ENU (REP 103): decoded by hand, it is the monitor's NED record at its stamp with x
    # and y swapped and z negated.
    assert stamps[0] == 0, stamps[:3]
    first = deserialize_message(_payloads(seen, "/odometry")[0][1], Odometry)
    ts = np.load(out / "timeseries.npz")
    north, east, down = ts["x"][int(np.flatnonzero(np.round(ts["t"] * 1e9) == stamps[0])[0]), :3]
    assert (first.pose.pose.position.x, first.pose.pose.position.y,
            first.pose.pose.position.z) == (east, north, -down)
    assert _payloads(seen, "/plant/status"), "no plant/status (latched) received"
    log = (out / "logs" / "foxglove_bridge.log").read_text()
    assert "Traceback" not in log and "foxglove_bridge stopped" in log, log
    assert_no_orphans(out)


@pytest.mark.ros
def test_realtime_run_is_live_on_foxglove(tmp_path):
    from ros_env import free_port, isolated_env
    env = isolated_env(86)
    out, result, port = tmp_path / "run", tmp_path / "seen.json", free_port()
    url = f"ws://127.0.0.1:{port}"
    run = _Output(_popen([REPO / "scripts" / "run_sil.sh", "--mode", "realtime", "--duration",
                          "4", "--foxglove", port, "--no-record", "--no-visualization",
                          "--out", out], env))
    client = None
    try:
        client = _start_client(url, result, "/odometry", env=env)
        run.wait_for(rf"^Foxglove: {re.escape(url)}$", 120)
        text = run.finish(240)
    finally:
        for p in (run, client):
            if p is not None and p.proc.poll() is None:
                os.killpg(p.proc.pid, signal.SIGKILL)
    assert run.proc.returncode == 0, text
    seen = _seen(client, result)
    odometry = _odometry(seen)
    stamps = [s for _, s, _ in odometry]
    # 200 Hz for 4 s: the viewer joined before the flight, so it saw most of it (a volatile
    # publisher: what came before the bridge's subscription matched is not for it). Measured
    # 733 and 742 of 800: at most three times the 67 missed may be missing.
    assert len(odometry) >= 600, f"{len(odometry)} odometry messages"
    assert stamps == sorted(set(stamps))
    # Of the states the monitor recorded while the viewer watched, the viewer got (measured) all;
    # the monitor itself keeps about 60 % of the plant's steps in realtime.
    compared, recorded = _as_recorded(out, odometry)
    assert compared >= 0.9 * recorded > 0, (compared, recorded)


# --- the bridge by hand -------------------------------------------------------------------------

_PUBLISHER = """
import sys, time, rclpy
from std_msgs.msg import String
from heli_msgs_py.wire import topics
rclpy.init()
node = rclpy.create_node("status_source")
status = node.create_publisher(String, "plant/status", topics.STATUS_QOS)
other = node.create_publisher(String, "elsewhere/chatter", 10)
status.publish(String(data=sys.argv[1]))
while rclpy.ok():
    other.publish(String(data="x"))
    rclpy.spin_once(node, timeout_sec=0.1)
"""


@pytest.mark.ros
def test_bridge_by_hand_forwards_the_published_bytes(tmp_path):
    from rclpy.serialization import deserialize_message, serialize_message
    from ros_env import free_port, isolated_env
    from std_msgs.msg import String

    from heli_control.graph.processes import node_command
    env = isolated_env(87)
    port, result = free_port(), tmp_path / "seen.json"
    text = json.dumps({"state": "flying", "t": 1.25})
    bridge_cmd = [*node_command("heli_control", "foxglove_bridge"), "--ros-args",
                  "-p", f"port:={port}", "-p", "topics:=stack"]
    source = _popen([sys.executable, "-c", _PUBLISHER, text], env)
    bridge = _Output(_popen(bridge_cmd, env))
    client = watcher = None
    url = f"ws://127.0.0.1:{port}"
    try:
        bridge.wait_for(rf"Foxglove: {re.escape(url)} ", 120)
        # A second bridge on the same port: one line, exit code 2, nothing started.
        second = subprocess.run(bridge_cmd, env=env, capture_output=True, text=True,
                                timeout=120)
        assert second.returncode == 2, second.stdout + second.stderr
        assert second.stderr.count("\n") == 1 and "Traceback" not in second.stderr
        assert second.stderr.startswith(f"error: cannot listen on {url}: "), second.stderr
        # A first viewer: the topic is subscribed with its publisher's QoS, the latched
        # message arrives; when it goes, the topic is unsubscribed.
        watcher = _start_client(url, tmp_path / "first.json", "/plant/status", env=env)
        watcher.wait_for(r"^received /plant/status$", 60)
        bridge.wait_for(r"forwarding /plant/status \(reliable, transient_local\)", 10)
        os.killpg(watcher.proc.pid, signal.SIGKILL)
        watcher.proc.wait()
        bridge.wait_for(r"stopped forwarding /plant/status: no client", 30)
        # The next one subscribes it again, and gets the latched message again.
        client = _start_client(url, result, "/plant/status", env=env)
        client.wait_for(r"^received /plant/status$", 60)
        assert bridge.text.count("forwarding /plant/status (") == 2, bridge.text
        os.killpg(bridge.proc.pid, signal.SIGTERM)
        out = bridge.finish(30)
    finally:
        for p in (bridge, client, watcher):
            if p is not None and p.proc.poll() is None:
                os.killpg(p.proc.pid, signal.SIGKILL)
        os.killpg(source.pid, signal.SIGKILL)
        source.wait()
    assert bridge.proc.returncode == 0, out
    assert "Traceback" not in out and "foxglove_bridge stopped" in out, out
    seen = _seen(client, result)
    assert seen["closed"]
    assert "/elsewhere/chatter" not in seen["channels"]    # topics:=stack
    _check_channels(seen)
    # The CDR bytes as DDS delivered them: rclpy's serialization of the message, padded with
    # zeros to a multiple of 4 as the wire carries it.
    (_, data), = _payloads(seen, "/plant/status")
    cdr = serialize_message(String(data=text))
    assert data[:len(cdr)] == cdr and data[len(cdr):] == bytes(-len(cdr) % 4)
    assert deserialize_message(data, String).data == text


# --- without a graph ----------------------------------------------------------------------------

def test_the_foxglove_option(tmp_path, capsys):
    from heli_control.nodes.foxglove_bridge import PARAMETERS
    from heli_control.sim import run_options
    from heli_control.tools import launch_sil, offline_sim

    def parse(*argv):
        return run_options.parse_args(launch_sil.build_parser(), list(argv),
                                      run_options.GRAPH_MODES)
    assert parse().foxglove is None
    assert parse("--foxglove").foxglove == run_options.FOXGLOVE_PORT == PARAMETERS["port"][0]
    assert parse("--foxglove", "0", "--seed", "2").foxglove == 0
    assert parse("--mode", "realtime", "--foxglove", "9000").foxglove == 9000
    # The run does not wait for a viewer unless told: the nodes' parameters are the same with
    # it; --wait-for-viewer counts the bridge among the odometry subscribers the plant awaits.
    assert (launch_sil.overrides_from(parse("--foxglove"))
            == launch_sil.overrides_from(parse()))
    def awaited(*argv):
        return launch_sil.overrides_from(parse(*argv))["/**"]["ros__parameters"]["timing"][
            "expected_subscribers"]
    assert awaited("--foxglove", "--wait-for-viewer") == awaited("--foxglove") + 1
    for tool, argv, words in [(launch_sil, ["--foxglove", "70000"], "0 to 65535"),
                              (offline_sim, ["--foxglove"], "lockstep|realtime"),
                              (launch_sil, ["--wait-for-viewer"], "only with --foxglove")]:
        with pytest.raises(SystemExit) as exc:
            tool.main([*argv, "--out", str(tmp_path / "out")])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--foxglove" in err and words in err, err
    assert not (tmp_path / "out").exists()


def test_subscription_qos_matches_every_publisher():
    from rclpy.qos import DurabilityPolicy as D
    from rclpy.qos import QoSProfile
    from rclpy.qos import ReliabilityPolicy as R

    from heli_control.recording.foxglove_channels import BRIDGE_DEPTH, subscription_qos
    from heli_msgs_py.wire import topics
    q = subscription_qos([topics.LOCKSTEP_QOS, topics.STATUS_QOS])
    assert (q.reliability, q.durability, q.depth) == (R.RELIABLE, D.TRANSIENT_LOCAL,
                                                      BRIDGE_DEPTH)
    q = subscription_qos([topics.STATUS_QOS, topics.REALTIME_QOS])   # one volatile writer
    assert (q.reliability, q.durability) == (R.RELIABLE, D.VOLATILE)
    best_effort = QoSProfile(depth=10, reliability=R.BEST_EFFORT)
    assert subscription_qos([topics.REALTIME_QOS, best_effort]).reliability == R.BEST_EFFORT
    assert BRIDGE_DEPTH == topics.LOCKSTEP_QOS.depth


@pytest.mark.ros
def test_the_launcher_reports_the_bridge(tmp_path):
    from heli_control.nodes.foxglove_bridge import websocket_url
    from heli_control.tools.launch_sil import foxglove_news

    class Proc:
        def __init__(self, code):
            self.returncode = code

        def poll(self):
            return self.returncode

    log = tmp_path / "foxglove_bridge.log"
    assert foxglove_news(Proc(None), log) is None   # not started yet
    log.write_text("[INFO] [1.0] [foxglove_bridge]: foxglove_bridge up: Foxglove: "
                   "ws://127.0.0.1:8765 (21 channels, topics: all)\n")
    assert foxglove_news(Proc(None), log) == "Foxglove: ws://127.0.0.1:8765"
    log.write_text("foxglove_bridge: error: cannot listen on ws://127.0.0.1:8765: in use\n")
    news = foxglove_news(Proc(2), log)
    assert news.startswith("foxglove_bridge exited (code 2): foxglove_bridge: error: cannot "
                           "listen") and news.endswith("without the live view")
    assert websocket_url("::1", 8765) == "ws://[::1]:8765"


if __name__ == "__main__":
    if sys.argv[1:2] == ["client"]:
        raise SystemExit(client_main(sys.argv[2:]))
    raise SystemExit(f"usage: {sys.argv[0]} client URL OUT.json TOPIC...")
