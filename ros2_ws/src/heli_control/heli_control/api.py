"""Python API for notebooks and scripts: one offline run (``run``, the same as
``run_sil.sh --mode offline``) and a Monte Carlo campaign (``campaign``, the same as
``scripts/campaign.sh``).

Example::

    from heli_control.api import campaign, run
    r = run(controller="dobc", scenario="slalom", seed=1, duration_s=10.0)
    print(r.metrics["rms_pos_error_m"], r.result.x.shape)   # metrics.json content, time series
    table = campaign(runs=20, controllers=("dobc", "bsmc"), vary=("seed", "wind"), duration_s=5.0)
    # one dict per run (a results.csv row)
    print(table[0]["controller"], table[0]["rms_pos_error_m"])
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

# The campaign entry point, re-exported.
from heli_control.campaigns.runner import run_campaign as campaign  # noqa: F401
from heli_control.sim.config import RunConfig, default_parameter_files
from heli_control.sim.engines import simulate
from heli_control.sim.run_files import run_metrics, write_outputs
from heli_control.sim.run_result import RunResult


@dataclass
class Run:
    """An offline run: its configuration, time series (NED/FRD, SI) and metrics.json content."""

    config: RunConfig
    result: RunResult
    metrics: dict[str, Any]

    def save(self, out: str | Path) -> Path:
        """Write metrics.json and timeseries.npz to ``out``, as the command line does."""
        write_outputs(self.result, Path(out))
        return Path(out)


def make_config(params_files: Sequence[str | Path] = (), **overrides: Any) -> RunConfig:
    """RunConfig from the packages' YAML files, then ``params_files``, then keyword overrides
    (RunConfig field names: controller, variant, scenario, seed, duration_s, control_rate_hz,
    ...)."""
    return RunConfig.from_files([*default_parameter_files(), *params_files], **overrides)


def run(controller: str = "dobc", variant: str = "corrected", scenario: str = "slalom",
        seed: int = 0, duration_s: float = 25.0, control_rate_hz: float = 1000.0,
        disturbance: bool = True, params_files: Sequence[str | Path] = (),
        **overrides: Any) -> Run:
    """One offline closed-loop run; raises ParameterError for a bad configuration."""
    cfg = make_config(params_files, controller=controller, variant=variant, scenario=scenario,
                      seed=seed, duration_s=duration_s, control_rate_hz=control_rate_hz,
                      disturbance_enabled=disturbance, **overrides)
    res = simulate(cfg)
    return Run(cfg, res, run_metrics(res))
