"""The plant's parameter schema: Table 1, integration, Section 5's disturbance, the initial state,
the faults and the sensors.

Each parameter is declared here once (type, default, unit, range, meaning, equation);
heli_sim/config/helicopter.yaml, faults.yaml and sensors.yaml are generated from
:data:`HELICOPTER`, :data:`FAULTS` and :data:`SENSORS`, and the dataclasses of the plant take
their defaults and checks from them.
Frames and units are the core's: NED world, FRD body, m, m/s, rad, rad/s, m/s².
"""

from __future__ import annotations

from dataclasses import replace

from heli_msgs_py.params.ranges import POSITIVE, SEED, Range
from heli_msgs_py.params.schema import Parameter, Schema
from heli_msgs_py.wire.frames import INPUT_NAMES

#: The actuator channels a fault may name.
CHANNELS = ("none", *INPUT_NAMES)
GUST_TYPES = ("none", "step", "one_minus_cos", "dryden")

HELICOPTER = Schema(
    "Plant of Fang et al. (2015): Table 1, integration, Section 5 disturbance and initial state.\n"
    "ROS 2 parameter file: pass with  --ros-args --params-file helicopter.yaml",
    [Parameter("helicopter.mass_kg", 8.2, "m", "kg", Range(0.01, 1000.0), "Table 1"),
     Parameter("helicopter.gravity_m_s2", 9.81, "g", "m/s^2", Range(0.1, 100.0)),
     Parameter("helicopter.z_w", -0.7615, "Z_w, linkage gain of thrust to w", "1/s",
               equation="(13), Table 1"),
     Parameter("helicopter.z_col", -131.4125, "Z_col, linkage gain of thrust to delta_col, "
               "non-zero", "m/(rad s^2)", equation="(13), Table 1"),
     Parameter("helicopter.inertia_kg_m2", (0.18, 0.34, 0.28), "diag(Jxx, Jyy, Jzz)", "kg m^2",
               POSITIVE, "Table 1"),
     Parameter("helicopter.a_diag", (-48.1757, -25.5048, -0.9808), "diagonal of A", "1/s",
               equation="(9), Table 1"),
     Parameter("helicopter.b_matrix", (0.0, 0.0, 1689.5, 0.0, 0.0, 894.5, 0.0, 0.0,
                                       -0.3705, 0.0, 0.0, 135.8),
               "B, row-major 3x4, columns [col lon lat ped]; B1 (rows 1-2, lon/lat) regular, "
               "N_ped non-zero", "1/s^2", equation="(9)-(10), Table 1"),
     Parameter("plant.integration_step_s", 0.001, "RK4 step; the command is held between "
               "control samples", "s", Range(1e-6, 0.1)),
     Parameter("plant.actuator_limits_enabled", False, "clamp commands to "
               "plant.actuator_limits_rad (the paper has no limits)"),
     Parameter("plant.actuator_limits_rad", (0.35, 0.26, 0.26, 0.26), "|delta| limits "
               "[col lon lat ped]: a small helicopter's blade-pitch travel, about +-20 deg "
               "collective, +-15 deg cyclic and pedal", "rad",
               Range(0.0, 10.0, exclusive_minimum=True)),
     Parameter("plant.servo_enabled", False, "servo dynamics between the command and the rotor "
               "(heli_sim/physics/servos.py; the paper's plant has none): per channel a "
               "first-order lag, a rate limit and a travel limit, stepped at the control rate"),
     Parameter("plant.servo_time_constant_s", (0.02, 0.02, 0.02, 0.01), "servo first-order "
               "lag time constant [col lon lat ped]", "s",
               Range(0.0, 10.0, exclusive_minimum=True)),
     Parameter("plant.servo_rate_limit_rad_s", (4.0, 4.0, 4.0, 8.0), "servo blade-angle rate "
               "limit [col lon lat ped]", "rad/s", Range(0.0, 1e4, exclusive_minimum=True)),
     Parameter("plant.servo_travel_rad", (0.35, 0.26, 0.26, 0.26), "servo travel limits "
               "|s| [col lon lat ped]", "rad", Range(0.0, 10.0, exclusive_minimum=True)),
     Parameter("plant.lost_speed_m_s", 50.0, "the run ends 'vehicle lost' beyond this speed",
               "m/s", Range(0.1, 1e4)),
     Parameter("plant.lost_distance_m", 1000.0, "... or beyond this distance from the origin "
               "(or |roll|, |pitch| > 85 deg: heli_sim/physics/safety.py MAX_TILT_RAD)", "m",
               Range(1.0, 1e7)),
     Parameter("disturbance.enabled", True, "compounded disturbance d = Delta x + d_wind on",
               equation="Section 5", read_only=False),
     Parameter("disturbance.seed", 0, "seed of Delta = default_rng(seed).uniform(-0.1, 0.1, "
               "(6, 12))", allowed=SEED, read_only=False),
     Parameter("disturbance.uncertainty_scale", 1.0, "scale of Delta x", "",
               Range(0.0, 100.0), read_only=False),
     Parameter("disturbance.wind_scale", 1.0, "scale of d_wind", "", Range(0.0, 100.0),
               read_only=False),
     Parameter("initial_state.position_m", (8.0, 2.0, 1.0), "initial position P0 NED "
               "[north, east, down]", "m", equation="Section 5"),
     Parameter("initial_state.euler_rad", (0.0, 0.0, 0.2), "initial Euler angles Theta0 "
               "[roll, pitch, yaw] NED/FRD, |roll|, |pitch| < pi/2 (Assumption 5)", "rad",
               equation="Section 5")],
    notes={"helicopter": "Table 1 (the paper's NED/FRD frames, SI units)",
           "disturbance": "d = uncertainty_scale*Delta*x + wind_scale*d_wind(t), Section 5",
           "initial_state": "Section 5: at rest"})

