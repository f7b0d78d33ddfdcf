# Plant of Fang et al. (2015): Table 1, integration, Section 5 disturbance and initial state.
# ROS 2 parameter file: pass with  --ros-args --params-file helicopter.yaml
# Generated from heli_sim/physics/parameters.py: edit the schema there, then run
#   python -m heli_control.tools.parameter_files
/**:
  ros__parameters:
    helicopter:                              # Table 1 (the paper's NED/FRD frames, SI units)
      mass_kg: 8.2                           # m (kg); Table 1
      gravity_m_s2: 9.81                     # g (m/s^2)
      z_w: -0.7615                           # Z_w, linkage gain of thrust to w (1/s); eq. (13), Table 1
      z_col: -131.4125                       # Z_col, linkage gain of thrust to delta_col, non-zero (m/(rad s^2)); eq. (13), Table 1
      inertia_kg_m2: [0.18, 0.34, 0.28]      # diag(Jxx, Jyy, Jzz) (kg m^2); Table 1
      a_diag: [-48.1757, -25.5048, -0.9808]  # diagonal of A (1/s); eq. (9), Table 1
      b_matrix: [0.0, 0.0, 1689.5, 0.0, 0.0, 894.5, 0.0, 0.0, -0.3705, 0.0, 0.0, 135.8] # B, row-major 3x4, columns [col lon lat ped]; B1 (rows 1-2, lon/lat) regular, N_ped non-zero (1/s^2); eq. (9)-(10), Table 1
    plant:
      integration_step_s: 0.001              # RK4 step; the command is held between control samples (s)
      actuator_limits_enabled: false         # clamp commands to plant.actuator_limits_rad (the paper has no limits)
      actuator_limits_rad: [0.35, 0.26, 0.26, 0.26] # |delta| limits [col lon lat ped]: a small helicopter's blade-pitch travel, about +-20 deg collective, +-15 deg cyclic and pedal (rad)
      servo_enabled: false                   # servo dynamics between the command and the rotor (heli_sim/physics/servos.py; the paper's plant has none): per channel a first-order lag, a rate limit and a travel limit, stepped at the control rate
      servo_time_constant_s: [0.02, 0.02, 0.02, 0.01] # servo first-order lag time constant [col lon lat ped] (s)
      servo_rate_limit_rad_s: [4.0, 4.0, 4.0, 8.0] # servo blade-angle rate limit [col lon lat ped] (rad/s)
      servo_travel_rad: [0.35, 0.26, 0.26, 0.26] # servo travel limits |s| [col lon lat ped] (rad)
      lost_speed_m_s: 50.0                   # the run ends 'vehicle lost' beyond this speed (m/s)
      lost_distance_m: 1000.0                # ... or beyond this distance from the origin (or |roll|, |pitch| > 85 deg: heli_sim/physics/safety.py MAX_TILT_RAD) (m)
    disturbance:                             # d = uncertainty_scale*Delta*x + wind_scale*d_wind(t), Section 5
      enabled: true                          # compounded disturbance d = Delta x + d_wind on; Section 5
      seed: 0                                # seed of Delta = default_rng(seed).uniform(-0.1, 0.1, (6, 12))
      uncertainty_scale: 1.0                 # scale of Delta x
      wind_scale: 1.0                        # scale of d_wind
    initial_state:                           # Section 5: at rest
      position_m: [8.0, 2.0, 1.0]            # initial position P0 NED [north, east, down] (m); Section 5
      euler_rad: [0.0, 0.0, 0.2]             # initial Euler angles Theta0 [roll, pitch, yaw] NED/FRD, |roll|, |pitch| < pi/2 (Assumption 5) (rad); Section 5
