"""Parameters shared by the observer, trajectory, controller and monitor nodes.

They declare every parameter of timing.yaml, helicopter.yaml (the controller's
model, Table 1) and controller.yaml (Table 2, BSMC, corrections, reference,
safety), and build the same :class:`RunConfig` as the offline simulator.
"""

from __future__ import annotations

from heli_control.sim.config import RunConfig
from heli_msgs_py.params.stack_files import STACK_FILES
from heli_msgs_py.params.timing import TimingConfig
from heli_msgs_py.runtime.node_params import (
    current_values,
    declare_from_defaults,
    install_validator,
)
from heli_msgs_py.runtime.node_runtime import defaults_from
from heli_sim.nodes.plant_params import DOCS as PLANT_DOCS

PARAMETER_FILES = STACK_FILES

_GAIN = (1e-9, 1e6)
DOCS = {
    **PLANT_DOCS,
    "controller_type": ("dobc | bsmc", None),
    "controller.variant": ("paper (equations as written) | corrected (see README)", None),
    "actuator_limit_rad": ("|delta| limit on every input (rad); 0 = none, as in the paper",
                           (0.0, 10.0)),
    "k_z": ("k_z of (44) (1/s)", _GAIN), "k_psi": ("k_psi of (52) (1/s)", _GAIN),
    "k_p1": ("k_P1 of (63), 2 values (1/s)", None), "k_v1": ("k_V1 of (68), 2 values (1/s)", None),
    "k_r1": ("k_R1 of (73), 2 values (1/s)", None),
    "lam_w": ("lambda_w, super-twisting (85) for (80)", _GAIN),
    "alpha_w": ("alpha_w for (80)", _GAIN),
    "lam_r": ("lambda_r for (81)", _GAIN), "alpha_r": ("alpha_r for (81)", _GAIN),
    "lam_omega1": ("lambda_Omega1 for (82)", _GAIN),
    "alpha_omega1": ("alpha_Omega1 for (82)", _GAIN),
    "lam_v": ("lambda_V of observer (31)", _GAIN), "alpha_v": ("alpha_V of observer (31)", _GAIN),
    "lam_omega": ("lambda_Omega of observer (32)", _GAIN),
    "alpha_omega": ("alpha_Omega of observer (32)", _GAIN),
    "k1_68": ("k1 of differentiator (89) on R_1d (68)", _GAIN), "k2_68": ("k2 on (68)", _GAIN),
    "k1_73": ("k1 of differentiator (89) on Omega_1d (73)", _GAIN), "k2_73": ("k2 on (73)", _GAIN),
    "k_sw_w": ("BSMC switching gain, altitude (m/s^2)", _GAIN),
    "k_sw_r": ("BSMC switching gain, yaw", _GAIN),
    "k_sw_omega1": ("BSMC switching gain, p and q", _GAIN),
    "smooth_reference": ("corrected: C4 reference from the vehicle's initial state", None),
    "omega1_linear_gain": ("corrected: linear term of ref. [23] in the Omega1 law (1/s); 0 = off",
                           (0.0, 1e6)),
    "tilt_limit_rad": ("corrected: |R_1d| <= sin(limit); 0 = off", (0.0, 1.57)),
    "cross_term_scale": ("corrected: scale c of the e_V1*T term of (73); 1 = paper", (0.0, 10.0)),
    "scenario": ("slalom | hover | step | circle | figure8 | waypoints | external "
                 "(hold until a setpoint)", None),
    "max_speed_m_s": ("external setpoints: speed limit of the planned reference (m/s)",
                      (1e-3, 100.0)),
    "max_vertical_speed_m_s": ("external setpoints: vertical speed limit (m/s)", (1e-3, 100.0)),
    "max_acceleration_m_s2": ("external setpoints: acceleration limit (m/s^2)", (1e-3, 100.0)),
    "max_tilt_rad": ("external setpoints: thrust tilt limit atan2(|a_xy|, g - a_z) (rad)",
                     (1e-3, 1.57)),
    "max_yaw_rate_rad_s": ("external setpoints: yaw rate limit (rad/s)", (1e-3, 100.0)),
    "min_segment_s": ("external setpoints: shortest segment duration (s)", (1e-3, 1e4)),
    "size_m": ("circle radius, figure-eight half-width, step length (m)", (1e-3, 1e4)),
    "period_s": ("circle/figure-eight period; step at period/4 lasting period/4 (s)", (1e-2, 1e5)),
    "waypoints_file": ("scenario waypoints: YAML 'waypoints: [[t, east, north, up, yaw], ...]' "
                       "(ENU)", None),
    "blend_width_s": ("C4 blend width at each breakpoint of (95) (s)", (1e-3, 100.0)),
    "start_blend_s": ("blend from the initial state into the scenario (s)", (1e-3, 100.0)),
    "hover_point_m": ("hover point NED (m)", None),
    "divergence_tilt_rad": ("roll/pitch beyond which the vehicle is lost (rad)", (0.01, 1.5707)),
    "divergence_position_m": ("position error beyond which the run has diverged (m)", (0.01, 1e6)),
    "feasibility_check": ("end runs whose path needs a thrust tilt beyond the limit", None),
    "feasibility_max_tilt_rad": ("required thrust tilt limit (rad)", (0.01, 3.1416)),
}


def validate(merged: dict) -> RunConfig:
    """The run configuration of a full parameter set (ParameterError if one is bad)."""
    return RunConfig.from_parameters(merged)


def declare_run_parameters(node, on_accept=None) -> tuple[RunConfig, TimingConfig, list[str]]:
    """Declare, read and validate; returns (run config, timing, parameter names)."""
    defaults = defaults_from(PARAMETER_FILES)
    names = list(defaults)
    # Structure (mode, rates, model) is fixed for a run; gains and corrections may change.
    writable = ("dobc.", "bsmc.", "corrections.")
    declare_from_defaults(node, defaults, DOCS, read_only=lambda n: not n.startswith(writable))
    params = current_values(node, names)
    cfg = validate(params)
    timing = TimingConfig.from_parameters(params)
    install_validator(node, names, validate, on_accept)
    return cfg, timing, names
