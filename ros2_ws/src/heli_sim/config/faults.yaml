# Fault injection (heli_sim/physics/faults.py): all off by default. Read by the plant (which applies
# them) and by every other node and the offline simulator (so analysis knows what was on).
# Frames and units of the core: NED world, FRD body, m, m/s, rad, rad/s, m/s^2.
# Lockstep: drops and delays are emulated at the plant with stamps on the control grid
# (the receiver keeps the last delivered sample), so runs stay deterministic.
/**:
  ros__parameters:
    faults:
      seed: 0                                    # every random draw of the faults (one stream per fault)
      odometry_noise_std: [0.0, 0.0, 0.0, 0.0]   # white noise std: position m, velocity m/s, attitude rad, rate rad/s
      odometry_bias: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # state [P V Theta Omega], NED/FRD
      odometry_drop_rate: 0.0                    # probability a sample is lost (consumers keep the last one)
      odometry_delay_s: 0.0                      # transport delay, rounded to control periods
      command_drop_rate: 0.0                     # probability a command is lost (the plant keeps the last one)
      command_delay_s: 0.0                       # transport delay, rounded to control periods
      actuator_stuck_channel: none               # none | delta_col | delta_lon | delta_lat | delta_ped
      actuator_stuck_at_s: 0.0                   # the channel freezes at its value at this time
      actuator_saturated_channel: none           # none | delta_col | delta_lon | delta_lat | delta_ped
      actuator_saturation_rad: 0.0               # that channel limited to +-this
      gust_type: none                            # none | step | one_minus_cos | dryden  (adds to d_V)
      gust_start_s: 0.0
      gust_duration_s: 1.0
      gust_amplitude_m_s2: [0.0, 0.0, 0.0]       # NED; dryden: RMS per axis
      gust_length_scale_m: 50.0                  # dryden: L (time constant L/V)
      gust_airspeed_m_s: 5.0                     # dryden: V
      plant_mass_factor: 1.0                     # plant mass = factor x Table 1 (controller keeps Table 1)
      plant_inertia_factor: 1.0                  # plant inertia = factor x Table 1
