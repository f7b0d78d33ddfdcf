"""What every node's ``main`` does: init, parameters from the YAML defaults, spin, clean shutdown."""

from __future__ import annotations

import sys
from typing import Any, Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from heli_msgs_py.param_file import ParameterError, config_dir, merge_parameter_files


def defaults_from(files: list[tuple[str, str]]) -> dict[str, Any]:
    """Flattened defaults of ``[(package, file.yaml), ...]``."""
    return merge_parameter_files([config_dir(pkg) / name for pkg, name in files])


def wall_timer(node, period_s: float, callback):
    """A timer on the steady (wall) clock: with use_sim_time, ROS-time timers would
    wait for /clock, which the plant only publishes once the loop runs."""
    from rclpy.clock import Clock, ClockType
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def make_executor():
    """EventsExecutor where rclpy has it (lower latency per hop), else SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except Exception:  # pragma: no cover - older rclpy
        return SingleThreadedExecutor()


def run_node(factory: Callable[[], Any], args=None) -> int:
    """Create the node, spin until it finishes or Ctrl-C, shut down cleanly; exit code of the node."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        try:
            node = factory()
        except (ParameterError, ParameterException) as exc:
            # A bad value (ours or rclpy's type/range check): say which and stop.
            print(f"error: {exc}", file=sys.stderr)
            return 2
        executor = make_executor()
        executor.add_node(node)
        done = getattr(node, "ready_to_exit", None) or (lambda: getattr(node, "finished", False))
        while rclpy.ok() and not done():
            executor.spin_once(timeout_sec=0.05)
        code = int(getattr(node, "exit_code", 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        shutdown(node)
    return code


def shutdown(node) -> None:
    """Destroy the node (if any) and shut rclpy down, tolerating a context already shut down by a signal."""
    if node is not None:
        try:
            node.destroy_node()
        except Exception:
            pass
    if rclpy.ok():
        rclpy.shutdown()
