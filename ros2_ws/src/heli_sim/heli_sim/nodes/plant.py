"""``ros2 run heli_sim plant``: integrates the helicopter, owns simulated time, publishes odometry.

Parameter ``timing.mode`` picks how simulated time advances: ``lockstep``
(:mod:`heli_sim.nodes.lockstep_stepper`, one control period per command, deterministic) or
``realtime`` (:mod:`heli_sim.nodes.realtime_stepper`, on the wall clock).
"""

from __future__ import annotations

from dataclasses import replace
import json
import time

from geometry_msgs.msg import AccelStamped
from nav_msgs.msg import Odometry
import rclpy
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from heli_msgs_py.params.param_file import ParameterError
from heli_msgs_py.params.timing import TimingConfig
from heli_msgs_py.runtime import exit_status
from heli_msgs_py.runtime.health import ERROR, NodeHealth
from heli_msgs_py.runtime.node_params import (
    current_values,
    declare_parameters,
    install_validator,
)
from heli_msgs_py.runtime.node_runtime import run_node, wall_timer
from heli_msgs_py.runtime.vehicle_frames import vehicle_frames
from heli_msgs_py.wire import codecs, topics
from heli_sim.nodes.command_path import CommandPath
from heli_sim.nodes.fault_switch import FaultSwitch
from heli_sim.nodes.lockstep_stepper import LockstepStepper
from heli_sim.nodes.plant_params import FRAME_PREFIX, PARAMETERS
from heli_sim.nodes.realtime_stepper import RealtimeStepper
from heli_sim.nodes.sensor_publishing import SensorPublishing
from heli_sim.nodes.start_gate import StartGate
from heli_sim.physics.fault_schedule import initial_faults, measurement_faulted
from heli_sim.physics.faults import FaultInjector
from heli_sim.physics.plant_config import PlantConfig
from heli_sim.physics.servos import ServoModel

try:   # built into the venv by scripts/build_tf2_msgs.sh (not on PyPI); without it, no /tf
    from tf2_msgs.msg import TFMessage
except ImportError:
    TFMessage = None


def _plant_parameters(params: dict) -> dict:
    return {k: v for k, v in params.items()
            if not k.startswith("timing.") and k != FRAME_PREFIX.name}


def _disturbance_of(cfg: PlantConfig) -> tuple:
    return cfg.disturbance_enabled, cfg.seed, cfg.uncertainty_scale, cfg.wind_scale


