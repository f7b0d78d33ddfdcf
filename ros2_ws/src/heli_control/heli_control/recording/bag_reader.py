"""Reads a complete rosbag2 MCAP bag: its summary, topics, run information and messages."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Message

from heli_control.recording.bag_format import RUN_METADATA, BagError, mcap_path_of
from heli_control.recording.bag_qos import parse_qos_yaml


@dataclass
class TopicInfo:
    """One topic of a bag: name, message type, message count, offered QoS and type hash."""

    topic: str
    msgtype: str
    count: int
    qos: list[dict]
    type_hash: str = ""


def read_summary(mcap: Path):
    """The summary of a complete MCAP file (raises BagError if it has none)."""
    with open(mcap, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except (McapError, EOFError, OSError, ValueError) as exc:
            raise BagError(
                f"{mcap}: not a complete MCAP file ({exc}); run 'heli_bag repair'") from exc
    if summary is None or summary.statistics is None:
        raise BagError(f"{mcap}: the MCAP file has no summary (recording interrupted?); "
                       f"run 'heli_bag repair'")
    return summary


def topics_of(bag: str | Path) -> dict[str, TopicInfo]:
    summary = read_summary(mcap_path_of(bag))
    out = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        out[ch.topic] = TopicInfo(ch.topic, schema.name if schema else "",
                                  summary.statistics.channel_message_counts.get(cid, 0),
                                  parse_qos_yaml(ch.metadata.get("offered_qos_profiles", "")),
                                  ch.metadata.get("topic_type_hash", ""))
    return out


def run_metadata(bag: str | Path) -> dict[str, str]:
    """The ``heli_sil`` MCAP metadata record (run parameters etc.), {} if there is none."""
    with open(mcap_path_of(bag), "rb") as f:
        try:
            for m in make_reader(f).iter_metadata():
                if m.name == RUN_METADATA:
                    return dict(m.metadata)
        except (McapError, EOFError, ValueError):
            pass
    return {}


def iter_messages(bag: str | Path, topics: Iterable[str] | None = None,
                  log_time_order: bool = True) -> Iterator[tuple[str, str, Message]]:
    """(topic, msgtype, mcap Message) of a complete bag, in log-time order."""
    mcap = mcap_path_of(bag)
    with open(mcap, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(
                topics=list(topics) if topics else None, log_time_order=log_time_order):
            yield channel.topic, schema.name if schema else "", message
