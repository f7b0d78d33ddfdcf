"""Parameters shared by the observer, trajectory, controller, estimator and monitor nodes.

They declare every parameter of the stack's schemas (timing, Table 1 and faults: the
plant's, read-only here; Table 2, BSMC, corrections, reference, safety: the controller's),
and build the same :class:`RunConfig` as the offline simulator.
"""

from __future__ import annotations

from heli_control.control.parameters import CONTROLLER
from heli_control.sim.config import RunConfig
from heli_msgs_py.params.timing import TimingConfig
from heli_msgs_py.runtime.node_params import (
    current_values,
    declare_parameters,
    install_validator,
)
from heli_msgs_py.wire import topics
from heli_sim.nodes.plant_params import RUN_PARAMETERS


def validate(merged: dict) -> RunConfig:
    """The run configuration of a full parameter set (ParameterError if one is bad)."""
    return RunConfig.from_parameters(merged)


def declare_run_parameters(node, on_accept=None) -> tuple[RunConfig, TimingConfig, list[str]]:
    """Declare, read and validate; returns (run config, timing, parameter names)."""
    # Structure (mode, rates, model) is fixed for a run; gains and corrections may change
    # (the controller's schema says which).
    names = declare_parameters(node, (*RUN_PARAMETERS, *CONTROLLER), own=CONTROLLER)
    params = current_values(node, names)
    cfg = validate(params)
    timing = TimingConfig.from_parameters(params)
    install_validator(node, names, validate, on_accept)
    return cfg, timing, names


def state_topic(cfg: RunConfig) -> str:
    """The odometry the observer and the controller fly on: the plant's (``state_source``
    truth) or the estimator's (estimate)."""
    return topics.ODOMETRY_FILTERED if cfg.state_source == "estimate" else topics.ODOMETRY
