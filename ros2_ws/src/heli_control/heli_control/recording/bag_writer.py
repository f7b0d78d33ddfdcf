"""Writes a rosbag2 MCAP bag: one channel per topic, serialized CDR messages, crash-safe chunks.

Crash safety: the MCAP file is written unbuffered, one ``write`` per record group, so every
completed chunk is in the kernel as soon as it is finished; the recorder closes a chunk when it
reaches ``chunk_size`` bytes or when its flush timer fires. After a SIGKILL the file has no
summary or footer, and :func:`heli_control.recording.bag_repair.repair` mends it. On close,
metadata.yaml is generated *from the finished MCAP file*
(:func:`heli_control.recording.bag_metadata.write_metadata_yaml`).

The writing is done by the ``mcap`` package's Writer; nothing of the format is written by hand
here.
"""

from __future__ import annotations

import os
from pathlib import Path

from mcap.writer import CompressionType, Writer

from heli_control.recording.bag_format import BagError, mcap_name
from heli_control.recording.bag_metadata import write_metadata_yaml
from heli_control.recording.bag_qos import qos_yaml
from heli_control.recording.bag_schemas import message_definition, type_hash

PROFILE = "ros2"
LIBRARY = "heli_sil recorder (mcap python Writer)"
#: Uncompressed bytes per chunk. At most this much (plus one message) is lost when the recorder
#: is killed: ~2000 messages of this stack (~260 B each), ~280 lockstep steps, or the recorder's
#: flush period in realtime. The writer keeps an index entry per chunk until the bag is closed
#: (the MCAP summary needs them): fewer, larger chunks keep an hour-long recording in bounded
#: memory. (Chunk size hardly changes the file size: 64 KiB to 1 MiB chunks of a 25 s run give
#: 11.9 to 11.6 MB.)
DEFAULT_CHUNK_SIZE = 512 * 1024


class UnbufferedFile:
    """What the mcap Writer writes to: every write goes straight to the kernel (no user-space
    buffer a SIGKILL could lose), and a failed write (disk full) raises at once."""

    def __init__(self, path: Path):
        self._f = open(path, "xb", buffering=0)
        self._pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = self._f.write(view)
            if n is None or n <= 0:
                raise OSError(f"short write to {self._f.name}")
            view = view[n:]
            self._pos += n
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def fsync(self) -> None:
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


class BagWriter:
    """Writes one bag directory. ``add_topic`` once per topic, then ``write`` serialized CDR
    bytes."""

    def __init__(self, bag_dir: str | Path, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = "zstd", overwrite: bool = False, library: str = LIBRARY):
        self.dir = Path(bag_dir).absolute()
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}
        if compression not in comp:
            raise BagError(f"compression '{compression}': expected zstd, lz4 or none")
        if chunk_size < 1024:
            raise BagError(f"chunk size {chunk_size} B is too small (>= 1024)")
        if self.dir.exists() and not self.dir.is_dir():
            raise BagError(f"cannot record to {self.dir}: it exists and is not a directory")
        if self.dir.is_dir() and any(self.dir.iterdir()):
            if not overwrite:
                raise BagError(f"cannot record to {self.dir}: the directory exists and is not "
                               f"empty (choose another path or allow overwriting)")
            for p in self.dir.iterdir():
                if (p.name == "metadata.yaml" or p.suffix == ".mcap"
                        or p.name.endswith(".mcap.broken")):
                    p.unlink()
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BagError(
                f"cannot create bag directory {self.dir}: {exc.strerror or exc}") from exc
        self.path = self.dir / mcap_name(self.dir)
        try:
            self._file = UnbufferedFile(self.path)
        except OSError as exc:
            raise BagError(f"cannot create {self.path}: {exc.strerror or exc}") from exc
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=comp[compression])
        self.chunk_size = chunk_size
        self.compression = compression
        self._schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.message_count = 0
        self.closed = False
        try:
            self._writer.start(profile=PROFILE, library=library)
        except OSError as exc:
            self._file.close()
            raise BagError(f"cannot write {self.path}: {exc.strerror or exc}") from exc

    def add_topic(self, topic: str, msgtype: str, offered_qos: list[dict]) -> int:
        """Register ``topic`` (fully qualified) of ``msgtype`` ('pkg/msg/Name'); returns the
        channel id."""
        if topic in self.channels:
            return self.channels[topic]
        sid = self._schemas.get(msgtype)
        if sid is None:
            sid = self._writer.register_schema(msgtype, "ros2msg",
                                               message_definition(msgtype).encode())
            self._schemas[msgtype] = sid
        meta = {"offered_qos_profiles": qos_yaml(offered_qos)}
        h = type_hash(msgtype)
        if h:
            meta["topic_type_hash"] = h
        cid = self._writer.register_channel(topic, "cdr", sid, meta)
        self.channels[topic] = cid
        self.counts[topic] = 0
        return cid

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None, sequence: int = 0) -> None:
        """Write one serialized message (raises OSError on a failed write, e.g. disk full)."""
        cid = self.channels[topic]
        self._writer.add_message(cid, int(log_time_ns), data,
                                 int(log_time_ns if publish_time_ns is None else publish_time_ns),
                                 sequence=int(sequence) & 0xFFFFFFFF)
        self.counts[topic] += 1
        self.message_count += 1

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, {k: str(v) for k, v in data.items()})

    def flush(self, fsync: bool = False) -> None:
        """Close the open chunk (if it has messages) and hand it to the kernel; ``fsync`` to disk
        too."""
        self._writer.flush()
        if fsync:
            self._file.fsync()

    def close(self) -> dict:
        """Finish the MCAP file (summary, statistics, indexes, footer) and write metadata.yaml."""
        if self.closed:
            return {}
        self.closed = True
        try:
            self._writer.finish()
            self._file.fsync()
        finally:
            self._file.close()
        return write_metadata_yaml(self.dir)
