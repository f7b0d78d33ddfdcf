"""``ros2 run heli_sim plant``: integrates the helicopter, owns simulated time, publishes odometry and /clock.

Modes (parameter ``timing.mode``):

* lockstep — publishes odometry(t_k), then waits for the command stamped t_k,
  integrates one control period and publishes odometry(t_k+1). Deterministic;
  as fast as the graph answers. Gives up with a message naming the silent node
  after ``timing.lockstep_timeout_s`` of wall time.
* realtime — integrates on a wall-clock timer (``timing.plant_rate_hz``),
  publishes odometry at ``timing.control_rate_hz`` and flies on the newest
  command; a command older than ``timing.command_timeout_s`` is stale (the last
  one is held, and said so); after ``timing.fallback_after_s`` without commands
  the plant holds trim (δ = 0).

Topics (relative): odometry (nav_msgs/Odometry), disturbance/true
(geometry_msgs/AccelStamped), /clock, plant/status (std_msgs/String, JSON);
subscribes command/actuators (sensor_msgs/JointState).
"""

from __future__ import annotations

from collections import deque
import json
import math
import time

from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from heli_msgs_py.params.timing import TimingConfig
from heli_msgs_py.runtime.health import ERROR, OK, WARN, NodeHealth, StampGuard
from heli_msgs_py.runtime.node_params import (
    current_values,
    declare_from_defaults,
    install_validator,
)
from heli_msgs_py.runtime.node_runtime import defaults_from, run_node, wall_timer
from heli_msgs_py.runtime.periodic_loop import PeriodicLoop
from heli_msgs_py.wire import codecs, topics
from heli_sim.nodes.plant_params import DOCS, PARAMETER_FILES
from heli_sim.physics.faults import FaultInjector, clamp_to_limits
from heli_sim.physics.plant_config import PlantConfig
from heli_sim.physics.safety import command_problem


