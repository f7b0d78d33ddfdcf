"""What every node's ``main`` does: init, parameters from the YAML defaults, spin, clean
shutdown."""

from __future__ import annotations

import sys
from typing import Any, Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from heli_msgs_py.params.param_file import ParameterError, merge_parameter_files
from heli_msgs_py.params.stack_files import STACK_FILES, stack_file_paths


def defaults_from(files) -> dict[str, Any]:
    """Flattened defaults of ``[(package, file.yaml), ...]`` (a subset of STACK_FILES)."""
    return merge_parameter_files(stack_file_paths(files))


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


#: Sections of the stack's parameter files: a key in one of them that no file
#: declares is a typo, refused at start whichever node reads it.
STACK_SECTIONS = ("timing", "helicopter", "plant", "disturbance", "initial_state", "faults",
                  "controller", "dobc", "bsmc", "corrections", "reference", "safety", "setpoints")


def params_files_in(argv) -> list[str]:
    """The ``--params-file`` arguments of a ROS command line."""
    argv = list(argv or [])
    return [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--params-file"]


def where_defined(name: str, files: list[str], node_name: str | None) -> str:
    """' (in FILE)' for the last params file that sets ``name``, else ''."""
    from heli_msgs_py.params.param_file import load_parameter_file
    found = ""
    for f in files:
        try:
            if name in load_parameter_file(f, node_name):
                found = f
        except Exception:  # unreadable files were reported by rcl already
            pass
    return f" (in {found})" if found else ""


def check_overrides(node, files: list[str]) -> None:
    """Refuse keys of the stack's sections that no parameter file of the stack declares."""
    known = set(defaults_from(STACK_FILES))
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    bad = sorted(k for k in overrides if k.split(".", 1)[0] in STACK_SECTIONS and k not in known
                 and not node.has_parameter(k))
    if bad:
        where = where_defined(bad[0], files, node.get_name())
        raise ParameterError(f"unknown parameter(s) {', '.join(repr(b) for b in bad)}{where}: "
                             f"not in any of the stack's parameter files (typo?)")


def _explain(exc: Exception, files: list[str]) -> str:
    import re
    text = str(exc)
    m = (re.search(r"parameter '([^']+)'", text)
         or re.search(r"Parameter ([\w./]+) out of range", text))
    if m and files and " (in " not in text:
        text += where_defined(m.group(1), files, None)
    return text


def run_node(factory: Callable[[], Any], args=None) -> int:
    """Create the node, spin until it finishes or Ctrl-C, shut down cleanly; exit code of the node.

    Bad parameters stop the node at start with exit code 2 and one line naming
    the file, the key and the reason: a YAML syntax error, an unknown key of the
    stack's sections, a wrong type, a value out of range.
    """
    argv = sys.argv if args is None else args
    files = params_files_in(argv)
    try:
        rclpy.init(args=args)
    except Exception as exc:  # rcl's parse error of a --params-file (RCLError)
        if "params file" in str(exc) or "parse" in str(exc):
            print(f"error: invalid parameter file {' '.join(files) or '?'}: {exc}",
                  file=sys.stderr)
            return 2
        raise
    node = None
    code = 0
    try:
        try:
            node = factory()
            check_overrides(node, files)
        except (ParameterError, ParameterException) as exc:
            # A bad value (ours or rclpy's type/range check): say which and stop.
            print(f"error: {_explain(exc, files)}", file=sys.stderr)
            return 2
        executor = make_executor()
        executor.add_node(node)
        done = getattr(node, "ready_to_exit", None) or (lambda: getattr(node, "finished", False))
        profile = _profiler(node)
        try:
            while rclpy.ok() and not done():
                executor.spin_once(timeout_sec=0.05)
        finally:
            if profile is not None:
                profile()
        code = int(getattr(node, "exit_code", 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        shutdown(node)
    return code


def _profiler(node):
    """With HELI_PROFILE_DIR set, profile the spin loop (cProfile, callbacks included) and write
    DIR/<node name>.prof at the end: ``python -m pstats DIR/controller.prof``. None otherwise."""
    import os
    out = os.environ.get("HELI_PROFILE_DIR")
    if not out:
        return None
    import cProfile
    from pathlib import Path
    prof = cProfile.Profile()
    prof.enable()

    def stop():
        prof.disable()
        Path(out).mkdir(parents=True, exist_ok=True)
        prof.dump_stats(str(Path(out) / f"{node.get_name()}.prof"))
    return stop


def shutdown(node) -> None:
    """Destroy the node (if any) and shut rclpy down, tolerating a context a signal already shut
    down."""
    if node is not None:
        try:
            node.destroy_node()
        except Exception:
            pass
    if rclpy.ok():
        rclpy.shutdown()
