"""visualization_msgs/MarkerArray of simple shapes, as a message or as serialized CDR bytes.

A shape is a :class:`MarkerShape` (a pose, a scale, a colour and, for LINE_STRIP and
SPHERE_LIST, an ``(n, 3)`` array of points). :func:`marker_array` makes the rclpy message;
:func:`marker_array_cdr` writes that message's bytes (rclpy deserializes them into the
former, tests/test_cdr.py), the points with one numpy copy. The difference is what a path
marker costs: rclpy builds and converts one Python ``Point`` per point, ~18 µs each (a
MarkerArray of two 2000-point paths: ~70 ms of CPU, measured), where the bytes take well under
a millisecond.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import struct

from geometry_msgs.msg import Point
import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from heli_msgs_py.wire import cdr
from heli_msgs_py.wire.codecs import stamp_from_ns

_I32x3 = struct.Struct("<3i")
_F32x4 = struct.Struct("<4f")


@dataclass(frozen=True)
class MarkerShape:
    """One marker of a MarkerArray (action ADD, no lifetime): namespace, id, Marker type, pose
    (x, y, z, qx, qy, qz, qw), scale (x, y, z), colour (r, g, b, a) and its points (m)."""

    ns: str
    id: int
    type: int
    pose: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


def _points(shape: MarkerShape) -> np.ndarray:
    """The shape's points as a C-ordered little-endian (n, 3) float64 array; ValueError if they
    are not (n, 3)."""
    pts = np.ascontiguousarray(shape.points, dtype="<f8")
    if pts.size == 0:
        return pts.reshape(0, 3)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"marker {shape.ns!r} {shape.id}: points must be (n, 3), "
                         f"got shape {pts.shape}")
    return pts


def marker_array(shapes: list[MarkerShape], stamp_ns: int, frame: str) -> MarkerArray:
    """The MarkerArray message of ``shapes``, stamped ``stamp_ns`` in ``frame``."""
    stamp = stamp_from_ns(stamp_ns)
    out = MarkerArray()
    for s in shapes:
        m = Marker()
        m.header.frame_id, m.header.stamp = frame, stamp
        m.ns, m.id, m.type, m.action = s.ns, s.id, s.type, Marker.ADD
        p, o = m.pose.position, m.pose.orientation
        p.x, p.y, p.z, o.x, o.y, o.z, o.w = (float(v) for v in s.pose)
        m.scale.x, m.scale.y, m.scale.z = (float(v) for v in s.scale)
        # float32 on the wire: the message holds what a subscriber gets
        r, g, b, a = (float(c) for c in np.float32(s.color))
        m.color = ColorRGBA(r=r, g=g, b=b, a=a)
        m.points = [Point(x=float(q[0]), y=float(q[1]), z=float(q[2])) for q in _points(s)]
        out.markers.append(m)
    return out


def marker_array_cdr(shapes: list[MarkerShape], stamp_ns: int, frame: str) -> bytes:
    """:func:`marker_array`, serialized (plain little-endian CDR, as rmw_fastrtps writes it)."""
    w = cdr.Writer()
    w.u32(len(shapes))
    for s in shapes:
        w.time(stamp_ns)                          # header
        w.string(frame)
        w.string(s.ns)
        w.align(4)
        w.raw(_I32x3.pack(s.id, s.type, Marker.ADD))
        w.doubles(tuple(float(v) for v in s.pose) + tuple(float(v) for v in s.scale))
        w.align(4)
        w.raw(_F32x4.pack(*s.color))
        w.time(0)                                 # lifetime: forever
        w.raw(b"\x00")                            # frame_locked
        points = _points(s)
        w.u32(len(points))
        if len(points):
            w.align(8)
            w.raw(points.tobytes())
        w.u32(0)                                  # colors
        w.string("")                              # texture_resource
        w.time(0)                                 # texture: header, format, data
        w.string("")
        w.string("")
        w.u32(0)
        w.u32(0)                                  # uv_coordinates
        w.string("")                              # text
        w.string("")                              # mesh_resource
        w.string("")                              # mesh_file: filename, data
        w.u32(0)
        w.raw(b"\x00")                            # mesh_use_embedded_materials
    return w.bytes()
