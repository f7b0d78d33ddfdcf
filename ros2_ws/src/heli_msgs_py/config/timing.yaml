# Timing of a run, read by every node (and by the offline simulator for the control rate and
# duration). ROS 2 parameter file: pass with  --ros-args --params-file timing.yaml
# Generated from heli_msgs_py/params/timing.py: edit the schema there, then run
#   python -m heli_control.tools.parameter_files
/**:
  ros__parameters:
    timing:
      mode: lockstep                         # how the nodes step
      duration_s: 25.0                       # simulated duration (s)
      control_rate_hz: 1000.0                # lockstep step rate; realtime odometry, observer and controller rate (Hz)
      reference_rate_hz: 100.0               # realtime trajectory rate (Hz)
      plant_rate_hz: 1000.0                  # realtime plant integration rate, >= the control rate (Hz)
      command_timeout_s: 0.05                # realtime: a command older than this is stale (the plant holds the last one) (s)
      fallback_after_s: 0.1                  # realtime: after this long without a command, hold trim (a held cyclic command spins the rotor disc: B/A of Table 1) (s)
      lockstep_timeout_s: 10.0               # lockstep: wall time to wait for a command before giving up (s)
      expected_subscribers: 3                # lockstep: odometry subscribers to wait for before t = 0 (observer, trajectory, controller)
      wait_for_monitor: false                # lockstep: wait for the run monitor's ready signal too
