"""/tf: the plant's odom → base_link transforms (tf2_msgs/TFMessage), encoded and recorded.

The encoding is checked against rclpy's deserialisation (no DDS): one TransformStamped with the
odometry's stamp, frames and pose. The DDS tests run a short lockstep graph and read its bag
back with rosbags, then two namespaced vehicles with their own frame prefixes on one /tf.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

from graph_run import finish, rosbags_messages, stop
from hypothesis import given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from ros_env import isolated_env

# Built into the venv by the set-up (scripts/build_tf2_msgs.sh): not importing it is a failure.
from tf2_msgs.msg import TFMessage

from heli_msgs_py.runtime.vehicle_frames import frame_prefix_for
from heli_msgs_py.wire import codecs, topics

#: REP 2011 type hash of tf2_msgs/msg/TFMessage (Jazzy).
TF_TYPE_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"

finite = st.floats(-1e6, 1e6, allow_nan=False, width=64)


def states():
    return st.tuples(st.lists(finite, min_size=3, max_size=3),
                     st.lists(finite, min_size=3, max_size=3),
                     st.tuples(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1)),
                     st.lists(finite, min_size=3, max_size=3)).map(
        lambda t: np.array([*t[0], *t[1], *t[2], *t[3]]))


def assert_transform_is_pose(tf, odom) -> None:
    """The TransformStamped ``tf`` carries exactly the Odometry ``odom``'s stamp, frames, pose."""
    assert tf.header.stamp == odom.header.stamp
    assert tf.header.frame_id == odom.header.frame_id
    assert tf.child_frame_id == odom.child_frame_id
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    t, r = tf.transform.translation, tf.transform.rotation
    assert (t.x, t.y, t.z) == (p.x, p.y, p.z)
    assert (r.x, r.y, r.z, r.w) == (q.x, q.y, q.z, q.w)


@settings(max_examples=200, deadline=None)
@given(states(), st.integers(0, (2 ** 31 - 1) * 10 ** 9),
       st.sampled_from(["", "heli1/", "heli2", "a/b/"]))
def test_tf_encoding_equals_the_odometry_pose(x, stamp_ns, prefix):
    world = topics.prefixed_frame(prefix, topics.WORLD_FRAME)
    body = topics.prefixed_frame(prefix, topics.BODY_FRAME)
    odom_bytes, tf_bytes = codecs.encode_odometry_tf_cdr(x, stamp_ns, world, body)
    assert odom_bytes == codecs.encode_odometry_cdr(x, stamp_ns, world, body)
    odom = deserialize_message(odom_bytes, Odometry)
    msg = deserialize_message(tf_bytes, TFMessage)
    assert len(msg.transforms) == 1
    assert_transform_is_pose(msg.transforms[0], odom)
    # the prefixed odometry is still accepted by every odometry subscriber
    assert codecs.decode_odometry_cdr(odom_bytes)[0] == stamp_ns


def test_prefixed_frames():
    assert topics.prefixed_frame("", "odom") == "odom"
    assert topics.prefixed_frame("heli1/", "odom") == "heli1/odom"
    assert topics.prefixed_frame("/heli1", "base_link") == "heli1/base_link"
    x = np.zeros(12)
    with pytest.raises(codecs.MessageError):
        codecs.decode_odometry_cdr(codecs.encode_odometry_cdr(x, 0, "heli1/map"))
    with pytest.raises(codecs.MessageError):
        codecs.decode_odometry_cdr(codecs.encode_odometry_cdr(x, 0, "myodom"))


def test_a_namespaced_vehicle_names_its_frames_after_its_namespace_unless_told():
    assert frame_prefix_for("", "/heli1") == "heli1"
    assert frame_prefix_for("", "/fleet/heli2") == "fleet/heli2"
    assert frame_prefix_for("", "/") == ""              # the root namespace: odom, base_link
    assert frame_prefix_for("/", "/heli1") == ""        # no prefix, said so
    assert frame_prefix_for("uav7/", "/heli1") == "uav7"
    assert topics.prefixed_frame(frame_prefix_for("", "/heli1"), topics.WORLD_FRAME) == (
        "heli1/odom")


def test_without_tf_no_second_message():
    odom_bytes, tf_bytes = codecs.encode_odometry_tf_cdr(np.zeros(12), 5, with_tf=False)
    assert tf_bytes is None
    assert odom_bytes == codecs.encode_odometry_cdr(np.zeros(12), 5)


# --- over DDS: a recorded lockstep run, two namespaced vehicles -------------------------------
RATE_HZ = 200.0
#: The recorded run is analysed: long enough that the 5 s metrics window is not empty.
DURATION_S = 6.0
#: The two vehicles are not analysed.
FLEET_DURATION_S = 2.0


def _samples(duration_s: float) -> int:
    return int(duration_s * RATE_HZ) + 1


