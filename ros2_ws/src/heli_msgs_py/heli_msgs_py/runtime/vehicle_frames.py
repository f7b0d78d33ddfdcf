"""A vehicle's tf frames: ``odom`` and ``base_link`` under its prefix, by default its namespace.

Two vehicles on one ROS domain share the one ``/tf`` tree, so each names its frames apart:
the node ``/heli1/plant`` publishes ``heli1/odom`` → ``heli1/base_link``. The parameter
``frame_prefix`` says otherwise: ``''`` (the default) takes the node's namespace, ``'/'`` no
prefix at all, anything else is the prefix itself. The plant (odometry, /tf, the true
disturbance), the trajectory (the reference) and the visualization (the markers) read it the
same way, so a vehicle's messages all carry its frames.
"""

from __future__ import annotations

from heli_msgs_py.params.schema import Parameter
from heli_msgs_py.runtime.node_params import descriptor
from heli_msgs_py.wire import topics

FRAME_PREFIX = Parameter("frame_prefix", "", "prefix of the vehicle's odom and base_link "
                         "frames: '' the node's namespace (/heli1: heli1/odom), '/' none, "
                         "else the prefix itself ('heli1/')")


def frame_prefix_for(value: str, namespace: str) -> str:
    """The prefix of a node in ``namespace`` whose ``frame_prefix`` is ``value``."""
    if value == "":
        return namespace.strip("/")
    return value.strip("/")


def vehicle_frames(node) -> tuple[str, str]:
    """(world, body) frames of ``node``'s vehicle: ``frame_prefix`` declared (read-only) if it
    is not yet, and the rule of :func:`frame_prefix_for` applied to the node's namespace."""
    if not node.has_parameter(FRAME_PREFIX.name):
        node.declare_parameter(FRAME_PREFIX.name, FRAME_PREFIX.default,
                               descriptor(FRAME_PREFIX, read_only=True))
    value = node.get_parameter(FRAME_PREFIX.name).value
    prefix = frame_prefix_for(str(value), node.get_namespace())
    return (topics.prefixed_frame(prefix, topics.WORLD_FRAME),
            topics.prefixed_frame(prefix, topics.BODY_FRAME))
