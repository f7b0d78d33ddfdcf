"""Exit statuses of the stack's executables: each status once, with when it is given.

The nodes, the player and the launcher return these; the table of docs/integration.md is
generated from :data:`BY_EXECUTABLE`, and tests/test_exit_status.py runs every row of it.
"""

from __future__ import annotations

#: Finished, or stopped on request (SIGINT, SIGTERM).
OK = 0
#: The work could not be done (a loop failed, a bag could not be written or read).
FAILED = 1
#: Bad arguments or parameters, refused at start with one line naming them.
BAD_ARGUMENTS = 2
#: Lockstep gave up: no command (or no peers at start) within ``timing.lockstep_timeout_s``.
LOCKSTEP_TIMEOUT = 3
#: The run monitor had no complete sample to write metrics from.
NOTHING_RECORDED = 4
#: The launcher's ``--timeout`` (wall time) was exceeded.
WALL_TIMEOUT = 124
#: Stopped on request before the end (the player, the launcher): 128 + SIGINT, as a shell says.
INTERRUPTED = 130

_NODE_STOP = (OK, "finished, or stopped by SIGINT or SIGTERM in any phase")
_NODE_PARAMETERS = (BAD_ARGUMENTS, "a bad parameter or parameter file at start")

#: executable -> ((status, when), ...), in the order of the documentation's table.
BY_EXECUTABLE: dict[str, tuple[tuple[int, str], ...]] = {
    "plant": (
        _NODE_STOP,
        (FAILED, "its realtime integration loop failed"),
        _NODE_PARAMETERS,
        (LOCKSTEP_TIMEOUT, "lockstep: no command, or not all its peers at start, within "
                           "timing.lockstep_timeout_s"),
    ),
    "observer": (_NODE_STOP, _NODE_PARAMETERS),
    "trajectory": (_NODE_STOP, _NODE_PARAMETERS),
    "controller": (_NODE_STOP, _NODE_PARAMETERS),
    "monitor": (
        _NODE_STOP,
        _NODE_PARAMETERS,
        (LOCKSTEP_TIMEOUT, "the plant reported a lockstep timeout (metrics.json is written)"),
        (NOTHING_RECORDED, "the run ended without one complete sample: no files written"),
    ),
    "visualization": (_NODE_STOP, _NODE_PARAMETERS),
    "recorder": (
        (OK, "stopped by SIGINT or SIGTERM: the bag is complete"),
        (FAILED, "the bag could not be written or finished (heli_bag repair recovers it)"),
        (BAD_ARGUMENTS, "a bad parameter: an existing bag without overwrite, an unwritable "
                        "path"),
    ),
    "foxglove_bridge": (
        _NODE_STOP,
        (BAD_ARGUMENTS, "a bad parameter, or its port cannot be opened"),
    ),
    "player": (
        (OK, "the bag was played to its end"),
        (FAILED, "the bag cannot be read, or a peer it waits for is not matched in time"),
        (BAD_ARGUMENTS, "bad arguments: a topic the bag does not have, a malformed --pace"),
        (INTERRUPTED, "stopped by SIGINT or SIGTERM before the end of the bag"),
    ),
    "launch_sil, scripts/run_sil.sh": (
        (OK, "the run completed (or the vehicle was lost: metrics.json says which)"),
        (FAILED, "no metrics written, the recording incomplete, or its analysis failed"),
        (BAD_ARGUMENTS, "bad arguments, or the recorder could not start"),
        (LOCKSTEP_TIMEOUT, "the monitor's: the plant timed out in lockstep"),
        (NOTHING_RECORDED, "the monitor's: no complete sample"),
        (WALL_TIMEOUT, "the run exceeded --timeout of wall time"),
        (INTERRUPTED, "stopped by SIGINT or SIGTERM (each node gets SIGINT, SIGTERM 5 s later, "
                      "SIGKILL 2 s after that; the recorder and the monitor 15 s)"),
    ),
}


def rows() -> list[tuple[str, int, str]]:
    """(executable, status, when) for every row of the table."""
    return [(exe, code, when) for exe, statuses in BY_EXECUTABLE.items()
            for code, when in statuses]
