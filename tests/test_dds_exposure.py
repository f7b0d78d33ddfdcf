"""Network exposure: no socket of a running node is reachable from another machine.

The nodes run with the environment the scripts give them (scripts/_env.sh): the Fast DDS profile
ros2_ws/src/heli_msgs_py/config/fastdds_localhost.xml (FASTRTPS_DEFAULT_PROFILES_FILE) with
ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT. Every IPv4/IPv6 socket a node's processes hold
(/proc/<pid>/fd -> socket:[inode], looked up in
/proc/<pid>/net/{tcp,tcp6,udp,udp6,udplite,udplite6,raw,raw6}) must be bound to 127.0.0.0/8 or
::1. Multicast group memberships do not show there; a socket bound to 0.0.0.0 / :: (every
interface) or to an interface's own address fails the check.

The negative control starts the same node without the profile
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, no profile) and finds sockets bound to 0.0.0.0: the check
can fail. No test here sends anything but to 127.0.0.1: every node runs with LOCALHOST discovery or
the loopback profile.
"""

from __future__ import annotations

import ipaddress
import json
import os
from pathlib import Path
import signal
import socket
import struct
import subprocess
import sys
import time

import pytest

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "ros2_ws" / "src" / "heli_msgs_py" / "config" / "fastdds_localhost.xml"
# what Fast DDS 2.14 reads (FASTDDS_DEFAULT_PROFILES_FILE is 3.x)
PROFILE_VAR = "FASTRTPS_DEFAULT_PROFILES_FILE"
TABLES = ("tcp", "tcp6", "udp", "udp6", "udplite", "udplite6", "raw", "raw6")


def _domain(offset: int) -> str:
    return str(1 + (int(os.environ.get("ROS_DOMAIN_ID", "1")) + offset) % 100)


def _script_env(offset: int, **overrides: str | None) -> dict:
    """The environment ``source scripts/_env.sh`` exports (default mode), with ``overrides``
    (None: unset)."""
    env = {k: v for k, v in os.environ.items() if k not in ("HELI_SIL_MULTI_HOST", PROFILE_VAR)}
    env["ROS_DOMAIN_ID"] = _domain(offset)
    r = subprocess.run(["bash", "-c", 'source scripts/_env.sh && env -0'], cwd=REPO, env=env,
                       capture_output=True, timeout=600)
    assert r.returncode == 0, r.stderr.decode()
    out = dict(item.split("=", 1) for item in r.stdout.decode().split("\0") if "=" in item)
    for k, v in overrides.items():
        if v is None:
            out.pop(k, None)
        else:
            out[k] = v
    return out


def _exe(pkg: str, name: str) -> list[str]:
    from heli_control.graph.processes import node_command
    return node_command(pkg, name)


# --- what a process has bound ------------------------------------------------------------------

def _address(hex_addr: str) -> ipaddress._BaseAddress:
    """/proc/net/* prints the address as 32-bit words in host byte order."""
    raw = b"".join(struct.pack("=I", int(hex_addr[i:i + 8], 16))
                   for i in range(0, len(hex_addr), 8))
    family = socket.AF_INET6 if len(raw) == 16 else socket.AF_INET
    return ipaddress.ip_address(socket.inet_ntop(family, raw))


def _group_pids(pgid: int) -> list[int]:
    """Every live process of a process group (a node may be a child of `ros2 run`)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                pids.append(int(d.name))
    return pids


def bound_sockets(pid: int) -> list[tuple[str, ipaddress._BaseAddress, int]]:
    """(table, local address, local port) of every IPv4/IPv6 socket the process holds."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:  # closed meanwhile
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:["):-1])
    found = []
    for table in TABLES:
        try:
            lines = Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]
        except OSError:  # e.g. no IPv6, or udplite not built
            continue
        for line in lines:
            cols = line.split()
            if len(cols) > 9 and cols[9] in inodes:
                hex_addr, hex_port = cols[1].split(":")
                found.append((table, _address(hex_addr), int(hex_port, 16)))
    return found


def _is_loopback(addr: ipaddress._BaseAddress) -> bool:
    mapped = getattr(addr, "ipv4_mapped", None)
    return (mapped or addr).is_loopback


def exposed(sockets) -> list:
    """The sockets bound to something other than loopback (0.0.0.0 and :: included)."""
    return [s for s in sockets if not _is_loopback(s[1])]