#: The faults fixed for a run; the plant may be commanded every other ``faults.*`` while flying
#: (``ros2 param set /plant faults.command_drop_rate 0.2``: from its next sample on).
FIXED_FAULTS = ("faults.seed", "faults.schedule", "faults.publish_truth")


def _writable(parameters: list[Parameter]) -> list[Parameter]:
    return [p if p.name in FIXED_FAULTS else replace(p, read_only=False) for p in parameters]


FAULTS = Schema(
    "Fault injection (heli_sim/physics/faults.py): all off by default. Read by the plant (which\n"
    "applies them) and by every other node and the offline simulator (so analysis knows what\n"
    "was on). Lockstep: drops and delays are emulated at the plant with stamps on the control\n"
    "grid (the receiver keeps the last delivered sample), so runs stay deterministic.",
    _writable([
     Parameter("faults.seed", 0, "seed of every random fault draw (one stream per fault)",
               allowed=SEED),
     Parameter("faults.odometry_noise_std", (0.0, 0.0, 0.0, 0.0), "odometry white noise std "
               "[position m, velocity m/s, attitude rad, rate rad/s]", "", Range(0.0, 100.0)),
     Parameter("faults.odometry_bias", (0.0,) * 12, "odometry bias in state order "
               "[P V Theta Omega], NED/FRD", "", Range(-1e3, 1e3)),
     Parameter("faults.odometry_drop_rate", 0.0, "probability an odometry sample is lost "
               "(consumers keep the last one)", "", Range(0.0, 0.999)),
     Parameter("faults.odometry_delay_s", 0.0, "odometry transport delay, rounded to control "
               "periods", "s", Range(0.0, 10.0)),
     Parameter("faults.command_drop_rate", 0.0, "probability a command is lost (the plant "
               "keeps the last one)", "", Range(0.0, 0.999)),
     Parameter("faults.command_delay_s", 0.0, "command transport delay, rounded to control "
               "periods", "s", Range(0.0, 10.0)),
     Parameter("faults.actuator_stuck_channel", "none", "channel frozen at its value at "
               "actuator_stuck_at_s", choices=CHANNELS),
     Parameter("faults.actuator_stuck_at_s", 0.0, "time the stuck channel freezes", "s",
               Range(0.0, 1e6)),
     Parameter("faults.actuator_saturated_channel", "none", "channel limited to "
               "+-actuator_saturation_rad", choices=CHANNELS),
     Parameter("faults.actuator_saturation_rad", 0.0, "limit of the saturated channel", "rad",
               Range(0.0, 10.0)),
     Parameter("faults.servo_time_constant_factor", 1.0, "servo time constants = factor x "
               "plant.servo_time_constant_s; != 1 switches the servo model on", "",
               Range(0.01, 1000.0)),
     Parameter("faults.servo_runaway_channel", "none", "servo driven to its +travel at its "
               "rate limit whatever is commanded; switches the servo model on",
               choices=CHANNELS),
     Parameter("faults.tail_rotor_effectiveness", 1.0, "scale of the pedal channel's effect "
               "on the rotor (0: tail rotor ineffective)", "", Range(0.0, 1.0)),
     Parameter("faults.gust_type", "none", "gust added to d_V", choices=GUST_TYPES),
     Parameter("faults.gust_start_s", 0.0, "gust start", "s", Range(0.0, 1e6)),
     Parameter("faults.gust_duration_s", 1.0, "gust duration", "s", Range(1e-3, 1e6)),
     Parameter("faults.gust_amplitude_m_s2", (0.0, 0.0, 0.0), "gust amplitude NED; dryden: "
               "RMS per axis", "m/s^2", Range(-1e3, 1e3)),
     Parameter("faults.gust_length_scale_m", 50.0, "dryden: length scale L (time constant "
               "L/V)", "m", Range(1e-3, 1e6)),
     Parameter("faults.gust_airspeed_m_s", 5.0, "dryden: airspeed V", "m/s",
               Range(1e-3, 1e4)),
     Parameter("faults.plant_mass_factor", 1.0, "plant mass = factor x Table 1 (the "
               "controller keeps Table 1)", "", Range(0.01, 100.0)),
     Parameter("faults.plant_inertia_factor", 1.0, "plant inertia = factor x Table 1", "",
               Range(0.01, 100.0)),
     Parameter("faults.schedule", "", "catalogue faults on for windows of time, entries "
               "NAME[@START[-END]] (s) separated by spaces or commas; each on over the rest "
               "of faults.* while its window lasts"),
     Parameter("faults.publish_truth", False, "publish ground_truth/odometry and take the "
               "metrics on it even without a measurement fault configured, so that one may "
               "be commanded while flying (ros2 param set /plant faults.*)")]))

