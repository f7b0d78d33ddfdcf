"""The recorder node's own parameters (all read-only), declared and checked at start.

``flow_control`` (off by default): in lockstep, report progress on ``run/progress`` as the
monitor does, so the plant never runs more than ``topics.LOCKSTEP_WINDOW`` steps ahead of the
recorder. Not needed for completeness (the recorder's readers keep 2000 samples per topic), and
with it a dead recorder stalls the run.

``fault.kill_after_messages`` (tests only): SIGKILL itself after writing that many messages, to
measure what a crash loses.
"""

from __future__ import annotations

from dataclasses import dataclass

from rcl_interfaces.msg import ParameterDescriptor

from heli_control.recording import bag_writer
from heli_msgs_py.params.param_file import ParameterError

#: Name -> (default, description).
PARAMETERS = {
    "bag_path": ("", "bag directory to create (required)"),
    "chunk_size": (bag_writer.DEFAULT_CHUNK_SIZE,
                   "uncompressed bytes per MCAP chunk (what a crash can lose)"),
    "compression": ("zstd", "chunk compression: zstd | lz4 | none"),
    "flush_period_s": (1.0, "close the open chunk and hand it to the kernel at least this "
                            "often (s)"),
    "fsync": (True, "fsync the bag at every periodic flush"),
    "overwrite": (False, "replace an existing bag at bag_path"),
    "ready_timeout_s": (5.0, "subscribe odometry after this long even if some topic has no "
                             "publisher (s)"),
    "flow_control": (False, "lockstep: report progress on run/progress so the plant never runs "
                            "more than topics.LOCKSTEP_WINDOW steps ahead of the recorder (then "
                            "a dead recorder stalls the run)"),
    "fault.kill_after_messages": (0, None),
}


@dataclass(frozen=True)
class RecorderOptions:
    """The values of :data:`PARAMETERS`, checked."""

    bag_path: str
    chunk_size: int
    compression: str
    flush_period_s: float
    fsync: bool
    overwrite: bool
    ready_timeout_s: float
    flow_control: bool
    kill_after_messages: int


def declare_recorder_parameters(node) -> RecorderOptions:
    """Declare :data:`PARAMETERS` on ``node`` and read them; ParameterError if one is bad."""
    for name, (default, description) in PARAMETERS.items():
        extra = {"description": description} if description else {}
        node.declare_parameter(name, default, ParameterDescriptor(read_only=True, **extra))
    value = {name: node.get_parameter(name).value for name in PARAMETERS}
    if not value["bag_path"]:
        raise ParameterError("parameter 'bag_path': required (the bag directory to create)")
    if not value["flush_period_s"] > 0:
        raise ParameterError("parameter 'flush_period_s': must be > 0")
    return RecorderOptions(
        bag_path=value["bag_path"], chunk_size=int(value["chunk_size"]),
        compression=str(value["compression"]), flush_period_s=float(value["flush_period_s"]),
        fsync=bool(value["fsync"]), overwrite=bool(value["overwrite"]),
        ready_timeout_s=float(value["ready_timeout_s"]),
        flow_control=bool(value["flow_control"]),
        kill_after_messages=int(value["fault.kill_after_messages"]))
