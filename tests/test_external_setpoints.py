"""Another ROS stack flies the helicopter: setpoints from a separate process into a lockstep graph.

One recorded lockstep run (scenario ``external``: hold the start point until a setpoint; DOBC with
the default disturbance, seed 0; 200 Hz to keep the test short: DURATION_S simulated, flown several
times faster than real time) while tests/external_stack.py, a separate process with its own rclpy,
publishes a PoseStamped in an unknown frame (refused), then a valid PoseStamped on command/pose
and, once the vehicle is there, a nav_msgs/Path of two poses on command/path. Everything is checked
from the bag with readers that share no code with the stack (rosbags, mcap-ros2-support):

* each goal reached: within TOL_M (0.1 m) of it at the planned arrival + SETTLE_S (1 s), and
  staying so until the next setpoint (or the end);
* the reference stays within the configured limits (setpoints.* of controller.yaml) and has no
  jump: between two samples position changes by at most v_max·dt, velocity by at most a_max·dt;
* the command has no discontinuity: around each setpoint's application no step between two
  samples larger than anywhere else in the flight (SWITCH_STEP_RATIO);
* the markers are in the bag, decodable by both readers, in ``odom``, and the vehicle marker is at
  the odometry pose of its stamp;
* the Foxglove layout's topics and message paths exist in the bag's schemas.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import re
import subprocess
import sys

from graph_run import rosbags_messages, stop
import numpy as np
import pytest
from ros_env import isolated_env

from heli_control.sim.config import RunConfig

pytestmark = pytest.mark.ros  # node processes over DDS

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / "docs" / "foxglove" / "heli_sil_layout.json"
RATE_HZ = 200.0
DT = 1.0 / RATE_HZ
# Sim time for both goals: the other stack waits in wall time (discovery, resends), and the
# lockstep graph at 200 Hz flies several times faster than real time (a 2 s wait: 10 s of flight).
DURATION_S = 60.0
TOL_M = 0.1
SETTLE_S = 1.0
#: Around a setpoint's application (± SWITCH_WINDOW_S) the command may step between two samples by
#: at most SWITCH_STEP_RATIO × the largest step of the rest of the flight (the super-twisting law's
#: own step at 200 Hz, about 0.03 rad on δ_lon): a replanning adds nothing a steady flight does not
#: have.
SWITCH_WINDOW_S = 0.25
SWITCH_STEP_RATIO = 1.0
FIRST_SETPOINT_AFTER_S = 2.0   # the other stack waits for the observer's start transient to pass
# Start: NED (8, 2, 1) = ENU (2, 8, -1), heading NED 0.2 rad. Goals ENU (east, north, up, yaw ENU).
POSE_GOAL = [4.0, 9.0, 0.0, math.pi / 2]
PATH_GOALS = [[4.0, 11.0, 0.0, math.pi / 2], [2.0, 11.0, 0.5, math.pi]]


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    out = tmp_path_factory.mktemp("external") / "run"
    env = isolated_env(71)
    launcher = subprocess.Popen(
        [sys.executable, "-m", "heli_control.tools.launch_sil", "--mode", "lockstep",
         "--visualization", "--scenario", "external", "--duration", str(DURATION_S),
         "--control-rate-hz", str(RATE_HZ), "--out", str(out), "--no-analysis"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        start_new_session=True)
    spec = {"pose": POSE_GOAL, "path": PATH_GOALS, "tol_m": TOL_M, "settle_s": SETTLE_S,
            "start_after_s": FIRST_SETPOINT_AFTER_S}
    stack = subprocess.Popen([sys.executable, str(REPO / "tests" / "external_stack.py"),
                              json.dumps(spec)], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        stack_out, _ = stack.communicate(timeout=150)
        log, _ = launcher.communicate(timeout=150)
    except subprocess.TimeoutExpired:
        stop(stack, 20.0)
        stop(launcher, 20.0)
        pytest.fail("the external stack or the run did not finish")
    finally:
        stop(stack, 20.0)
        stop(launcher, 20.0)
    assert launcher.returncode == 0, log
    assert stack.returncode == 0, stack_out + "\n" + (out / "logs" / "trajectory.log").read_text()
    report = json.loads(stack_out.strip().splitlines()[-1])
    return {"out": out, "bag": out / "bag", "report": report, "log": log,
            "messages": _rosbags_messages(out / "bag")}


def _rosbags_messages(bag: Path):
    """(topic, decoded message) with rosbags."""
    return [(topic, m) for topic, _, m in rosbags_messages(bag)]


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _series(flight, topic):
    return [m for t, m in flight["messages"] if t == topic]


def _odometry(flight) -> tuple[np.ndarray, np.ndarray]:
    msgs = _series(flight, "/odometry")
    t = np.array([_stamp(m) for m in msgs])
    p = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z]
                  for m in msgs])
    return t, p


def _plans(flight) -> list[dict]:
    return [s for s in (json.loads(m.data) for m in _series(flight, "/setpoint/status"))
            if s["state"] == "planned"]


def test_the_other_stack_reaches_each_goal(flight):
    rep = flight["report"]
    assert "frame_id 'map' is unknown" in rep["refused"]["reason"]
    assert [g["kind"] for g in rep["goals"]] == ["pose", "path"]
    plans = _plans(flight)
    assert [p["kind"] for p in plans] == ["pose", "path"]
    assert all(p["within_limits"] for p in plans)
    np.testing.assert_allclose(plans[0]["goals_enu"], [POSE_GOAL[:3]])
    np.testing.assert_allclose(plans[1]["goals_enu"], [g[:3] for g in PATH_GOALS])
    t, p = _odometry(flight)
    ends = [plans[1]["applied_at_s"], t[-1] + DT]
    for plan, goals, until in ((plans[0], [POSE_GOAL], ends[0]), (plans[1], PATH_GOALS, ends[1])):
        for arrival, goal in zip(plan["arrival_s"], goals):
            stay_until = until if goal is goals[-1] else arrival + SETTLE_S + DT
            settled = (t >= arrival + SETTLE_S) & (t < stay_until)
            assert settled.any(), (arrival, until)
            err = np.linalg.norm(p[settled] - goal[:3], axis=1)
            assert err.max() < TOL_M, (goal, err.max())
        # the documented time: the plan's arrival; the pose's 2.4 m take ~5 s at the default limits
        assert plan["arrival_s"][-1] - plan["applied_at_s"] < 15.0
    # heading at the end: the last pose's yaw (ENU π, facing west)
    last = _series(flight, "/odometry")[-1].pose.pose.orientation
    yaw = math.atan2(2 * (last.w * last.z + last.x * last.y), 1 - 2 * (last.y ** 2 + last.z ** 2))
    assert abs(math.remainder(yaw - math.pi, 2 * math.pi)) < 0.05


def test_reference_within_limits_and_without_jumps(flight):
    lim = RunConfig.from_files().setpoint_limits
    # Lockstep publishes the reference in chunks of points: the series is every point, by its time.
    points = {}
    for r in _series(flight, "/reference"):
        for p in r.points:
            t_ns = ((r.header.stamp.sec + p.time_from_start.sec) * 10 ** 9
                    + r.header.stamp.nanosec + p.time_from_start.nanosec)
            points.setdefault(t_ns, p)
    stamps = sorted(points)
    assert np.all(np.diff(stamps) == round(DT * 1e9))   # every control step, once
    pts = [points[s] for s in stamps]
    pos = np.array([[p.transforms[0].translation.x, p.transforms[0].translation.y,
                     p.transforms[0].translation.z] for p in pts])
    vel = np.array([[p.velocities[0].linear.x, p.velocities[0].linear.y,
                     p.velocities[0].linear.z] for p in pts])
    acc = np.array([[p.accelerations[0].linear.x, p.accelerations[0].linear.y,
                     p.accelerations[0].linear.z] for p in pts])
    tol = 1 + 1e-6
    assert np.max(np.linalg.norm(vel, axis=1)) <= lim.max_speed_m_s * tol
    assert np.max(np.abs(vel[:, 2])) <= lim.max_vertical_speed_m_s * tol
    assert np.max(np.linalg.norm(acc, axis=1)) <= lim.max_acceleration_m_s2 * tol
    tilt = np.arctan2(np.hypot(acc[:, 0], acc[:, 1]), 9.81 + acc[:, 2])   # ENU: up is +z
    assert np.max(tilt) <= lim.max_tilt_rad * tol
    assert np.max(np.linalg.norm(np.diff(pos, axis=0), axis=1)) <= lim.max_speed_m_s * DT * tol
    assert (np.max(np.linalg.norm(np.diff(vel, axis=0), axis=1))
            <= lim.max_acceleration_m_s2 * DT * tol)
    assert np.linalg.norm(vel, axis=1).max() > 0.5 * lim.max_speed_m_s  # it did move


def test_command_has_no_discontinuity_at_the_switches(flight):
    cmds = _series(flight, "/command/actuators")
    u = np.array([list(m.position) for m in cmds])
    t = np.array([_stamp(m) for m in cmds])[1:]
    steps = np.abs(np.diff(u, axis=0))
    assert np.all(np.isfinite(u))
    applied = [p["applied_at_s"] for p in _plans(flight)]
    assert min(applied) >= FIRST_SETPOINT_AFTER_S
    near = np.zeros(len(t), bool)
    for a in applied:
        near |= np.abs(t - a) <= SWITCH_WINDOW_S
    steady = ~near & (t > 1.0)   # the first second: the observer's transient from d̂ = 0
    assert near.sum() >= 2 * len(applied) * SWITCH_WINDOW_S * RATE_HZ
    for c in range(4):
        assert steps[near, c].max() <= SWITCH_STEP_RATIO * steps[steady, c].max(), (
            c, steps[near, c].max(), steps[steady, c].max())


def test_markers_in_the_bag_with_both_readers(flight):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    n_expected = int(DURATION_S / 0.1) + 1
    with open(flight["bag"] / "bag_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        mcap_markers = [m for _, ch, _, m
                        in reader.iter_decoded_messages(topics=["/visualization/markers"])]
    ros_markers = _series(flight, "/visualization/markers")
    assert len(mcap_markers) == len(ros_markers) == n_expected
    odom = {_stamp(m): m.pose.pose for m in _series(flight, "/odometry")}
    for a, b in zip(ros_markers, mcap_markers):
        assert ([(m.ns, m.id, m.type) for m in a.markers]
                == [(m.ns, m.id, m.type) for m in b.markers])
        by_ns = {(m.ns, m.id): m for m in a.markers}
        vehicle = by_ns[("vehicle", 0)]
        assert vehicle.header.frame_id == "odom" and vehicle.type == 0  # ARROW
        pose = odom[_stamp(vehicle)]
        at = vehicle.pose.position
        assert (at.x, at.y, at.z) == pytest.approx(
            (pose.position.x, pose.position.y, pose.position.z), abs=1e-12)
    last = {m.ns: m for m in ros_markers[-1].markers}
    assert set(last) == {"vehicle", "flown_path", "reference_path", "goals"}
    assert len(last["flown_path"].points) == n_expected
    assert last["flown_path"].type == 4   # LINE_STRIP
    end = last["flown_path"].points[-1]
    assert math.dist((end.x, end.y, end.z), PATH_GOALS[-1][:3]) < TOL_M
    assert [(g.x, g.y, g.z) for g in last["goals"].points] == [tuple(g[:3]) for g in PATH_GOALS]


def _layout_paths(layout: dict) -> set[str]:
    """Every message path a panel of the layout plots or shows."""
    paths = set()
    for cfg in layout["configById"].values():
        for s in cfg.get("paths", []):
            paths.add(s["value"])
        for topic in cfg.get("topics", {}):
            paths.add(topic)
        if "topicPath" in cfg:
            paths.add(cfg["topicPath"])
    return paths


def _resolve(store, msgtype: str, fields: list[str]) -> str:
    """Walk ``fields`` (name or name[i]) through rosbags' field definitions of ``msgtype``; the
    type reached (a message type, or the base type name)."""
    for f in fields:
        m = re.fullmatch(r"(\w+)(\[\d+\])?", f)
        assert m, f
        defs = dict((name, d) for name, d in store.fielddefs[msgtype][1])
        assert m.group(1) in defs, f"{msgtype} has no field {m.group(1)}"
        kind, spec = defs[m.group(1)]
        if m.group(2):  # indexing: a sequence or array
            assert kind.name in ("SEQUENCE", "ARRAY"), f"{msgtype}.{f} is not a sequence"
            kind, spec = spec[0]
        if kind.name == "NAME":
            msgtype = spec
        else:
            assert kind.name == "BASE", f"{msgtype}.{f}"
            msgtype = spec[0]
    return msgtype


def test_foxglove_layout_refers_to_what_the_bag_has(flight):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    layout = json.loads(LAYOUT.read_text())
    store = get_typestore(Stores.EMPTY)
    with Reader(flight["bag"]) as r:
        types = {c.topic: c.msgtype for c in r.connections}
        for c in r.connections:
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
    paths = _layout_paths(layout)
    assert len(paths) >= 20
    for path in sorted(paths):
        # "/topic.field.sub[0].x" (Foxglove message path; @ modifiers apply to the value, not the
        # schema)
        value, _, modifiers = path.partition(".@")
        topic, _, rest = value.partition(".")
        assert topic in types, f"layout topic {topic} not in the bag"
        reached = _resolve(store, types[topic], rest.split(".")) if rest else types[topic]
        if modifiers.startswith("rpy"):
            assert reached == "geometry_msgs/msg/Quaternion", path
            assert modifiers.split(".")[1] in ("roll", "pitch", "yaw"), path
        elif rest:
            assert reached in ("float64", "float32", "string"), (path, reached)
    # a panel per figure of the paper
    titles = " ".join(str(c.get("title", "")) for c in layout["configById"].values())
    for fig in ("Figure 3", "Figure 4", "Figure 5", "Figure 6"):
        assert fig in titles
