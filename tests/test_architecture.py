"""The mathematics stays free of ROS: the core modules import without rclpy."""

import subprocess
import sys

CORE = ["heli_sim.model", "heli_sim.disturbance", "heli_sim.integrator", "heli_sim.plant_config", "heli_sim.safety",
        "heli_control.super_twisting", "heli_control.disturbance_observer", "heli_control.backstepping",
        "heli_control.dobc", "heli_control.bsmc", "heli_control.trajectories", "heli_control.config",
        "heli_control.closed_loop", "heli_control.metrics", "heli_control.offline_cli",
        "heli_sim.column_compiler", "heli_control.compiled_loop",
        "heli_msgs_py.frames", "heli_msgs_py.param_file", "heli_msgs_py.timing"]


def test_core_modules_do_not_import_rclpy():
    code = ("import sys\n" + "".join(f"import {m}\n" for m in CORE) +
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'nav_msgs')]\n"
            "print(bad)\nsys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, f"core imports ROS: {r.stdout} {r.stderr}"
