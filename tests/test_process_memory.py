"""process_memory.retain_freed_memory: a process's later runs fault in no fresh page.

Each case runs in a process of its own (the setting is process-wide): three "runs" allocate the
11 MB of arrays a 25 s, 1 kHz run returns, each while the previous one is still held (as a
loop ``result = simulate(...)`` does), then six more are counted.
"""

import json
import subprocess
import sys

ALLOCATE_RUNS = """
import json, resource, sys
import numpy as np
from heli_control.sim.process_memory import retain_freed_memory
retained = retain_freed_memory() if sys.argv[1] == "retain" else None
def run():   # x, u, d, d_hat, virtual, reference, raw reference of 25 001 samples
    return [np.ones((25001, w)) for w in (12, 4, 6, 6, 4, 12, 12)]
r = run(); r = run(); r = run()
faults = []
for _ in range(6):
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    r = run()
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
print(json.dumps({"retained": retained, "faults": faults}))
"""
PAGES_PER_RUN = 25001 * 56 * 8 // 4096      # 2734 pages of 4 KiB


def _faults(mode: str) -> dict:
    out = subprocess.run([sys.executable, "-c", ALLOCATE_RUNS, mode], capture_output=True,
                         text=True, check=True, timeout=120)
    return json.loads(out.stdout)


def test_later_runs_fault_in_no_page():
    default, retained = _faults("default"), _faults("retain")
    # glibc's defaults: every other run maps its arrays afresh (the freed ones were unmapped)
    assert max(default["faults"]) >= 0.9 * PAGES_PER_RUN, default
    assert retained["retained"] is True
    assert max(retained["faults"]) < 0.02 * PAGES_PER_RUN, retained
