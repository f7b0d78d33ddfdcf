# Realtime overrides of timing.yaml: pass after it, e.g.
#   ros2 run heli_sim plant --ros-args --params-file realtime.yaml
# Generated from heli_msgs_py/params/timing.py (REALTIME): edit the schema there, then run
#   python -m heli_control.tools.parameter_files
/**:
  ros__parameters:
    timing:
      mode: realtime                         # how the nodes step
      control_rate_hz: 200.0                 # lockstep step rate; realtime odometry, observer and controller rate (Hz)
      reference_rate_hz: 100.0               # realtime trajectory rate (Hz)
      plant_rate_hz: 1000.0                  # realtime plant integration rate, >= the control rate (Hz)
