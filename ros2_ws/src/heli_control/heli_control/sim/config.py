"""Run configuration: Table 1, Table 2, variant and scenario, from the ROS parameters.

The parameters are declared by the packages' schemas: ``timing.*`` in
heli_msgs_py/params/timing.py; ``helicopter.*`` (Table 1), ``plant.*``, ``disturbance.*``,
``initial_state.*``, ``faults.*`` in heli_sim/physics/parameters.py; ``controller.*``,
``dobc.*`` (Table 2), ``bsmc.*``, ``corrections.*``, ``reference.*``, ``safety.*``,
``setpoints.*`` in heli_control/control/parameters.py. The defaults of :class:`RunConfig`
are theirs, and the parameter files generated from them (heli_msgs_py.params.stack_files
.STACK_FILES) hold the same values. Every value is checked; a bad one raises
:class:`ParameterError` naming it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar, Mapping

import numpy as np

from heli_control.control import trajectories
from heli_control.control.backstepping import Corrections, GuardRails
from heli_control.control.bsmc import BsmcGains, make_bsmc
from heli_control.control.disturbance_observer import DisturbanceObserver
from heli_control.control.dobc import DobcGains, make_dobc
from heli_control.control.parameters import (
    CONTROLLER,
    CONTROLLERS,
    DISCRETIZATIONS,
    SCENARIOS,
    STATE_SOURCES,
    VARIANTS,
)
from heli_control.control.setpoint_planner import SetpointLimits
from heli_control.control.trajectories import Hover, PaperSlalom, Trajectory, smooth_slalom
from heli_control.sim.waypoint_file import load_waypoints
from heli_msgs_py.params.param_file import (
    ParameterError,
    as_choice,
    merge_parameter_files,
)
from heli_msgs_py.params.ranges import Range
from heli_msgs_py.params.stack_files import stack_file_paths
from heli_msgs_py.params.timing import TIMING, TimingConfig
from heli_sim.numerics.integrator import HelicopterPlant
from heli_sim.physics.faults import FaultConfig
from heli_sim.physics.model import HelicopterParams
from heli_sim.physics.parameters import HELICOPTER
from heli_sim.physics.plant_config import PLANT_PREFIXES, PlantConfig
from heli_sim.physics.safety import MAX_TILT_RAD
from heli_sim.physics.sensors import SensorsConfig

#: PlantConfig's servo fields, RunConfig's with the prefix ``plant_``.
SERVO_FIELDS = ("servo_enabled", "servo_time_constant_s", "servo_rate_limit_rad_s",
                "servo_travel_rad")
CONTROL_PREFIXES = ("controller.", "dobc.", "bsmc.", "corrections.", "reference.", "safety.",
                    "setpoints.", "metrics.")

#: The controller's parameters: the defaults of everything RunConfig adds to the plant.
_YAML = CONTROLLER.defaults()


def default_parameter_files() -> list[Path]:
    """The stack's parameter files (heli_msgs_py.params.stack_files.STACK_FILES)."""
    return stack_file_paths()


def _yaml_corrections() -> Corrections:
    """The schema's ``corrections.*`` (the corrected variant's values)."""
    return Corrections(**{f.name: _YAML["corrections." + f.name] for f in fields(Corrections)})


