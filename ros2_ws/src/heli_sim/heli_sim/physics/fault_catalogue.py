"""The fault catalogue and the fault schedule's entries: named sets of ``faults.*`` parameters
and the windows of time they are on for.

Each entry of :data:`FAULTS` is a set of ``faults.*`` parameters (without the prefix; see
heli_sim/config/faults.yaml) and a line on what the stack does about it. A schedule
(``faults.schedule``, ``--fault NAME[@START[-END]]``) names catalogue entries, each with a
window of time: :func:`parse_schedule` reads it into :class:`FaultWindow` objects, which
heli_sim.physics.fault_schedule turns into the run's timeline. Nothing here imports ROS.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import re

#: name -> (faults.* overrides, what the stack does about it)
FAULTS: dict[str, tuple[dict, str]] = {
    "none": ({}, "-"),
    "odometry_noise": ({"odometry_noise_std": [0.02, 0.05, 0.005, 0.02]},
                       "published odometry noisy; truth on ground_truth/odometry; "
                       "metrics on the truth"),
    "odometry_bias": ({"odometry_bias": [0.1, -0.1, 0.05, 0.0, 0.0, 0.0,
                                         0.01, 0.01, 0.0, 0.0, 0.0, 0.0]},
                      "constant offset in the odometry; "
                      "the controller tracks the biased estimate"),
    "odometry_drop_20pct": ({"odometry_drop_rate": 0.2},
                            "a lost sample: consumers keep the last one delivered (counted)"),
    "odometry_delay_10ms": ({"odometry_delay_s": 0.01}, "odometry content 10 control periods old"),
    "command_drop_20pct": ({"command_drop_rate": 0.2},
                           "a lost command: the plant keeps the last one (counted)"),
    "command_delay_10ms": ({"command_delay_s": 0.01}, "the rotor gets u(t - 10 ms)"),
    "lateral_cyclic_stuck": ({"actuator_stuck_channel": "delta_lat", "actuator_stuck_at_s": 10.0},
                             "delta_lat frozen at its t = 10 s value"),
    "collective_saturated": ({"actuator_saturated_channel": "delta_col",
                              "actuator_saturation_rad": 0.06},
                             "delta_col limited to +-0.06 rad"),
    "servo_slow": ({"servo_time_constant_factor": 5.0},
                   "servo time constants x5 (servo model on; heli_sim/physics/servos.py)"),
    "servo_runaway": ({"servo_runaway_channel": "delta_lat"},
                      "delta_lat servo runs to its +travel at its rate limit"),
    "tail_rotor_loss": ({"tail_rotor_effectiveness": 0.0},
                        "the pedal has no effect on the rotor"),
    "gust_step": ({"gust_type": "step", "gust_start_s": 8.0, "gust_duration_s": 2.0,
                   "gust_amplitude_m_s2": [2.0, 2.0, 0.0]}, "2.8 m/s^2 horizontal step for 2 s"),
    "gust_1_cos": ({"gust_type": "one_minus_cos", "gust_start_s": 8.0, "gust_duration_s": 2.0,
                    "gust_amplitude_m_s2": [0.0, 3.0, 1.0]},
                   "1-cos gust, peak 3 m/s^2 east, 1 down"),
    "turbulence_dryden": ({"gust_type": "dryden", "gust_start_s": 0.0, "gust_duration_s": 1000.0,
                           "gust_amplitude_m_s2": [1.0, 1.0, 0.5]},
                          "Dryden-like, RMS [1 1 0.5] m/s^2, L/V = 10 s"),
    "mass_plus_20pct": ({"plant_mass_factor": 1.2, "plant_inertia_factor": 1.2},
                        "plant 20 % heavier (mass and inertia) than the controller's Table 1"),
}

_ENTRY = re.compile(r"^(?P<name>[A-Za-z0-9_]+)"
                    r"(?:@(?P<start>[0-9.eE+]+)(?:-(?P<end>[0-9.eE+]+))?)?$")


@dataclass(frozen=True)
class FaultWindow:
    """One catalogue fault on over [start_s, end_s) (``end_s`` inf: to the end of the run).

    A fault with an onset time of its own (a gust's start, a stuck actuator's time) acts from
    the window's start: ``NAME@START-END`` moves its onset to START and makes a gust last to
    END. Without ``@``, the window is the catalogue's own times: a gust's [start, start +
    duration), a stuck actuator's [stuck_at, inf), every other fault [0, inf).
    """

    name: str
    start_s: float
    end_s: float
    #: the faults.* parameters (without the prefix) the fault sets while on
    overrides: tuple[tuple[str, object], ...]

    @classmethod
    def parse(cls, text: str) -> "FaultWindow":
        """``NAME``, ``NAME@START`` or ``NAME@START-END`` (seconds); ValueError naming the
        problem otherwise."""
        m = _ENTRY.match(text.strip())
        if m is None:
            raise ValueError(f"'{text}' is not NAME[@START[-END]] (START, END in seconds)")
        name = m["name"]
        if name not in FAULTS or name == "none":
            raise ValueError(f"unknown fault '{name}' (choose from "
                             f"{', '.join(n for n in FAULTS if n != 'none')})")
        params = dict(FAULTS[name][0])
        try:
            start = float(m["start"]) if m["start"] is not None else None
            end = float(m["end"]) if m["end"] is not None else None
        except ValueError:
            raise ValueError(f"'{text}': START and END must be numbers of seconds") from None
        if start is not None and not (math.isfinite(start) and start >= 0.0):
            raise ValueError(f"'{text}': START must be a finite time >= 0 s")
        if end is not None and not (math.isfinite(end) and end > start):
            raise ValueError(f"'{text}': END must be a finite time after START")
        is_gust = params.get("gust_type", "none") != "none"
        if start is None:     # the catalogue's own times
            start = params.get("gust_start_s", params.get("actuator_stuck_at_s", 0.0))
            end = start + params["gust_duration_s"] if is_gust else math.inf
        else:
            if is_gust:
                params["gust_start_s"] = start
                if end is not None:
                    params["gust_duration_s"] = end - start
                end = start + params["gust_duration_s"]
            if "actuator_stuck_at_s" in params:
                params["actuator_stuck_at_s"] = start
            end = math.inf if end is None else end
        return cls(name, float(start), float(end),
                   tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in params.items()))

    def spec(self) -> str:
        """The window as ``NAME@START[-END]``, which :meth:`parse` reads back to it."""
        end = "" if math.isinf(self.end_s) else f"-{self.end_s:g}"
        return f"{self.name}@{self.start_s:g}{end}"


def split_entries(text: str) -> list[str]:
    """The entries of a schedule, separated by commas or whitespace."""
    return [e for e in re.split(r"[,\s]+", text.strip()) if e]


def parse_schedule(text: str) -> tuple[FaultWindow, ...]:
    """The windows of a schedule: entries ``NAME[@START[-END]]`` separated by commas or
    whitespace ("" is none)."""
    return tuple(FaultWindow.parse(e) for e in split_entries(text))
