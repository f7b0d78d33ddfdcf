"""heli_sim: the helicopter plant of the paper (eqs. (12)-(15), Table 1), its disturbances and
faults, the numerics that integrate it, and the plant node."""