@dataclass
class RunConfig:
    """Everything one closed-loop run needs. Defaults are the paper's Section 5.

    Each default is the schemas' (the controller's here, the timing's and the plant's
    through TimingConfig and PlantConfig); the few fields that are not parameters say so.
    """

    controller: str = _YAML["controller_type"]
    variant: str = _YAML["controller.variant"]
    discretization: str = _YAML["controller.discretization"]   # explicit | implicit
    state_source: str = _YAML["controller.state_source"]       # truth | estimate
    scenario: str = _YAML["reference.scenario"]
    seed: int = PlantConfig.seed
    duration_s: float = TimingConfig.duration_s
    control_rate_hz: float = TimingConfig.control_rate_hz
    integration_step_s: float = PlantConfig.integration_step_s
    disturbance_enabled: bool = PlantConfig.disturbance_enabled
    uncertainty_scale: float = PlantConfig.uncertainty_scale
    wind_scale: float = PlantConfig.wind_scale
    plant_params: HelicopterParams = field(default_factory=HelicopterParams)
    model_params: HelicopterParams | None = None   # not a parameter: the controller's model
    #                                                (None: the plant's Table 1)
    dobc_gains: DobcGains = field(default_factory=DobcGains)
    bsmc_gains: BsmcGains = field(default_factory=BsmcGains)
    corrections: Corrections = field(default_factory=_yaml_corrections)
    smooth_reference: bool = _YAML["corrections.smooth_reference"]   # C⁴ reference from the start
    reference_blend_width_s: float = _YAML["reference.blend_width_s"]
    reference_start_blend_s: float = _YAML["reference.start_blend_s"]
    hover_point_m: tuple[float, float, float] = _YAML["reference.hover_point_m"]   # circle, step
    scenario_size_m: float = _YAML["reference.size_m"]      # circle radius, figure-eight, step
    scenario_period_s: float = _YAML["reference.period_s"]  # circle/figure-eight period; step
    waypoints_file: str = _YAML["reference.waypoints_file"]  # YAML mission (ENU, see README)
    x0_position_m: tuple[float, float, float] = PlantConfig.x0_position_m
    x0_euler_rad: tuple[float, float, float] = PlantConfig.x0_euler_rad
    actuator_limit_rad: float = _YAML["controller.actuator_limit_rad"]   # 0 = no limit (paper)
    divergence_tilt_rad: float = _YAML["safety.divergence_tilt_rad"]
    divergence_position_m: float = _YAML["safety.divergence_position_m"]
    feasibility_check: bool = _YAML["safety.feasibility_check"]
    feasibility_max_tilt_rad: float = _YAML["safety.feasibility_max_tilt_rad"]
    metrics_from_s: float = 5.0        # not a parameter: metrics after the start transient
    chatter_cutoff_hz: float = _YAML["metrics.chatter_cutoff_hz"]
    chatter_window_s: float = _YAML["metrics.chatter_window_s"]
    setpoint_limits: SetpointLimits = field(default_factory=SetpointLimits)   # setpoints.*
    wire_roundtrip: bool = True        # not a parameter: signals through the ROS frame conversions
    plant_actuator_limits_enabled: bool = PlantConfig.actuator_limits_enabled   # heli_sim plant.*
    plant_actuator_limits_rad: tuple[float, float, float, float] = PlantConfig.actuator_limits_rad
    faults: FaultConfig = field(default_factory=FaultConfig)   # heli_sim/config/faults.yaml
    lost_speed_m_s: float = PlantConfig.lost_speed_m_s
    lost_distance_m: float = PlantConfig.lost_distance_m
    plant_servo_enabled: bool = PlantConfig.servo_enabled      # heli_sim/physics/servos.py
    plant_servo_time_constant_s: tuple[float, float, float, float] = (
        PlantConfig.servo_time_constant_s)
    plant_servo_rate_limit_rad_s: tuple[float, float, float, float] = (
        PlantConfig.servo_rate_limit_rad_s)
    plant_servo_travel_rad: tuple[float, float, float, float] = PlantConfig.servo_travel_rad
    sensors: SensorsConfig = field(default_factory=SensorsConfig)   # heli_sim/config/sensors.yaml

    #: Allowed values of the numeric settings: their parameters' (the command line checks the
    #: same).
    RANGES: ClassVar[dict[str, Range]] = {
        "seed": HELICOPTER["disturbance.seed"].allowed,
        "duration_s": TIMING["timing.duration_s"].allowed,
        "control_rate_hz": TIMING["timing.control_rate_hz"].allowed,
        "integration_step_s": HELICOPTER["plant.integration_step_s"].allowed,
    }

    def __post_init__(self) -> None:
        as_choice("controller", self.controller, CONTROLLERS)
        as_choice("variant", self.variant, VARIANTS)
        as_choice("discretization", self.discretization, DISCRETIZATIONS)
        as_choice("state_source", self.state_source, STATE_SOURCES)
        as_choice("scenario", self.scenario, SCENARIOS)
        for name, allowed in self.RANGES.items():
            allowed.check(name, getattr(self, name))

    @property
    def control_period_ns(self) -> int:
        """The control period in integer nanoseconds: sample k is stamped k·period_ns, as on the
        wire."""
        return int(round(1e9 / self.control_rate_hz))

    @property
    def control_period_s(self) -> float:
        return self.control_period_ns * 1e-9

    @property
    def sample_count(self) -> int:
        """Control samples of a run that completes: k = 0 .. duration / period."""
        return int(round(self.duration_s * 1e9 / self.control_period_ns)) + 1

    def sample_stamps_s(self) -> np.ndarray:
        """t_k (s) of every control sample: stamp k·period_ns, read as the nodes read it
        ((k·period_ns)·1e-9); what every offline engine samples the references at."""
        return (np.arange(self.sample_count, dtype=np.int64) * self.control_period_ns) * 1e-9

    def plant_config(self) -> PlantConfig:
        return PlantConfig(self.plant_params, self.integration_step_s, self.disturbance_enabled,
                           self.seed, self.uncertainty_scale, self.wind_scale, self.x0_position_m,
                           self.x0_euler_rad, self.plant_actuator_limits_enabled,
                           self.plant_actuator_limits_rad, self.faults, self.lost_speed_m_s,
                           self.lost_distance_m, self.plant_servo_enabled,
                           self.plant_servo_time_constant_s, self.plant_servo_rate_limit_rad_s,
                           self.plant_servo_travel_rad, self.sensors)

    @property
    def active_corrections(self) -> Corrections:
        return self.corrections if self.variant == "corrected" else Corrections()

    @property
    def active_discretization(self) -> str:
        """The laws' discretization flown: ``discretization``, but the paper variant's equations
        are integrated as a plain sampled loop would, explicitly."""
        return "explicit" if self.variant == "paper" else self.discretization

    @property
    def uses_smooth_reference(self) -> bool:
        return self.variant == "corrected" and self.smooth_reference

    def x0(self) -> np.ndarray:
        return self.plant_config().x0()

    def trajectory(self, x0: np.ndarray | None = None) -> Trajectory:
        """The reference the controller is given; the corrected one starts at ``x0`` (default:
        the initial state)."""
        x0 = self.x0() if x0 is None else x0
        start = np.array([*x0[0:3], x0[8]]) if self.uses_smooth_reference else None
        sb = self.reference_start_blend_s
        c, size, period = self.hover_point_m, self.scenario_size_m, self.scenario_period_s
        if self.scenario == "hover":
            return Hover(c, 0.0, start, sb)
        if self.scenario == "external":  # hold the start until an external setpoint arrives
            return Hover(tuple(x0[0:3]), float(x0[8]))
        if self.scenario == "circle":
            return trajectories.circle(c, size, period, start, sb)
        if self.scenario == "figure8":
            return trajectories.figure_eight(c, size, period, start, sb)
        if self.scenario == "step":
            return trajectories.step(c, (c[0] + size, c[1], c[2]), max(period / 4, sb), period / 4,
                                     start, sb)
        if self.scenario == "waypoints":
            return trajectories.waypoints(load_waypoints(self.waypoints_file), start, sb)
        if self.uses_smooth_reference:
            return smooth_slalom(start, self.reference_blend_width_s, self.reference_start_blend_s)
        return PaperSlalom()

    def paper_trajectory(self) -> Trajectory:
        """The raw reference of the scenario (eq. (95) for the slalom; the manoeuvre without start
        blend)."""
        if self.scenario == "slalom":
            return PaperSlalom()
        return replace(self, variant="paper").trajectory()

    def build_controller(self):
        """The DOBC or BSMC of this configuration, discretised at the control period."""
        h = self.control_period_s
        model = self.model_params or self.plant_params
        limit = self.actuator_limit_rad if self.actuator_limit_rad > 0 else None
        guards = GuardRails(max_abs_tilt_rad=min(self.divergence_tilt_rad, MAX_TILT_RAD))
        implicit = self.active_discretization == "implicit"
        if self.controller == "dobc":
            return make_dobc(model, self.dobc_gains, h, self.active_corrections, guards, limit,
                             implicit)
        return make_bsmc(model, self.dobc_gains, self.bsmc_gains, h, self.active_corrections,
                         guards, limit, implicit)

    def build_observer(self) -> DisturbanceObserver | None:
        """The observers (31)-(32) for the DOBC; None for the BSMC (d̂ = 0)."""
        if self.controller != "dobc":
            return None
        g = self.dobc_gains
        return DisturbanceObserver(self.model_params or self.plant_params, g.lam_v, g.alpha_v,
                                   g.lam_omega, g.alpha_omega, self.control_period_s,
                                   self.active_discretization == "implicit")

    def build(self) -> "RunParts":
        return RunParts(self.plant_config().build(), self.build_observer(),
                        self.build_controller(), self.paper_trajectory())

    # ------------------------------------------------------------------
    @classmethod
    def from_parameters(cls, params: Mapping[str, Any], **overrides: Any) -> "RunConfig":
        """Build from flattened ROS parameters (the stack's files merged), then apply
        ``overrides``."""
        known_prefixes = PLANT_PREFIXES + CONTROL_PREFIXES + ("timing.",)
        stray = [k for k in params
                 if not k.startswith(known_prefixes) and k != "controller_type"]
        if stray:
            raise ParameterError(f"unknown parameter(s): {', '.join(sorted(stray))}")
        kw: dict[str, Any] = {**_plant_fields(params), **_controller_fields(params),
                              **_reference_fields(params), **_safety_fields(params)}
        kw["setpoint_limits"] = SetpointLimits.from_parameters(params)
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def from_files(cls, paths=None, **overrides: Any) -> "RunConfig":
        paths = default_parameter_files() if paths is None else paths
        return cls.from_parameters(merge_parameter_files(paths), **overrides)

    def with_(self, **changes: Any) -> "RunConfig":
        return replace(self, **changes)


