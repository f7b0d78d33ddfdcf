"""A bag's metadata.yaml (rosbag2_bagfile_information, version 9), generated from its MCAP file.

It is always generated *from the finished MCAP file*, so its ``offered_qos_profiles`` are those
of the channels (rosbags yields nothing for a topic where they differ).
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml

from heli_control.recording.bag_format import RUN_METADATA, mcap_path_of
from heli_control.recording.bag_qos import parse_qos_yaml
from heli_control.recording.bag_reader import read_summary, run_metadata

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9


def write_metadata_yaml(bag_dir: str | Path) -> dict:
    """metadata.yaml (rosbag2 version 9) generated from the complete MCAP file of ``bag_dir``."""
    bag_dir = Path(bag_dir)
    mcap = mcap_path_of(bag_dir)
    summary = read_summary(mcap)
    st = summary.statistics
    topics = []
    for cid, ch in sorted(summary.channels.items()):
        schema = summary.schemas.get(ch.schema_id)
        tm = {"name": ch.topic, "type": schema.name if schema else "",
              "serialization_format": ch.message_encoding,
              "offered_qos_profiles": parse_qos_yaml(ch.metadata.get("offered_qos_profiles", "")),
              "type_description_hash": ch.metadata.get("topic_type_hash", "")}
        topics.append({"topic_metadata": tm,
                       "message_count": int(st.channel_message_counts.get(cid, 0))})
    start = int(st.message_start_time) if st.message_count else 0
    duration = int(st.message_end_time - st.message_start_time) if st.message_count else 0
    custom = {f"{RUN_METADATA}.{k}": v for k, v in run_metadata(mcap).items()}
    info = {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": int(st.message_count),
        "topics_with_message_count": topics,
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [mcap.name],
        "files": [{"path": mcap.name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": int(st.message_count)}],
        "custom_data": custom,
        "ros_distro": ROS_DISTRO,
    }
    doc = {"rosbag2_bagfile_information": info}
    target = (bag_dir if bag_dir.is_dir() else bag_dir.parent) / "metadata.yaml"
    tmp = target.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=False, width=1 << 20))
    os.replace(tmp, target)
    return doc
