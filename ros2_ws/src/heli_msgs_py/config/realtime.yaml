# Realtime overrides of timing.yaml: pass after it, e.g.
#   ros2 run heli_sim plant --ros-args --params-file realtime.yaml
# 200 Hz control holds all flyable seeds of 0-9 (README, "control rate").
/**:
  ros__parameters:
    timing:
      mode: realtime
      control_rate_hz: 200.0
      reference_rate_hz: 100.0
      plant_rate_hz: 1000.0
