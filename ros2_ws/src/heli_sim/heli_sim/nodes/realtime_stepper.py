"""The plant's realtime mode: simulated time follows the wall clock.

The plant integrates on its own clock (:class:`heli_msgs_py.runtime.periodic_loop.PeriodicLoop`,
``timing.plant_rate_hz``), publishes odometry at ``timing.control_rate_hz`` and flies on the
newest command. A command older than ``timing.command_timeout_s`` is stale (the last one is held,
and said so); after ``timing.fallback_after_s`` without commands the plant holds trim (δ = 0).
The loop takes the commands itself, from the subscription's queue at each tick: no executor
callback then holds the interpreter's lock when a tick is due (:class:`PlantNode
<heli_sim.nodes.plant.PlantNode>` leaves that subscription out of what its executor serves).
The end status reports the loop's period jitter and the odometry-to-command latency.
"""

from __future__ import annotations

import math
import time

import numpy as np

from heli_msgs_py.runtime import exit_status
from heli_msgs_py.runtime.health import OK, WARN, StampGuard
from heli_msgs_py.runtime.jitter import LatencyStats
from heli_msgs_py.runtime.node_runtime import wall_timer
from heli_msgs_py.runtime.periodic_loop import PeriodicLoop
from heli_msgs_py.runtime.taking import take_waiting
from heli_msgs_py.wire import topics

#: A late tick catches up at most this many substeps at once.
MAX_CATCH_UP_SUBSTEPS = 50
#: Odometry send times kept for the latency statistics.
SENT_TIMES_KEPT = 1000