def _launch(out: Path, env: dict, duration_s: float, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--mode", "lockstep",
           "--duration", str(duration_s), "--control-rate-hz", str(RATE_HZ), "--out", str(out),
           "--no-visualization", *extra]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def _tf_and_odometry(bag: Path) -> tuple[list, dict]:
    """(transforms in log order, {stamp ns: odometry}) of a bag, read with rosbags."""
    transforms, odom = [], {}
    for topic, _, msg in rosbags_messages(bag):
        if topic == topics.TF:
            transforms.extend(msg.transforms)
        elif topic.endswith("/" + topics.ODOMETRY):
            s = msg.header.stamp
            odom[s.sec * 10 ** 9 + s.nanosec] = msg
    return transforms, odom


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("tf") / "run"
    finish(_launch(out, isolated_env(71), DURATION_S), timeout=240)
    return out


@pytest.mark.ros
def test_bag_holds_one_transform_per_odometry_sample(recorded):
    from heli_control.recording import bag_reader
    bag = recorded / "bag"
    tf_topic = bag_reader.topics_of(bag)[topics.TF]
    assert tf_topic.msgtype == "tf2_msgs/msg/TFMessage"
    assert tf_topic.type_hash == TF_TYPE_HASH
    # as discovered: DDS does not tell a publisher's history (keep last 100) to the others
    assert tf_topic.qos and all(q["reliability"] == "reliable" and q["durability"] == "volatile"
                                for q in tf_topic.qos), tf_topic.qos
    transforms, odom = _tf_and_odometry(bag)
    n = _samples(DURATION_S)
    assert len(odom) == n
    assert len(transforms) == n
    for tf in transforms:
        s = tf.header.stamp
        assert_transform_is_pose(tf, odom[s.sec * 10 ** 9 + s.nanosec])
    assert ({(tf.header.frame_id, tf.child_frame_id) for tf in transforms}
            == {(topics.WORLD_FRAME, topics.BODY_FRAME)})
    report = (recorded / "analysis" / "report.md").read_text()
    assert f"/tf: {n} transforms for {n} odometry samples (one each)" in report


#: A /tf subscriber (as tf2's TransformListener subscribes): counts the (parent, child) pairs it
#: receives until "stop" on stdin (or the time limit), then prints them as JSON.
_LISTENER = """
import json, sys, threading, time
import rclpy
from tf2_msgs.msg import TFMessage
from heli_msgs_py.wire import topics
rclpy.init()
node = rclpy.create_node("tf_listener")
seen = {}
def on_tf(msg):
    for t in msg.transforms:
        key = t.header.frame_id + " " + t.child_frame_id
        seen[key] = seen.get(key, 0) + 1
node.create_subscription(TFMessage, topics.TF, on_tf, topics.TF_QOS)
stopped = threading.Event()
threading.Thread(target=lambda: (sys.stdin.readline(), stopped.set()), daemon=True).start()
deadline = time.monotonic() + float(sys.argv[1])
print("listening", flush=True)
while time.monotonic() < deadline and not stopped.is_set():
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps(seen), flush=True)
"""


@pytest.mark.ros
def test_two_vehicles_share_one_tf_tree(tmp_path):
    env = isolated_env(72)
    runs = {}
    for name in ("heli1", "heli2"):
        params = tmp_path / f"{name}.yaml"
        # two graphs start at once on a shared 2-core machine: a node can take over 10 s to
        # come up, so each waits longer for the others
        params.write_text("/**:\n  ros__parameters:\n    timing:\n"
                          "      lockstep_timeout_s: 60.0\n")
        runs[name] = tmp_path / name
    listener = subprocess.Popen([sys.executable, "-c", _LISTENER, "300"], env=env,
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                start_new_session=True)
    try:
        assert listener.stdout.readline().strip() == "listening"
        procs = {name: _launch(out, env, FLEET_DURATION_S, "--namespace", f"/{name}",
                               "--no-analysis", "--timeout", "150",
                               "--params-file", str(tmp_path / f"{name}.yaml"))
                 for name, out in runs.items()}
        for p in procs.values():
            finish(p, timeout=180)
        out, _ = listener.communicate("stop\n", timeout=30)
    finally:
        stop(listener)
    seen = json.loads(out.strip().splitlines()[-1])
    pairs = {tuple(k.split(" ")) for k in seen}
    assert pairs == {("heli1/odom", "heli1/base_link"), ("heli2/odom", "heli2/base_link")}, seen
    for name, out_dir in runs.items():
        transforms, odom = _tf_and_odometry(out_dir / "bag")
        assert {o.header.frame_id for o in odom.values()} == {f"{name}/odom"}
        assert {o.child_frame_id for o in odom.values()} == {f"{name}/base_link"}
        mine = [t for t in transforms if t.header.frame_id == f"{name}/odom"]
        assert len(mine) == len(odom) == _samples(FLEET_DURATION_S)
