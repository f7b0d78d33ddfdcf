"""Node health on ``diagnostics`` (diagnostic_msgs/DiagnosticArray): rejections, modes, faults.

Every node of the stack has one :class:`NodeHealth`. A rejected message is
logged (throttled, with what was wrong), counted per input topic and reason,
and the counts are published once a second (wall clock) and when the node
finishes, so ``ros2 topic echo diagnostics``, rqt_robot_monitor, the recorder and
the analysis all see them. The topic name is relative (``diagnostics``): in the
root namespace it is the standard ``/diagnostics``.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy

from heli_msgs_py.wire.topics import DIAGNOSTICS, STATUS_QOS

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class StampGuard:
    """Rejects stamps from the past (not newer than the newest accepted) and from the future
    (more than ``max_ahead_ns`` beyond a reference time, when one is given)."""

    def __init__(self, max_ahead_ns: int | None = None):
        self.newest: int | None = None
        self.max_ahead_ns = max_ahead_ns

    def check(self, stamp_ns: int, now_ns: int | None = None) -> str | None:
        if self.newest is not None and stamp_ns <= self.newest:
            return (f"stamp from the past: {stamp_ns * 1e-9:.6f} s <= newest accepted "
                    f"{self.newest * 1e-9:.6f} s")
        if (now_ns is not None and self.max_ahead_ns is not None
                and stamp_ns > now_ns + self.max_ahead_ns):
            return f"stamp from the future: {stamp_ns * 1e-9:.6f} s > now {now_ns * 1e-9:.6f} s"
        self.newest = stamp_ns
        return None


class NodeHealth:
    """Counts rejections and publishes the node's DiagnosticStatus."""

    def __init__(self, node, period_s: float = 1.0):
        from heli_msgs_py.runtime.node_runtime import wall_timer
        self.node = node
        self.rejected: Counter[str] = Counter()       # per input topic
        self.reasons: Counter[str] = Counter()        # per "topic: reason class"
        self.last_rejection = ""
        self.values: dict[str, Any] = {}
        self.level: bytes = OK
        self.message = "ok"
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, STATUS_QOS)
        wall_timer(node, period_s, self.publish)

    @property
    def total_rejected(self) -> int:
        return sum(self.rejected.values())

    def reject(self, topic: str, reason: str) -> None:
        """Count and log (throttled) a rejected message on ``topic``; the node keeps its last valid
        data."""
        self.rejected[topic] += 1
        self.reasons[f"{topic}: {reason.split(':')[0]}"] += 1
        self.last_rejection = f"{topic}: {reason}"
        self.node.get_logger().warn(f"{topic} rejected ({self.rejected[topic]} so far): {reason}",
                                    throttle_duration_sec=1.0)

    def accept(self, topic: str, decode, msg, guard: StampGuard | None = None):
        """``decode(msg)``, a codec's (stamp ns, value), or None if the message on ``topic`` is
        rejected (counted and logged): the codec raises MessageError, or the stamp ``guard``
        refuses the stamp (realtime)."""
        from heli_msgs_py.wire.codecs import MessageError
        try:
            stamp, value = decode(msg)
        except MessageError as exc:
            self.reject(topic, str(exc))
            return None
        bad = guard.check(stamp) if guard is not None else None
        if bad:
            self.reject(topic, bad)
            return None
        return stamp, value

    def set(self, **values: Any) -> None:
        self.values.update(values)

    def set_level(self, level: bytes, message: str) -> None:
        self.level, self.message = level, message

    def status(self) -> DiagnosticStatus:
        level, message = self.level, self.message
        if level == OK and self.rejected:
            level, message = WARN, f"{self.total_rejected} input message(s) rejected"
        kv = [KeyValue(key="rejected_total", value=str(self.total_rejected))]
        kv += [KeyValue(key=f"rejected/{t}", value=str(n))
               for t, n in sorted(self.rejected.items())]
        kv += [KeyValue(key=f"reason/{r}", value=str(n)) for r, n in sorted(self.reasons.items())]
        if self.last_rejection:
            kv.append(KeyValue(key="last_rejection", value=self.last_rejection))
        kv += [KeyValue(key=k, value=str(v)) for k, v in self.values.items()]
        return DiagnosticStatus(level=level, name=self.node.get_fully_qualified_name(),
                                message=message, hardware_id="heli_sil", values=kv)

    def publish(self) -> None:
        if not rclpy.ok():
            return
        msg = DiagnosticArray()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.status = [self.status()]
        self._pub.publish(msg)


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """The key/values of a DiagnosticStatus as a dict (for tests and analysis)."""
    return {kv.key: kv.value for kv in status.values}
