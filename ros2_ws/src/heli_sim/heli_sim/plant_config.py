"""Plant configuration from ROS parameters: ``helicopter.*``, ``plant.*``, ``disturbance.*``, ``initial_state.*``.

Shared by the plant node and the offline simulator, so both build the same plant
from the same file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from heli_msgs_py.param_file import ParameterError, as_bool, as_float, as_int, as_vector, check_unknown
from heli_sim.disturbance import CompoundedDisturbance
from heli_sim.integrator import HelicopterPlant
from heli_sim.model import HelicopterParams, initial_state

PLANT_PREFIXES = ("helicopter.", "plant.", "disturbance.", "initial_state.")


def section(params: Mapping[str, Any], prefix: str, known) -> dict[str, Any]:
    """The ``prefix.*`` entries without the prefix; unknown names are refused."""
    sec = {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix)}
    check_unknown(sec, set(known), where=f"'{prefix}*': ")
    return sec


@dataclass(frozen=True)
class PlantConfig:
    params: HelicopterParams = field(default_factory=HelicopterParams)
    integration_step_s: float = 1e-3
    disturbance_enabled: bool = True
    seed: int = 0
    uncertainty_scale: float = 1.0
    wind_scale: float = 1.0
    x0_position_m: tuple[float, float, float] = (8.0, 2.0, 1.0)
    x0_euler_rad: tuple[float, float, float] = (0.0, 0.0, 0.2)

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> "PlantConfig":
        kw: dict[str, Any] = {"params": HelicopterParams.from_parameters(params, "helicopter.")}
        sec = section(params, "plant.", {"integration_step_s"})
        if "integration_step_s" in sec:
            kw["integration_step_s"] = as_float("plant.integration_step_s", sec["integration_step_s"], positive=True)
        sec = section(params, "disturbance.", {"enabled", "seed", "uncertainty_scale", "wind_scale"})
        if "enabled" in sec:
            kw["disturbance_enabled"] = as_bool("disturbance.enabled", sec["enabled"])
        if "seed" in sec:
            kw["seed"] = as_int("disturbance.seed", sec["seed"], minimum=0)
        for k in ("uncertainty_scale", "wind_scale"):
            if k in sec:
                kw[k] = as_float("disturbance." + k, sec[k], nonnegative=True)
        sec = section(params, "initial_state.", {"position_m", "euler_rad"})
        if "position_m" in sec:
            kw["x0_position_m"] = tuple(as_vector("initial_state.position_m", sec["position_m"], 3))
        if "euler_rad" in sec:
            e = as_vector("initial_state.euler_rad", sec["euler_rad"], 3)
            if abs(e[0]) >= math.pi / 2 or abs(e[1]) >= math.pi / 2:
                raise ParameterError("parameter 'initial_state.euler_rad': |roll|, |pitch| must be < pi/2 "
                                     "(Assumption 5)")
            kw["x0_euler_rad"] = tuple(e)
        return cls(**kw)

    def x0(self):
        return initial_state(self.x0_position_m, self.x0_euler_rad)

    def disturbance(self) -> CompoundedDisturbance:
        return CompoundedDisturbance.from_seed(self.seed, self.disturbance_enabled, self.uncertainty_scale,
                                               self.wind_scale)

    def build(self) -> HelicopterPlant:
        return HelicopterPlant(self.params, self.disturbance(), self.x0(), self.integration_step_s)
