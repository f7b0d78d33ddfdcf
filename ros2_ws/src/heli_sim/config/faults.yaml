# Fault injection (heli_sim/physics/faults.py): all off by default. Read by the plant (which
# applies them) and by every other node and the offline simulator (so analysis knows what
# was on). Lockstep: drops and delays are emulated at the plant with stamps on the control
# grid (the receiver keeps the last delivered sample), so runs stay deterministic.
# Generated from heli_sim/physics/parameters.py: edit the schema there, then run
#   python -m heli_control.tools.parameter_files
/**:
  ros__parameters:
    faults:
      seed: 0                                # seed of every random fault draw (one stream per fault)
      odometry_noise_std: [0.0, 0.0, 0.0, 0.0] # odometry white noise std [position m, velocity m/s, attitude rad, rate rad/s]
      odometry_bias: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0] # odometry bias in state order [P V Theta Omega], NED/FRD
      odometry_drop_rate: 0.0                # probability an odometry sample is lost (consumers keep the last one)
      odometry_delay_s: 0.0                  # odometry transport delay, rounded to control periods (s)
      command_drop_rate: 0.0                 # probability a command is lost (the plant keeps the last one)
      command_delay_s: 0.0                   # command transport delay, rounded to control periods (s)
      actuator_stuck_channel: none           # channel frozen at its value at actuator_stuck_at_s
      actuator_stuck_at_s: 0.0               # time the stuck channel freezes (s)
      actuator_saturated_channel: none       # channel limited to +-actuator_saturation_rad
      actuator_saturation_rad: 0.0           # limit of the saturated channel (rad)
      servo_time_constant_factor: 1.0        # servo time constants = factor x plant.servo_time_constant_s; != 1 switches the servo model on
      servo_runaway_channel: none            # servo driven to its +travel at its rate limit whatever is commanded; switches the servo model on
      tail_rotor_effectiveness: 1.0          # scale of the pedal channel's effect on the rotor (0: tail rotor ineffective)
      gust_type: none                        # gust added to d_V
      gust_start_s: 0.0                      # gust start (s)
      gust_duration_s: 1.0                   # gust duration (s)
      gust_amplitude_m_s2: [0.0, 0.0, 0.0]   # gust amplitude NED; dryden: RMS per axis (m/s^2)
      gust_length_scale_m: 50.0              # dryden: length scale L (time constant L/V) (m)
      gust_airspeed_m_s: 5.0                 # dryden: airspeed V (m/s)
      plant_mass_factor: 1.0                 # plant mass = factor x Table 1 (the controller keeps Table 1)
      plant_inertia_factor: 1.0              # plant inertia = factor x Table 1
      schedule: ""                           # catalogue faults on for windows of time, entries NAME[@START[-END]] (s) separated by spaces or commas; each on over the rest of faults.* while its window lasts
      publish_truth: false                   # publish ground_truth/odometry and take the metrics on it even without a measurement fault configured, so that one may be commanded while flying (ros2 param set /plant faults.*)
