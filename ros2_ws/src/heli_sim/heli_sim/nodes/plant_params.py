"""The plant node's parameters: the schemas it declares, and its own ``frame_prefix``."""

from __future__ import annotations

from heli_msgs_py.params.timing import TIMING
from heli_msgs_py.runtime.vehicle_frames import FRAME_PREFIX
from heli_sim.physics.parameters import FAULTS, HELICOPTER, SENSORS

__all__ = ["FRAME_PREFIX", "PARAMETERS", "RUN_PARAMETERS"]

#: The parameters of a run the plant owns: timing, Table 1, plant, disturbance, initial state,
#: faults, sensors (the files of heli_msgs_py.params.stack_files.PLANT_FILES).
RUN_PARAMETERS = (*TIMING, *HELICOPTER, *FAULTS, *SENSORS)
#: Every parameter the plant declares (``frame_prefix``, beside the stack's files: the offline
#: engines have no use for it; heli_msgs_py.runtime.vehicle_frames).
PARAMETERS = (*RUN_PARAMETERS, FRAME_PREFIX)