class PlantNode(Node):
    def __init__(self):
        super().__init__("plant")
        defaults = defaults_from(PARAMETER_FILES)
        self._names = list(defaults)
        declare_from_defaults(self, defaults, DOCS, read_only=lambda n: not n.startswith("disturbance."))
        params = current_values(self, self._names)
        self.cfg = PlantConfig.from_parameters({k: v for k, v in params.items() if not k.startswith("timing.")})
        self.timing = TimingConfig.from_parameters(params)
        install_validator(self, self._names, self._validate, self._apply)
        self.plant = self.cfg.build()
        self.period_ns = self.timing.control_period_ns
        self.faults = FaultInjector(self.cfg.faults, self.period_ns * 1e-9)
        self.limits = self.cfg.actuator_limits
        self.clamped: dict[str, int] = {}
        self.health = NodeHealth(self)
        self.health.set(faults=json.dumps(self.cfg.faults.active()),
                        actuator_limits=str(list(self.limits)) if self.limits is not None else "off")
        self._command_guard = StampGuard(max_ahead_ns=0)
        self._newest_odom_ns = 0
        self.n_samples = int(round(self.timing.duration_s * 1e9 / self.period_ns)) + 1
        mode = self.timing.mode
        qos = topics.data_qos(mode)
        self.pub_odom = self.create_publisher(Odometry, topics.ODOMETRY, qos)
        self.pub_truth = (self.create_publisher(Odometry, topics.ODOMETRY_TRUE, qos)
                          if self.cfg.faults.affects_measurement else None)
        self.pub_dist = self.create_publisher(AccelStamped, topics.DISTURBANCE_TRUE, qos)
        self.pub_clock = self.create_publisher(Clock, topics.CLOCK, topics.CLOCK_QOS)
        self.pub_status = self.create_publisher(String, topics.PLANT_STATUS, topics.STATUS_QOS)
        self.sub_command = self.create_subscription(JointState, topics.COMMAND, self._on_command, qos, raw=True)
        self.finished = False
        self.exit_code = 0
        self.k = 0
        self.u = np.zeros(4)
        self.u_valid = np.zeros(4)   # the last command that passed the checks (trim before the first)
        # Both modes wait for their subscribers (and the run monitor, if asked)
        # before t = 0: discovery takes milliseconds to seconds.
        self._monitor_ready = not self.timing.wait_for_monitor
        self._monitor_done = False
        # Lockstep flow control: consumers that must not fall behind (by name) and their progress.
        self._progress: dict[str, int] = {"monitor": -1} if self.timing.wait_for_monitor else {}
        self._held_command = None
        self._inbox: deque = deque()     # realtime: (arrival time, raw command) from the executor thread
        if self.timing.wait_for_monitor:
            self.create_subscription(String, topics.MONITOR_STATUS, self._on_monitor, topics.STATUS_QOS)
            self.create_subscription(String, topics.RUN_PROGRESS, self._on_progress, topics.LOCKSTEP_QOS)
        self._wait_since = time.monotonic()
        self._started = False
        self._start_timer = wall_timer(self, 0.01, self._try_start)
        self._status({"state": "waiting", "mode": mode})
        self.get_logger().info(
            f"plant up: mode {mode}, {self.timing.control_rate_hz:g} Hz, {self.timing.duration_s:g} s, "
            f"seed {self.cfg.seed}, disturbance {'on' if self.cfg.disturbance_enabled else 'off'}")
        for name, what in self.cfg.faults.active().items():
            self.get_logger().warn(f"fault injected: {name}: {what}")

    # -- parameters ----------------------------------------------------------
    def _validate(self, merged):
        PlantConfig.from_parameters({k: v for k, v in merged.items() if not k.startswith("timing.")})
        TimingConfig.from_parameters(merged)

    def _apply(self, merged):
        # Only disturbance.* is writable at run time: rebuild d(t, x) in place.
        self.cfg = PlantConfig.from_parameters({k: v for k, v in merged.items() if not k.startswith("timing.")})
        self.plant.disturbance = self.cfg.disturbance()

    # -- shared --------------------------------------------------------------
    def _status(self, info: dict) -> None:
        if rclpy.ok():
            self.pub_status.publish(String(data=json.dumps(info)))

    def _publish_sample(self, stamp_ns: int) -> None:
        x = self.plant.x
        # Sensor and odometry-link faults act on what is published, not on the truth.
        self.pub_odom.publish(codecs.encode_odometry_cdr(self.faults.measure(x), stamp_ns))
        if self.pub_truth is not None:
            self.pub_truth.publish(codecs.encode_odometry_cdr(x, stamp_ns))
        self._newest_odom_ns = stamp_ns
        self.pub_dist.publish(codecs.encode_disturbance_cdr(self.plant.disturbance(stamp_ns * 1e-9, x), stamp_ns))
        # /clock is volatile: a subscriber matched later never gets earlier samples, so skipping them while
        # nobody listens changes nothing for anyone (and saves ~50 us of CPU per sample).
        if self.pub_clock.get_subscription_count():
            self.pub_clock.publish(codecs.encode_clock_cdr(stamp_ns))

    def _fault_report(self) -> dict:
        c = self.faults.counters
        return {"faults": self.cfg.faults.active(), "odometry_dropped": c.odometry_dropped,
                "commands_dropped": c.commands_dropped, "commands_clamped": dict(self.clamped)}

    def _apply_faults(self, t: float, u: np.ndarray) -> np.ndarray:
        """Command-link and actuator faults, then the actuator limits (counted, reported once per channel)."""
        u = self.faults.actuate(t, u)
        before = set(self.clamped)
        u = clamp_to_limits(u, self.limits, self.clamped)
        for name in set(self.clamped) - before:
            self.get_logger().warn(f"command {name} clamped to the actuator limit (first at t={t:.3f} s)")
        self.health.set(commands_clamped=json.dumps(self.clamped))
        return u

    def _finish(self, state: str, reason: str, code: int = 0, **extra) -> None:
        self._status({"state": state, "reason": reason, "t_s": self.plant.t, "k": self.k,
                      "rejected_commands": self.health.total_rejected, **self._fault_report(), **extra})
        self.health.set(state=state, end_reason=reason, **{k: json.dumps(v) if isinstance(v, dict) else v
                                                           for k, v in self._fault_report().items()})
        if state == "lost":
            self.health.set_level(ERROR, reason)
        elif code:
            self.health.set_level(ERROR, reason)
        self.health.publish()
        (self.get_logger().error if code else self.get_logger().info)(reason)
        self.exit_code = code
        self.finished = True
        self._finished_at = time.monotonic()

    def _decode_command(self, msg):
        try:
            stamp, u = codecs.decode_command(msg)
        except codecs.MessageError as exc:
            self.health.reject(topics.COMMAND, str(exc))
            return None
        bad = command_problem(u)
        if bad:
            self.health.reject(topics.COMMAND, bad)
            if self.timing.mode == "lockstep" and self._started and stamp == self.k * self.period_ns:
                # Lockstep must not stall on it: the plant keeps the last valid command (as the offline loop).
                return stamp, self.u_valid
            return None
        self.u_valid = u
        return stamp, u

    # -- lockstep ------------------------------------------------------------
    def _on_monitor(self, msg: String) -> None:
        try:
            state = json.loads(msg.data).get("state")
        except ValueError:
            return
        self._monitor_ready = self._monitor_ready or state in ("ready", "done")
        self._monitor_done = state == "done"

    def _on_progress(self, msg: String) -> None:
        try:
            info = json.loads(msg.data)
            name, stamp = str(info["node"]), int(info["stamp_ns"])
        except (ValueError, KeyError, TypeError):
            return
        if name in self._progress or name == "recorder":
            self._progress[name] = max(self._progress.get(name, -1), stamp)
        if self._held_command is not None and self._consumers_keep_up():
            u, self._held_command = self._held_command, None
            self._lockstep_step(u)

    def _consumers_keep_up(self) -> bool:
        """True if every recording consumer has received up to W steps behind the current sample."""
        horizon = (self.k - topics.LOCKSTEP_WINDOW) * self.period_ns
        return all(p >= horizon for p in self._progress.values())

    def ready_to_exit(self) -> bool:
        """After the end, stay until the monitor has the final status (or 5 s), so it is delivered."""
        if not self.finished:
            return False
        waited = time.monotonic() - self._finished_at
        if self.timing.wait_for_monitor:
            return self._monitor_done or waited > 5.0
        return waited > 0.5

    def _try_start(self) -> None:
        if self.finished:
            self._start_timer.cancel()
            return
        if not self._started:
            # With sensor faults the run monitor listens to the truth instead of the odometry:
            # one odometry subscriber fewer, and the truth must have one.
            n_sub = self.pub_odom.get_subscription_count()
            monitor_on_truth = self.pub_truth is not None and self.timing.wait_for_monitor
            if monitor_on_truth:
                n_sub += min(1, self.pub_truth.get_subscription_count())
            # Realtime: the clock runs from t = 0 whether commands come or not, so wait for the controller's
            # command publisher too (discovery of one endpoint can take seconds; meanwhile the vehicle would
            # be on trim, falling).
            commander = self.timing.mode == "lockstep" or self.sub_command.get_publisher_count() > 0
            if n_sub >= self.timing.expected_subscribers and self._monitor_ready and commander:
                self._started = True
                self._start_timer.cancel()
                self._status({"state": "running", "mode": self.timing.mode})
                self._wait_since = time.monotonic()
                if self.timing.mode == "lockstep":
                    self._publish_sample(0)
                    self._watchdog = wall_timer(self, 0.1, self._check_lockstep_timeout)
                else:
                    self._setup_realtime()
            elif time.monotonic() - self._wait_since > self.timing.lockstep_timeout_s:
                missing = ("the run monitor" if not self._monitor_ready else
                           f"a publisher of '{self.resolve_topic_name(topics.COMMAND)}' (the controller)")
                if n_sub < self.timing.expected_subscribers:
                    missing = f"{self.timing.expected_subscribers - n_sub} odometry subscriber(s) (observer/trajectory/controller)"
                self._finish("timeout", f"waited {self.timing.lockstep_timeout_s:g} s at start for {missing}", 3)

    def _check_lockstep_timeout(self) -> None:
        if self.finished:
            return
        waited = time.monotonic() - self._wait_since
        if waited > self.timing.lockstep_timeout_s:
            t = self.k * self.period_ns * 1e-9
            self._finish("timeout", f"lockstep: no command for t={t:.3f} s on '{self.resolve_topic_name(topics.COMMAND)}'"
                         f" within {waited:.1f} s: the controller is silent, not running, or waiting for one of its inputs"
                         f" (its log names the missing one)", 3)

    def _on_command(self, msg: JointState) -> None:
        if self.timing.mode == "realtime" and self._started and not self.finished:
            # Only note it: the loop thread decodes and applies it at its next tick, so this
            # (executor-thread) callback holds the GIL as briefly as possible.
            self._inbox.append((time.monotonic(), msg))
            return
        got = self._decode_command(msg)
        if got is None or self.finished:
            return
        stamp, u = got
        if not self._started:
            return
        if self.timing.mode == "realtime":
            self._on_command_realtime(stamp, u)
            return
        expected = self.k * self.period_ns
        if stamp != expected:
            if stamp > expected:
                self.health.reject(topics.COMMAND, f"stamp from the future: {stamp * 1e-9:.6f} s, the plant is at "
                                                   f"{expected * 1e-9:.6f} s")
            return  # an old or duplicate command (transient-local replay): not an error
        if self.k >= self.n_samples - 1:
            self._finish("done", f"completed {self.n_samples} samples ({self.timing.duration_s:g} s)")
            return
        if not self._consumers_keep_up():
            self._held_command = u  # step when the slowest consumer has caught up (see _on_progress)
            return
        self._lockstep_step(u)

    def _lockstep_step(self, u: np.ndarray) -> None:
        self.plant.step(self._apply_faults(self.plant.t, u), self.period_ns * 1e-9)
        self.k += 1
        lost = self.cfg.lost(self.plant.x)
        self._wait_since = time.monotonic()
        self._publish_sample(self.k * self.period_ns)
        if lost:
            self._finish("lost", f"vehicle lost at t={self.plant.t:.3f} s: {lost}", 0)

    # -- realtime ------------------------------------------------------------
    def _setup_realtime(self) -> None:
        self.sub_dt = 1.0 / self.timing.plant_rate_hz
        self.odom_every = max(1, int(round(self.timing.plant_rate_hz / self.timing.control_rate_hz)))
        self.u_last_wall = None
        self.command_state = "none"
        self.tick = 0
        self.latencies: list[float] = []
        self.stale_count = 0
        # The integration clock: a thread on absolute deadlines (heli_msgs_py.runtime.periodic_loop), not an
        # rclpy timer sharing the executor with the command subscription.
        self.loop = PeriodicLoop(self.sub_dt, self._realtime_tick, "plant-loop")
        self.tick_wall = self.loop.ticks   # its wake-up times, for the jitter statistics
        self.t0_wall = time.monotonic()
        self.sent_wall: dict[int, float] = {0: self.t0_wall}
        self._publish_sample(0)
        self.loop.start(self.t0_wall)
        wall_timer(self, 1.0, self._realtime_status)

    def _take_commands(self) -> None:
        """Realtime, loop thread: the commands received since the last tick, in arrival order."""
        while self._inbox:
            arrived, msg = self._inbox.popleft()
            got = self._decode_command(msg)
            if got is not None:
                self._on_command_realtime(*got, arrived)

    def _on_command_realtime(self, stamp_ns: int, u: np.ndarray, now: float) -> None:
        bad = self._command_guard.check(stamp_ns, self._newest_odom_ns)
        if bad:
            self.health.reject(topics.COMMAND, bad)
            return
        u = self._apply_faults(stamp_ns * 1e-9, u)
        sent = self.sent_wall.pop(stamp_ns, None)
        if sent is not None:
            self.latencies.append(now - sent)
        self.u = u
        self.u_last_wall = now
        if self.command_state != "fresh":
            self.get_logger().info("commands arriving: flying on them")
        self.command_state = "fresh"

    def _realtime_tick(self, now: float) -> bool:
        """One tick of the realtime loop (its thread); False ends the loop."""
        if self.finished:
            return False
        self._take_commands()
        age = math.inf if self.u_last_wall is None else now - self.u_last_wall
        u = self.u
        if age > self.timing.command_timeout_s:
            self.stale_count += 1   # ticks flown without a fresh command (held or trim)
            if self.command_state == "fresh":
                # Said even when a late tick goes straight past the hold into trim.
                self.get_logger().warn(f"command stale ({age * 1e3:.0f} ms old): holding the last command")
                self.command_state = "stale"
        if age > self.timing.fallback_after_s:
            u = np.zeros(4)
            if self.command_state != "trim":
                self.get_logger().warn("no command yet: holding trim (delta = 0)" if self.u_last_wall is None
                                       else f"no command for {age:.2f} s: holding trim (delta = 0)")
                self.command_state = "trim"
        # Simulated time follows the wall clock: do every substep that is due
        # (a late timer tick catches up, at most 50 substeps at once).
        due = min(int((now - self.t0_wall) / self.sub_dt), self.tick + 50)
        while self.tick < due:
            self.plant.step(u, self.sub_dt)
            self.tick += 1
            if self.tick % self.odom_every == 0:
                stamp = int(round(self.tick * self.sub_dt * 1e9))
                self.sent_wall[stamp] = time.monotonic()
                if len(self.sent_wall) > 1000:
                    self.sent_wall.pop(next(iter(self.sent_wall)))
                self._publish_sample(stamp)
        lost = self.cfg.lost(self.plant.x)
        if lost:
            self._finish("lost", f"vehicle lost at t={self.plant.t:.3f} s: {lost}", 0, **self._timing_stats())
        elif self.plant.t >= self.timing.duration_s - 1e-12:
            self._finish("done", f"completed {self.timing.duration_s:g} s in realtime", 0, **self._timing_stats())
        return not self.finished

    def _timing_stats(self) -> dict:
        from heli_msgs_py.runtime.jitter import latency_stats, period_stats
        return {"plant_loop": period_stats(self.tick_wall, self.sub_dt),
                "odometry_to_command_latency_s": latency_stats(self.latencies),
                "stale_ticks": self.stale_count, "command_state": self.command_state}

    def _realtime_status(self) -> None:
        loop = getattr(self, "loop", None)
        if loop is not None and loop.error is not None and not self.finished:
            self._finish("error", f"realtime loop failed: {loop.error!r}", 1)
        if not self.finished:
            self._status({"state": "running", "mode": "realtime", "t_s": self.plant.t,
                          "command_state": self.command_state, "stale_ticks": self.stale_count})
            self.health.set(command_state=self.command_state, stale_ticks=self.stale_count, t_s=self.plant.t)
            if self.command_state == "fresh":
                self.health.set_level(OK, "flying on fresh commands")
            else:
                self.health.set_level(WARN, f"command {self.command_state}")


    def destroy_node(self):
        loop = getattr(self, "loop", None)
        if loop is not None:
            loop.stop()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
