"""tf2_msgs built into the venv (scripts/build_tf2_msgs.sh): it imports, serialises, and has
upstream Jazzy's type hash, so tf2 listeners of a ROS install accept its messages."""

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import time

import pytest

REPO = Path(__file__).resolve().parents[1]
BUILD_SCRIPT = REPO / "scripts" / "build_tf2_msgs.sh"
# tf2_msgs/msg/TFMessage of ROS 2 Jazzy (its share/tf2_msgs/msg/TFMessage.json).
UPSTREAM_HASH = "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
BUILD_TOOLS = ("gcc", "g++", "cmake")


def _tf2_msgs():
    """The tf2_msgs.msg module; a skip where the set-up could not build it (no compiler)."""
    try:
        import tf2_msgs.msg
    except ImportError as exc:
        missing = [t for t in BUILD_TOOLS if shutil.which(t) is None]
        if missing:
            pytest.skip(f"tf2_msgs not built here (missing {', '.join(missing)})")
        raise AssertionError(f"tf2_msgs does not import although {', '.join(BUILD_TOOLS)} are "
                             f"installed ({exc}); see .venv/.tf2_msgs_build.log") from exc
    return tf2_msgs.msg


def _share_dirs():
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    return [Path(p) / "share" / "tf2_msgs" for p in [*prefixes, sys.prefix]]


def test_tf2_msgs_imports():
    msg = _tf2_msgs()
    assert msg.TFMessage.__name__ == "TFMessage"
    assert "transforms" in msg.TFMessage.get_fields_and_field_types()


def test_tfmessage_round_trips_through_rclpy_serialization():
    from geometry_msgs.msg import TransformStamped
    from rclpy.serialization import deserialize_message, serialize_message

    msg = _tf2_msgs()
    out = msg.TFMessage()
    for i, child in enumerate(("base_link", "rotor")):
        t = TransformStamped()
        t.header.stamp.sec, t.header.stamp.nanosec = 12, 345_000_000 + i
        t.header.frame_id = "map"
        t.child_frame_id = child
        t.transform.translation.x, t.transform.translation.y = 1.5, -2.25
        t.transform.rotation.z, t.transform.rotation.w = 0.6, 0.8
        out.transforms.append(t)
    data = serialize_message(out)
    back = deserialize_message(data, msg.TFMessage)
    assert back == out
    assert [t.child_frame_id for t in back.transforms] == ["base_link", "rotor"]


def test_installed_type_description_has_the_upstream_hash():
    _tf2_msgs()
    found = [d / "msg" / "TFMessage.json" for d in _share_dirs()
             if (d / "msg" / "TFMessage.json").is_file()]
    assert found, f"no share/tf2_msgs/msg/TFMessage.json under {_share_dirs()}"
    hashes = {h["type_name"]: h["hash_string"]
              for h in json.loads(found[0].read_text())["type_hashes"]}
    assert hashes["tf2_msgs/msg/TFMessage"] == UPSTREAM_HASH


@pytest.mark.ros
def test_publisher_announces_the_upstream_hash():
    """The hash the compiled type support gives DDS: what a remote tf2 listener compares."""
    import rclpy

    msg = _tf2_msgs()
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("tf2_msgs_hash_probe", context=context)
        node.create_publisher(msg.TFMessage, "tf", 1)
        deadline = time.monotonic() + 5.0
        infos = node.get_publishers_info_by_topic("/tf")
        while not infos and time.monotonic() < deadline:
            time.sleep(0.05)
            infos = node.get_publishers_info_by_topic("/tf")
        assert [str(i.topic_type_hash) for i in infos] == [UPSTREAM_HASH]
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_build_script_skips_when_tf2_msgs_imports():
    _tf2_msgs()
    r = subprocess.run(["bash", str(BUILD_SCRIPT), sys.prefix], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout + r.stderr == ""


def test_build_script_says_in_one_line_which_tool_is_missing(tmp_path):
    # A venv whose Python imports nothing and a PATH without compilers: nothing is built.
    venv, bin_dir = tmp_path / "venv", tmp_path / "bin"
    (venv / "bin").mkdir(parents=True)
    bin_dir.mkdir()
    python = venv / "bin" / "python"
    python.write_text("#!/bin/sh\nexit 1\n")
    python.chmod(0o755)
    (bin_dir / "dirname").symlink_to(shutil.which("dirname"))
    r = subprocess.run([shutil.which("bash"), str(BUILD_SCRIPT), str(venv)], capture_output=True,
                       text=True, timeout=60, env={"PATH": str(bin_dir), "HOME": str(tmp_path)})
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "gcc g++ cmake" in lines[0] and "without /tf" in lines[0]
    assert list(venv.iterdir()) == [venv / "bin"]
