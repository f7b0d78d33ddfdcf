"""rosbag2 MCAP bags: writer, reader helpers and repair (the ``heli_bag`` command is
:mod:`heli_control.tools.heli_bag`).

A bag is a directory laid out as ``ros2 bag record -s mcap`` lays it out::

    BAG/metadata.yaml          rosbag2_bagfile_information, version 9
    BAG/<BAG name>_0.mcap      MCAP, profile ros2, chunked (zstd), with summary

Every channel has message encoding ``cdr`` and a schema of encoding
``ros2msg`` holding the full concatenated message definition (the type's .msg
text, then every dependency after a line of 80 ``=`` and ``MSG: pkg/Type``, as
rosbag2's LocalMessageDefinitionSource writes it), generated from the .msg
files installed with the message packages. The channel metadata holds the
offered QoS profiles (YAML) and the RIHS01 type hash; metadata.yaml is always
generated *from the finished MCAP file*, so its ``offered_qos_profiles`` are
those of the channels (rosbags yields nothing for a topic where they differ).

Crash safety: the MCAP file is written unbuffered, one ``write`` per record
group, so every completed chunk is in the kernel as soon as it is finished; the
recorder closes a chunk when it reaches ``chunk_size`` bytes or when its flush
timer fires. After a SIGKILL the file has no summary or footer: ``repair``
reads every complete, CRC-valid chunk and rewrites a complete, indexed file and
metadata.yaml (the damaged original is kept as ``*.mcap.broken``).

The writing is done by the ``mcap`` package's Writer; nothing of the format is
written by hand here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import functools
import json
import os
from pathlib import Path
import re
import sys
from typing import Iterable, Iterator

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer
import yaml

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
PROFILE = "ros2"
LIBRARY = "heli_sil recorder (mcap python Writer)"
#: Uncompressed bytes per chunk. At most this much (plus one message) is lost when the recorder
#: is killed: ~2000 messages of this stack (~260 B each), ~280 lockstep steps, or the recorder's
#: flush period in realtime. The writer keeps an index entry per chunk until the bag is closed
#: (the MCAP summary needs them): fewer, larger chunks keep an hour-long recording in bounded
#: memory. (Chunk size hardly changes the file size: 64 KiB to 1 MiB chunks of a 25 s run give
#: 11.9 to 11.6 MB.)
DEFAULT_CHUNK_SIZE = 512 * 1024
#: MCAP metadata record (and metadata.yaml custom_data prefix) for run information.
RUN_METADATA = "heli_sil"
SEPARATOR = "=" * 80

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}


class BagError(RuntimeError):
    """A bag cannot be written, read or repaired; the text says why."""


# --------------------------------------------------------------------------
# Message definitions and type hashes, from the installed interface files.

def _share_dirs() -> list[Path]:
    dirs = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    dirs.append(Path(sys.prefix) / "share")
    dirs.extend(sorted(Path("/opt/ros").glob("*/share")))
    seen, out = set(), []
    for d in dirs:
        if d not in seen and d.is_dir():
            seen.add(d)
            out.append(d)
    return out


def _split_type(msgtype: str) -> tuple[str, str]:
    """'pkg/msg/Name' or 'pkg/Name' → ('pkg', 'Name')."""
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise BagError(f"not a message type name: '{msgtype}' (expected pkg/msg/Name)")


def _interface_file(pkg: str, name: str, ext: str) -> Path | None:
    for share in _share_dirs():
        p = share / pkg / "msg" / f"{name}.{ext}"
        if p.is_file():
            return p
    return None


def _msg_dependencies(pkg: str, text: str) -> list[str]:
    """'pkg/Name' of every non-primitive field type of a .msg text, in order."""
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        token = line.split()[0]
        if "=" in line and len(line.split("=", 1)[0].split()) == 2:
            continue  # constant: TYPE NAME=VALUE
        base = re.sub(r"\[.*\]$", "", token)
        base = re.sub(r"<=\d+$", "", base)
        if base in _PRIMITIVES:
            continue
        if "/" in base:
            dep_pkg, dep_name = _split_type(base)
        elif base == "Header":
            dep_pkg, dep_name = "std_msgs", "Header"
        else:
            dep_pkg, dep_name = pkg, base
        deps.append(f"{dep_pkg}/{dep_name}")
    return deps


@functools.lru_cache(maxsize=None)
def message_definition(msgtype: str) -> str:
    """The full ``ros2msg`` definition of ``msgtype`` (e.g. 'nav_msgs/msg/Odometry')."""
    pkg, name = _split_type(msgtype)
    root = _interface_file(pkg, name, "msg")
    if root is None:
        return _definition_from_rosbags(msgtype)
    text = root.read_text()
    out = [text]
    seen: set[str] = set()
    stack = list(reversed(_msg_dependencies(pkg, text)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, dname = dep.split("/")
        f = _interface_file(dpkg, dname, "msg")
        if f is None:
            raise BagError(f"message definition of '{dep}' (needed by {msgtype}) not found under "
                           f"{', '.join(str(d) for d in _share_dirs())}")
        dtext = f.read_text()
        out.append(f"\n{SEPARATOR}\nMSG: {dep}\n{dtext}")
        stack.extend(reversed(_msg_dependencies(dpkg, dtext)))
    return "".join(out)


def _definition_from_rosbags(msgtype: str) -> str:
    try:
        from rosbags.typesys import Stores, get_typestore
        store = get_typestore(Stores.ROS2_JAZZY)
        pkg, name = _split_type(msgtype)
        return store.generate_msgdef(f"{pkg}/msg/{name}", ros_version=2)[0]
    except Exception as exc:  # pragma: no cover - every type of this stack is installed
        raise BagError(f"no message definition for '{msgtype}': {exc}") from exc


@functools.lru_cache(maxsize=None)
def type_hash(msgtype: str) -> str:
    """RIHS01 type hash from the installed ``.json`` type description ('' if unknown)."""
    pkg, name = _split_type(msgtype)
    f = _interface_file(pkg, name, "json")
    if f is None:
        return ""
    try:
        for h in json.loads(f.read_text()).get("type_hashes", []):
            if h.get("type_name") == f"{pkg}/msg/{name}":
                return h.get("hash_string", "")
    except ValueError:
        pass
    return ""


def message_class(msgtype: str):
    """The Python class of 'pkg/msg/Name'."""
    import importlib
    pkg, name = _split_type(msgtype)
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"message type '{msgtype}' is not installed: {exc}") from exc


def type_name_of(cls) -> str:
    """'pkg/msg/Name' of a generated message class."""
    mod = cls.__module__.split(".")
    return f"{mod[0]}/msg/{cls.__name__}"


# --------------------------------------------------------------------------
# QoS profiles as rosbag2 (metadata version 9) writes them.

_INFINITE_NS = 2 ** 63 - 1


def _duration_dict(ns: int) -> dict:
    ns = int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_to_dict(qos) -> dict:
    """An rclpy QoSProfile → the v9 dict (policy names in lower case, durations as
    sec/nsec)."""
    return {
        "history": qos.history.name.lower(),
        "depth": int(qos.depth),
        "reliability": qos.reliability.name.lower(),
        "durability": qos.durability.name.lower(),
        "deadline": _duration_dict(qos.deadline.nanoseconds),
        "lifespan": _duration_dict(qos.lifespan.nanoseconds),
        "liveliness": qos.liveliness.name.lower(),
        "liveliness_lease_duration": _duration_dict(qos.liveliness_lease_duration.nanoseconds),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def qos_from_dict(d: dict, min_depth: int = 1):
    """The v9 dict → an rclpy QoSProfile for a publisher/subscription (unknown policies →
    defaults)."""
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    def pol(enum, key, default):
        v = d.get(key, default)
        try:
            p = enum(v) if isinstance(v, int) else enum[str(v).upper()]
        except (KeyError, ValueError):
            p = enum[default.upper()]
        return (enum[default.upper()]
                if p.name in ("UNKNOWN", "SYSTEM_DEFAULT", "BEST_AVAILABLE") else p)

    def dur(key):
        t = d.get(key) or {}
        ns = int(t.get("sec", 0)) * 1_000_000_000 + int(t.get("nsec", 0))
        return Duration(nanoseconds=min(ns, _INFINITE_NS))

    history = pol(HistoryPolicy, "history", "keep_last")
    return QoSProfile(history=history, depth=max(int(d.get("depth", 0) or 0), min_depth),
                      reliability=pol(ReliabilityPolicy, "reliability", "reliable"),
                      durability=pol(DurabilityPolicy, "durability", "volatile"),
                      deadline=dur("deadline"), lifespan=dur("lifespan"),
                      liveliness=pol(LivelinessPolicy, "liveliness", "automatic"),
                      liveliness_lease_duration=dur("liveliness_lease_duration"),
                      avoid_ros_namespace_conventions=bool(
                          d.get("avoid_ros_namespace_conventions", False)))


def qos_yaml(profiles: list[dict]) -> str:
    """Channel-metadata form of the offered QoS profiles: a YAML list (the same dicts as
    metadata.yaml)."""
    return (yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False).strip()
            if profiles else "")


def parse_qos_yaml(text: str) -> list[dict]:
    if not text:
        return []
    v = yaml.safe_load(text)
    return v if isinstance(v, list) else []


# --------------------------------------------------------------------------
# Writing

class _UnbufferedFile:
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


def mcap_name(bag_dir: Path) -> str:
    return f"{Path(bag_dir).name}_0.mcap"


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
            self._file = _UnbufferedFile(self.path)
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


# --------------------------------------------------------------------------
# Reading

def mcap_path_of(bag: str | Path) -> Path:
    """The MCAP file of a bag directory (or the file itself)."""
    bag = Path(bag)
    if bag.is_file():
        return bag
    if not bag.is_dir():
        raise BagError(f"no bag at {bag}")
    meta = bag / "metadata.yaml"
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            files = [bag / Path(p).name for p in info.get("relative_file_paths", [])]
            if len(files) == 1 and files[0].is_file():
                return files[0]
        except (yaml.YAMLError, KeyError, TypeError):
            pass
    files = sorted(p for p in bag.glob("*.mcap"))
    if not files:
        raise BagError(f"no .mcap file in {bag}")
    if len(files) > 1:
        raise BagError(f"{bag} holds several .mcap files ({', '.join(p.name for p in files)}); "
                       f"only one-file bags are supported")
    return files[0]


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


# --------------------------------------------------------------------------
# Repair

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
    out = _UnbufferedFile(tmp)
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
