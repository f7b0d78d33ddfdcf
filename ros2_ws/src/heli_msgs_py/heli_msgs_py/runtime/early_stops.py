"""Stop requests counted from an executable's first instant, before rclpy is even imported.

Importing rclpy, numpy and the stack takes most of a second; a Ctrl-C in that time would
otherwise raise KeyboardInterrupt somewhere in an import (a traceback) and a SIGTERM would kill
the process with no say. Each executable's entry point (``executables.py`` of each package)
catches both signals first, with nothing but the standard library, then imports its module;
:class:`heli_msgs_py.runtime.node_runtime.StopSignals` takes over the same list of requests, so
a signal that came during the imports stops the node as soon as it is up.
"""

from __future__ import annotations

import importlib
import signal

#: SIGINT and SIGTERM received so far, in order (shared with StopSignals).
RECEIVED: list[int] = []
SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _record(signum, frame) -> None:
    RECEIVED.append(signum)


def catch() -> None:
    """Record SIGINT and SIGTERM from now on instead of acting on them."""
    for s in SIGNALS:
        signal.signal(s, _record)


def run(module: str, function: str = "main") -> int:
    """Catch the stop signals, then import ``module`` and return ``module.function()``."""
    catch()
    return getattr(importlib.import_module(module), function)()