class PlantNode(Node):
    """Subscribes command/actuators (sensor_msgs/JointState) and, with ``timing.wait_for_monitor``,
    monitor/status and run/progress; publishes per sample odometry (nav_msgs/Odometry) and its
    odom → base_link transform on /tf (tf2_msgs/TFMessage, frames under ``frame_prefix``),
    ground_truth/odometry (with measurement faults), disturbance/true (geometry_msgs/AccelStamped),
    servo/positions (sensor_msgs/JointState, with servo dynamics on), the enabled sensors
    (imu/data, gnss/fix, gnss/velocity, barometer/pressure, magnetometer)
    and /clock (while someone listens), and plant/status (std_msgs/String, JSON: waiting, running,
    then the end and its reason).

    It waits for its odometry subscribers (and the run monitor, if asked) before t = 0, since
    discovery takes milliseconds to seconds, then hands the run to its stepper.
    """

    def __init__(self):
        super().__init__("plant")
        self._names = declare_parameters(self, PARAMETERS)
        params = current_values(self, self._names)
        self.cfg = PlantConfig.from_parameters(_plant_parameters(params))
        self.timing = TimingConfig.from_parameters(params)
        install_validator(self, self._names, self._validate, self._apply)
        self.plant = self.cfg.build()
        self.period_ns = self.timing.control_period_ns
        # Every stream drawn at every sample: the faults may change at any sample (a command),
        # and the draws of sample k are then those of an offline run with the same timeline.
        self.faults = FaultInjector(initial_faults(self.cfg.faults), self.period_ns * 1e-9,
                                    draws=(True, True, True))
        limits = self.cfg.actuator_limits
        self.health = NodeHealth(self)
        self.health.set(faults=json.dumps(self.cfg.faults.active()),
                        actuator_limits=str(list(limits)) if limits is not None else "off")
        self.servos = ServoModel.of(self.cfg, self.period_ns * 1e-9)
        #: The schedule's and the commanded fault changes, applied sample by sample.
        self.switch = FaultSwitch(self, self.cfg.faults, self.period_ns)
        #: True when the truth is published: a measurement fault may then be commanded.
        self.truth_published = measurement_faulted(self.cfg.faults)
        self.health.set(fault_events=0, faults_active=json.dumps(self.switch.active.active()))
        self.commands = CommandPath(self.faults, limits, self.health, self.get_logger(),
                                    self.servos)
        self.newest_odom_ns = 0
        self.world_frame, self.body_frame = vehicle_frames(self)
        mode = self.timing.mode
        qos = topics.data_qos(mode)
        self.pub_odom = self.create_publisher(Odometry, topics.ODOMETRY, qos)
        self.pub_truth = (self.create_publisher(Odometry, topics.ODOMETRY_TRUE, qos)
                          if self.truth_published else None)
        self.pub_tf = (self.create_publisher(TFMessage, topics.TF, topics.TF_QOS)
                       if TFMessage is not None else None)
        self.pub_dist = self.create_publisher(AccelStamped, topics.DISTURBANCE_TRUE, qos)
        self.pub_servo = (self.create_publisher(JointState, topics.SERVO_POSITIONS, qos)
                          if self.servos.dynamic else None)
        self.pub_clock = self.create_publisher(Clock, topics.CLOCK, topics.CLOCK_QOS)
        #: sensors.* (read-only): the suite and its publishers, sampled in publish_sample.
        self.sensors = SensorPublishing(self, self.cfg.sensors, self.timing.control_rate_hz,
                                        self.cfg.params.gravity_m_s2, self.period_ns, qos)
        self.pub_status = self.create_publisher(String, topics.PLANT_STATUS, topics.STATUS_QOS)
        self.sub_command = self.create_subscription(JointState, topics.COMMAND, self._on_command,
                                                    qos, raw=True)
        #: A subscription the executor does not serve (the realtime loop takes it itself).
        self.loop_subscription = None
        self.finished = False
        self.finished_at: float | None = None
        self.exit_code = 0
        self.stepper = LockstepStepper(self) if mode == "lockstep" else RealtimeStepper(self)
        self.gate = StartGate(self)
        if self.timing.wait_for_monitor:
            self.create_subscription(String, topics.MONITOR_STATUS, self.gate.on_monitor,
                                     topics.STATUS_QOS)
            self.create_subscription(String, topics.RUN_PROGRESS, self.stepper.on_progress,
                                     topics.LOCKSTEP_QOS)
        self.started = False
        self._start_timer = wall_timer(self, 0.01, self._try_start)
        self.status({"state": "waiting", "mode": mode})
        self.get_logger().info(
            f"plant up: mode {mode}, {self.timing.control_rate_hz:g} Hz, "
            f"{self.timing.duration_s:g} s, seed {self.cfg.seed}, "
            f"disturbance {'on' if self.cfg.disturbance_enabled else 'off'}")
        if self.pub_tf is None:
            self.get_logger().warn("tf2_msgs is not installed (scripts/build_tf2_msgs.sh): "
                                   "no /tf")
        for name, what in self.cfg.faults.active().items():
            self.get_logger().warn(f"fault injected: {name}: {what}")

    @property
    def subscriptions(self):
        """The subscriptions an executor serves (it reads this property): all but
        ``loop_subscription``, whose messages the realtime integration loop takes itself."""
        skip = getattr(self, "loop_subscription", None)
        return (s for s in super().subscriptions if s is not skip)

    # -- parameters ----------------------------------------------------------
    def _validate(self, merged):
        cfg = PlantConfig.from_parameters(_plant_parameters(merged))
        TimingConfig.from_parameters(merged)
        # without the truth published, no window of the schedule faults the measurement: the
        # commanded faults.* alone may
        if (not self.truth_published and cfg.faults != self.cfg.faults
                and cfg.faults.affects_measurement):
            raise ParameterError(
                "a measurement fault (odometry noise, bias, drop, delay) needs the truth for "
                "the metrics, which this run does not publish: launch it with "
                "faults.publish_truth true to command one while flying")

    def _apply(self, merged):
        # disturbance.* rebuilds d(t, x) in place (with the faults in effect now); faults.* are
        # queued for the next sample (FaultSwitch).
        cfg = PlantConfig.from_parameters(_plant_parameters(merged))
        old, self.cfg = self.cfg, cfg
        if cfg.faults != old.faults:
            k = self.switch.command(cfg.faults)
            changed = [f"faults.{n}" for n in cfg.faults.__dataclass_fields__
                       if getattr(cfg.faults, n) != getattr(old.faults, n)]
            self.health.set(fault_command_accepted_at_k=k)
            self.get_logger().info(f"faults commanded at sample {k}: {', '.join(changed)}; "
                                   f"applied from sample {k + 1}")
        if _disturbance_of(cfg) != _disturbance_of(old):
            self.plant.disturbance = replace(cfg, faults=self.switch.active).disturbance()

    # -- for the steppers and the start gate ------------------------------------
    def status(self, info: dict) -> None:
        """Publish ``info`` on plant/status."""
        if rclpy.ok():
            self.pub_status.publish(String(data=json.dumps(info)))

    def publish_sample(self, stamp_ns: int, k: int) -> None:
        """Odometry (as measured) and its /tf, the truth, the true disturbance, the sensors due
        and /clock at sample ``k``, stamped ``stamp_ns``."""
        x = self.plant.x
        # Sensor and odometry-link faults act on what is published, not on the truth: the
        # transform is the published odometry's pose, encoded with it. /tf is volatile, as
        # /clock below: it is encoded and sent only while a subscriber is matched.
        with_tf = self.pub_tf is not None and self.pub_tf.get_subscription_count() > 0
        odom, tf = codecs.encode_odometry_tf_cdr(self.faults.measure(x), stamp_ns,
                                                 self.world_frame, self.body_frame,
                                                 with_tf=with_tf)
        self.pub_odom.publish(odom)
        if tf is not None:
            self.pub_tf.publish(tf)
        if self.pub_truth is not None:
            self.pub_truth.publish(codecs.encode_odometry_cdr(x, stamp_ns, self.world_frame,
                                                              self.body_frame))
        self.newest_odom_ns = stamp_ns
        d = self.plant.disturbance(stamp_ns * 1e-9, x)
        self.pub_dist.publish(codecs.encode_disturbance_cdr(d, stamp_ns, self.world_frame))
        self.sensors.publish(k, self.plant, x, d)
        if self.pub_servo is not None:    # the positions reached at this sample
            self.pub_servo.publish(codecs.encode_servo_positions_cdr(
                self.servos.positions, stamp_ns, self.body_frame))
        # /clock is volatile: a subscriber matched later never gets earlier samples, so skipping
        # them while nobody listens changes nothing for anyone and saves an encoding and a send
        # per sample (docs/performance.md, "The measurements behind the code").
        if self.pub_clock.get_subscription_count():
            self.pub_clock.publish(codecs.encode_clock_cdr(stamp_ns))

    def _fault_report(self) -> dict:
        c = self.faults.counters
        faults = self.cfg.faults.active()    # as the offline loop's fault_counts
        if self.cfg.faults.schedule:
            faults["schedule"] = self.cfg.faults.schedule
        return {"faults": faults, "odometry_dropped": c.odometry_dropped,
                "commands_dropped": c.commands_dropped,
                "commands_clamped": dict(self.commands.clamped)}

    def finish(self, state: str, reason: str, code: int = 0, **extra) -> None:
        """End the run: the final status and health, logged; ``code`` is the exit code."""
        report = self._fault_report()
        self.status({"state": state, "reason": reason, "t_s": self.plant.t, "k": self.stepper.k,
                     "rejected_commands": self.health.total_rejected, **report,
                     "fault_events": self.switch.event_dicts(), **extra})
        self.health.set(state=state, end_reason=reason,
                        **{k: json.dumps(v) if isinstance(v, dict) else v
                           for k, v in report.items()})
        if state == "lost" or code:
            self.health.set_level(ERROR, reason)
        self.health.publish()
        (self.get_logger().error if code else self.get_logger().info)(reason)
        self.exit_code = code
        self.finished = True
        self.finished_at = time.monotonic()

    # -- start and end -------------------------------------------------------
    def _on_command(self, msg) -> None:
        """Lockstep (in realtime the loop takes the commands: ``loop_subscription``)."""
        if self.started and not self.finished:
            self.stepper.on_command(msg)
        else:
            self.commands.decode(msg)   # counted if refused, else the last valid command

    def _try_start(self) -> None:
        if self.finished:
            self._start_timer.cancel()
            return
        if self.started:
            return
        missing = self.gate.missing()
        if missing is None:
            self.started = True
            self._start_timer.cancel()
            self.status({"state": "running", "mode": self.timing.mode})
            self.stepper.start()
        elif self.gate.waited_s() > self.timing.lockstep_timeout_s:
            self.finish("timeout", f"waited {self.timing.lockstep_timeout_s:g} s at start "
                                   f"for {missing}", exit_status.LOCKSTEP_TIMEOUT)

    def ready_to_exit(self) -> bool:
        """After the end, stay until the monitor has the final status, so it is delivered."""
        return self.finished and self.gate.may_exit(self.finished_at)

    def destroy_node(self):
        self.stepper.stop()
        return super().destroy_node()


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
