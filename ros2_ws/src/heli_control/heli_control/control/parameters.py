"""The controller's parameter schema: Table 2, the BSMC baseline, the corrections, the reference,
safety and external setpoints.

Each parameter is declared here once (type, default, unit, range, meaning, equation);
heli_control/config/controller.yaml is generated from :data:`CONTROLLER`, and DobcGains,
BsmcGains, SetpointLimits and RunConfig take their defaults and checks from it. Gains, BSMC
switching gains and corrections may change while the nodes run; the rest is fixed for a run.
"""

from __future__ import annotations

import math

from heli_msgs_py.params.ranges import Range
from heli_msgs_py.params.schema import Parameter, Schema
from heli_sim.physics.safety import MAX_TILT_RAD

CONTROLLERS = ("dobc", "bsmc")
VARIANTS = ("paper", "corrected")
DISCRETIZATIONS = ("explicit", "implicit")
STATE_SOURCES = ("truth", "estimate")
SCENARIOS = ("slalom", "hover", "step", "circle", "figure8", "waypoints", "external")

#: A gain of Table 2 or of the baseline.
GAIN = Range(0.0, 1e6, exclusive_minimum=True)
#: A limit of the external setpoints' planner.
LIMIT = Range(1e-3, 100.0)
#: Below π/2: a tilt the thrust can have.
TILT = Range(1e-3, 1.57)


def _gain(name: str, default, description: str, equation: str = "", unit: str = "") -> Parameter:
    """A writable gain (``ros2 param set`` while flying)."""
    return Parameter(name, default, description, unit, GAIN, equation=equation, read_only=False)


def _table2() -> list[Parameter]:
    """``dobc.*``: Table 2 (the backstepping gains also serve the BSMC)."""
    return [
        _gain("dobc.k_z", 1.0, "k_z", "(44)", "1/s"),
        _gain("dobc.k_psi", 5.0, "k_psi", "(52)", "1/s"),
        _gain("dobc.k_p1", (1.0, 1.0), "k_P1", "(63)", "1/s"),
        _gain("dobc.k_v1", (3.0, 3.0), "k_V1", "(68)", "1/s"),
        _gain("dobc.k_r1", (5.0, 5.0), "k_R1", "(73)", "1/s"),
        _gain("dobc.lam_w", 0.15, "lambda_w of the super-twisting law in (80)", "(85)"),
        _gain("dobc.alpha_w", 0.05, "alpha_w of (80)", "(85)"),
        _gain("dobc.lam_r", 0.5, "lambda_r of (81)", "(85)"),
        _gain("dobc.alpha_r", 1.5, "alpha_r of (81)", "(85)"),
        _gain("dobc.lam_omega1", 0.5, "lambda_Omega1 of (82)", "(85)"),
        _gain("dobc.alpha_omega1", 1.5, "alpha_Omega1 of (82)", "(85)"),
        _gain("dobc.lam_v", 1.0, "lambda_V of the observer", "(31)"),
        _gain("dobc.alpha_v", 3.0, "alpha_V of the observer", "(31)"),
        _gain("dobc.lam_omega", 2.0, "lambda_Omega of the observer", "(32)"),
        _gain("dobc.alpha_omega", 10.0, "alpha_Omega of the observer", "(32)"),
        _gain("dobc.k1_68", 20.0, "k1 of the differentiator on R_1d (68)", "(89)"),
        _gain("dobc.k2_68", 30.0, "k2 of the differentiator on R_1d (68)", "(89)"),
        _gain("dobc.k1_73", 20.0, "k1 of the differentiator on Omega_1d (73)", "(89)"),
        _gain("dobc.k2_73", 30.0, "k2 of the differentiator on Omega_1d (73)", "(89)"),
    ]


def _baseline_and_corrections() -> list[Parameter]:
    """``bsmc.*`` (v = -k sign(s)) and ``corrections.*`` (used with variant corrected only)."""
    return [
        _gain("bsmc.k_sw_w", 15.0, "switching gain, altitude channel (above |d_w| <= 13 m/s^2 "
              "of seeds 0-9)", "(80)", "m/s^2"),
        _gain("bsmc.k_sw_r", 5.0, "switching gain, yaw channel", "(81)", "rad/s^2"),
        _gain("bsmc.k_sw_omega1", 20.0, "switching gain, p and q channel", "(82)", "rad/s^2"),
        Parameter("corrections.smooth_reference", True, "C4 reference that starts at the "
                  "vehicle's initial state", read_only=False),
        Parameter("corrections.omega1_linear_gain", 100.0, "linear term of ref. [23] in the "
                  "Omega1 law (0 = off)", "1/s", Range(0.0, 1e6), "(82)", read_only=False),
        Parameter("corrections.tilt_limit_rad", 0.0, "saturate |R_1d| <= sin(limit) (0 = off)",
                  "rad", Range(0.0, 1.57), "(68)", read_only=False),
        Parameter("corrections.cross_term_scale", 0.2, "scale c of the e_V1*T term (1 = paper): "
                  "weight 1/c on e_R1 in V3", "", Range(0.0, 10.0), "(73)", read_only=False),
    ]


