# Plant of Fang et al. (2015): Table 1, integration, Section 5 disturbance and initial state.
# ROS 2 parameter file: pass with  --ros-args --params-file helicopter.yaml
# These are the defaults: the nodes declare them, and the core's dataclasses (HelicopterParams,
# PlantConfig, RunConfig) read theirs from this file.
/**:
  ros__parameters:
    helicopter:                      # Table 1 (paper's NED/FRD frames, SI units)
      mass_kg: 8.2
      gravity_m_s2: 9.81
      z_w: -0.7615                   # 1/s, linkage gain of thrust to w
      z_col: -131.4125               # m/(rad s^2), linkage gain of thrust to delta_col
      inertia_kg_m2: [0.18, 0.34, 0.28]          # diag(Jxx, Jyy, Jzz)
      a_diag: [-48.1757, -25.5048, -0.9808]      # 1/s, diagonal of A in (9)
      b_matrix: [0.0,     0.0,   1689.5, 0.0,    # 1/s^2, B of (9)-(10), row-major 3x4,
                 0.0,     894.5, 0.0,    0.0,    # columns [col lon lat ped]
                 -0.3705, 0.0,   0.0,    135.8]
    plant:
      integration_step_s: 0.001      # RK4 step; the command is held between control samples
      actuator_limits_enabled: false # clamp commands to actuator_limits_rad (the paper has no limits)
      actuator_limits_rad: [0.35, 0.26, 0.26, 0.26]  # |delta| [col lon lat ped] (rad): a small
                                                     # helicopter's blade-pitch travel, about
                                                     # +-20 deg collective, +-15 deg cyclic/pedal
      lost_speed_m_s: 50.0           # the run ends "vehicle lost" beyond this speed,
      lost_distance_m: 1000.0        # this distance from the origin, or |roll|, |pitch| > 85 deg
                                     # (heli_sim/physics/safety.py MAX_TILT_RAD)
    disturbance:                     # d = uncertainty_scale*Delta*x + wind_scale*d_wind(t), Section 5
      enabled: true
      seed: 0                        # Delta = default_rng(seed).uniform(-0.1, 0.1, (6, 12))
      uncertainty_scale: 1.0
      wind_scale: 1.0
    initial_state:                   # Section 5: P0 = [8 2 1] m, Theta0 = [0 0 0.2] rad, at rest
      position_m: [8.0, 2.0, 1.0]
      euler_rad: [0.0, 0.0, 0.2]
