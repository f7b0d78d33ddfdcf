# Timing of a run, read by every node (and by the offline simulator for the control rate and duration).
# These are the defaults: the nodes declare them, and TimingConfig reads its own from this file.
/**:
  ros__parameters:
    timing:
      mode: lockstep                 # lockstep | realtime
      duration_s: 25.0
      control_rate_hz: 1000.0        # lockstep step; realtime odometry, observer and controller rate
      reference_rate_hz: 100.0       # realtime trajectory rate
      plant_rate_hz: 1000.0          # realtime plant integration rate
      command_timeout_s: 0.05        # realtime: older commands are stale (the plant holds the last one)
      fallback_after_s: 0.1          # realtime: after this long without a command, hold trim (zero): a held
                                     # cyclic command of 0.05 rad spins the rotor disc at ~1.7 rad/s (B/A, Table 1)
      lockstep_timeout_s: 10.0       # lockstep: wall time to wait for a command before giving up
      expected_subscribers: 3        # lockstep: odometry subscribers to wait for (observer, trajectory, controller)
      wait_for_monitor: false        # lockstep: wait for the run monitor too
