"""Repairs an interrupted recording: a complete, indexed MCAP file and metadata.yaml again.

After a SIGKILL the MCAP file has no summary or footer: :func:`repair` reads every complete,
CRC-valid chunk and rewrites a complete, indexed file and metadata.yaml (the damaged original is
kept as ``*.mcap.broken``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path

from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from heli_control.recording.bag_format import BagError, mcap_path_of
from heli_control.recording.bag_metadata import write_metadata_yaml
from heli_control.recording.bag_reader import read_summary
from heli_control.recording.bag_writer import DEFAULT_CHUNK_SIZE, UnbufferedFile


@dataclass
class RepairReport:
    """What :func:`repair` found and did to a bag's MCAP file."""

    mcap: Path
    was_complete: bool
    messages: int = 0
    chunks: int = 0
    bad_chunks: int = 0
    bytes_dropped: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)
    backup: Path | None = None
    max_chunk_messages: int = 0
    reason: str = ""

    def text(self) -> str:
        if self.was_complete:
            return (f"{self.mcap}: already complete ({self.messages} messages); "
                    f"metadata.yaml regenerated")
        return (f"{self.mcap}: recovered {self.messages} messages in {self.chunks} chunks "
                f"({self.bad_chunks} damaged chunk(s) and {self.bytes_dropped} trailing bytes "
                f"dropped: {self.reason}); original kept as {self.backup}")


def _scan(mcap: Path):
    """Every record of the data section that can be read completely, and where reading stopped."""
    header = None
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    metadata: list[Metadata] = []
    chunk_sizes: list[int] = []
    bad = 0
    good_end = 0
    reason = "end of data section"
    with open(mcap, "rb") as f:
        reader = StreamReader(f, emit_chunks=True, record_size_limit=1 << 30)
        it = reader.records
        while True:
            try:
                rec = next(it)
            except StopIteration:
                break
            except Exception as exc:  # EndOfFile, struct errors, bad magic: the file ends here
                reason = (f"file ends in a record at byte {good_end} "
                          f"({type(exc).__name__}{': ' if str(exc) else ''}{exc})")
                break
            good_end = f.tell()
            if isinstance(rec, Header):
                header = rec
            elif isinstance(rec, Schema):
                schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                channels.setdefault(rec.id, rec)
            elif isinstance(rec, Metadata):
                metadata.append(rec)
            elif isinstance(rec, Message):
                messages.append(rec)
            elif isinstance(rec, Chunk):
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except Exception:
                    bad += 1
                    continue
                n = 0
                for r in inner:
                    if isinstance(r, Schema):
                        schemas.setdefault(r.id, r)
                    elif isinstance(r, Channel):
                        channels.setdefault(r.id, r)
                    elif isinstance(r, Message):
                        messages.append(r)
                        n += 1
                chunk_sizes.append(n)
            elif isinstance(rec, (DataEnd, Footer)):
                reason = "complete data section"
                break
        size = mcap.stat().st_size
    return header, schemas, channels, messages, metadata, chunk_sizes, bad, size - good_end, reason


def _is_complete(mcap: Path) -> bool:
    try:
        read_summary(mcap)
        return True
    except BagError:
        return False


def repair(bag: str | Path, *, backup: bool = True,
           chunk_size: int = DEFAULT_CHUNK_SIZE) -> RepairReport:
    """Turn an interrupted recording into a complete, indexed bag with a valid metadata.yaml."""
    bag = Path(bag)
    mcap = mcap_path_of(bag)
    bag_dir = bag if bag.is_dir() else bag.parent
    if _is_complete(mcap):
        doc = write_metadata_yaml(bag_dir)
        info = doc["rosbag2_bagfile_information"]
        return RepairReport(mcap, True, messages=info["message_count"],
                            per_topic={t["topic_metadata"]["name"]: t["message_count"]
                                       for t in info["topics_with_message_count"]})
    header, schemas, channels, messages, metadata, chunk_sizes, bad, dropped, reason = _scan(mcap)
    if header is None:
        raise BagError(f"{mcap}: no MCAP header: nothing to recover")
    tmp = mcap.with_name(mcap.name + ".repair.tmp")
    tmp.unlink(missing_ok=True)
    out = UnbufferedFile(tmp)
    w = Writer(out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    w.start(profile=header.profile, library=header.library)
    for m in metadata:
        w.add_metadata(m.name, m.metadata)
    sid_map = {0: 0}
    for sid in sorted(schemas):
        s = schemas[sid]
        sid_map[sid] = w.register_schema(s.name, s.encoding, s.data)
    cid_map = {}
    for cid in sorted(channels):
        c = channels[cid]
        cid_map[cid] = w.register_channel(c.topic, c.message_encoding,
                                          sid_map.get(c.schema_id, 0), c.metadata)
    per_topic: dict[str, int] = {c.topic: 0 for c in channels.values()}
    kept = 0
    for m in messages:
        if m.channel_id not in cid_map:
            continue
        w.add_message(cid_map[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
        per_topic[channels[m.channel_id].topic] += 1
        kept += 1
    w.finish()
    out.fsync()
    out.close()
    backup_path = None
    if backup:
        backup_path = mcap.with_name(mcap.name + ".broken")
        os.replace(mcap, backup_path)
    os.replace(tmp, mcap)
    write_metadata_yaml(bag_dir)
    return RepairReport(mcap, False, messages=kept, chunks=len(chunk_sizes), bad_chunks=bad,
                        bytes_dropped=dropped, per_topic=per_topic, backup=backup_path,
                        max_chunk_messages=max(chunk_sizes, default=0), reason=reason)
