"""heli_sim.numerics: how the model is computed: column equations run on scalars, arrays or
traced into compiled programs, and the RK4 integrator; no ROS."""
