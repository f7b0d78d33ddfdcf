"""One source for each default: the dataclasses agree with the YAML files the nodes declare.

Every field of every configuration dataclass is enumerated: a field added later is checked
too (or must be listed here as not a parameter, with the reason).
"""

import ast
from dataclasses import MISSING, fields, is_dataclass
import math
from pathlib import Path

import numpy as np
import pytest

from heli_control.control.backstepping import Corrections, GuardRails
from heli_control.control.bsmc import BsmcGains
from heli_control.control.dobc import DobcGains
from heli_control.control.setpoint_planner import SetpointLimits
from heli_control.sim.config import SERVO_FIELDS, RunConfig, default_parameter_files
from heli_msgs_py.params.param_file import merge_parameter_files
from heli_msgs_py.params.stack_files import PLANT_FILES, STACK_FILES, stack_file_paths
from heli_msgs_py.params.timing import TimingConfig
from heli_sim.physics.faults import FaultConfig
from heli_sim.physics.model import HelicopterParams, initial_state
from heli_sim.physics.plant_config import PlantConfig
from heli_sim.physics.safety import MAX_TILT_RAD, vehicle_lost
from heli_sim.physics.sensors import SENSOR_NAMES, SensorsConfig

SRC = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"
YAML = merge_parameter_files(stack_file_paths())

#: Dataclasses whose fields are the parameters of one section, named alike.
SECTIONS = [(HelicopterParams, "helicopter."), (TimingConfig, "timing."), (DobcGains, "dobc."),
            (BsmcGains, "bsmc."), (FaultConfig, "faults."), (SetpointLimits, "setpoints.")]

#: A field made of a whole section: compared with what from_parameters builds from the files.
NESTED = "nested"

PLANT_CONFIG = {
    "params": NESTED, "faults": NESTED, "sensors": NESTED,
    "integration_step_s": "plant.integration_step_s",
    "actuator_limits_enabled": "plant.actuator_limits_enabled",
    "actuator_limits_rad": "plant.actuator_limits_rad",
    "lost_speed_m_s": "plant.lost_speed_m_s", "lost_distance_m": "plant.lost_distance_m",
    **{f: f"plant.{f}" for f in SERVO_FIELDS},
    "disturbance_enabled": "disturbance.enabled", "seed": "disturbance.seed",
    "uncertainty_scale": "disturbance.uncertainty_scale",
    "wind_scale": "disturbance.wind_scale",
    "x0_position_m": "initial_state.position_m", "x0_euler_rad": "initial_state.euler_rad",
}

#: Fields of RunConfig that are no parameter of any file, and why.
RUN_CONFIG_NOT_PARAMETERS = {
    "model_params": "the controller's own model (None: the plant's Table 1)",
    "metrics_from_s": "the metrics window of the offline tools",
    "wire_roundtrip": "a switch of the offline engines",
}

RUN_CONFIG = {
    "controller": "controller_type", "variant": "controller.variant",
    "discretization": "controller.discretization", "state_source": "controller.state_source",
    "chatter_cutoff_hz": "metrics.chatter_cutoff_hz",
    "chatter_window_s": "metrics.chatter_window_s",
    "actuator_limit_rad": "controller.actuator_limit_rad",
    "scenario": "reference.scenario", "reference_blend_width_s": "reference.blend_width_s",
    "reference_start_blend_s": "reference.start_blend_s",
    "hover_point_m": "reference.hover_point_m", "scenario_size_m": "reference.size_m",
    "scenario_period_s": "reference.period_s", "waypoints_file": "reference.waypoints_file",
    "smooth_reference": "corrections.smooth_reference",
    "divergence_tilt_rad": "safety.divergence_tilt_rad",
    "divergence_position_m": "safety.divergence_position_m",
    "feasibility_check": "safety.feasibility_check",
    "feasibility_max_tilt_rad": "safety.feasibility_max_tilt_rad",
    "duration_s": "timing.duration_s", "control_rate_hz": "timing.control_rate_hz",
    "seed": "disturbance.seed", "integration_step_s": "plant.integration_step_s",
    "disturbance_enabled": "disturbance.enabled",
    "uncertainty_scale": "disturbance.uncertainty_scale",
    "wind_scale": "disturbance.wind_scale",
    "x0_position_m": "initial_state.position_m", "x0_euler_rad": "initial_state.euler_rad",
    "plant_actuator_limits_enabled": "plant.actuator_limits_enabled",
    "plant_actuator_limits_rad": "plant.actuator_limits_rad",
    "lost_speed_m_s": "plant.lost_speed_m_s", "lost_distance_m": "plant.lost_distance_m",
    **{f"plant_{f}": f"plant.{f}" for f in SERVO_FIELDS},
    "plant_params": NESTED, "dobc_gains": NESTED, "bsmc_gains": NESTED,
    "corrections": NESTED, "setpoint_limits": NESTED, "faults": NESTED, "sensors": NESTED,
}


