"""The recorder's run loop: messages taken from the subscriptions in batches, not one by one.

A message handled by the executor costs one executor wake-up; a batch taken straight from the
subscriptions' queues costs one pass. So the loop blocks in the executor only while idle
(timers, the first message of a burst), then takes whole batches, pausing briefly between them
so one builds up (the readers keep 2000 messages each). When stopped it
takes what is still queued (the run has ended: the queues empty in milliseconds).

The node given is the recorder: ``subs`` (full topic name -> raw subscription),
``record(topic, data, info)``, ``finished`` and ``count`` (messages recorded).
"""

from __future__ import annotations

import time

import rclpy

from heli_msgs_py.runtime.taking import take_waiting

#: Pause between batches (s): a few ms of messages per batch, far below the readers' depth.
BATCH_PAUSE_S = 0.002
#: After a stop: the longest drain, and the quiet time that ends it (s).
DRAIN_MAX_S = 5.0
DRAIN_QUIET_S = 0.3


def take_all(node, limit: int = 20000) -> int:
    """Take every message waiting in the node's subscriptions (at most ``limit``); the number
    taken."""
    n = 0
    for topic, sub in list(node.subs.items()):
        if n >= limit or node.finished:
            break
        for data, info in take_waiting(sub):
            node.record(topic, data, info)
            n += 1
            if n >= limit or node.finished:
                break
    return n


def spin_in_batches(node, executor, stops: list, on_stop=None) -> None:
    """Run until rclpy shuts down, a signal is in ``stops`` or the node has finished; call
    ``on_stop()`` if a signal ended it; then drain the queues (a second signal ends the
    drain)."""
    while rclpy.ok() and not stops and not node.finished:
        if take_all(node):
            executor.spin_once(timeout_sec=0.0)
            time.sleep(BATCH_PAUSE_S)
        else:
            executor.spin_once(timeout_sec=0.05)
    if stops and on_stop is not None:
        on_stop()
    last, quiet_since = node.count, time.monotonic()
    deadline = quiet_since + DRAIN_MAX_S
    while (rclpy.ok() and not node.finished and len(stops) < 2
           and time.monotonic() < deadline):
        if not take_all(node):
            executor.spin_once(timeout_sec=0.02)
        now = time.monotonic()
        if node.count != last:
            last, quiet_since = node.count, now
        elif now - quiet_since > DRAIN_QUIET_S:
            break
