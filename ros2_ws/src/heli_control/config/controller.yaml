# Controller of Fang et al. (2015): Table 2 gains, BSMC baseline, corrections, reference, safety.
# ROS 2 parameter file: pass with  --ros-args --params-file controller.yaml
# These are the defaults: the nodes declare them, and the core's dataclasses (DobcGains,
# BsmcGains, RunConfig) read theirs from this file.
/**:
  ros__parameters:
    controller_type: dobc            # dobc | bsmc
    controller:
      variant: corrected             # paper (equations exactly as written) | corrected
      actuator_limit_rad: 0.0        # 0 = no limits (as in the paper)
    dobc:                            # Table 2
      k_z: 1.0                       # (44)
      k_psi: 5.0                     # (52)
      k_p1: [1.0, 1.0]               # (63)
      k_v1: [3.0, 3.0]               # (68)
      k_r1: [5.0, 5.0]               # (73)
      lam_w: 0.15                    # super-twisting law (85) in (80)
      alpha_w: 0.05
      lam_r: 0.5                     # (81)
      alpha_r: 1.5
      lam_omega1: 0.5                # (82)
      alpha_omega1: 1.5
      lam_v: 1.0                     # observer (31)
      alpha_v: 3.0
      lam_omega: 2.0                 # observer (32)
      alpha_omega: 10.0
      k1_68: 20.0                    # differentiator (89) on R_1d (68)
      k2_68: 30.0
      k1_73: 20.0                    # differentiator (89) on Omega_1d (73)
      k2_73: 30.0
    bsmc:                            # baseline: v = -k sign(s) (- k_lin s in the Omega1 channel when corrected)
      k_sw_w: 15.0                   # m/s^2 (above |d_w| <= 13 m/s^2 of seeds 0-9)
      k_sw_r: 5.0                    # rad/s^2
      k_sw_omega1: 20.0              # rad/s^2
    corrections:                     # used only with variant: corrected; each one switchable
      smooth_reference: true         # C4 reference that starts at the vehicle's state
      omega1_linear_gain: 100.0      # 1/s, linear term of ref. [23] in the Omega1 law (0 = off)
      tilt_limit_rad: 0.0            # saturate |R_1d| <= sin(limit) (0 = off)
      cross_term_scale: 0.2          # scale c of the e_V1*T term of (73) (1 = paper): weight 1/c on e_R1 in V3
    reference:
      scenario: slalom               # slalom (95) | hover | step | circle | figure8 | waypoints | external
      blend_width_s: 2.0             # C4 blend around each breakpoint of (95)
      start_blend_s: 4.0             # from the initial state into (95)
      hover_point_m: [0.0, 0.0, 0.0] # NED; also the centre of circle/figure8 and the origin of step
      size_m: 5.0                    # circle radius, figure-eight half-width, step length (north)
      period_s: 20.0                 # circle/figure8 period; step at period/4 lasting period/4
      waypoints_file: ""             # scenario waypoints: YAML 'waypoints: [[t, east, north, up, yaw], ...]' (ENU)
    safety:
      divergence_tilt_rad: 1.4835    # 85 deg (safety.py MAX_TILT_RAD): beyond it the vehicle
                                     # is lost (Assumption 5)
      divergence_position_m: 50.0
      feasibility_check: true
      feasibility_max_tilt_rad: 1.3963   # 80 deg of required thrust tilt along the path
    setpoints:                       # external setpoints (command/pose, command/path, command/trajectory)
      max_speed_m_s: 2.0             # |V| of the planned reference
      max_vertical_speed_m_s: 1.0    # |w|
      max_acceleration_m_s2: 1.0     # |dV/dt|
      max_tilt_rad: 0.35             # thrust tilt atan2(|a_xy|, g - a_z) the reference may ask (20 deg)
      max_yaw_rate_rad_s: 0.5
      min_segment_s: 1.0             # shortest segment (and settle) duration
