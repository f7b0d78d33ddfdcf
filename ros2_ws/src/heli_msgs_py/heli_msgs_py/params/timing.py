"""Timing of a run, shared by every node and the offline simulator: ``timing.*`` parameters."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from heli_msgs_py.params.param_file import (
    ParameterError,
    as_bool,
    as_choice,
    as_float,
    as_int,
    check_unknown,
)

MODES = ("lockstep", "realtime")


@dataclass(frozen=True)
class TimingConfig:
    """The ``timing.*`` parameters of a run (heli_msgs_py/config/timing.yaml): mode, rates, timeouts."""

    mode: str = "lockstep"
    duration_s: float = 25.0
    control_rate_hz: float = 1000.0      # lockstep step; realtime odometry, observer and controller rate
    reference_rate_hz: float = 100.0     # realtime trajectory publishing rate
    plant_rate_hz: float = 1000.0        # realtime integration timer
    command_timeout_s: float = 0.05      # realtime: a command older than this is stale
    fallback_after_s: float = 1.0        # realtime: after this long without commands, hold trim
    lockstep_timeout_s: float = 10.0     # lockstep: give up waiting for a command after this (wall) time
    expected_subscribers: int = 3        # lockstep: odometry subscribers the plant waits for
    wait_for_monitor: bool = False       # lockstep: also wait for the run monitor's ready signal

    NAMES = ("mode", "duration_s", "control_rate_hz", "reference_rate_hz", "plant_rate_hz", "command_timeout_s",
             "fallback_after_s", "lockstep_timeout_s", "expected_subscribers", "wait_for_monitor")

    @property
    def control_period_ns(self) -> int:
        return int(round(1e9 / self.control_rate_hz))

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any], prefix: str = "timing.") -> "TimingConfig":
        sec = {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix)}
        check_unknown(sec, cls.NAMES, where=f"'{prefix}*': ")
        kw: dict[str, Any] = {}
        if "mode" in sec:
            kw["mode"] = as_choice(prefix + "mode", sec["mode"], MODES)
        for k in ("duration_s", "control_rate_hz", "reference_rate_hz", "plant_rate_hz", "command_timeout_s",
                  "fallback_after_s", "lockstep_timeout_s"):
            if k in sec:
                kw[k] = as_float(prefix + k, sec[k], positive=True)
        if "expected_subscribers" in sec:
            kw["expected_subscribers"] = as_int(prefix + "expected_subscribers", sec["expected_subscribers"], minimum=0)
        if "wait_for_monitor" in sec:
            kw["wait_for_monitor"] = as_bool(prefix + "wait_for_monitor", sec["wait_for_monitor"])
        t = cls(**kw)
        if t.plant_rate_hz < t.control_rate_hz:
            raise ParameterError(f"parameter '{prefix}plant_rate_hz': must be >= control_rate_hz "
                                 f"({t.plant_rate_hz} < {t.control_rate_hz})")
        return t
