"""heli_control.estimation: state estimation from the sensor models (an error-state EKF fusing
the IMU, GNSS, barometer and magnetometer); no ROS."""