def default_of(f):
    assert f.default is not MISSING or f.default_factory is not MISSING, f"{f.name}: no default"
    return f.default if f.default is not MISSING else f.default_factory()


def flat(value):
    """Lists and nested tuples as one flat tuple (b_matrix is a 3x4 in code, 12 in YAML)."""
    if isinstance(value, (list, tuple)):
        return tuple(v for item in value for v in flat(item))
    return (value,)


def assert_same(what, default, in_yaml):
    assert flat(default) == flat(in_yaml), f"{what}: default {default!r}, YAML {in_yaml!r}"
    kinds = {type(v) is bool for v in flat(default) + flat(in_yaml)}
    assert len(kinds) <= 1, f"{what}: a bool on one side only ({default!r}, {in_yaml!r})"


@pytest.mark.parametrize("cls,prefix", SECTIONS, ids=[c.__name__ for c, _ in SECTIONS])
def test_section_dataclass_defaults_are_the_yaml(cls, prefix):
    params = [f for f in fields(cls) if f.init]
    in_yaml = {k[len(prefix):]: v for k, v in YAML.items() if k.startswith(prefix)}
    assert sorted(f.name for f in params) == sorted(in_yaml), "fields and YAML keys differ"
    for f in params:
        assert_same(f"{cls.__name__}.{f.name}", default_of(f), in_yaml[f.name])


@pytest.mark.parametrize("cls,mapping,not_parameters", [
    (PlantConfig, PLANT_CONFIG, {}),
    (RunConfig, RUN_CONFIG, RUN_CONFIG_NOT_PARAMETERS),
], ids=["PlantConfig", "RunConfig"])
def test_config_defaults_are_the_yaml(cls, mapping, not_parameters):
    built = cls.from_parameters(YAML)
    names = {f.name for f in fields(cls) if f.init}
    unclassified = names - set(mapping) - set(not_parameters)
    assert not unclassified, f"new field(s) {sorted(unclassified)}: map them to their YAML key"
    assert not (set(mapping) | set(not_parameters)) - names, "the mapping names a lost field"
    for f in fields(cls):
        if f.name not in mapping:
            continue
        default = default_of(f)
        if mapping[f.name] == NESTED:
            assert is_dataclass(default)
            assert default == getattr(built, f.name), f"{cls.__name__}.{f.name}"
        else:
            assert_same(f"{cls.__name__}.{f.name}", default, YAML[mapping[f.name]])


def test_every_yaml_parameter_reaches_the_run_config():
    """Every key of the stack's files is a dataclass field (SECTIONS) or mapped above."""
    covered = {prefix + f.name for cls, prefix in SECTIONS for f in fields(cls) if f.init}
    covered |= {k for k in RUN_CONFIG.values() if k != NESTED}
    covered |= {"corrections." + f.name for f in fields(Corrections)}
    covered |= {"sensors.seed"} | {f"sensors.{name}.{f.name}" for name in SENSOR_NAMES
                                   for f in fields(getattr(SensorsConfig(), name))}
    assert sorted(set(YAML) - covered) == []
    assert SensorsConfig() == SensorsConfig.from_parameters(YAML)