def test_check_itself():
    ip = ipaddress.ip_address
    assert _address("0100007F") == ip("127.0.0.1") or sys.byteorder == "big"
    assert _address("00000000000000000000000001000000") == ip("::1") or sys.byteorder == "big"
    assert exposed([("udp", ip("0.0.0.0"), 7400)])
    assert exposed([("udp6", ip("::"), 7400)])
    assert exposed([("udp", ip("192.0.2.2"), 1)])
    assert not exposed([("udp", ip("127.0.0.1"), 1), ("udp", ip("127.3.0.1"), 1),
                        ("udp6", ip("::1"), 1), ("udp6", ip("::ffff:127.0.0.1"), 1)])
    # This process: a socket bound to every interface is seen and flagged, one on loopback is not.
    with (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a,
          socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as b):
        a.bind(("0.0.0.0", 0))
        b.bind(("127.0.0.1", 0))
        mine = {port: addr for _, addr, port in bound_sockets(os.getpid())}
        assert mine[a.getsockname()[1]] == ipaddress.ip_address("0.0.0.0")
        assert mine[b.getsockname()[1]] == ipaddress.ip_address("127.0.0.1")


# --- real nodes --------------------------------------------------------------------------------

def _start(cmd: list[str], env: dict, log: Path) -> subprocess.Popen:
    with open(log, "wb") as f:
        return subprocess.Popen(cmd, env=env, stdout=f, stderr=subprocess.STDOUT,
                                start_new_session=True)


def _wait_up(p: subprocess.Popen, log: Path, timeout: float = 60.0) -> None:
    """Until the node logs '<name> up' (its participant, publishers and subscriptions exist)."""
    deadline = time.monotonic() + timeout
    while " up" not in log.read_text(errors="replace"):
        assert p.poll() is None, (
            f"node exited ({p.returncode}):\n{log.read_text(errors='replace')}")
        assert time.monotonic() < deadline, (
            f"node not up in {timeout} s:\n{log.read_text(errors='replace')}")
        time.sleep(0.1)


def _stop(procs: list[subprocess.Popen]) -> None:
    """SIGINT each process group, then SIGKILL what is left: no orphans."""
    for sig, grace in ((signal.SIGINT, 10.0), (signal.SIGKILL, 5.0)):
        for p in procs:
            if _group_pids(p.pid):
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and any(_group_pids(p.pid) for p in procs):
            for p in procs:
                p.poll()  # reap
            time.sleep(0.1)
    for p in procs:
        p.wait(5)
    assert not any(_group_pids(p.pid) for p in procs), "processes left running"


def _node_sockets(procs: list[subprocess.Popen]) -> dict[int, list]:
    return {pid: bound_sockets(pid) for p in procs for pid in _group_pids(p.pid)}


def _run_nodes(tmp_path: Path, env: dict, nodes, ready: tuple[str, str] | None = None,
               timeout: float = 60.0) -> dict[int, list]:
    """Start the nodes (``(package, executable, extra arguments)``), wait until each is up and,
    with ``ready = (executable, text)``, until that node's log says ``text``; return every socket
    each of their processes had bound, sampled every 0.1 s until then."""
    procs = []
    seen: dict[int, set] = {}

    def sample():
        for pid, socks in _node_sockets(procs).items():
            seen.setdefault(pid, set()).update(socks)
    try:
        for pkg, name, extra in nodes:
            procs.append(_start([*_exe(pkg, name), *extra], env, tmp_path / f"{name}.log"))
        for p, (_, name, _) in zip(procs, nodes):
            _wait_up(p, tmp_path / f"{name}.log")
        sample()
        if ready is not None:
            log = tmp_path / f"{ready[0]}.log"
            deadline = time.monotonic() + timeout
            while ready[1] not in log.read_text(errors="replace"):
                assert all(p.poll() is None for p in procs), "a node exited"
                assert time.monotonic() < deadline, (
                    f"{ready[0]} did not say {ready[1]!r} in {timeout:g} s:\n"
                    f"{log.read_text(errors='replace')}")
                sample()
                time.sleep(0.1)
            sample()
        return {pid: sorted(socks, key=str) for pid, socks in seen.items()}
    finally:
        _stop(procs)


@pytest.mark.ros
def test_default_environment_binds_loopback_only(tmp_path):
    env = _script_env(71)
    assert Path(env[PROFILE_VAR]) == PROFILE and PROFILE.is_file()
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    # The plant starts on the controller's subscription alone; the controller, once it has the
    # plant's first odometry, names the reference it waits for: both have discovered each other
    # and exchanged data, so every socket discovery and traffic open exists.
    plant_alone = ["--ros-args", "-p", "timing.expected_subscribers:=1",
                   "-p", "timing.wait_for_monitor:=false"]
    socks = _run_nodes(tmp_path, env, [("heli_control", "controller", []),
                                       ("heli_sim", "plant", plant_alone)],
                       ready=("controller", "waiting for reference"))
    assert len(socks) >= 2
    for pid, s in socks.items():
        assert any(t.startswith("udp") for t, _, _ in s), (
            f"pid {pid}: no DDS socket found, check not exercised: {s}")
        assert not exposed(s), f"pid {pid} has sockets off loopback: {exposed(s)} (all: {s})"


