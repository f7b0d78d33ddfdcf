"""The fault catalogue: the faults of docs/faults.md's table, one run per fault.

Each entry of :data:`FAULTS` is a set of ``faults.*`` parameters (see
heli_sim/config/faults.yaml); the same dictionaries feed the fault-injection
tests of the node graph. ``python -m heli_control.tools.fault_study`` flies
each, DOBC against BSMC, prints the markdown table and writes one metrics.json
per run under ``--out``.
"""

from __future__ import annotations

from heli_control.sim.config import RunConfig
from heli_sim.physics.faults import FaultConfig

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


def fault_config(fault: str) -> FaultConfig:
    """The catalogue's ``fault`` over faults.yaml's defaults (``none``: no fault)."""
    params, _ = FAULTS[fault]
    return FaultConfig.from_parameters({f"faults.{k}": v for k, v in params.items()})


def config_for(fault: str, controller: str, **overrides) -> RunConfig:
    """The stack's run with the catalogue's ``fault``, flown by ``controller``."""
    return RunConfig.from_files(controller=controller, faults=fault_config(fault), **overrides)
