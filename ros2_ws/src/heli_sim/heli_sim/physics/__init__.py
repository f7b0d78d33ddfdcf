"""heli_sim.physics: the 6-DOF model (12)-(15) with Table 1, the compounded disturbance
d = Δx + d_wind, faults, safety limits and the plant configuration; no ROS."""
