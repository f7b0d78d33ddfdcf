"""The fault timeline of a run: which faults are on at each control sample, and the events that
switch them.

A run's faults are ``faults.*`` (on for the whole run) plus the windows of ``faults.schedule``
(heli_sim.physics.fault_catalogue). A window [start, end) is on from the first sample stamped
at or after its start to the first stamped at or after its end; while on, its catalogue
parameters replace those of ``faults.*`` (windows later in the schedule over earlier ones).
:class:`FaultTimeline` gives the faults in effect at sample 0 and each later change, with the
events that caused it; every engine and the plant node switch their faults at the same
samples, so a schedule is applied alike offline and in lockstep. A fault commanded while
flying (``ros2 param set /plant faults.*``) is a change of the same kind, made by the plant
node at its next sample: :func:`command_events` describes it. Nothing here imports ROS.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
import math

from heli_sim.physics.fault_catalogue import FaultWindow, parse_schedule
from heli_sim.physics.faults import FaultConfig

#: What an event did: a fault came on, changed, or was cleared.
ONSET, CHANGE, CLEAR = "onset", "change", "clear"
#: Who made it: the schedule, or a parameter set while flying.
SCHEDULE, COMMAND = "schedule", "command"


@dataclass(frozen=True)
class FaultEvent:
    """A fault switched at sample ``k`` (stamp ``t_s``): ``fault`` (a catalogue name, or the
    ``faults.*`` names a command changed), ``kind`` (onset, change, clear), ``cause``
    (schedule, command) and ``detail`` (what is on, in words)."""

    k: int
    t_s: float
    fault: str
    kind: str
    cause: str
    detail: str

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class FaultChange:
    """From sample ``k`` on, the faults are ``config``; ``events`` say why."""

    k: int
    config: FaultConfig
    events: tuple[FaultEvent, ...]


def sample_at(t_s: float, period_ns: int) -> int:
    """The first control sample stamped at or after ``t_s`` (stamps k * period, as the nodes
    read them; 1e-12 s of round-off allowed, as the stuck actuator's onset)."""
    if math.isinf(t_s):
        return -1
    k = max(0, int(math.ceil(t_s * 1e9 / period_ns)) - 1)
    while (k * period_ns) * 1e-9 < t_s - 1e-12:
        k += 1
    return k


def stamp_s(k: int, period_ns: int) -> float:
    """Sample k's stamp in seconds, as the nodes read it."""
    return (k * period_ns) * 1e-9


def _with_windows(base: FaultConfig, windows) -> FaultConfig:
    cfg = base
    for w in windows:
        cfg = replace(cfg, **dict(w.overrides))
    return cfg


def _describe(cfg: FaultConfig) -> str:
    return "; ".join(f"{k}: {v}" for k, v in cfg.active().items()) or "no fault"


def initial_faults(faults: FaultConfig) -> FaultConfig:
    """The faults in effect at sample 0 (the windows that start at t = 0)."""
    return _with_windows(replace(faults, schedule=""),
                         [w for w in parse_schedule(faults.schedule) if w.start_s <= 1e-12])


def fault_sets(faults: FaultConfig) -> list[FaultConfig]:
    """``faults.*`` alone and with each window of its schedule: what a run may fly with, for
    questions asked before it starts (which topics it needs)."""
    base = replace(faults, schedule="")
    return [base, *(_with_windows(base, [w]) for w in parse_schedule(faults.schedule))]


def measurement_faulted(faults: FaultConfig) -> bool:
    """True if the odometry may differ from the truth at some time of the run (``faults.*``, a
    window of the schedule, or ``faults.publish_truth``: a measurement fault may be commanded
    while flying): then the plant publishes the truth and the metrics are taken on it."""
    return faults.publish_truth or any(f.affects_measurement for f in fault_sets(faults))


class FaultTimeline:
    """The faults of one run sample by sample: :attr:`initial` at sample 0, then
    :attr:`changes`; :attr:`events` lists every window's onset and clearance."""

    def __init__(self, faults: FaultConfig, period_ns: int):
        self.period_ns = period_ns
        self.windows: tuple[FaultWindow, ...] = parse_schedule(faults.schedule)
        base = replace(faults, schedule="")
        self.spans = spans = [(sample_at(w.start_s, period_ns), sample_at(w.end_s, period_ns))
                              for w in self.windows]
        edges = sorted({0, *(a for a, _ in spans), *(b for _, b in spans if b >= 0)})
        self.changes: list[FaultChange] = []
        self.events: list[FaultEvent] = []
        previous = None
        for k in edges:
            on = [w for w, (a, b) in zip(self.windows, spans) if a <= k and (b < 0 or k < b)]
            cfg = _with_windows(base, on)
            t = stamp_s(k, period_ns)
            events = tuple(
                [FaultEvent(k, t, w.name, CLEAR, SCHEDULE, f"window {w.spec()} ended")
                 for w, (a, b) in zip(self.windows, spans) if b == k and a < k]
                + [FaultEvent(k, t, w.name, ONSET, SCHEDULE, f"window {w.spec()}: "
                              f"{_describe(_with_windows(base, [w]))}")
                   for w, (a, b) in zip(self.windows, spans) if a == k and (b < 0 or a < b)])
            self.events += events
            if previous is None:
                self.initial = cfg
            elif cfg != previous or events:
                self.changes.append(FaultChange(k, cfg, events))
            previous = cfg

    @property
    def configs(self) -> list[FaultConfig]:
        """Every set of faults the run flies with, in order."""
        return [self.initial, *(c.config for c in self.changes)]

    @property
    def draws(self) -> tuple[bool, bool, bool]:
        """The random streams any of the run's faults use (FaultInjector's ``draws``)."""
        return tuple(any(c.draws[i] for c in self.configs) for i in range(3))

    @property
    def affects_measurement(self) -> bool:
        """True if the odometry differs from the truth at some sample."""
        return any(c.affects_measurement for c in self.configs)

    def faults_at(self, k: int, base: FaultConfig) -> FaultConfig:
        """The faults at sample k over ``base`` (the ``faults.*`` commanded while flying): base
        with the windows on at k over it."""
        return _with_windows(replace(base, schedule=""),
                             [w for w, (a, b) in zip(self.windows, self.spans)
                              if a <= k and (b < 0 or k < b)])

    def events_until(self, k_last: int) -> list[FaultEvent]:
        """The events of samples 0 .. k_last (a run that ended early)."""
        return [e for e in self.events if e.k <= k_last]


def command_events(before: FaultConfig, after: FaultConfig, k: int,
                   period_ns: int) -> list[FaultEvent]:
    """The event of a fault commanded at sample k: the ``faults.*`` that changed, an onset when
    nothing was on before, a clearance when nothing is on after, else a change."""
    changed = [f"faults.{name}" for name in FaultConfig.__dataclass_fields__
               if getattr(before, name) != getattr(after, name)]
    if not changed:
        return []
    was, now = before.active(), after.active()
    kind = ONSET if not was and now else CLEAR if was and not now else CHANGE
    return [FaultEvent(k, stamp_s(k, period_ns), ",".join(changed), kind, COMMAND,
                       _describe(after))]
