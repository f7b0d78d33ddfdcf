"""A run's sensor samples: what the plant node's sensors publish, from the recorded truth.

The sensors do not act on the flight, so an offline run samples them after it flew, from its
recorded state, the input the rotor flew (RunResult.u_flown) and the true disturbance, with
the rule the plant node applies as it flies (heli_sim.physics.sensors.sensor_state_derivative,
the plant's own Table 1 at each sample under the fault timeline): the same draws, the same
numbers, so an offline run's ``sensor_*`` columns of timeseries.npz are a lockstep bag's sensor
messages.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from heli_control.sim.run_result import RunResult
from heli_sim.physics.fault_schedule import FaultTimeline
from heli_sim.physics.sensors import SensorRecord, SensorSuite, sensor_state_derivative


def sensor_columns(result: RunResult) -> dict[str, np.ndarray]:
    """``sensor_<name>`` -> rows [stamp s, values] of each enabled sensor over the run
    (heli_sim.physics.sensors.SensorRecord); nothing when every sensor is off."""
    cfg = result.config
    suite = SensorSuite(cfg.sensors, cfg.control_rate_hz, cfg.plant_params.gravity_m_s2)
    if not suite.sensors:
        return {}
    period_ns = cfg.control_period_ns
    plant = cfg.plant_config()
    params, changes = plant.true_params, {}
    for change in FaultTimeline(cfg.faults, period_ns).changes:
        changes[change.k] = replace(plant, faults=change.config).true_params
    flown = result.u_flown if result.u_flown is not None else np.zeros((len(result.t), 4))
    record = SensorRecord()
    for k in range(len(result.t)):
        params = changes.get(k, params)
        if suite.due(k):
            xdot = sensor_state_derivative(params, result.x[k], flown[k], result.d_true[k])
            record.add(suite, k, period_ns, suite.sample(k, result.x[k], xdot))
    return {name: rows for name, rows in record.arrays().items()
            if name[len("sensor_"):] in suite.sensors}
