"""The stack's parameter files and the defaults they declare.

The YAML files under each package's ``config`` folder are the defaults every node
declares (``ros2 param list`` shows them; ROS users edit them). They are listed once
here, as ``(package, file)`` pairs in the order they are merged; each node declares
the subset it needs. The dataclasses of the core read their defaults from the same
files through :func:`yaml_defaults`, so a default is written in one place only.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Any

from heli_msgs_py.params.param_file import config_dir, load_parameter_file

#: Every parameter file of the stack, as ``(package, file)``, in the order they are merged.
STACK_FILES: tuple[tuple[str, str], ...] = (
    ("heli_msgs_py", "timing.yaml"),
    ("heli_sim", "helicopter.yaml"),
    ("heli_sim", "faults.yaml"),
    ("heli_control", "controller.yaml"),
)

#: The plant node's subset: timing, Table 1, plant, disturbance, initial state, faults.
PLANT_FILES: tuple[tuple[str, str], ...] = STACK_FILES[:3]

#: The realtime overrides of timing.yaml (passed after it by the launcher in realtime mode).
REALTIME_FILE: tuple[str, str] = ("heli_msgs_py", "realtime.yaml")


def stack_file_paths(files=STACK_FILES) -> list[Path]:
    """The paths of ``files`` (``(package, file)`` pairs), installed or in the source tree."""
    return [config_dir(package) / name for package, name in files]


@cache
def _file_defaults(package: str, name: str) -> dict[str, Any]:
    return load_parameter_file(config_dir(package) / name)


def yaml_defaults(package: str, name: str, prefix: str = "") -> dict[str, Any]:
    """The ``/**`` parameters of ``package``'s ``config/name`` whose name starts with ``prefix``.

    The prefix is removed from the names; lists become tuples, so the values can be
    dataclass defaults. The file is read once per process.
    """
    return {key[len(prefix):]: tuple(value) if isinstance(value, list) else value
            for key, value in _file_defaults(package, name).items() if key.startswith(prefix)}
