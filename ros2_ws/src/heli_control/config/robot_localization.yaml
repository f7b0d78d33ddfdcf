# robot_localization for the helicopter's sensors: ekf_node fuses the IMU (imu/data) and the GNSS
# fix made odometry by navsat_transform_node (odometry/gps) into odometry/filtered, in odom
# (ENU, REP 105) with base_link (FLU, REP 103) as the child frame. docs/integration.md,
# "Estimating the state", says how to start both; the fix topic is gnss/fix, so
# navsat_transform_node is started with the remapping gps/fix:=gnss/fix.
#
# What robot_localization does not take: barometer/pressure (sensor_msgs/FluidPressure),
# magnetometer (sensor_msgs/MagneticField) and gnss/velocity (a world-frame twist, where its twist
# inputs are body-frame). The heading is the one ekf_node integrates from initial_state with the
# gyroscope; heli_control.estimation.ekf fuses all five topics.
ekf_filter_node:
  ros__parameters:
    # Hz, the rate odometry/filtered is published at: the control rate in realtime
    # (realtime.yaml's timing.control_rate_hz), as the observer steps once per estimate
    frequency: 200.0
    sensor_timeout: 0.1
    two_d_mode: false               # a helicopter: full 3D
    publish_tf: false               # the plant already broadcasts odom -> base_link
    map_frame: map
    odom_frame: odom
    base_link_frame: base_link
    world_frame: odom
    # A fix is stamped when it was measured (sensors.gnss.latency_s before it is published):
    # keep a history and re-run the filter from the fix's stamp.
    smooth_lagged_data: true
    history_length: 1.0             # s, longer than the GNSS latency
    gravitational_acceleration: 9.81   # helicopter.gravity_m_s2
    # The default plant start, heli_sim's x0_position_m (8, 2, 1) NED and x0_euler_rad
    # (0, 0, 0.2): ENU (2, 8, -1), yaw pi/2 - 0.2 from east. The order is x, y, z, roll, pitch,
    # yaw, vx, vy, vz, vroll, vpitch, vyaw, ax, ay, az.
    initial_state: [2.0, 8.0, -1.0, 0.0, 0.0, 1.3707963, 0.0, 0.0, 0.0,
                    0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    initial_estimate_covariance: [0.01, 0.01, 0.01, 1.0e-4, 1.0e-4, 1.0e-4, 0.0025, 0.0025,
                                  0.0025, 1.0e-4, 1.0e-4, 1.0e-4, 0.01, 0.01, 0.01]

    # IMU: angular velocity and linear acceleration (FLU); the message carries no orientation
    # (orientation_covariance[0] = -1), so ekf_node removes gravity with its own attitude.
    imu0: imu/data
    imu0_config: [false, false, false,
                  false, false, false,
                  false, false, false,
                  true,  true,  true,
                  true,  true,  true]
    imu0_differential: false
    imu0_relative: false
    imu0_queue_size: 10
    imu0_remove_gravitational_acceleration: true

    # GNSS position in odom, from navsat_transform_node.
    odom0: odometry/gps
    odom0_config: [true,  true,  true,
                   false, false, false,
                   false, false, false,
                   false, false, false,
                   false, false, false]
    odom0_differential: false
    odom0_relative: false
    odom0_queue_size: 10

navsat_transform_node:
  ros__parameters:
    frequency: 10.0                 # Hz, sensors.gnss.rate_hz
    delay: 1.0                      # s before the transform is computed
    # The heading comes from ekf_node's odometry/filtered (ENU, 0 = east, true north), not
    # from the IMU, which carries no orientation: no declination and no offset to add.
    use_odometry_yaw: true
    magnetic_declination_radians: 0.0
    yaw_offset: 0.0
    # A local tangent plane at the first fix (as pymap3d.geodetic2enu), not the UTM grid.
    use_local_cartesian: true
    # Keep the altitude: the first fix is matched to the filter's z, so odometry/gps's z is in
    # odom.
    zero_altitude: false
    wait_for_datum: false
    broadcast_cartesian_transform: false
    publish_filtered_gps: true      # gps/filtered: odometry/filtered back as a NavSatFix
