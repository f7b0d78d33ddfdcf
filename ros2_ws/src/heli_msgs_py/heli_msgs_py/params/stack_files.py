"""The stack's parameter files: which they are, in which order they are merged, where they are.

The YAML files under each package's ``config`` folder hold every parameter's default, as
generated from the packages' schemas (heli_control.tools.parameter_files); ROS users pass
and edit them (``--params-file``). They are listed once here, as ``(package, file)`` pairs
in the order they are merged.
"""

from __future__ import annotations

from pathlib import Path

from heli_msgs_py.params.param_file import config_dir

#: Every parameter file of the stack, as ``(package, file)``, in the order they are merged.
STACK_FILES: tuple[tuple[str, str], ...] = (
    ("heli_msgs_py", "timing.yaml"),
    ("heli_sim", "helicopter.yaml"),
    ("heli_sim", "faults.yaml"),
    ("heli_sim", "sensors.yaml"),
    ("heli_control", "controller.yaml"),
)

#: The plant node's subset: timing, Table 1, plant, disturbance, initial state, faults, sensors.
PLANT_FILES: tuple[tuple[str, str], ...] = STACK_FILES[:4]

#: The realtime overrides of timing.yaml (passed after it by the launcher in realtime mode).
REALTIME_FILE: tuple[str, str] = ("heli_msgs_py", "realtime.yaml")


def stack_file_paths(files=STACK_FILES) -> list[Path]:
    """The paths of ``files`` (``(package, file)`` pairs), installed or in the source tree."""
    return [config_dir(package) / name for package, name in files]
