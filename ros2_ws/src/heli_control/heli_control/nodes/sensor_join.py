"""Sensor messages joined by control sample: what the estimator takes at each sample.

The plant publishes the odometry (the estimator's tick) and the sensor topics from different
publishers, so the messages of one sample arrive in any order. A :class:`SensorJoin` keeps them
by the control sample they are delivered at (a GNSS fix, stamped with its measurement, is
delivered its latency later) and hands each sample on, in order, once its tick and every sensor
message due there are in: the outputs ``SensorSuite.sample`` gives offline at that sample.

In lockstep nothing is lost, so a sample waits for all of them. In realtime a message can be
lost or late, so the tick of a later sample also hands on every earlier sample still waiting,
with what it has; a message for a sample already handed on is counted late and dropped.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from heli_msgs_py.wire import topics
from heli_sim.physics.sensors import SensorSuite


class SensorJoin:
    """Calls ``on_complete(k, outputs)`` once per control sample k, in order: ``outputs`` is
    name -> values of the sensors delivered at k, in the suite's order (the GNSS fix and
    velocity concatenated, as the suite gives them), empty where none is.

    ``tick(stamp_ns)`` and ``put(topic, stamp_ns, values)`` return None, or why a stamp was
    refused (not on the control grid). ``realtime``: see the module's docstring; ``late``
    counts the messages dropped for coming after their sample, ``incomplete`` the samples
    handed on without some of theirs.
    """

    def __init__(self, suite: SensorSuite, period_ns: int,
                 on_complete: Callable[[int, dict[str, np.ndarray]], None],
                 realtime: bool = False) -> None:
        self.suite = suite
        self.realtime = realtime
        self.late = 0
        self.incomplete = 0
        self.period_ns = period_ns
        self.on_complete = on_complete
        #: control samples between a sensor's measurement and its delivery (its stamp and k)
        self.delay = {name: -suite.stamp_ns(name, 0, period_ns) // period_ns
                      for name in suite.sensors}
        self.sensor_of = {topic: name for name in suite.sensors
                          for topic in topics.SENSOR_TOPICS[name]}
        self.ticks: set[int] = set()
        self.messages: dict[int, dict[str, np.ndarray]] = {}
        self.next_k = 0
        self.waiting_since: float | None = None

    def _sample(self, stamp_ns: int) -> int | None:
        k, rest = divmod(stamp_ns, self.period_ns)
        return None if rest else k

    def tick(self, stamp_ns: int) -> str | None:
        """The odometry of a sample is out: that sample may be processed."""
        k = self._sample(stamp_ns)
        if k is None:
            return f"stamp {stamp_ns} ns not on the control grid"
        if k >= self.next_k:
            self.ticks.add(k)
            if self.realtime:
                self._flush_before(k)
            self.drain()
        return None

    def put(self, topic: str, stamp_ns: int, values: np.ndarray) -> str | None:
        """Keep one sensor message (stamped with its measurement's time)."""
        k = self._sample(stamp_ns)
        if k is None:
            return f"stamp {stamp_ns} ns not on the control grid"
        k += self.delay[self.sensor_of[topic]]
        if k >= self.next_k:
            self.messages.setdefault(k, {})[topic] = values
            self.drain()
        elif self.realtime:
            self.late += 1
        return None

    def expected(self, k: int) -> list[str]:
        """The sensor topics delivered at sample k."""
        return [topic for name in self.suite.due(k) if k >= self.delay[name]
                for topic in topics.SENSOR_TOPICS[name]]

    def missing(self) -> list[str]:
        """What the next sample waits for: its tick (``odometry``) and sensor topics."""
        have = self.messages.get(self.next_k, {})
        tick = [] if self.next_k in self.ticks else [topics.ODOMETRY]
        return tick + [t for t in self.expected(self.next_k) if t not in have]

    def drain(self) -> None:
        """Hand on every complete sample from the next one on."""
        while not self.missing():
            self._hand_on(self.next_k)
        if self.waiting_since is None and (self.next_k in self.ticks
                                           or self.next_k in self.messages):
            self.waiting_since = time.monotonic()

    def _flush_before(self, k: int) -> None:
        """Realtime: hand on every sample before k that has a tick or a message, with what it
        has (a sensor whose messages are not all in is left out of it); skip the others."""
        waiting = sorted(j for j in {*self.ticks, *self.messages} if j < k)
        for j in waiting:
            self.incomplete += 1
            self._hand_on(j)
        self.next_k = max(self.next_k, k)

    def _hand_on(self, k: int) -> None:
        """Give sample k's outputs to ``on_complete``; the next sample is k + 1."""
        self.ticks.discard(k)
        have = self.messages.pop(k, {})
        outputs = {}
        for name in self.suite.due(k):
            if k >= self.delay[name]:
                parts = [have.get(t) for t in topics.SENSOR_TOPICS[name]]
                if all(part is not None for part in parts):
                    outputs[name] = parts[0] if len(parts) == 1 else np.concatenate(parts)
        self.next_k = k + 1
        self.waiting_since = None
        self.on_complete(k, outputs)
