"""Timing of a run, shared by every node and the offline simulator: ``timing.*`` parameters.

:data:`TIMING` declares them (heli_msgs_py/config/timing.yaml is generated from it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from heli_msgs_py.params.param_file import ParameterError
from heli_msgs_py.params.ranges import Range
from heli_msgs_py.params.schema import Parameter, Schema

MODES = ("lockstep", "realtime")

#: heli_msgs_py/config/timing.yaml: the timing of a run, declared by every node.
TIMING = Schema(
    "Timing of a run, read by every node (and by the offline simulator for the control rate and\n"
    "duration). ROS 2 parameter file: pass with  --ros-args --params-file timing.yaml",
    [Parameter("timing.mode", "lockstep", "how the nodes step", choices=MODES),
     Parameter("timing.duration_s", 25.0, "simulated duration", "s", Range(0.001, 1e6)),
     Parameter("timing.control_rate_hz", 1000.0, "lockstep step rate; realtime odometry, "
               "observer and controller rate", "Hz", Range(1.0, 10000.0)),
     Parameter("timing.reference_rate_hz", 100.0, "realtime trajectory rate", "Hz",
               Range(1.0, 10000.0)),
     Parameter("timing.plant_rate_hz", 1000.0, "realtime plant integration rate, >= the control "
               "rate", "Hz", Range(1.0, 100000.0)),
     Parameter("timing.command_timeout_s", 0.05, "realtime: a command older than this is stale "
               "(the plant holds the last one)", "s", Range(1e-4, 100.0)),
     Parameter("timing.fallback_after_s", 0.1, "realtime: after this long without a command, "
               "hold trim (a held cyclic command spins the rotor disc: B/A of Table 1)", "s",
               Range(1e-3, 1000.0)),
     Parameter("timing.lockstep_timeout_s", 10.0, "lockstep: wall time to wait for a command "
               "before giving up", "s", Range(0.01, 3600.0)),
     Parameter("timing.expected_subscribers", 3, "lockstep: odometry subscribers to wait for "
               "before t = 0 (observer, trajectory, controller)", "",
               Range(0, 100, integer=True)),
     Parameter("timing.wait_for_monitor", False, "lockstep: wait for the run monitor's ready "
               "signal too")])

#: heli_msgs_py/config/realtime.yaml: the overrides of timing.yaml for realtime runs (200 Hz
#: control holds every flyable seed of 0-9: README, "control rate").
REALTIME = {"timing.mode": "realtime", "timing.control_rate_hz": 200.0,
            "timing.reference_rate_hz": 100.0, "timing.plant_rate_hz": 1000.0}
REALTIME_TITLE = ("Realtime overrides of timing.yaml: pass after it, e.g.\n"
                  "  ros2 run heli_sim plant --ros-args --params-file realtime.yaml")

_DEFAULTS = TIMING.defaults("timing.")


@dataclass(frozen=True)
class TimingConfig:
    """The ``timing.*`` parameters of a run (:data:`TIMING`): mode, rates and timeouts."""

    mode: str = _DEFAULTS["mode"]
    duration_s: float = _DEFAULTS["duration_s"]
    control_rate_hz: float = _DEFAULTS["control_rate_hz"]
    reference_rate_hz: float = _DEFAULTS["reference_rate_hz"]
    plant_rate_hz: float = _DEFAULTS["plant_rate_hz"]
    command_timeout_s: float = _DEFAULTS["command_timeout_s"]
    fallback_after_s: float = _DEFAULTS["fallback_after_s"]
    lockstep_timeout_s: float = _DEFAULTS["lockstep_timeout_s"]
    expected_subscribers: int = _DEFAULTS["expected_subscribers"]
    wait_for_monitor: bool = _DEFAULTS["wait_for_monitor"]

    NAMES: ClassVar[tuple[str, ...]] = tuple(_DEFAULTS)

    @property
    def control_period_ns(self) -> int:
        return int(round(1e9 / self.control_rate_hz))

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> "TimingConfig":
        """From flattened parameters (``timing.*``; other names are ignored), each checked."""
        t = cls(**TIMING.checked(params, "timing."))
        if t.plant_rate_hz < t.control_rate_hz:
            raise ParameterError(f"parameter 'timing.plant_rate_hz': must be >= control_rate_hz "
                                 f"({t.plant_rate_hz} < {t.control_rate_hz})")
        return t
