"""The plant's lockstep mode: one control period per command, as fast as the graph answers.

The plant publishes odometry(t_k), waits for the command stamped t_k, integrates one control
period and publishes odometry(t_k+1). Deterministic: the run is the offline loop's. It gives up
with a message naming the silent node after ``timing.lockstep_timeout_s`` of wall time without
the command it waits for.

Flow control: the consumers that must see every sample (the run monitor, and a recorder that asks
for it) report on ``run/progress`` how far they have received; the plant holds a command that
would take it more than ``topics.LOCKSTEP_WINDOW`` steps ahead of the slowest one until it has
caught up.
"""

from __future__ import annotations

import json
import time

import numpy as np

from heli_msgs_py.runtime import exit_status
from heli_msgs_py.runtime.node_runtime import wall_timer
from heli_msgs_py.wire import topics


class LockstepStepper:
    """Steps the plant node's model one control period per command stamped with its sample time.

    ``node`` is the :class:`heli_sim.nodes.plant.PlantNode` that owns it: its model, timing,
    health, publishing and end of the run.
    """

    def __init__(self, node) -> None:
        self.node = node
        self.period_ns = node.period_ns
        self.n_samples = int(round(node.timing.duration_s * 1e9 / self.period_ns)) + 1
        #: Index of the current sample: the plant waits for the command stamped k * period.
        self.k = 0
        #: Consumers that must not fall behind (by name) and the newest stamp each received.
        self.progress: dict[str, int] = {"monitor": -1} if node.timing.wait_for_monitor else {}
        #: A command held until the slowest consumer has caught up.
        self.held_command: np.ndarray | None = None
        self.wait_since = time.monotonic()
        self.watchdog = None

    @property
    def expected_stamp_ns(self) -> int:
        """The stamp of the command the plant waits for."""
        return self.k * self.period_ns

    def start(self) -> None:
        """t = 0: publish the first sample and start the silence watchdog."""
        self.wait_since = time.monotonic()
        self.node.switch.begin_sample(0)
        self.node.publish_sample(0, 0)
        self.watchdog = wall_timer(self.node, 0.1, self._check_timeout)

    def stop(self) -> None:
        """Nothing runs outside the executor."""

    def on_command(self, msg) -> None:
        """A command while running: step if it is the one waited for."""
        node = self.node
        expected = self.expected_stamp_ns
        # A refused command for this step does not stall the run: the plant keeps the last valid
        # command (as the offline loop does).
        got = node.commands.decode(msg, hold_at_ns=expected)
        if got is None or node.finished:
            return
        stamp, u = got
        if stamp != expected:
            if stamp > expected:
                node.health.reject(topics.COMMAND,
                                   f"stamp from the future: {stamp * 1e-9:.6f} s, "
                                   f"the plant is at {expected * 1e-9:.6f} s")
            return  # an old or duplicate command (transient-local replay): not an error
        if self.k >= self.n_samples - 1:
            node.finish("done", f"completed {self.n_samples} samples "
                                f"({node.timing.duration_s:g} s)")
            return
        if not self._consumers_keep_up():
            self.held_command = u  # stepped when the slowest consumer has caught up
            return
        self._step(u)

    def on_progress(self, msg) -> None:
        """A consumer's ``run/progress`` report: step on a held command once all keep up."""
        try:
            info = json.loads(msg.data)
            name, stamp = str(info["node"]), int(info["stamp_ns"])
        except (ValueError, KeyError, TypeError):
            return
        if name in self.progress or name == "recorder":
            self.progress[name] = max(self.progress.get(name, -1), stamp)
        if self.held_command is not None and self._consumers_keep_up():
            u, self.held_command = self.held_command, None
            self._step(u)

    def _consumers_keep_up(self) -> bool:
        """True if every recording consumer has received up to W steps behind the current
        sample."""
        horizon = (self.k - topics.LOCKSTEP_WINDOW) * self.period_ns
        return all(p >= horizon for p in self.progress.values())

    def _step(self, u: np.ndarray) -> None:
        node = self.node
        plant = node.plant
        flown = node.commands.actuate(plant.t, u)
        plant.step(flown, self.period_ns * 1e-9)
        node.sensors.u_flown = flown    # what the sensors' derivative at k + 1 flies on
        self.k += 1
        if self.k == 1:
            # as the realtime plant says it: the moment the flight starts, for whoever watches
            node.get_logger().info("commands arriving: flying on them")
        lost = node.cfg.lost(plant.x)
        self.wait_since = time.monotonic()
        node.switch.begin_sample(self.k)     # a fault change due at k, before its odometry
        node.publish_sample(self.k * self.period_ns, self.k)
        if lost:
            node.finish("lost", f"vehicle lost at t={plant.t:.3f} s: {lost}", 0)

    def _check_timeout(self) -> None:
        node = self.node
        if node.finished:
            return
        waited = time.monotonic() - self.wait_since
        if waited > node.timing.lockstep_timeout_s:
            t = self.k * self.period_ns * 1e-9
            node.finish("timeout",
                        f"lockstep: no command for t={t:.3f} s on "
                        f"'{node.resolve_topic_name(topics.COMMAND)}' within {waited:.1f} s: "
                        "the controller is silent, not running, or waiting for one of its inputs"
                        " (its log names the missing one)", exit_status.LOCKSTEP_TIMEOUT)
