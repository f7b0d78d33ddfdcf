"""``python -m heli_control.tools.fault_study``: docs/faults.md's fault table, one run per fault.

DOBC against BSMC on each fault of :data:`heli_control.sim.fault_catalogue.FAULTS`.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import FAULTS, config_for
from heli_control.sim.run_files import run_metrics


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=1, help="Delta seed (default 1)")
    ap.add_argument("--duration", type=float, default=25.0, help="simulated seconds (default 25)")
    ap.add_argument("--rate", type=float, default=1000.0, help="control rate Hz (default 1000)")
    ap.add_argument("--only", nargs="*", choices=list(FAULTS), help="faults to run (default: all)")
    ap.add_argument("--out", type=Path, default=None,
                    help="directory for <fault>_<controller>.json metrics")
    a = ap.parse_args(argv)
    rows = []
    for fault in a.only or list(FAULTS):
        cells = []
        for ctrl in ("dobc", "bsmc"):
            cfg = config_for(fault, ctrl, seed=a.seed, duration_s=a.duration,
                             control_rate_hz=a.rate)
            res = simulate(cfg)
            m = run_metrics(res)
            if a.out:
                a.out.mkdir(parents=True, exist_ok=True)
                (a.out / f"{fault}_{ctrl}.json").write_text(json.dumps(m, indent=2))
            rms = m.get("rms_pos_error_m")
            cells.append(f"{rms * 1e3:.1f} mm" if rms is not None and math.isfinite(rms) else "-")
            cells.append(res.end_reason.split(" at t=")[0]
                         + (f" ({res.t[-1]:.2f} s)" if res.end_reason != "completed" else ""))
        rows.append(f"| {fault} | {FAULTS[fault][1]} | " + " | ".join(cells) + " |")
        print(rows[-1], flush=True)
    print("\n| fault | what the stack does | DOBC RMS | DOBC end | BSMC RMS | BSMC end |"
          "\n|---|---|---|---|---|---|")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
