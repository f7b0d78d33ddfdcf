"""Bag writer, readers, metadata and repair without ROS traffic (heli_control.recording.bag_*).

Expectations come from the formats' own readers: rosbags (rosbag2 directory
reader with its MCAP storage) and mcap-ros2-support decode what BagWriter
wrote; a truncated file (what SIGKILL leaves) is repaired into a bag both open.
"""

from __future__ import annotations

from collections import Counter
import os
from pathlib import Path
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from rclpy.serialization import serialize_message
import yaml

from heli_control.recording import (
    bag_format,
    bag_qos,
    bag_reader,
    bag_repair,
    bag_schemas,
    bag_writer,
)
from heli_msgs_py.wire import codecs, topics

ODOM = "nav_msgs/msg/Odometry"
CMD = "sensor_msgs/msg/JointState"


def _qos(q):
    return [bag_qos.qos_to_dict(q)]


def _write_bag(path: Path, n: int, chunk_size: int = 4096,
               flush_every: int = 0) -> list[tuple[str, bytes]]:
    """n odometry + n commands, stamped k ms; returns what was written, in order."""
    w = bag_writer.BagWriter(path, chunk_size=chunk_size)
    w.add_topic("/odometry", ODOM, _qos(topics.LOCKSTEP_QOS))
    w.add_topic("/command/actuators", CMD, _qos(topics.LOCKSTEP_QOS))
    written = []
    for k in range(n):
        x = np.zeros(12)
        x[0:3] = [k * 0.01, 1.0, -2.0]
        for topic, msg in (("/odometry", codecs.encode_odometry(x, k * 1_000_000)),
                           ("/command/actuators",
                            codecs.encode_command(np.full(4, k * 1e-3), k * 1_000_000))):
            data = serialize_message(msg)
            w.write(topic, data, 1_000_000_000 + k * 1_000_000,
                    1_000_000_000 + k * 1_000_000 - 500)
            written.append((topic, data))
        if flush_every and (k + 1) % flush_every == 0:
            w.flush()
    return w, written


def _rosbags_read(bag: Path) -> list[tuple[str, bytes]]:
    from rosbags.rosbag2 import Reader
    with Reader(bag) as r:
        return [(c.topic, bytes(raw)) for c, _, raw in r.messages()]


def _mcap_ros2_read(mcap: Path) -> Counter:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return Counter(ch.topic for _, ch, _, _ in reader.iter_decoded_messages())


def test_message_definitions_are_complete_ros2msg():
    d = bag_schemas.message_definition(ODOM)
    odometry_msg = bag_schemas._interface_file("nav_msgs", "Odometry", "msg")
    assert d.startswith(Path(odometry_msg).read_text())
    deps = [line[5:] for line in d.splitlines() if line.startswith("MSG: ")]
    assert set(deps) == {"std_msgs/Header", "builtin_interfaces/Time",
                         "geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose",
                         "geometry_msgs/Point", "geometry_msgs/Quaternion",
                         "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist",
                         "geometry_msgs/Vector3"}
    assert d.count("=" * 80 + "\nMSG: ") == len(deps)
    # rosbags parses it into the same fields as its own Jazzy type store.
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    parsed = get_types_from_msg(d, ODOM)
    ref = get_typestore(Stores.ROS2_JAZZY)
    for name in ("nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseWithCovariance",
                 "std_msgs/msg/Header"):
        assert [f[0] for f in parsed[name][1]] == [f[0] for f in ref.fielddefs[name][1]], name
    assert bag_schemas.type_hash(ODOM).startswith("RIHS01_")


def test_qos_dict_round_trip():
    for q in (topics.LOCKSTEP_QOS, topics.REALTIME_QOS, topics.STATUS_QOS):
        d = bag_qos.qos_to_dict(q)
        assert bag_qos.parse_qos_yaml(bag_qos.qos_yaml([d])) == [d]
        back = bag_qos.qos_from_dict(d)
        assert (back.reliability, back.durability, back.history, back.depth) == \
            (q.reliability, q.durability, q.history, q.depth)
    d = bag_qos.qos_to_dict(topics.LOCKSTEP_QOS)
    assert d["reliability"] == "reliable" and d["durability"] == "transient_local"
    assert d["deadline"] == {"sec": 0, "nsec": 0}


