"""When the plant may start simulated time, and when it may exit after the end.

Before t = 0 the plant waits for ``timing.expected_subscribers`` odometry subscribers, for the
run monitor's "ready" (``timing.wait_for_monitor``) and, in realtime, for the controller's
command publisher: discovery takes milliseconds to seconds. After the end it waits for the
monitor's "done" (at most 5 s), so the final status is delivered.
"""

from __future__ import annotations

import json
import time

from heli_msgs_py.wire import topics

#: After the end: the longest wait for the monitor's "done", and the linger without a monitor (s).
MONITOR_DONE_WAIT_S = 5.0
LINGER_S = 0.5


class StartGate:
    """Tracks the run monitor's status and the plant node's matched endpoints.

    ``node`` is the :class:`heli_sim.nodes.plant.PlantNode` that owns it.
    """

    def __init__(self, node) -> None:
        self.node = node
        self.wait_for_monitor = node.timing.wait_for_monitor
        self.monitor_ready = not self.wait_for_monitor
        self.monitor_done = False
        self.since = time.monotonic()

    def on_monitor(self, msg) -> None:
        """A monitor/status message."""
        try:
            state = json.loads(msg.data).get("state")
        except ValueError:
            return
        self.monitor_ready = self.monitor_ready or state in ("ready", "done")
        self.monitor_done = state == "done"

    def missing(self) -> str | None:
        """What the start still waits for, or None if the plant may start."""
        node = self.node
        # With sensor faults the run monitor listens to the truth instead of the odometry:
        # one odometry subscriber fewer, and the truth must have one.
        n_sub = node.pub_odom.get_subscription_count()
        if node.pub_truth is not None and self.wait_for_monitor:
            n_sub += min(1, node.pub_truth.get_subscription_count())
        # Realtime: the clock runs from t = 0 whether commands come or not, so wait for the
        # controller's command publisher too (discovery of one endpoint can take seconds;
        # meanwhile the vehicle would be on trim, falling).
        commander = (node.timing.mode == "lockstep"
                     or node.sub_command.get_publisher_count() > 0)
        expected = node.timing.expected_subscribers
        if n_sub < expected:
            return f"{expected - n_sub} odometry subscriber(s) (observer/trajectory/controller)"
        if not self.monitor_ready:
            return "the run monitor"
        if not commander:
            return (f"a publisher of '{node.resolve_topic_name(topics.COMMAND)}' "
                    "(the controller)")
        return None

    def waited_s(self) -> float:
        """Wall time since the plant began to wait for the start (s)."""
        return time.monotonic() - self.since

    def may_exit(self, finished_at: float) -> bool:
        """After the end at ``finished_at`` (monotonic s): may the node go?"""
        waited = time.monotonic() - finished_at
        if self.wait_for_monitor:
            return self.monitor_done or waited > MONITOR_DONE_WAIT_S
        return waited > LINGER_S
