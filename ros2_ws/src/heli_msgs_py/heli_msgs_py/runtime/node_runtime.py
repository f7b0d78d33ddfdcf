"""What every node's ``main`` does: init, parameters from the schemas and files, spin, clean
shutdown.

Stopping: SIGINT and SIGTERM, once or several times, are requests to stop (:class:`StopSignals`).
The node leaves its spin loop within one spin (50 ms), finishes what it was doing and exits 0:
no KeyboardInterrupt is ever raised, so none can surface in a callback ("Exception in 'timers'
callback") or inside rclpy's C++ code (an abort), and a second Ctrl-C, or a terminal's Ctrl-C
followed by the launch system's own SIGINT, is the same request again. SIGKILL is the only hard
stop.
"""

from __future__ import annotations

import gc
import signal
import sys
from typing import Any, Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from heli_msgs_py.params.param_file import ParameterError, merge_parameter_files
from heli_msgs_py.params.stack_files import STACK_FILES, stack_file_paths
from heli_msgs_py.runtime import early_stops, exit_status


class StopSignals:
    """SIGINT and SIGTERM recorded as requests to stop, instead of Python's KeyboardInterrupt and
    rclpy's own handlers (which shut the context down under the callbacks that are running).

    ``install()`` before ``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)``;
    then the spin loop ends when the object is true. ``received`` lists the signals in order
    (the recorder ends its drain on the second).
    """

    SIGNALS = early_stops.SIGNALS

    def __init__(self) -> None:
        self.received: list[int] = []

    def install(self) -> "StopSignals":
        for s in self.SIGNALS:
            signal.signal(s, self._on_signal)
        # then the requests the executable's entry point recorded while it was importing
        # (heli_msgs_py.runtime.early_stops), taken over once
        self.received[:0] = early_stops.RECEIVED
        early_stops.RECEIVED.clear()
        return self

    def _on_signal(self, signum, frame) -> None:
        self.received.append(signum)

    def ignore_from_now(self) -> None:
        """Ignore both signals to the end: called once the process has finished, so a signal
        arriving while the interpreter exits (which restores the default handlers it had
        replaced, but not an ignored one) cannot kill it and change its exit status."""
        for s in self.SIGNALS:
            signal.signal(s, signal.SIG_IGN)

    def __bool__(self) -> bool:
        return bool(self.received)

    def __len__(self) -> int:
        return len(self.received)

    def describe(self) -> str:
        """``SIGINT``, ``SIGINT x2``, ``SIGTERM``: the first signal and how many came."""
        name = signal.Signals(self.received[0]).name if self.received else "none"
        return name + (f" x{len(self.received)}" if len(self.received) > 1 else "")


def init_rclpy(args, stops: StopSignals) -> None:
    """``rclpy.init`` without its signal handlers, ``stops`` installed first."""
    from rclpy.signals import SignalHandlerOptions
    stops.install()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)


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
    """Refuse keys of the stack's sections (``dobc.*``, ...) that no parameter file of the stack
    declares: a typo, refused at start whichever node reads it."""
    known = set(defaults_from(STACK_FILES))
    sections = {k.split(".", 1)[0] for k in known if "." in k}
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    bad = sorted(k for k in overrides if k.split(".", 1)[0] in sections and k not in known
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


def start_node(factory: Callable[[], Any], args, stops: StopSignals):
    """``rclpy.init`` (``stops`` installed) and the node; ``(node, None)``, or ``(None, 2)``
    after one line on stderr naming the bad parameter file, key or value (rclpy then shut
    down again).

    Refused: a YAML syntax error, an unknown key of the stack's sections, a wrong type, a value
    out of range.
    """
    argv = sys.argv if args is None else args
    files = params_files_in(argv)
    try:
        init_rclpy(args, stops)
    except Exception as exc:  # rcl's parse error of a --params-file (RCLError)
        if "params file" in str(exc) or "parse" in str(exc):
            print(f"error: invalid parameter file {' '.join(files) or '?'}: {exc}",
                  file=sys.stderr)
            return None, exit_status.BAD_ARGUMENTS
        raise
    try:
        node = factory()
        check_overrides(node, files)
    except (ParameterError, ParameterException) as exc:
        # A bad value (ours or rclpy's type/range check): say which and stop.
        print(f"error: {_explain(exc, files)}", file=sys.stderr)
        shutdown(None)
        return None, exit_status.BAD_ARGUMENTS
    return node, None


def run_node(factory: Callable[[], Any], args=None) -> int:
    """Create the node, spin until it finishes or is asked to stop (SIGINT, SIGTERM: exit code 0),
    shut down cleanly; exit code of the node.

    Bad parameters stop the node at start with exit code 2 and one line naming
    the file, the key and the reason (:func:`start_node`).
    """
    stops = StopSignals()
    node, refused = start_node(factory, args, stops)
    if node is None:
        stops.ignore_from_now()
        return refused
    code = exit_status.OK
    try:
        executor = make_executor()
        executor.add_node(node)
        # What exists once the node is up (modules, parameters, the model) lives to the end: out
        # of the collector's full passes, which otherwise walk it again and again in a long run.
        gc.freeze()
        done = getattr(node, "ready_to_exit", None) or (lambda: getattr(node, "finished", False))
        profile = _profiler(node)
        try:
            while rclpy.ok() and not done() and not stops:
                executor.spin_once(timeout_sec=0.05)
        finally:
            if profile is not None:
                profile()
        if stops:
            node.get_logger().info(f"stopping on {stops.describe()}")
            # a node that keeps what it did (the monitor's files) finishes it now; more
            # signals meanwhile are the same request
            on_stop = getattr(node, "on_stop", None)
            if on_stop is not None:
                on_stop()
        code = exit_status.OK if stops else int(getattr(node, "exit_code", exit_status.OK))
    except ExternalShutdownException:
        code = exit_status.OK
    finally:
        shutdown(node)
        stops.ignore_from_now()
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
