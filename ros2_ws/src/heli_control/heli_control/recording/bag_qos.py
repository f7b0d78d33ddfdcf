"""QoS profiles as rosbag2 (metadata version 9) writes them: rclpy QoSProfile ↔ dict ↔ YAML."""

from __future__ import annotations

import yaml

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
