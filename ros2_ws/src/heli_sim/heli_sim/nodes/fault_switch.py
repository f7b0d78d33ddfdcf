"""The plant node's faults while flying: the schedule's changes and the commanded ones, applied
at the sample they are due, and their events on ``events``.

The faults at sample k are the ``faults.*`` last commanded (the launch's, until a
``set_parameters`` changes them) with the windows of ``faults.schedule`` on at k over them
(:class:`heli_sim.physics.fault_schedule.FaultTimeline`). A command is queued when the
parameter is accepted and applied at the next sample; a schedule's change at the sample the
timeline names, as in the offline loop. Each stepper calls :meth:`FaultSwitch.begin_sample`
before it publishes sample k: the injector, the plant (Table 1, d(t, x)) and the servos switch
there, before the sample's odometry, true disturbance and command.
"""

from __future__ import annotations

from dataclasses import replace
import json
import threading

from diagnostic_msgs.msg import DiagnosticArray

from heli_msgs_py.wire import codecs, topics
from heli_sim.physics.fault_schedule import FaultEvent, FaultTimeline, command_events
from heli_sim.physics.faults import FaultConfig


class FaultSwitch:
    """The timeline, the commanded change waiting for its sample, and the events so far.

    ``node`` is the :class:`heli_sim.nodes.plant.PlantNode`: its injector (``faults``), model
    (``plant``), configuration (``cfg``), servos, health and logger. :meth:`command` runs on the
    executor (a parameter change), :meth:`begin_sample` on the stepper's thread.
    """

    def __init__(self, node, faults: FaultConfig, period_ns: int) -> None:
        self.node = node
        self.period_ns = period_ns
        self.timeline = FaultTimeline(faults, period_ns)
        #: The faults.* commanded (without the schedule), and those in effect now.
        self.base = replace(faults, schedule="")
        self.active = self.timeline.initial
        self._scheduled = {c.k for c in self.timeline.changes}
        self._events_at: dict[int, list[FaultEvent]] = {}
        for e in self.timeline.events:
            self._events_at.setdefault(e.k, []).append(e)
        self._lock = threading.Lock()
        self._pending: FaultConfig | None = None
        #: The last sample begun (-1 before t = 0).
        self.sample = -1
        self.events: list[FaultEvent] = []
        self.pub = node.create_publisher(DiagnosticArray, topics.FAULT_EVENTS, topics.EVENTS_QOS)

    def command(self, faults: FaultConfig) -> int:
        """Queue ``faults`` (the ``faults.*`` parameters accepted) for the next sample; returns
        the sample the plant is at (-1 before t = 0)."""
        with self._lock:
            self._pending = replace(faults, schedule="")
            return self.sample

    def begin_sample(self, k: int) -> None:
        """Sample k is about to be published: apply the change due at k (a schedule's, a
        command's), then log, count and publish its events."""
        with self._lock:
            pending, self._pending = self._pending, None
            self.sample = k
        events = list(self._events_at.get(k, ()))
        if pending is not None:
            events += command_events(self.base, pending, k, self.period_ns)
            self.base = pending
        if k in self._scheduled or pending is not None:
            cfg = self.timeline.faults_at(k, self.base)
            if cfg != self.active:
                self._switch(cfg)
        if events:
            self._report(k, events)

    def _switch(self, cfg: FaultConfig) -> None:
        node = self.node
        self.active = cfg
        node.faults.reconfigure(cfg)
        node.cfg.switch_faults(node.plant, cfg)
        node.servos.switch_faults(node.cfg, self.period_ns * 1e-9, cfg)

    def _report(self, k: int, events: list[FaultEvent]) -> None:
        node = self.node
        self.events += events
        for e in events:
            node.get_logger().info(f"fault event at sample {e.k} (t={e.t_s:.3f} s): {e.fault} "
                                   f"{e.kind} ({e.cause}): {e.detail}")
        node.health.set(fault_events=len(self.events),
                        faults_active=json.dumps(self.active.active()))
        self.pub.publish(codecs.encode_fault_events([e.as_dict() for e in events],
                                                    k * self.period_ns))

    def event_dicts(self) -> list[dict]:
        """The events so far, as the offline run lists them (RunResult.fault_events)."""
        return [e.as_dict() for e in self.events]
