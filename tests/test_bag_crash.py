"""SIGKILL of the recorder in the middle of a real run, then ``heli_bag repair``.

The recorder's fault-injection parameter ``fault.kill_after_messages`` makes it
SIGKILL itself right after writing its N-th message, so the test knows exactly
what it had recorded when it died (an external kill cannot know that). The
repaired bag must open in both readers and hold the recorded messages up to
the last closed chunk: at most one chunk's worth lost.
"""

from __future__ import annotations

from collections import Counter
import os
import signal
import struct
import subprocess
import sys

import numpy as np
import pytest
from ros_env import isolated_env
import yaml

from heli_control.recording import bag_format, bag_reader, bag_repair, bag_writer

pytestmark = pytest.mark.ros  # node processes over DDS

KILL_AFTER = 6000   # about 4 s of the run: several chunks closed by the flush timer before
RATE_HZ = 200.0
#: Bytes of an MCAP Message record besides its data: opcode 1, length 8, channel id 2,
#: sequence 4, log time 8, publish time 8.
MESSAGE_RECORD_OVERHEAD = 31


def _env(offset: int) -> dict:
    return isolated_env(offset)


def test_sigkill_mid_run_then_repair(tmp_path):
    fault = tmp_path / "fault.yaml"
    fault.write_text(yaml.safe_dump(
        {"/recorder": {"ros__parameters": {"fault": {"kill_after_messages": KILL_AFTER}}}}))
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--duration", "6",
           "--control-rate-hz", str(RATE_HZ), "--out", str(out), "--params-file", str(fault)]
    p = subprocess.Popen(cmd, env=_env(63), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True, start_new_session=True)
    try:
        log, _ = p.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        log, _ = p.communicate()
        pytest.fail(log)
    bag = out / "bag"
    # The flight went on and finished; the launcher says the recording is incomplete and how to
    # repair it.
    assert (out / "metrics.json").is_file(), log
    assert "recorder exited early (code -9)" in log, log
    assert f"heli_bag repair {bag}" in log and p.returncode == 1, log
    mcap = bag / "bag_0.mcap"
    assert mcap.is_file() and not (bag / "metadata.yaml").exists()
    with pytest.raises(bag_format.BagError, match="repair"):
        bag_reader.read_summary(mcap)

    rep = subprocess.run([sys.executable, "-m", "heli_control.tools.heli_bag", "repair", str(bag)],
                         capture_output=True, text=True, timeout=120)
    assert rep.returncode == 0, rep.stdout + rep.stderr
    assert "recovered" in rep.stdout and (bag / "bag_0.mcap.broken").is_file()

    # Both readers open the repaired bag and agree.
    from rosbags.rosbag2 import Reader
    with Reader(bag) as r:
        a = Counter(c.topic for c, _, _ in r.messages())
        assert r.message_count == sum(a.values())
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(mcap, "rb") as f:
        dec = make_reader(f, decoder_factories=[DecoderFactory()])
        b = Counter()
        odom = []
        for _, ch, m, msg in dec.iter_decoded_messages(log_time_order=False):
            b[ch.topic] += 1
            if ch.topic == "/odometry":
                odom.append(msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec)
    assert a == b
    recovered = sum(a.values())
    # Lost: what was written after the last closed chunk; never more than one chunk's worth
    # (a chunk closes once its records exceed chunk_size uncompressed bytes, or earlier on the
    # flush timer). How many messages fill a chunk, estimated from the message records of the
    # chunks written once the run was under way (>= 100 messages each, the same mix of topics
    # as the lost tail; the first ones, flushed by the timer while the nodes started, hold the
    # run's parameters and few other messages).
    _, _, _, messages, _, chunk_sizes, bad, dropped, _ = bag_repair._scan(
        bag / "bag_0.mcap.broken")
    ends = np.cumsum(chunk_sizes)
    record_bytes = [np.mean([MESSAGE_RECORD_OVERHEAD + len(m.data)
                             for m in messages[end - n:end]])
                    for n, end in zip(chunk_sizes, ends) if n >= 100]
    assert record_bytes, chunk_sizes
    one_chunk = bag_writer.DEFAULT_CHUNK_SIZE / min(record_bytes)
    lost = KILL_AFTER - recovered
    print(f"recovered {recovered} of {KILL_AFTER} messages in {len(chunk_sizes)} chunk(s) "
          f"{chunk_sizes}; lost {lost} (one chunk holds ~{one_chunk:.0f} messages of "
          f"{min(record_bytes):.0f} B); {dropped} bytes dropped")
    assert bad == 0 and recovered > 0
    assert 0 <= lost <= one_chunk + 1
    # Exactly the messages of every chunk the recorder closed before it died, counted with the
    # mcap library's own stream reader over the file as the SIGKILL left it.
    assert recovered == _messages_in_closed_chunks(bag / "bag_0.mcap.broken") > 0
    # What is kept is the start of the run, without holes.
    period = int(1e9 / RATE_HZ)
    assert odom and odom[0] == 0 and np.array_equal(np.diff(odom), np.full(len(odom) - 1, period))
    assert a["/run/params"] == 1
    # metadata.yaml describes the repaired file.
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == recovered
    assert sum(t["message_count"] for t in meta["topics_with_message_count"]) == recovered


def _messages_in_closed_chunks(mcap) -> int:
    """Message records inside the complete Chunk records of an MCAP file (mcap's reader)."""
    from mcap.exceptions import McapError
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk
    n = 0
    with open(mcap, "rb") as f:
        try:
            for rec in StreamReader(f, emit_chunks=True).records:
                if isinstance(rec, Chunk):
                    n += sum(isinstance(r, Message) for r in breakup_chunk(rec))
        except (McapError, EOFError, ValueError, struct.error):   # the record cut off at the end
            pass
    return n


def test_unwritable_bag_path_stops_the_run_at_start(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "bag").write_text("not a directory")
    cmd = [sys.executable, "-m", "heli_control.tools.launch_sil", "--duration", "1",
           "--control-rate-hz", str(RATE_HZ), "--out", str(out), "--no-analysis"]
    p = subprocess.run(cmd, env=_env(64), capture_output=True, text=True, timeout=120,
                       start_new_session=True)
    assert p.returncode == 2, p.stderr
    assert "recorder failed at start" in p.stderr and "is not a directory" in p.stderr, p.stderr
    assert not (out / "metrics.json").exists()