@dataclass
class RunParts:
    """The objects one run is made of, built from a RunConfig: plant, observer, controller and
    the paper's reference."""

    plant: HelicopterPlant
    observer: DisturbanceObserver | None
    controller: Any
    paper_trajectory: Trajectory


def _gains(cls, params: Mapping[str, Any], prefix: str):
    """A gains dataclass from ``prefix*``, each gain checked by its parameter."""
    return cls(**CONTROLLER.checked(params, prefix))


def _plant_fields(params: Mapping[str, Any]) -> dict[str, Any]:
    """RunConfig's fields from the plant's and the timing's parameters."""
    plant = PlantConfig.from_parameters(params)
    kw: dict[str, Any] = {
        "plant_params": plant.params, "integration_step_s": plant.integration_step_s,
        "disturbance_enabled": plant.disturbance_enabled, "seed": plant.seed,
        "uncertainty_scale": plant.uncertainty_scale, "wind_scale": plant.wind_scale,
        "x0_position_m": plant.x0_position_m, "x0_euler_rad": plant.x0_euler_rad,
        "plant_actuator_limits_enabled": plant.actuator_limits_enabled,
        "plant_actuator_limits_rad": plant.actuator_limits_rad, "faults": plant.faults,
        "lost_speed_m_s": plant.lost_speed_m_s, "lost_distance_m": plant.lost_distance_m,
        **{f"plant_{k}": getattr(plant, k) for k in SERVO_FIELDS}, "sensors": plant.sensors}
    timing = TimingConfig.from_parameters(params)
    kw["control_rate_hz"], kw["duration_s"] = timing.control_rate_hz, timing.duration_s
    return kw


