"""The entry points of heli_control's nodes, the player and the launcher.

Each catches SIGINT and SIGTERM from its first instant (:mod:`heli_msgs_py.runtime.early_stops`),
then imports its module and runs its ``main``: a Ctrl-C while the interpreter is still importing
rclpy stops the executable cleanly, as at any later moment. ``python -m heli_control.executables
NAME [ARGS ...]`` runs one of them the same way (``scripts/run_sil.sh`` starts the launcher so).
The command-line tools that are not stopped by signals (offline_sim, heli_bag, heli_analyze)
keep Python's own Ctrl-C and are not here.
"""

from __future__ import annotations

import sys

from heli_msgs_py.runtime import early_stops


def observer() -> int:
    """``ros2 run heli_control observer``."""
    return early_stops.run("heli_control.nodes.observer")


def trajectory() -> int:
    """``ros2 run heli_control trajectory``."""
    return early_stops.run("heli_control.nodes.trajectory")


def controller() -> int:
    """``ros2 run heli_control controller``."""
    return early_stops.run("heli_control.nodes.controller")


def estimator() -> int:
    """``ros2 run heli_control estimator``."""
    return early_stops.run("heli_control.nodes.estimator")


def monitor() -> int:
    """``ros2 run heli_control monitor``."""
    return early_stops.run("heli_control.nodes.monitor")


def recorder() -> int:
    """``ros2 run heli_control recorder``."""
    return early_stops.run("heli_control.nodes.recorder")


def player() -> int:
    """``ros2 run heli_control player BAG``."""
    return early_stops.run("heli_control.nodes.player")


def visualization() -> int:
    """``ros2 run heli_control visualization``."""
    return early_stops.run("heli_control.nodes.visualization")


def foxglove_bridge() -> int:
    """``ros2 run heli_control foxglove_bridge``."""
    return early_stops.run("heli_control.nodes.foxglove_bridge")


def launch_sil() -> int:
    """``ros2 run heli_control launch_sil`` (``scripts/run_sil.sh``)."""
    return early_stops.run("heli_control.tools.launch_sil")


ENTRY_POINTS = ("observer", "trajectory", "controller", "estimator", "monitor", "recorder",
                "player", "visualization", "foxglove_bridge", "launch_sil")


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in ENTRY_POINTS:
        print(f"usage: python -m heli_control.executables {{{','.join(ENTRY_POINTS)}}} [ARGS]",
              file=sys.stderr)
        sys.exit(2)
    sys.argv = sys.argv[1:]
    sys.exit(globals()[sys.argv[0]]())
