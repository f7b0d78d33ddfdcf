"""Plant configuration from ROS parameters: ``helicopter.*``, ``plant.*``, ``disturbance.*``,
``initial_state.*``, ``faults.*``.

Shared by the plant node and the offline simulator, so both build the same plant
from the same file.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any, Mapping

import numpy as np

from heli_msgs_py.params.param_file import ParameterError
from heli_sim.numerics.integrator import HelicopterPlant
from heli_sim.physics.disturbance import CompoundedDisturbance
from heli_sim.physics.fault_schedule import fault_sets, initial_faults
from heli_sim.physics.faults import DisturbanceWithGust, FaultConfig, Gust
from heli_sim.physics.model import (
    INITIAL_EULER_RAD,
    INITIAL_POSITION_M,
    HelicopterParams,
    initial_state,
)
from heli_sim.physics.parameters import HELICOPTER
from heli_sim.physics.safety import DEFAULT_MAX_DISTANCE_M, DEFAULT_MAX_SPEED_M_S, vehicle_lost
from heli_sim.physics.sensors import SensorsConfig
from heli_sim.physics.servos import servos_move_in

PLANT_PREFIXES = ("helicopter.", "plant.", "disturbance.", "initial_state.", "faults.",
                  "sensors.")

_DEFAULTS = HELICOPTER.defaults()


@dataclass(frozen=True)
class PlantConfig:
    """The plant's parameters (helicopter.yaml, faults.yaml): model, integration, disturbance and
    faults.

    The defaults and checks are the schema's (heli_sim/physics/parameters.py: HELICOPTER,
    FAULTS).
    """

    params: HelicopterParams = field(default_factory=HelicopterParams)
    integration_step_s: float = _DEFAULTS["plant.integration_step_s"]
    disturbance_enabled: bool = _DEFAULTS["disturbance.enabled"]
    seed: int = _DEFAULTS["disturbance.seed"]
    uncertainty_scale: float = _DEFAULTS["disturbance.uncertainty_scale"]
    wind_scale: float = _DEFAULTS["disturbance.wind_scale"]
    x0_position_m: tuple[float, float, float] = INITIAL_POSITION_M
    x0_euler_rad: tuple[float, float, float] = INITIAL_EULER_RAD
    actuator_limits_enabled: bool = _DEFAULTS["plant.actuator_limits_enabled"]
    actuator_limits_rad: tuple[float, float, float, float] = _DEFAULTS["plant.actuator_limits_rad"]
    faults: FaultConfig = field(default_factory=FaultConfig)
    lost_speed_m_s: float = DEFAULT_MAX_SPEED_M_S       # vehicle lost beyond this speed
    lost_distance_m: float = DEFAULT_MAX_DISTANCE_M     # ... or this distance from the origin
    servo_enabled: bool = _DEFAULTS["plant.servo_enabled"]     # heli_sim/physics/servos.py
    servo_time_constant_s: tuple[float, float, float, float] = (
        _DEFAULTS["plant.servo_time_constant_s"])
    servo_rate_limit_rad_s: tuple[float, float, float, float] = (
        _DEFAULTS["plant.servo_rate_limit_rad_s"])
    servo_travel_rad: tuple[float, float, float, float] = _DEFAULTS["plant.servo_travel_rad"]
    #: the vehicle's sensors (sensors.yaml; heli_sim/physics/sensors.py)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> "PlantConfig":
        """From flattened parameters (``helicopter.*``, ``plant.*``, ``disturbance.*``,
        ``initial_state.*``, ``faults.*``; other names are ignored), each checked."""
        plant = HELICOPTER.checked(params, "plant.")
        disturbance = HELICOPTER.checked(params, "disturbance.")
        x0 = HELICOPTER.checked(params, "initial_state.")
        euler = x0.get("euler_rad", INITIAL_EULER_RAD)
        if abs(euler[0]) >= math.pi / 2 or abs(euler[1]) >= math.pi / 2:
            raise ParameterError("parameter 'initial_state.euler_rad': |roll|, |pitch| must "
                                 "be < pi/2 (Assumption 5)")
        renamed = {"enabled": "disturbance_enabled", "position_m": "x0_position_m",
                   "euler_rad": "x0_euler_rad"}
        return cls(params=HelicopterParams.from_parameters(params),
                   faults=FaultConfig.from_parameters(params),
                   sensors=SensorsConfig.from_parameters(params),
                   **{renamed.get(k, k): v for k, v in {**plant, **disturbance, **x0}.items()})

    def x0(self):
        return initial_state(self.x0_position_m, self.x0_euler_rad)

    def disturbance(self):
        """d(t, x) the plant integrates: Section 5's d, plus the gust of ``faults`` if one is
        on."""
        base = CompoundedDisturbance.from_seed(self.seed, self.disturbance_enabled,
                                               self.uncertainty_scale, self.wind_scale)
        faults = initial_faults(self.faults)
        if faults.gust_type == "none":
            return base
        return DisturbanceWithGust(base, Gust(faults))

    @property
    def servos_on(self) -> bool:
        """True when the plant's servos move as servos (``plant.servo_enabled`` or a servo
        fault, at some time of the fault schedule): their positions are then published and
        recorded."""
        return servos_move_in(self, fault_sets(self.faults))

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
        """The plant's own Table 1: the nominal one scaled by the model-mismatch fault (at
        sample 0 of the fault schedule)."""
        f = initial_faults(self.faults)
        if f.plant_mass_factor == 1.0 and f.plant_inertia_factor == 1.0:
            return self.params
        return self.params.scaled(f.plant_mass_factor, f.plant_inertia_factor)

    def build(self) -> HelicopterPlant:
        """The plant: its own Table 1 (model mismatch), d(t, x) with the gust, x0, RK4 step,
        with the faults of sample 0 of its schedule."""
        return HelicopterPlant(self.true_params, self.disturbance(), self.x0(),
                               self.integration_step_s)

    def switch_faults(self, plant: HelicopterPlant, faults: FaultConfig) -> None:
        """``plant`` flies with ``faults`` from now on: its Table 1 (model mismatch) and
        d(t, x) with the gust (a fault timeline's change)."""
        now = replace(self, faults=faults)
        plant.params, plant.disturbance = now.true_params, now.disturbance()
