"""Plain little-endian CDR (XCDR1), rmw_fastrtps's wire form, for the messages of the hot path.

rclpy's conversion between Python messages and their serialized form is the
largest cost of a node's step here: building a nav_msgs/Odometry (two 36-double
covariances) and handing it to rmw costs ~100-200 µs, taking one back as a
Python object about as much. Publishing ``bytes`` (``Publisher.publish`` takes
them) and subscribing with ``raw=True`` skips both; this module writes and
reads those bytes. Alignment is relative to the payload, after the 4-byte
encapsulation header; padding is written as zeros. The codecs in
:mod:`heli_msgs_py.wire.codecs` are checked against rclpy's own (de)serialisation
(tests/test_cdr.py).
"""

from __future__ import annotations

import struct

ENCAPSULATION = b"\x00\x01\x00\x00"   # CDR_LE, no options: what rmw_fastrtps writes

_U32 = struct.Struct("<I")
_U16 = struct.Struct("<H")
_TIME = struct.Struct("<iI")
_DOUBLES = {}


class CdrError(ValueError):
    """Bytes that are not the expected plain little-endian CDR message (the text says why)."""


def doubles(n: int) -> struct.Struct:
    s = _DOUBLES.get(n)
    if s is None:
        s = _DOUBLES[n] = struct.Struct(f"<{n}d")
    return s


def time_bytes(ns: int) -> bytes:
    """builtin_interfaces/Time or Duration from ns (sec floored, nanosec in [0, 1e9)), 4-aligned
    where it is written."""
    sec = ns // 1_000_000_000
    if not -2 ** 31 <= sec < 2 ** 31:
        raise CdrError(f"time {ns} ns is outside builtin_interfaces/Time (int32 seconds)")
    return _TIME.pack(sec, ns % 1_000_000_000)


def read_time(data, off: int) -> int:
    """The builtin_interfaces/Time at byte ``off`` of ``data``, in ns (the caller checked the
    length)."""
    sec, nsec = _TIME.unpack_from(data, off)
    return sec * 1_000_000_000 + nsec


def read_u32(data, off: int) -> int:
    """The uint32 at byte ``off`` of ``data`` (the caller checked the length)."""
    return _U32.unpack_from(data, off)[0]


def aligned(off: int, n: int) -> int:
    """``off`` (from the start of the bytes) moved up to a multiple of ``n`` from the payload's
    start, after the 4-byte encapsulation header."""
    return off + (-(off - 4)) % n


def string_field(s: str) -> bytes:
    """A CDR string's bytes after its length: UTF-8 and the terminating NUL."""
    return s.encode("utf-8") + b"\x00"


class Writer:
    """Appends CDR fields to a bytearray, aligning each to its size."""

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION)

    def align(self, n: int) -> None:
        pad = aligned(len(self.buf), n) - len(self.buf)
        if pad:
            self.buf += b"\x00" * pad

    def octet(self, v: int) -> None:
        """An int8 or uint8 (``v`` of either sign, written as its byte)."""
        self.buf.append(v & 0xFF)

    def u16(self, v: int) -> None:
        self.align(2)
        self.buf += _U16.pack(v)

    def u32(self, v: int) -> None:
        self.align(4)
        self.buf += _U32.pack(v)

    def time(self, ns: int) -> None:
        """builtin_interfaces/Time or Duration from ns (:func:`time_bytes`)."""
        self.align(4)
        self.buf += time_bytes(ns)

    def string(self, s: str) -> None:
        data = string_field(s)
        self.u32(len(data))
        self.buf += data

    def strings(self, items) -> None:
        self.u32(len(items))
        for s in items:
            self.string(s)

    def doubles(self, values) -> None:
        self.align(8)
        self.buf += doubles(len(values)).pack(*values)

    def double_seq(self, values) -> None:
        self.u32(len(values))
        if values:
            self.doubles(values)

    def raw(self, data: bytes) -> None:
        self.buf += data

    def bytes(self) -> bytes:
        return bytes(self.buf)


class Reader:
    """Reads CDR fields in order from serialized bytes; CdrError, naming ``what``, if malformed."""

    __slots__ = ("data", "off", "what")

    def __init__(self, data, what: str) -> None:
        data = bytes(data)
        if len(data) < 4 or data[0:2] != ENCAPSULATION[0:2]:
            raise CdrError(f"{what}: not little-endian plain CDR (or truncated)")
        self.data, self.off, self.what = data, 4, what

    def _need(self, size: int, align: int) -> int:
        off = aligned(self.off, align)
        if off + size > len(self.data):
            raise CdrError(f"{self.what}: truncated serialized message")
        self.off = off + size
        return off

    def u8(self) -> int:
        return self.data[self._need(1, 1)]

    def i8(self) -> int:
        v = self.u8()
        return v - 256 if v > 127 else v

    def u16(self) -> int:
        return _U16.unpack_from(self.data, self._need(2, 2))[0]

    def u32(self) -> int:
        return read_u32(self.data, self._need(4, 4))

    def time(self) -> int:
        return read_time(self.data, self._need(8, 4))

    def string(self) -> str:
        n = self.u32()
        if n == 0:
            raise CdrError(f"{self.what}: string without its terminating NUL")
        off = self._need(n, 1)
        return self.data[off:off + n - 1].decode("utf-8", "replace")

    def count(self, limit: int = 1_000_000) -> int:
        n = self.u32()
        if n > limit:
            raise CdrError(f"{self.what}: sequence of {n} elements (more than {limit})")
        return n

    def strings(self) -> list[str]:
        return [self.string() for _ in range(self.count())]

    def doubles(self, n: int) -> tuple[float, ...]:
        if n == 0:
            return ()
        return doubles(n).unpack_from(self.data, self._need(8 * n, 8))

    def double_seq(self, limit: int = 1_000_000) -> tuple[float, ...]:
        return self.doubles(self.count(limit))
