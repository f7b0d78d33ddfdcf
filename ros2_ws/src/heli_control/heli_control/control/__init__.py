"""heli_control.control: the paper's mathematics: super-twisting observers (31)-(32), the
backstepping DOBC (40)-(89), the BSMC baseline, trajectories (95) and the setpoint planner;
no ROS."""
