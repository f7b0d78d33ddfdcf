"""The plant node's parameters: the schemas it declares, and its own ``frame_prefix``."""

from __future__ import annotations

from heli_msgs_py.params.schema import Parameter
from heli_msgs_py.params.timing import TIMING
from heli_sim.physics.parameters import FAULTS, HELICOPTER

#: The plant node's own parameter, beside the stack's files (the offline engines have no use
#: for it): a prefix puts a vehicle's tf frames apart, "heli1/" → heli1/odom, heli1/base_link
#: (odometry and /tf), so namespaced vehicles share one /tf tree.
FRAME_PREFIX = Parameter("frame_prefix", "", "prefix of the odom and base_link frames of "
                         "odometry and /tf ('' none; 'heli1/' for a namespaced vehicle)")

#: The parameters of a run the plant owns: timing, Table 1, plant, disturbance, initial state,
#: faults (the files of heli_msgs_py.params.stack_files.PLANT_FILES).
RUN_PARAMETERS = (*TIMING, *HELICOPTER, *FAULTS)
#: Every parameter the plant declares.
PARAMETERS = (*RUN_PARAMETERS, FRAME_PREFIX)