def test_runconfig_defaults_equal_the_files():
    assert RunConfig() == RunConfig.from_files()


def test_corrections_default_is_the_paper():
    """Corrections() is the paper (all off); controller.yaml holds the corrected variant's."""
    off = Corrections()
    assert (off.omega1_linear_gain, off.tilt_limit_rad, off.cross_term_scale) == (0.0, 0.0, 1.0)
    assert RunConfig(variant="paper").active_corrections == off


def test_initial_state_is_section5_from_the_yaml():
    x = initial_state()
    assert x[0:3].tolist() == YAML["initial_state.position_m"]
    assert x[6:9].tolist() == YAML["initial_state.euler_rad"]
    assert not x[3:6].any() and not x[9:12].any()
    assert PlantConfig().x0().tolist() == x.tolist()


# ---------------------------------------------------------------------------
# the 85° limit

def _python_sources():
    return [p for pkg in ("heli_msgs_py", "heli_sim", "heli_control")
            for p in sorted((SRC / pkg / pkg).rglob("*.py"))]


def test_the_85_degree_limit_is_defined_once():
    where = [str(p.relative_to(SRC)) for p in _python_sources()
             if "radians(85" in p.read_text()]
    assert where == ["heli_sim/heli_sim/physics/safety.py"]
    assert MAX_TILT_RAD == math.radians(85.0)
    g = GuardRails()
    assert g.max_abs_tilt_rad == MAX_TILT_RAD and g.min_abs_r33 == math.cos(MAX_TILT_RAD)
    # The parameter file states the same limit to its 4 decimals.
    assert YAML["safety.divergence_tilt_rad"] == round(MAX_TILT_RAD, 4)
    assert RunConfig().build_controller().guards.max_abs_tilt_rad <= MAX_TILT_RAD


def test_vehicle_lost_limits_are_the_plant_parameters():
    x = np.zeros(12)
    x[6] = MAX_TILT_RAD + 1e-6
    assert "roll" in vehicle_lost(x)
    x[6] = MAX_TILT_RAD
    assert vehicle_lost(x) is None
    assert PlantConfig().lost_speed_m_s == YAML["plant.lost_speed_m_s"]


# ---------------------------------------------------------------------------
# the list of parameter files

def _pairs_of_yaml_files(node) -> bool:
    """A list or tuple literal of two or more ("package", "file.yaml") pairs."""
    if not isinstance(node, (ast.List, ast.Tuple)) or len(node.elts) < 2:
        return False
    return all(isinstance(e, ast.Tuple) and len(e.elts) == 2
               and all(isinstance(s, ast.Constant) and isinstance(s.value, str) for s in e.elts)
               and e.elts[1].value.endswith(".yaml") for e in node.elts)


def test_the_list_of_parameter_files_is_defined_once():
    where = [str(p.relative_to(SRC)) for p in _python_sources()
             if any(_pairs_of_yaml_files(n) for n in ast.walk(ast.parse(p.read_text())))]
    assert where == ["heli_msgs_py/heli_msgs_py/params/stack_files.py"]


def test_every_user_of_the_list_takes_it_from_stack_files():
    from heli_control.control.parameters import CONTROLLER
    from heli_msgs_py.runtime import node_runtime
    from heli_sim.nodes import plant_params
    # The plant declares what its files hold; the other nodes, the controller's schema too.
    plant_files = merge_parameter_files(stack_file_paths(PLANT_FILES))
    assert [p.name for p in plant_params.RUN_PARAMETERS] == list(plant_files)
    assert [p.name for p in (*plant_params.RUN_PARAMETERS, *CONTROLLER)] == list(YAML)
    assert set(PLANT_FILES) <= set(STACK_FILES)
    assert default_parameter_files() == stack_file_paths()
    assert set(node_runtime.defaults_from(STACK_FILES)) == set(YAML)
    assert all(p.is_file() for p in stack_file_paths())