def test_written_bag_reads_back_with_both_readers(tmp_path):
    bag = tmp_path / "b"
    w, written = _write_bag(bag, 300)
    doc = w.close()
    info = doc["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["b_0.mcap"] and (bag / "b_0.mcap").is_file()
    assert info["message_count"] == 600
    assert ({t["topic_metadata"]["name"]: t["message_count"]
             for t in info["topics_with_message_count"]}
            == {"/odometry": 300, "/command/actuators": 300})
    assert _rosbags_read(bag) == written          # every message, byte for byte, in order
    assert (_mcap_ros2_read(bag / "b_0.mcap")
            == Counter({"/odometry": 300, "/command/actuators": 300}))
    summary = bag_reader.read_summary(bag / "b_0.mcap")
    assert (summary.statistics.chunk_count > 5
            and all(c.compression == "zstd" for c in summary.chunk_indexes))
    assert summary.chunk_indexes and all(c.message_index_offsets for c in summary.chunk_indexes)
    ch = next(c for c in summary.channels.values() if c.topic == "/odometry")
    schema = summary.schemas[ch.schema_id]
    assert (schema.encoding, ch.message_encoding, schema.name) == ("ros2msg", "cdr", ODOM)
    # metadata.yaml's QoS is exactly the channel's (else rosbags yields nothing)
    tm = next(t["topic_metadata"] for t in info["topics_with_message_count"]
              if t["topic_metadata"]["name"] == "/odometry")
    assert tm["offered_qos_profiles"] == yaml.safe_load(ch.metadata["offered_qos_profiles"])


def test_unwritable_paths_fail_at_start(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(bag_format.BagError, match="cannot create bag directory"):
        bag_writer.BagWriter(f / "bag")
    with pytest.raises(bag_format.BagError, match="not a directory"):
        bag_writer.BagWriter(f)
    full = tmp_path / "existing"
    full.mkdir()
    (full / "something").write_text("x")
    with pytest.raises(bag_format.BagError, match="not empty"):
        bag_writer.BagWriter(full)
    with pytest.raises(bag_format.BagError, match="cannot create bag directory"):
        bag_writer.BagWriter("/proc/heli_bag_test/bag")


def test_disk_full_fails_at_first_failed_write_and_is_repairable(tmp_path):
    """RLIMIT_FSIZE makes the kernel refuse writes past 64 KiB, as a full disk does."""
    bag = tmp_path / "full"
    script = textwrap.dedent(f"""
        import resource, signal, sys
        import numpy as np
        from rclpy.serialization import serialize_message
        from heli_control.recording import bag_qos, bag_writer
        from heli_msgs_py.wire import codecs, topics
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (65536, 65536))
        w = bag_writer.BagWriter({str(bag)!r}, chunk_size=4096)
        w.add_topic("/odometry", "nav_msgs/msg/Odometry",
                    [bag_qos.qos_to_dict(topics.LOCKSTEP_QOS)])
        for k in range(100000):
            try:
                w.write("/odometry", serialize_message(codecs.encode_odometry(np.zeros(12), k)),
                        10 + k)
            except OSError as exc:
                print("FAILED", k, exc.errno)
                sys.exit(0)
        print("NO FAILURE")
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=60)
    assert "FAILED" in out.stdout, out.stdout + out.stderr
    k, errno_ = map(int, out.stdout.split()[1:3])
    assert errno_ == 27  # EFBIG: the write that crossed the limit raised at once
    rep = bag_repair.repair(bag)
    # Writes 0..k-1 returned; write k raised, but it may have been the one that flushed the chunk
    # holding message k, with only the records after the chunk refused: k + 1 at most.
    assert not rep.was_complete and 0 < rep.messages <= k + 1
    assert k - rep.messages <= rep.max_chunk_messages + 1
    assert len(_rosbags_read(bag)) == rep.messages


def _chunk_ends(mcap: Path) -> list[tuple[int, int]]:
    """(end offset, messages) of each chunk of a complete file."""
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk
    out = []
    with open(mcap, "rb") as f:
        for rec in StreamReader(f, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                out.append((f.tell(), sum(isinstance(r, Message) for r in breakup_chunk(rec))))
    return out


@pytest.mark.parametrize("cut", [0.37, 0.71, 0.999])
def test_repair_of_a_truncated_recording(tmp_path, cut):
    """The file as a SIGKILL at some point leaves it: everything written before that point, nothing
    after."""
    bag = tmp_path / "cut"
    w, written = _write_bag(bag, 400, chunk_size=8192)
    w.close()
    (bag / "metadata.yaml").unlink()
    mcap = bag / "cut_0.mcap"
    at = int(mcap.stat().st_size * cut)
    ends = _chunk_ends(mcap)
    complete_before = sum(n for end, n in ends if end <= at)
    with open(mcap, "r+b") as f:
        f.truncate(at)
    with pytest.raises(bag_format.BagError):
        bag_reader.read_summary(mcap)
    rep = bag_repair.repair(bag)
    assert not rep.was_complete and rep.backup.exists()
    got = _rosbags_read(bag)
    assert got == written[:len(got)]            # a prefix of what was written, byte for byte
    assert len(got) == complete_before          # every complete chunk before the cut, nothing else
    assert max(n for _, n in ends) == rep.max_chunk_messages or len(got) == 0
    assert sum(_mcap_ros2_read(mcap).values()) == len(got) == rep.messages
    again = bag_repair.repair(bag)                  # idempotent
    assert again.was_complete and again.messages == len(got)


def test_repair_of_a_complete_bag_only_rewrites_metadata(tmp_path):
    bag = tmp_path / "ok"
    w, written = _write_bag(bag, 50)
    w.close()
    (bag / "metadata.yaml").unlink()
    rep = bag_repair.repair(bag)
    assert rep.was_complete and rep.messages == 100
    assert _rosbags_read(bag) == written


def test_heli_bag_cli_info_and_repair(tmp_path):
    bag = tmp_path / "cli"
    w, _ = _write_bag(bag, 20)
    w.close()
    exe = [sys.executable, "-m", "heli_control.tools.heli_bag"]
    out = subprocess.run([*exe, "info", str(bag)], capture_output=True, text=True, timeout=60)
    assert (out.returncode == 0 and "/odometry" in out.stdout
            and "reliable/transient_local" in out.stdout)
    out = subprocess.run([*exe, "repair", str(tmp_path / "missing")], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 1 and "no bag at" in out.stderr
    assert os.path.exists(bag / "metadata.yaml")