class RealtimeStepper:
    """Integrates the plant node's model on a wall-clock loop thread and flies the newest command.

    ``node`` is the :class:`heli_sim.nodes.plant.PlantNode` that owns it: its model, timing,
    health, publishing and end of the run. The loop thread takes the commands from the node's
    ``sub_command`` at each tick, then decodes and applies them; the executor never runs a
    callback for them (``node.loop_subscription``).
    """

    def __init__(self, node) -> None:
        self.node = node
        timing = node.timing
        self.sub_dt = 1.0 / timing.plant_rate_hz
        self.odom_every = max(1, int(round(timing.plant_rate_hz / timing.control_rate_hz)))
        #: ``k`` of the final status: this loop counts substeps (``tick``), not samples.
        self.k = 0
        self.u = np.zeros(4)
        self.u_last_wall: float | None = None
        self.command_state = "none"
        self.tick = 0
        self.latencies = LatencyStats()
        self.stale_count = 0   # ticks flown without a fresh command (held or trim)
        self._command_guard = StampGuard(max_ahead_ns=0)
        # The integration clock: a thread on absolute deadlines, not an rclpy timer sharing the
        # executor with the node's other callbacks.
        self.loop = PeriodicLoop(self.sub_dt, self._tick, "plant-loop")
        self.t0_wall: float | None = None
        #: Odometry stamp -> when it was published, on the system clock (s): the clock of the
        #: reception times rmw gives the commands.
        self.sent_wall: dict[int, float] = {}
        node.loop_subscription = node.sub_command
        self.status_timer = None

    def start(self) -> None:
        """t = 0: publish the first sample, start the loop and the once-a-second status."""
        # What came before t = 0 (a controller of an earlier run) is checked and counted, as in
        # lockstep, not flown.
        for msg, _info in take_waiting(self.node.sub_command):
            self.node.commands.decode(msg)
        self.t0_wall = time.monotonic()
        self.sent_wall = {0: time.time()}
        self.node.switch.begin_sample(0)
        self.node.publish_sample(0, 0)
        self.loop.start(self.t0_wall)
        self.status_timer = wall_timer(self.node, 1.0, self._status)

    def stop(self) -> None:
        """Stop the loop thread."""
        self.loop.stop()

    def on_progress(self, msg) -> None:
        """Realtime has no flow control: progress reports change nothing."""

    def _take_commands(self, now: float) -> None:
        """Loop thread: the commands received since the last tick, in arrival order."""
        for msg, info in take_waiting(self.node.sub_command):
            got = self.node.commands.decode(msg)
            if got is not None:
                # rmw's reception stamp (0 where an rmw gives none: then the time taken)
                received_ns = info.get("received_timestamp") or time.time_ns()
                self._apply_command(*got, now, received_ns * 1e-9)

    def _apply_command(self, stamp_ns: int, u: np.ndarray, now: float,
                       received: float) -> None:
        """``now``: the tick (monotonic s); ``received``: its reception (system clock s)."""
        node = self.node
        bad = self._command_guard.check(stamp_ns, node.newest_odom_ns)
        if bad:
            node.health.reject(topics.COMMAND, bad)
            return
        u = node.commands.actuate(stamp_ns * 1e-9, u)
        sent = self.sent_wall.pop(stamp_ns, None)
        if sent is not None:
            self.latencies.add(received - sent)
        self.u = u
        self.u_last_wall = now
        if self.command_state != "fresh":
            node.get_logger().info("commands arriving: flying on them")
        self.command_state = "fresh"

    def _tick(self, now: float) -> bool:
        """One tick of the loop (its thread); False ends the loop."""
        node = self.node
        if node.finished:
            return False
        self._take_commands(now)
        age = math.inf if self.u_last_wall is None else now - self.u_last_wall
        u = self.u
        if age > node.timing.command_timeout_s:
            self.stale_count += 1
            if self.command_state == "fresh":
                # Said even when a late tick goes straight past the hold into trim.
                node.get_logger().warn(f"command stale ({age * 1e3:.0f} ms old): "
                                       "holding the last command")
                self.command_state = "stale"
        if age > node.timing.fallback_after_s:
            u = np.zeros(4)
            if self.command_state != "trim":
                node.get_logger().warn(
                    "no command yet: holding trim (delta = 0)" if self.u_last_wall is None
                    else f"no command for {age:.2f} s: holding trim (delta = 0)")
                self.command_state = "trim"
        # Simulated time follows the wall clock: do every substep that is due.
        due = min(int((now - self.t0_wall) / self.sub_dt), self.tick + MAX_CATCH_UP_SUBSTEPS)
        while self.tick < due:
            node.plant.step(u, self.sub_dt)
            node.sensors.u_flown = u      # the input over the substep ending at the sample
            self.tick += 1
            if self.tick % self.odom_every == 0:
                stamp = int(round(self.tick * self.sub_dt * 1e9))
                self.sent_wall[stamp] = time.time()
                if len(self.sent_wall) > SENT_TIMES_KEPT:
                    self.sent_wall.pop(next(iter(self.sent_wall)))
                # a fault change due at this sample, before its odometry (as in lockstep)
                k = self.tick // self.odom_every
                node.switch.begin_sample(k)
                node.publish_sample(stamp, k)
        t = node.plant.t
        lost = node.cfg.lost(node.plant.x)
        if lost:
            node.finish("lost", f"vehicle lost at t={t:.3f} s: {lost}", 0,
                        **self._timing_stats())
        elif t >= node.timing.duration_s - 1e-12:
            node.finish("done", f"completed {node.timing.duration_s:g} s in realtime", 0,
                        **self._timing_stats())
        return not node.finished

    def _timing_stats(self) -> dict:
        return {"plant_loop": self.loop.stats.summary(),
                "odometry_to_command_latency_s": self.latencies.summary(),
                "stale_ticks": self.stale_count, "command_state": self.command_state}

    def _status(self) -> None:
        node = self.node
        if self.loop.error is not None and not node.finished:
            node.finish("error", f"realtime loop failed: {self.loop.error!r}",
                        exit_status.FAILED)
        if not node.finished:
            node.status({"state": "running", "mode": "realtime", "t_s": node.plant.t,
                         "command_state": self.command_state, "stale_ticks": self.stale_count})
            node.health.set(command_state=self.command_state, stale_ticks=self.stale_count,
                            t_s=node.plant.t)
            if self.command_state == "fresh":
                node.health.set_level(OK, "flying on fresh commands")
            else:
                node.health.set_level(WARN, f"command {self.command_state}")