#: A sensor's sample rate, on the control grid (heli_sim.physics.sensors.rate_divisor).
SENSOR_RATE = Range(0.0, 1e5, exclusive_minimum=True)
#: A noise density, a random walk or a standard deviation.
NOISE = Range(0.0, 1e6)

SENSORS = Schema(
    "Sensor models (heli_sim/physics/sensors.py): IMU, GNSS, barometer, magnetometer, sampled\n"
    "from the true state and its derivative at sensor rates dividing timing.control_rate_hz.\n"
    "Each sensor draws from its own stream default_rng([sensors.seed, stream]).",
    [Parameter("sensors.seed", 0, "seed of the sensors' noise (one stream per sensor)",
               allowed=SEED),
     Parameter("sensors.imu.enabled", True, "IMU on: body rates and specific force"),
     Parameter("sensors.imu.rate_hz", 200.0, "IMU sample rate (on the control grid)",
               "Hz", SENSOR_RATE),
     Parameter("sensors.imu.gyroscope_noise_density", 0.0003394, "gyroscope white noise "
               "density (std per sample = density / sqrt(period))", "rad/s/sqrt(Hz)", NOISE),
     Parameter("sensors.imu.gyroscope_random_walk", 3.8785e-5, "gyroscope bias random walk "
               "(bias step std = random_walk * sqrt(period))", "rad/s^2/sqrt(Hz)", NOISE),
     Parameter("sensors.imu.accelerometer_noise_density", 0.004, "accelerometer white noise "
               "density", "m/s^2/sqrt(Hz)", NOISE),
     Parameter("sensors.imu.accelerometer_random_walk", 0.006, "accelerometer bias random "
               "walk", "m/s^3/sqrt(Hz)", NOISE),
     Parameter("sensors.gnss.enabled", True, "GNSS receiver on: geodetic fix and velocity"),
     Parameter("sensors.gnss.rate_hz", 10.0, "GNSS fix rate (on the control grid)",
               "Hz", SENSOR_RATE),
     Parameter("sensors.gnss.origin", (47.3977, 8.5456, 488.0), "geodetic origin of the NED "
               "world [latitude deg, longitude deg, altitude m] (WGS-84; the barometer takes "
               "the altitude as height above sea level)", "", Range(-1e4, 1e5)),
     Parameter("sensors.gnss.horizontal_noise_std", 1.0, "fix white noise std, east and north",
               "m", NOISE),
     Parameter("sensors.gnss.vertical_noise_std", 2.0, "fix white noise std, up", "m", NOISE),
     Parameter("sensors.gnss.velocity_noise_std", 0.1, "velocity white noise std, each ENU "
               "axis", "m/s", NOISE),
     Parameter("sensors.gnss.latency_s", 0.1, "a fix is delivered this long after it was "
               "measured, a whole number of GNSS periods", "s", Range(0.0, 10.0)),
     Parameter("sensors.barometer.enabled", True, "barometer on: ISA static pressure"),
     Parameter("sensors.barometer.rate_hz", 50.0, "barometer sample rate (on the control "
               "grid)", "Hz", SENSOR_RATE),
     Parameter("sensors.barometer.noise_std", 2.0, "pressure white noise std", "Pa", NOISE),
     Parameter("sensors.barometer.drift_random_walk", 0.1, "pressure drift random walk (drift "
               "step std = random_walk * sqrt(period))", "Pa/sqrt(s)", NOISE),
     Parameter("sensors.magnetometer.enabled", True, "magnetometer on: the Earth's field in "
               "the body"),
     Parameter("sensors.magnetometer.rate_hz", 50.0, "magnetometer sample rate (on the control "
               "grid)", "Hz", SENSOR_RATE),
     Parameter("sensors.magnetometer.field_ned", (2.16e-5, 0.14e-5, 4.25e-5), "Earth's "
               "magnetic field at the origin [north, east, down] (WMM near the default origin)",
               "T", Range(-1e-3, 1e-3)),
     Parameter("sensors.magnetometer.noise_std", 4e-7, "field white noise std, each axis",
               "T", NOISE)],
    notes={"sensors.imu": "body rates and specific force, FRD (Kalibr/RotorS noise model)",
           "sensors.gnss": "geodetic fix and ENU velocity (pymap3d, WGS-84)",
           "sensors.barometer": "ISA troposphere static pressure",
           "sensors.magnetometer": "constant field rotated into the body, FRD"})