def _reference_safety_setpoints() -> list[Parameter]:
    """``reference.*``, ``safety.*``, ``setpoints.*`` (the external setpoints' planner) and
    ``metrics.*`` (what the metrics call chattering)."""
    return [
        Parameter("reference.scenario", "slalom", "the reference flown; external: hold the "
                  "start until a setpoint arrives", choices=SCENARIOS, equation="slalom: (95)"),
        Parameter("reference.blend_width_s", 2.0, "C4 blend around each breakpoint of (95)",
                  "s", Range(1e-3, 100.0)),
        Parameter("reference.start_blend_s", 4.0, "blend from the initial state into the "
                  "scenario", "s", Range(1e-3, 100.0)),
        Parameter("reference.hover_point_m", (0.0, 0.0, 0.0), "hover point NED; also the "
                  "centre of circle and figure8 and the origin of step", "m"),
        Parameter("reference.size_m", 5.0, "circle radius, figure-eight half-width, step "
                  "length (north)", "m", Range(1e-3, 1e4)),
        Parameter("reference.period_s", 20.0, "circle and figure8 period; step at period/4 "
                  "lasting period/4", "s", Range(1e-2, 1e5)),
        Parameter("reference.waypoints_file", "", "scenario waypoints: YAML 'waypoints: "
                  "[[t, east, north, up, yaw], ...]' (ENU)"),
        Parameter("safety.divergence_tilt_rad", round(MAX_TILT_RAD, 4), "roll or pitch "
                  "beyond which the vehicle is lost (Assumption 5; 85 deg: "
                  "heli_sim/physics/safety.py MAX_TILT_RAD)", "rad", Range(0.01, 1.5707)),
        Parameter("safety.divergence_position_m", 50.0, "position error beyond which the run "
                  "has diverged", "m", Range(0.01, 1e6)),
        Parameter("safety.feasibility_check", True, "end runs whose path needs a thrust tilt "
                  "beyond safety.feasibility_max_tilt_rad"),
        Parameter("safety.feasibility_max_tilt_rad", round(math.radians(80.0), 4), "required "
                  "thrust tilt limit along the path (80 deg)", "rad", Range(0.01, 3.1416)),
        Parameter("setpoints.max_speed_m_s", 2.0, "|V| of the planned reference", "m/s", LIMIT),
        Parameter("setpoints.max_vertical_speed_m_s", 1.0, "|w| of the planned reference",
                  "m/s", LIMIT),
        Parameter("setpoints.max_acceleration_m_s2", 1.0, "|dV/dt| of the planned reference",
                  "m/s^2", LIMIT),
        Parameter("setpoints.max_tilt_rad", 0.35, "thrust tilt atan2(|a_xy|, g - a_z) the "
                  "reference may ask (20 deg)", "rad", TILT),
        Parameter("setpoints.max_yaw_rate_rad_s", 0.5, "yaw rate limit", "rad/s", LIMIT),
        Parameter("setpoints.min_segment_s", 1.0, "shortest segment (and settle) duration", "s",
                  Range(1e-3, 1e4)),
        Parameter("metrics.chatter_cutoff_hz", 20.0, "inputs' power above this frequency is "
                  "chattering (control_hf_power_share of metrics.json)", "Hz",
                  Range(0.01, 1e5)),
        Parameter("metrics.chatter_window_s", 0.05, "window of the moving mean the inputs' "
                  "chattering std is taken about", "s", Range(1e-4, 100.0)),
    ]


CONTROLLER = Schema(
    "Controller of Fang et al. (2015): Table 2 gains, BSMC baseline, corrections, reference,\n"
    "safety, external setpoints. ROS 2 parameter file: pass with\n"
    "  --ros-args --params-file controller.yaml",
    [Parameter("controller_type", "dobc", "the controller flown", choices=CONTROLLERS),
     Parameter("controller.variant", "corrected", "paper: the equations exactly as written; "
               "corrected: with corrections.* (docs/paper-study.md)", choices=VARIANTS),
     Parameter("controller.discretization", "implicit", "implicit: backward Euler in the signs "
               "of the laws, the observers and the differentiators, no numerical chattering; "
               "explicit: forward Euler, which chatters at the sample rate; the paper variant "
               "is always explicit (docs/paper-study.md)",
               equation="(31)-(32), (85), (89)", choices=DISCRETIZATIONS),
     Parameter("controller.state_source", "truth", "what the observer and the controller fly "
               "on: truth, the plant's odometry; estimate, the EKF's estimate from the "
               "sensors (heli_control/estimation; offline on the Python loop, in the node graph "
               "the estimator node)",
               choices=STATE_SOURCES),
     Parameter("controller.actuator_limit_rad", 0.0, "|delta| limit on every input the "
               "controller gives (0 = none, as in the paper)", "rad", Range(0.0, 10.0)),
     *_table2(), *_baseline_and_corrections(), *_reference_safety_setpoints()],
    notes={"dobc": "Table 2", "bsmc": "baseline: v = -k sign(s) (- k_lin s in the Omega1 "
           "channel when corrected)", "corrections": "variant corrected only, each one "
           "switchable", "setpoints": "external setpoints (command/pose, command/path, "
           "command/trajectory)", "metrics": "read by the run monitor and the offline tools"})
