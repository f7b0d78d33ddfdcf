"""Lockstep inputs joined by stamp: the sample of every input for one instant of the control grid.

In lockstep the nodes' inputs come from different publishers, so the samples for t_k arrive in
any order. A :class:`StampJoin` keeps each input's samples by stamp and hands the complete set
for t_0, t_1, ... to its callback, in order, as soon as the last of them is in; that makes each
node compute exactly what the offline loop computes at that step.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Iterable


class StampJoin:
    """Calls ``on_complete(stamp_ns, {input: value})`` once per control period, in stamp order.

    ``inputs`` maps each input's name to its lag in control periods: the sample for ``t_k`` of an
    input with lag L is the one stamped ``t_{k-L}`` (the observer needs the command answering the
    previous odometry); it is required only where that stamp is not before t = 0, and given as
    None there. The first input is the trigger: ``waiting_since`` is the wall time since its sample
    for the next stamp has been in while another one is missing (``missing`` names those).
    """

    def __init__(self, period_ns: int, inputs: dict[str, int],
                 on_complete: Callable[[int, dict[str, Any]], None]) -> None:
        self.period_ns = period_ns
        self.lags = dict(inputs)
        self.trigger = next(iter(self.lags))
        self.on_complete = on_complete
        self.samples: dict[str, dict[int, Any]] = {name: {} for name in self.lags}
        self.next_stamp = 0
        self.waiting_since: float | None = None

    def put(self, name: str, stamp_ns: int, value: Any) -> None:
        """Keep one sample of input ``name`` (samples too old to be used are dropped) and join."""
        self._keep(name, stamp_ns, value)
        self.drain()

    def put_many(self, name: str, samples: Iterable[tuple[int, Any]]) -> None:
        """Keep several samples of input ``name``, then join."""
        for stamp_ns, value in samples:
            self._keep(name, stamp_ns, value)
        self.drain()

    def _keep(self, name: str, stamp_ns: int, value: Any) -> None:
        if stamp_ns >= self.next_stamp - self.lags[name] * self.period_ns:
            self.samples[name][stamp_ns] = value

    def _source_stamp(self, name: str, stamp_ns: int) -> int:
        return stamp_ns - self.lags[name] * self.period_ns

    def _has(self, name: str, stamp_ns: int) -> bool:
        source = self._source_stamp(name, stamp_ns)
        return source < 0 or source in self.samples[name]

    def missing(self) -> list[str]:
        """The inputs without a sample for the next stamp, in the order they were given."""
        return [name for name in self.lags if not self._has(name, self.next_stamp)]

    def drain(self) -> None:
        """Hand on every complete stamp from the next one on."""
        s = self.next_stamp
        while all(self._has(name, s) for name in self.lags):
            values = {}
            for name in self.lags:
                source = self._source_stamp(name, s)
                values[name] = None if source < 0 else self.samples[name].pop(source)
            self.on_complete(s, values)
            s = self.next_stamp = s + self.period_ns
            self.waiting_since = None
        if s in self.samples[self.trigger] and self.waiting_since is None:
            self.waiting_since = time.monotonic()