def _controller_fields(params: Mapping[str, Any]) -> dict[str, Any]:
    """RunConfig's fields from controller_type, controller.*, dobc.*, bsmc.* and
    corrections.*."""
    kw: dict[str, Any] = {}
    if "controller_type" in params:
        kw["controller"] = CONTROLLER["controller_type"].check(params["controller_type"])
    kw.update(CONTROLLER.checked(params, "controller."))
    kw["dobc_gains"] = _gains(DobcGains, params, "dobc.")
    kw["bsmc_gains"] = _gains(BsmcGains, params, "bsmc.")
    corr = CONTROLLER.checked(params, "corrections.")
    if "smooth_reference" in corr:
        kw["smooth_reference"] = corr.pop("smooth_reference")
    kw["corrections"] = Corrections(**corr)
    return kw


def _reference_fields(params: Mapping[str, Any]) -> dict[str, Any]:
    """RunConfig's fields from reference.*."""
    renamed = {"size_m": "scenario_size_m", "period_s": "scenario_period_s",
               "blend_width_s": "reference_blend_width_s",
               "start_blend_s": "reference_start_blend_s"}
    return {renamed.get(k, k): v for k, v in CONTROLLER.checked(params, "reference.").items()}


def _safety_fields(params: Mapping[str, Any]) -> dict[str, Any]:
    """RunConfig's fields from safety.* and metrics.*."""
    return {**CONTROLLER.checked(params, "safety."), **CONTROLLER.checked(params, "metrics.")}
