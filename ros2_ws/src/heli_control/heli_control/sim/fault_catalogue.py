"""The fault catalogue's runs: the faults of docs/faults.md's table, one run per fault.

The entries of :data:`FAULTS` (heli_sim/physics/fault_catalogue.py) are sets of ``faults.*``
parameters (see heli_sim/config/faults.yaml); the same dictionaries feed the fault-injection
tests of the node graph. ``python -m heli_control.tools.fault_study`` flies
each, DOBC against BSMC, prints the markdown table and writes one metrics.json
per run under ``--out``.
"""

from __future__ import annotations

from collections.abc import Sequence

from heli_control.sim.config import RunConfig
from heli_sim.physics.fault_catalogue import FAULTS, parse_schedule, split_entries
from heli_sim.physics.faults import FaultConfig

__all__ = ["FAULTS", "config_for", "fault_config", "fault_parameters"]


def fault_parameters(faults: Sequence[str]) -> dict:
    """The ``faults.*`` parameters (without the prefix) of the catalogue entries ``faults``
    (``--fault``, each ``NAME[@START[-END]]``): a ``NAME``'s parameters, and ``schedule`` with
    the windowed ones (:func:`fault_config`); ValueError naming a bad entry."""
    cfg = fault_config(" ".join(faults) or "none")
    whole_run = {k for f in faults if "@" not in f for k in FAULTS[f.split("@")[0]][0]}
    out = {k: getattr(cfg, k) for k in sorted(whole_run)}
    if cfg.schedule:
        out["schedule"] = cfg.schedule
    return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}


def fault_config(fault: str) -> FaultConfig:
    """faults.yaml's defaults with ``fault``: catalogue entries separated by spaces or commas
    (``none``: no fault). A ``NAME`` sets the fault's parameters for the whole run (a gust or a
    stuck actuator at its own times); a ``NAME@START[-END]`` goes on the schedule, switched on
    and off at those times (heli_sim.physics.fault_schedule)."""
    if fault == "none":
        return FaultConfig()
    whole_run, timed = {}, []
    for window, text in zip(parse_schedule(fault), split_entries(fault)):  # ValueError if bad
        if "@" in text:
            timed.append(text)
        else:
            whole_run.update(FAULTS[window.name][0])
    return FaultConfig.from_parameters({**{f"faults.{k}": v for k, v in whole_run.items()},
                                        "faults.schedule": " ".join(timed)})


def config_for(fault: str, controller: str, **overrides) -> RunConfig:
    """The stack's run with the catalogue's ``fault``, flown by ``controller``."""
    return RunConfig.from_files(controller=controller, faults=fault_config(fault), **overrides)
