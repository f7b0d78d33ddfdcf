"""Messages taken straight from a subscription's queue, without an executor.

An executor hands each message to a callback: one wake-up and one dispatch per message, in the
executor's thread. A node that wants a whole batch at once (the recorder, the Foxglove bridge)
or wants its messages in a thread of its own (the realtime plant's integration loop) takes them
itself with :func:`take_waiting`.
"""

from __future__ import annotations

from typing import Iterator

from rclpy.exceptions import InvalidHandle


def take_waiting(sub) -> Iterator[tuple[bytes, dict]]:
    """The serialized messages waiting in ``sub``, oldest first, each with its message info
    (``received_timestamp``: ns on the system clock, as rmw stamps it); until the queue is
    empty or the subscription is destroyed. Each is taken when the iteration asks for it, so
    stopping early leaves the rest queued."""
    while True:
        try:
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, True)
        except InvalidHandle:   # destroyed meanwhile (unsubscribed, or the node shut down)
            return
        if got is None:
            return
        yield got
