"""Timing of a run, shared by every node and the offline simulator: ``timing.*`` parameters.

The defaults are heli_msgs_py/config/timing.yaml's (the file every node declares).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Mapping

from heli_msgs_py.params.param_file import (
    ParameterError,
    as_bool,
    as_choice,
    check_unknown,
)
from heli_msgs_py.params.ranges import NON_NEGATIVE_INT, POSITIVE, Range
from heli_msgs_py.params.stack_files import yaml_defaults

MODES = ("lockstep", "realtime")

_YAML = yaml_defaults("heli_msgs_py", "timing.yaml", "timing.")


@dataclass(frozen=True)
class TimingConfig:
    """The ``timing.*`` parameters of a run (heli_msgs_py/config/timing.yaml): mode, rates and
    timeouts."""

    mode: str = _YAML["mode"]
    duration_s: float = _YAML["duration_s"]
    control_rate_hz: float = _YAML["control_rate_hz"]        # lockstep step; realtime control rate
    reference_rate_hz: float = _YAML["reference_rate_hz"]    # realtime trajectory publishing rate
    plant_rate_hz: float = _YAML["plant_rate_hz"]            # realtime integration timer
    command_timeout_s: float = _YAML["command_timeout_s"]    # realtime: older commands are stale
    fallback_after_s: float = _YAML["fallback_after_s"]      # realtime: then hold trim
    lockstep_timeout_s: float = _YAML["lockstep_timeout_s"]  # lockstep: wall time to wait
    expected_subscribers: int = _YAML["expected_subscribers"]  # lockstep: before t = 0
    wait_for_monitor: bool = _YAML["wait_for_monitor"]       # lockstep: monitor's ready signal

    NAMES: ClassVar[tuple[str, ...]] = (
        "mode", "duration_s", "control_rate_hz", "reference_rate_hz", "plant_rate_hz",
        "command_timeout_s", "fallback_after_s", "lockstep_timeout_s", "expected_subscribers",
        "wait_for_monitor")

    #: Allowed values of the numeric parameters (the command line checks the same).
    RANGES: ClassVar[dict[str, Range]] = {
        "duration_s": POSITIVE, "control_rate_hz": POSITIVE, "reference_rate_hz": POSITIVE,
        "plant_rate_hz": POSITIVE, "command_timeout_s": POSITIVE, "fallback_after_s": POSITIVE,
        "lockstep_timeout_s": POSITIVE, "expected_subscribers": NON_NEGATIVE_INT}

    @property
    def control_period_ns(self) -> int:
        return int(round(1e9 / self.control_rate_hz))

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any],
                        prefix: str = "timing.") -> "TimingConfig":
        sec = {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix)}
        check_unknown(sec, cls.NAMES, where=f"'{prefix}*': ")
        kw: dict[str, Any] = {}
        if "mode" in sec:
            kw["mode"] = as_choice(prefix + "mode", sec["mode"], MODES)
        for k, allowed in cls.RANGES.items():
            if k in sec:
                kw[k] = allowed.check(prefix + k, sec[k])
        if "wait_for_monitor" in sec:
            kw["wait_for_monitor"] = as_bool(prefix + "wait_for_monitor", sec["wait_for_monitor"])
        t = cls(**kw)
        if t.plant_rate_hz < t.control_rate_hz:
            raise ParameterError(f"parameter '{prefix}plant_rate_hz': must be >= control_rate_hz "
                                 f"({t.plant_rate_hz} < {t.control_rate_hz})")
        return t
