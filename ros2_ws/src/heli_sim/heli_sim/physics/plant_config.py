"""Plant configuration from ROS parameters: ``helicopter.*``, ``plant.*``, ``disturbance.*``,
``initial_state.*``, ``faults.*``.

Shared by the plant node and the offline simulator, so both build the same plant
from the same file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, ClassVar, Mapping

import numpy as np

from heli_msgs_py.params.param_file import (
    ParameterError,
    as_bool,
    as_vector,
    check_unknown,
)
from heli_msgs_py.params.ranges import NON_NEGATIVE, NON_NEGATIVE_INT, POSITIVE, Range
from heli_msgs_py.params.stack_files import yaml_defaults
from heli_sim.numerics.integrator import HelicopterPlant
from heli_sim.physics.disturbance import CompoundedDisturbance
from heli_sim.physics.faults import DisturbanceWithGust, FaultConfig, Gust
from heli_sim.physics.model import (
    INITIAL_EULER_RAD,
    INITIAL_POSITION_M,
    HelicopterParams,
    initial_state,
)
from heli_sim.physics.safety import DEFAULT_MAX_DISTANCE_M, DEFAULT_MAX_SPEED_M_S, vehicle_lost

PLANT_PREFIXES = ("helicopter.", "plant.", "disturbance.", "initial_state.", "faults.")

_YAML = yaml_defaults("heli_sim", "helicopter.yaml")


def section(params: Mapping[str, Any], prefix: str, known) -> dict[str, Any]:
    """The ``prefix.*`` entries without the prefix; unknown names are refused."""
    sec = {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix)}
    check_unknown(sec, set(known), where=f"'{prefix}*': ")
    return sec


@dataclass(frozen=True)
class PlantConfig:
    """The plant's parameters (helicopter.yaml, faults.yaml): model, integration, disturbance and
    faults.

    The defaults are helicopter.yaml's and faults.yaml's.
    """

    params: HelicopterParams = field(default_factory=HelicopterParams)
    integration_step_s: float = _YAML["plant.integration_step_s"]
    disturbance_enabled: bool = _YAML["disturbance.enabled"]
    seed: int = _YAML["disturbance.seed"]
    uncertainty_scale: float = _YAML["disturbance.uncertainty_scale"]
    wind_scale: float = _YAML["disturbance.wind_scale"]
    x0_position_m: tuple[float, float, float] = INITIAL_POSITION_M
    x0_euler_rad: tuple[float, float, float] = INITIAL_EULER_RAD
    actuator_limits_enabled: bool = _YAML["plant.actuator_limits_enabled"]
    actuator_limits_rad: tuple[float, float, float, float] = _YAML["plant.actuator_limits_rad"]
    faults: FaultConfig = field(default_factory=FaultConfig)
    lost_speed_m_s: float = DEFAULT_MAX_SPEED_M_S       # vehicle lost beyond this speed
    lost_distance_m: float = DEFAULT_MAX_DISTANCE_M     # ... or this distance from the origin

    #: Allowed values of the numeric parameters (the command line checks the same).
    RANGES: ClassVar[dict[str, Range]] = {
        "plant.integration_step_s": POSITIVE, "plant.lost_speed_m_s": POSITIVE,
        "plant.lost_distance_m": POSITIVE, "disturbance.seed": NON_NEGATIVE_INT,
        "disturbance.uncertainty_scale": NON_NEGATIVE, "disturbance.wind_scale": NON_NEGATIVE}

    @classmethod
    def _checked(cls, sec: Mapping[str, Any], prefix: str, names) -> dict[str, Any]:
        """The entries ``names`` of ``sec`` present, each checked against its range."""
        return {k: cls.RANGES[prefix + k].check(prefix + k, sec[k]) for k in names if k in sec}

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> "PlantConfig":
        kw: dict[str, Any] = {"params": HelicopterParams.from_parameters(params, "helicopter.")}
        sec = section(params, "plant.", {"integration_step_s", "actuator_limits_enabled",
                                         "actuator_limits_rad", "lost_speed_m_s",
                                         "lost_distance_m"})
        kw.update(cls._checked(sec, "plant.",
                               ("lost_speed_m_s", "lost_distance_m", "integration_step_s")))
        if "actuator_limits_enabled" in sec:
            kw["actuator_limits_enabled"] = as_bool("plant.actuator_limits_enabled",
                                                    sec["actuator_limits_enabled"])
        if "actuator_limits_rad" in sec:
            kw["actuator_limits_rad"] = tuple(as_vector("plant.actuator_limits_rad",
                                                        sec["actuator_limits_rad"], 4,
                                                        positive=True))
        kw["faults"] = FaultConfig.from_parameters(params)
        sec = section(params, "disturbance.",
                      {"enabled", "seed", "uncertainty_scale", "wind_scale"})
        if "enabled" in sec:
            kw["disturbance_enabled"] = as_bool("disturbance.enabled", sec["enabled"])
        kw.update(cls._checked(sec, "disturbance.", ("seed", "uncertainty_scale", "wind_scale")))
        sec = section(params, "initial_state.", {"position_m", "euler_rad"})
        if "position_m" in sec:
            kw["x0_position_m"] = tuple(as_vector("initial_state.position_m", sec["position_m"],
                                                  3))
        if "euler_rad" in sec:
            e = as_vector("initial_state.euler_rad", sec["euler_rad"], 3)
            if abs(e[0]) >= math.pi / 2 or abs(e[1]) >= math.pi / 2:
                raise ParameterError("parameter 'initial_state.euler_rad': |roll|, |pitch| must "
                                     "be < pi/2 (Assumption 5)")
            kw["x0_euler_rad"] = tuple(e)
        return cls(**kw)

    def x0(self):
        return initial_state(self.x0_position_m, self.x0_euler_rad)

    def disturbance(self):
        """d(t, x) the plant integrates: Section 5's d, plus the gust of ``faults`` if one is
        on."""
        base = CompoundedDisturbance.from_seed(self.seed, self.disturbance_enabled,
                                               self.uncertainty_scale, self.wind_scale)
        if self.faults.gust_type == "none":
            return base
        return DisturbanceWithGust(base, Gust(self.faults))

    @property
    def actuator_limits(self) -> np.ndarray | None:
        """|δ| limits (4,) the plant clamps to, or None when limits are off."""
        if not self.actuator_limits_enabled:
            return None
        return np.asarray(self.actuator_limits_rad, dtype=float)

    def lost(self, x, max_tilt_rad: float | None = None) -> str | None:
        """Why the state x means a lost vehicle (attitude, speed, distance bounds), or None."""
        if max_tilt_rad is None:
            return vehicle_lost(x, max_speed_m_s=self.lost_speed_m_s,
                                max_distance_m=self.lost_distance_m)
        return vehicle_lost(x, max_tilt_rad, self.lost_speed_m_s, self.lost_distance_m)

    @property
    def true_params(self) -> HelicopterParams:
        """The plant's own Table 1: the nominal one scaled by the model-mismatch fault."""
        f = self.faults
        if f.plant_mass_factor == 1.0 and f.plant_inertia_factor == 1.0:
            return self.params
        return self.params.scaled(f.plant_mass_factor, f.plant_inertia_factor)

    def build(self) -> HelicopterPlant:
        """The plant: its own Table 1 (model mismatch), d(t, x) with the gust, x0, RK4 step."""
        return HelicopterPlant(self.true_params, self.disturbance(), self.x0(),
                               self.integration_step_s)
