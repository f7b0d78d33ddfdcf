# A waypoint mission for  --scenario waypoints  (reference.waypoints_file).
# REP 103 ENU (x east, y north, z up, yaw about up from east), times from t = 0, SI units.
waypoints:
  - [5.0,  2.0,  8.0, -1.0, 1.5708]   # t, east, north, up, yaw: first hold where the vehicle starts
  - [10.0, 2.0, 13.0,  0.0, 1.5708]
  - [15.0, 7.0, 13.0,  0.0, 1.5708]
  - [20.0, 7.0,  8.0,  0.0, 1.5708]
  - [25.0, 2.0,  8.0,  0.0, 1.5708]
