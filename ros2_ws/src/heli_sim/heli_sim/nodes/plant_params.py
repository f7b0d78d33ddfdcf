"""The plant node's parameters: which YAML files hold them, what each one means (its ROS
description)."""

from __future__ import annotations

from heli_msgs_py.params.stack_files import PLANT_FILES

PARAMETER_FILES = PLANT_FILES

#: The plant node's own parameters, beside the stack's files (the offline engines have no use
#: for them): ``frame_prefix`` puts a vehicle's tf frames apart, "heli1/" → heli1/odom,
#: heli1/base_link (odometry and /tf), so namespaced vehicles share one /tf tree.
NODE_DEFAULTS = {"frame_prefix": ""}


DOCS = {
    "mass_kg": ("m, Table 1 (kg)", (0.01, 1000.0)),
    "gravity_m_s2": ("g (m/s^2)", (0.1, 100.0)),
    "z_w": ("Z_w, Table 1 (1/s)", None),
    "z_col": ("Z_col, Table 1 (m/(rad s^2)), non-zero", None),
    "inertia_kg_m2": ("diag(Jxx, Jyy, Jzz), Table 1 (kg m^2)", None),
    "a_diag": ("diagonal of A in (9), Table 1 (1/s)", None),
    "b_matrix": ("B of (9)-(10), row-major 3x4, columns [col lon lat ped] (1/s^2)", None),
    "integration_step_s": ("RK4 step (s); the command is held between samples", (1e-6, 0.1)),
    "lost_speed_m_s": ("vehicle lost beyond this speed (m/s)", (0.1, 1e4)),
    "lost_distance_m": ("vehicle lost beyond this distance from the origin (m)", (1.0, 1e7)),
    "actuator_limits_enabled": ("clamp commands to plant.actuator_limits_rad (the paper has none)",
                                None),
    "actuator_limits_rad": ("|delta| limits [col lon lat ped] (rad)", None),
    "faults.seed": ("seed of every random fault draw", (0, 2 ** 31 - 1)),
    "odometry_noise_std": ("odometry white noise std [pos m, vel m/s, att rad, rate rad/s]", None),
    "odometry_bias": ("odometry bias, 12 values in state order [P V Theta Omega] NED/FRD", None),
    "odometry_drop_rate": ("probability an odometry sample is lost", (0.0, 0.999)),
    "odometry_delay_s": ("odometry transport delay (s, rounded to control periods)", (0.0, 10.0)),
    "command_drop_rate": ("probability a command is lost (the plant keeps the last one)",
                          (0.0, 0.999)),
    "command_delay_s": ("command transport delay (s, rounded to control periods)", (0.0, 10.0)),
    "actuator_stuck_channel": ("none | delta_col | delta_lon | delta_lat | delta_ped", None),
    "actuator_stuck_at_s": ("time the stuck channel freezes (s)", (0.0, 1e6)),
    "actuator_saturated_channel": ("none | delta_col | delta_lon | delta_lat | delta_ped", None),
    "actuator_saturation_rad": ("limit of the saturated channel (rad)", (0.0, 10.0)),
    "gust_type": ("none | step | one_minus_cos | dryden (adds to d_V)", None),
    "gust_start_s": ("gust start (s)", (0.0, 1e6)),
    "gust_duration_s": ("gust duration (s)", (1e-3, 1e6)),
    "gust_amplitude_m_s2": ("gust amplitude NED (m/s^2); dryden: RMS per axis", None),
    "gust_length_scale_m": ("dryden: length scale L (m)", (1e-3, 1e6)),
    "gust_airspeed_m_s": ("dryden: airspeed V (m/s)", (1e-3, 1e4)),
    "plant_mass_factor": ("plant mass = factor x Table 1; the controller keeps Table 1",
                          (0.01, 100.0)),
    "plant_inertia_factor": ("plant inertia = factor x Table 1", (0.01, 100.0)),
    "enabled": ("compounded disturbance d = Delta x + d_wind on/off (Section 5)", None),
    "seed": ("seed of Delta = default_rng(seed).uniform(-0.1, 0.1, (6, 12))", (0, 2 ** 31 - 1)),
    "uncertainty_scale": ("scale of Delta x", (0.0, 100.0)),
    "wind_scale": ("scale of d_wind", (0.0, 100.0)),
    "position_m": ("initial position NED (m) [north, east, down]", None),
    "euler_rad": ("initial Euler angles [roll, pitch, yaw] NED/FRD (rad)", None),
    "frame_prefix": ("prefix of the odom and base_link frames of odometry and /tf ('' none; "
                     "'heli1/' for a namespaced vehicle)", None),
    "mode": ("lockstep | realtime", None),
    "duration_s": ("simulated duration (s)", (0.001, 1e6)),
    "control_rate_hz": ("lockstep step rate; realtime odometry and control rate (Hz)",
                        (1.0, 10000.0)),
    "reference_rate_hz": ("realtime trajectory rate (Hz)", (1.0, 10000.0)),
    "plant_rate_hz": ("realtime integration rate (Hz)", (1.0, 100000.0)),
    "command_timeout_s": ("realtime: command age after which it is stale (s)", (1e-4, 100.0)),
    "fallback_after_s": ("realtime: time without command before holding trim (s)", (1e-3, 1000.0)),
    "lockstep_timeout_s": ("lockstep: wall time to wait for a command (s)", (0.01, 3600.0)),
    "expected_subscribers": ("lockstep: odometry subscribers to wait for before t=0", (0, 100)),
    "wait_for_monitor": ("lockstep: wait for the run monitor's ready signal", None),
}
