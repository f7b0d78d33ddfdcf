"""``--keep-cpus-awake``: one busy SCHED_IDLE process per CPU, so that no CPU goes idle."""

from __future__ import annotations

import os
import subprocess
import sys


class CpusKeptAwake:
    """One busy process per CPU under SCHED_IDLE while in the ``with`` block, so no CPU ever goes
    idle: what the kernel's ``idle=poll`` (or a VM guest's cpuidle-haltpoll) does.

    On a virtual machine an idle virtual CPU halts, and the host wakes it on its next timer or
    interrupt when it gets to it: a loop that sleeps to its deadline then wakes late by up to
    milliseconds (docs/performance.md gives the idle loop's floor with and without these
    processes). SCHED_IDLE runs them only when nothing else wants the
    CPU, so they take no CPU from the stack, but they burn every idle cycle of the machine:
    ``--keep-cpus-awake`` only.
    """

    def __init__(self, count: int | None = None) -> None:
        self.count = count or os.cpu_count() or 1
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> "CpusKeptAwake":
        def lowest():
            try:
                os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
            except (OSError, AttributeError):
                os.nice(19)
        for _ in range(self.count):
            self.procs.append(subprocess.Popen(
                [sys.executable, "-c", "while True: pass"], preexec_fn=lowest,
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, start_new_session=True))
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.wait()
        self.procs = []