@pytest.mark.ros
def test_negative_control_without_profile_binds_every_interface(tmp_path):
    """Without the profile (LOCALHOST range, no profile): rmw_fastrtps' own UDPv4 transport binds
    0.0.0.0."""
    env = _script_env(72, **{PROFILE_VAR: None, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    # a participant binds its sockets when it is created: up is the state to inspect
    socks = _run_nodes(tmp_path, env, [("heli_control", "controller", [])])
    every = [s for v in socks.values() for s in v]
    assert any(addr == ipaddress.ip_address("0.0.0.0") for _, addr, _ in every), every
    assert exposed(every)


@pytest.mark.ros
def test_launcher_children_bind_loopback_only(tmp_path):
    """The launcher run without _env.sh (no profile variable, no range): its nodes still get the
    profile."""
    env = {k: v for k, v in os.environ.items()
           if k not in (PROFILE_VAR, "ROS_AUTOMATIC_DISCOVERY_RANGE", "HELI_SIL_MULTI_HOST")}
    env["ROS_DOMAIN_ID"] = _domain(73)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--mode", "lockstep",
           "--duration", "2", "--out", str(out), "--no-record", "--no-analysis"]
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         start_new_session=True)
    try:
        pids_file = out / "pids.json"
        deadline = time.monotonic() + 60
        while not pids_file.exists() and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.1)
        assert pids_file.exists(), (p.communicate(timeout=60)[0].decode(errors="replace")
                                    if p.poll() is not None else "")
        pids = json.loads(pids_file.read_text())
        logs = [out / "logs" / f"{name}.log" for name in pids]
        # each node logs '<name> up' once created; the monitor 'monitor ready: all topics matched'
        while not all(f.exists() and any(w in f.read_text(errors="replace")
                                         for w in (" up", " ready"))
                      for f in logs):
            assert time.monotonic() < deadline and p.poll() is None, "nodes not up"
            time.sleep(0.1)
        # flying: every node has discovered its peers and data flows (the plant's log)
        plant_log = out / "logs" / "plant.log"
        while "commands arriving" not in plant_log.read_text(errors="replace"):
            assert time.monotonic() < deadline and p.poll() is None, "the graph did not fly"
            time.sleep(0.05)
        socks = {name: [s for pid in _group_pids(pgid) for s in bound_sockets(pid)]
                 for name, pgid in pids.items()}
        text, _ = p.communicate(timeout=180)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    text = text.decode(errors="replace")
    assert p.returncode == 0, text
    assert json.loads((out / "metrics.json").read_text())["end_reason"] == "completed", text
    for name, s in socks.items():
        assert any(t.startswith("udp") for t, _, _ in s), (
            f"{name}: no DDS socket seen (exited before inspection?): {s}\n{text}")
        assert not exposed(s), f"{name}: sockets off loopback: {exposed(s)} (all: {s})"
    for name, pgid in pids.items():
        assert not _group_pids(pgid), f"{name} left running"


def test_multi_host_switch():
    """HELI_SIL_MULTI_HOST=1 leaves the profile out (even an inherited one) and says so on stderr;
    no node is run."""
    env = dict(os.environ, HELI_SIL_MULTI_HOST="1", ROS_DOMAIN_ID=_domain(74))
    env[PROFILE_VAR] = str(PROFILE)  # as inherited from a shell that sourced _env.sh before
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    r = subprocess.run(["bash", "-c", 'source scripts/_env.sh && env -0'], cwd=REPO, env=env,
                       capture_output=True, timeout=600)
    assert r.returncode == 0, r.stderr.decode()
    out = dict(item.split("=", 1) for item in r.stdout.decode().split("\0") if "=" in item)
    assert PROFILE_VAR not in out
    assert out["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    notes = [line for line in r.stderr.decode().splitlines() if "HELI_SIL_MULTI_HOST" in line]
    assert len(notes) == 1, r.stderr.decode()

    from heli_control.graph.processes import keep_dds_local
    child = {"HELI_SIL_MULTI_HOST": "1", PROFILE_VAR: str(PROFILE),
             "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}
    keep_dds_local(child)
    assert PROFILE_VAR not in child and child["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    child = {}
    keep_dds_local(child)
    assert Path(child[PROFILE_VAR]).resolve() == PROFILE.resolve()
    assert child["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    child = {PROFILE_VAR: "/elsewhere/own.xml"}  # someone's own profile: kept, LOCALHOST range
    keep_dds_local(child)
    assert child == {PROFILE_VAR: "/elsewhere/own.xml",
                     "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                     "RMW_FASTRTPS_PUBLICATION_MODE": "SYNCHRONOUS"}
    child = {"RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS"}   # a user's choice is kept
    keep_dds_local(child)
    assert child["RMW_FASTRTPS_PUBLICATION_MODE"] == "ASYNCHRONOUS"


def test_conftest_default():
    if os.environ.get("HELI_SIL_MULTI_HOST") == "1":
        pytest.skip("multi-host mode")
    assert Path(os.environ[PROFILE_VAR]).resolve() == PROFILE.resolve()
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
