"""What the Foxglove bridge forwards: which topics, their channels' schemas, the QoS it reads
them with.

A channel carries its topic as it is on the wire: message encoding ``cdr`` (the serialized
bytes as received), schema name ``pkg/msg/Name`` and schema encoding ``ros2msg`` with the full
concatenated message definition. These are the schemas the bags carry
(:func:`heli_control.recording.bag_schemas.message_definition`), so a Foxglove layout reads a live
run and a bag alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from heli_control.recording import bag_schemas
from heli_control.recording.topic_recording import (
    RECORDED,
    RECORDED_ESTIMATE,
    RECORDED_SENSORS,
    RECORDED_SERVO,
    RECORDED_TRUTH,
)
from heli_msgs_py.wire import topics

MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"

#: Which topics are forwarded. ``stack``: the run's topics in the node's namespace, those the
#: recorder records (:data:`~heli_control.recording.topic_recording.RECORDED`), advertised from
#: the start; ``all``: those and every other topic of the graph that has a publisher and a
#: message type installed here, advertised as they are discovered.
TOPIC_SELECTIONS = ("all", "stack")

#: History of a bridge subscription: a lockstep publisher's whole history (LOCKSTEP_QOS keeps
#: 100 samples), so a viewer that subscribes during a lockstep run still gets the last 100
#: steps, and a status topic its last messages.
BRIDGE_DEPTH = topics.LOCKSTEP_QOS.depth


@dataclass(frozen=True)
class ChannelSpec:
    """One forwarded topic: its full name, message type and class, and schema text."""

    topic: str
    msgtype: str
    msg_class: type
    definition: str


def stack_topics(resolve: Callable[[str], str]) -> dict[str, str]:
    """Full name -> type name ('pkg/msg/Name') of the run's topics, the truth's, the servos',
    the estimator's and every sensor's included.

    ``resolve`` is the node's ``resolve_topic_name`` (relative names in its namespace).
    """
    return {resolve(name): bag_schemas.type_name_of(cls)
            for name, cls, _ in [*RECORDED, RECORDED_TRUTH, RECORDED_SERVO, RECORDED_ESTIMATE,
                                 *(e for es in RECORDED_SENSORS.values() for e in es)]}


def channel_spec(topic: str, msgtype: str) -> ChannelSpec:
    """The channel of ``topic`` of type ``msgtype``; BagError if the type is not installed."""
    return ChannelSpec(topic, msgtype, bag_schemas.message_class(msgtype),
                       bag_schemas.message_definition(msgtype))


def subscription_qos(offered: list[QoSProfile]) -> QoSProfile:
    """A subscription that matches every publisher offering ``offered``.

    Reliable only if every publisher is (a reliable reader does not match a best-effort
    writer), transient-local only if every publisher is (a transient-local reader does not
    match a volatile writer), so late joiners get the latched status messages and a lockstep
    publisher's history.
    """
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE
                                     for q in offered)
    latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=BRIDGE_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))
