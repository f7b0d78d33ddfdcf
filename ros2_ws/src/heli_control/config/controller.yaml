# Controller of Fang et al. (2015): Table 2 gains, BSMC baseline, corrections, reference,
# safety, external setpoints. ROS 2 parameter file: pass with
#   --ros-args --params-file controller.yaml
# Generated from heli_control/control/parameters.py: edit the schema there, then run
#   python -m heli_control.tools.parameter_files
/**:
  ros__parameters:
    controller_type: dobc                    # the controller flown
    controller:
      variant: corrected                     # paper: the equations exactly as written; corrected: with corrections.* (docs/paper-study.md)
      discretization: implicit               # implicit: backward Euler in the signs of the laws, the observers and the differentiators, no numerical chattering; explicit: forward Euler, which chatters at the sample rate; the paper variant is always explicit (docs/paper-study.md); eq. (31)-(32), (85), (89)
      state_source: truth                    # what the observer and the controller fly on: truth, the plant's odometry; estimate, the EKF's estimate from the sensors (heli_control/estimation; offline on the Python loop, in the node graph the estimator node)
      actuator_limit_rad: 0.0                # |delta| limit on every input the controller gives (0 = none, as in the paper) (rad)
    dobc:                                    # Table 2
      k_z: 1.0                               # k_z (1/s); eq. (44)
      k_psi: 5.0                             # k_psi (1/s); eq. (52)
      k_p1: [1.0, 1.0]                       # k_P1 (1/s); eq. (63)
      k_v1: [3.0, 3.0]                       # k_V1 (1/s); eq. (68)
      k_r1: [5.0, 5.0]                       # k_R1 (1/s); eq. (73)
      lam_w: 0.15                            # lambda_w of the super-twisting law in (80); eq. (85)
      alpha_w: 0.05                          # alpha_w of (80); eq. (85)
      lam_r: 0.5                             # lambda_r of (81); eq. (85)
      alpha_r: 1.5                           # alpha_r of (81); eq. (85)
      lam_omega1: 0.5                        # lambda_Omega1 of (82); eq. (85)
      alpha_omega1: 1.5                      # alpha_Omega1 of (82); eq. (85)
      lam_v: 1.0                             # lambda_V of the observer; eq. (31)
      alpha_v: 3.0                           # alpha_V of the observer; eq. (31)
      lam_omega: 2.0                         # lambda_Omega of the observer; eq. (32)
      alpha_omega: 10.0                      # alpha_Omega of the observer; eq. (32)
      k1_68: 20.0                            # k1 of the differentiator on R_1d (68); eq. (89)
      k2_68: 30.0                            # k2 of the differentiator on R_1d (68); eq. (89)
      k1_73: 20.0                            # k1 of the differentiator on Omega_1d (73); eq. (89)
      k2_73: 30.0                            # k2 of the differentiator on Omega_1d (73); eq. (89)
    bsmc:                                    # baseline: v = -k sign(s) (- k_lin s in the Omega1 channel when corrected)
      k_sw_w: 15.0                           # switching gain, altitude channel (above |d_w| <= 13 m/s^2 of seeds 0-9) (m/s^2); eq. (80)
      k_sw_r: 5.0                            # switching gain, yaw channel (rad/s^2); eq. (81)
      k_sw_omega1: 20.0                      # switching gain, p and q channel (rad/s^2); eq. (82)
    corrections:                             # variant corrected only, each one switchable
      smooth_reference: true                 # C4 reference that starts at the vehicle's initial state
      omega1_linear_gain: 100.0              # linear term of ref. [23] in the Omega1 law (0 = off) (1/s); eq. (82)
      tilt_limit_rad: 0.0                    # saturate |R_1d| <= sin(limit) (0 = off) (rad); eq. (68)
      cross_term_scale: 0.2                  # scale c of the e_V1*T term (1 = paper): weight 1/c on e_R1 in V3; eq. (73)
    reference:
      scenario: slalom                       # the reference flown; external: hold the start until a setpoint arrives; slalom: (95)
      blend_width_s: 2.0                     # C4 blend around each breakpoint of (95) (s)
      start_blend_s: 4.0                     # blend from the initial state into the scenario (s)
      hover_point_m: [0.0, 0.0, 0.0]         # hover point NED; also the centre of circle and figure8 and the origin of step (m)
      size_m: 5.0                            # circle radius, figure-eight half-width, step length (north) (m)
      period_s: 20.0                         # circle and figure8 period; step at period/4 lasting period/4 (s)
      waypoints_file: ""                     # scenario waypoints: YAML 'waypoints: [[t, east, north, up, yaw], ...]' (ENU)
    safety:
      divergence_tilt_rad: 1.4835            # roll or pitch beyond which the vehicle is lost (Assumption 5; 85 deg: heli_sim/physics/safety.py MAX_TILT_RAD) (rad)
      divergence_position_m: 50.0            # position error beyond which the run has diverged (m)
      feasibility_check: true                # end runs whose path needs a thrust tilt beyond safety.feasibility_max_tilt_rad
      feasibility_max_tilt_rad: 1.3963       # required thrust tilt limit along the path (80 deg) (rad)
    setpoints:                               # external setpoints (command/pose, command/path, command/trajectory)
      max_speed_m_s: 2.0                     # |V| of the planned reference (m/s)
      max_vertical_speed_m_s: 1.0            # |w| of the planned reference (m/s)
      max_acceleration_m_s2: 1.0             # |dV/dt| of the planned reference (m/s^2)
      max_tilt_rad: 0.35                     # thrust tilt atan2(|a_xy|, g - a_z) the reference may ask (20 deg) (rad)
      max_yaw_rate_rad_s: 0.5                # yaw rate limit (rad/s)
      min_segment_s: 1.0                     # shortest segment (and settle) duration (s)
    metrics:                                 # read by the run monitor and the offline tools
      chatter_cutoff_hz: 20.0                # inputs' power above this frequency is chattering (control_hf_power_share of metrics.json) (Hz)
      chatter_window_s: 0.05                 # window of the moving mean the inputs' chattering std is taken about (s)
