"""The parameter schemas: the committed files are theirs, every range is theirs, nothing pure reads
a file at import, and the ROS declarations say what the schemas say."""

import json
import math
import subprocess
import sys

import pytest
from test_architecture import PURE, project_modules, under

from heli_control.control.parameters import CONTROLLER
from heli_control.sim.config import RunConfig
from heli_control.tools import parameter_files
from heli_msgs_py.params.param_file import ParameterError, load_parameter_file
from heli_msgs_py.params.ranges import Range
from heli_msgs_py.params.schema import Parameter, Schema, yaml_value
from heli_msgs_py.params.timing import TIMING
from heli_sim.physics.parameters import FAULTS, HELICOPTER, SENSORS

SCHEMAS = (TIMING, HELICOPTER, FAULTS, CONTROLLER)
EVERY = [p for schema in SCHEMAS for p in schema]


def test_the_committed_parameter_files_are_what_the_schemas_generate():
    texts = parameter_files.generated()
    assert set(texts) == {*parameter_files.SCHEMAS, ("heli_msgs_py", "realtime.yaml")}
    for (package, name), text in texts.items():
        assert parameter_files.source_path(package, name).read_text() == text, (
            f"{package}/config/{name}: run python -m heli_control.tools.parameter_files")
    assert parameter_files.main(["--check"]) == 0


@pytest.mark.parametrize("key", list(parameter_files.SCHEMAS), ids=lambda k: k[1])
def test_each_file_reads_back_as_its_schema_with_the_same_types(key):
    schema, _ = parameter_files.SCHEMAS[key]
    values = load_parameter_file(parameter_files.source_path(*key))
    assert list(values) == [p.name for p in schema]
    for p in schema:
        read = tuple(values[p.name]) if isinstance(values[p.name], list) else values[p.name]
        assert read == p.default and type(read) is type(p.default), p.name
        if isinstance(read, tuple):
            assert all(type(v) is float for v in read), p.name


def test_a_float_keeps_its_point_and_a_word_that_yaml_would_retype_is_quoted():
    assert yaml_value(1e-6) == "1.0e-06" and yaml_value(25.0) == "25.0"
    assert yaml_value("on") == '"on"' and yaml_value("") == '""' and yaml_value("none") == "none"
    assert yaml_value((1.0, 2.5)) == "[1.0, 2.5]" and yaml_value(False) == "false"


def test_a_schema_refuses_a_default_outside_its_range_and_a_name_declared_twice():
    with pytest.raises(ParameterError, match="'x.gain': must be > 0"):
        Parameter("x.gain", 0.0, "a gain", allowed=Range(0.0, exclusive_minimum=True))
    p = Parameter("x.a", 1.0, "a")
    with pytest.raises(ValueError, match="x.a declared twice"):
        Schema("t", [p, p])


def _outside(p: Parameter):
    """A value of ``p`` just outside its range (one entry of an array), or None if unbounded."""
    r = p.allowed
    if r is None or r.maximum is None and r.minimum is None:
        return None
    bad = r.maximum + 1 if r.maximum is not None else r.minimum - (0 if r.exclusive_minimum
                                                                    else 1)
    bad = int(bad) if r.integer else float(bad)
    if isinstance(p.default, tuple):
        return [float(bad), *p.default[1:]]
    return bad


BOUNDED = [p for p in EVERY if _outside(p) is not None]


@pytest.mark.parametrize("p", BOUNDED, ids=lambda p: p.name)
def test_every_range_is_the_schemas_and_a_run_refuses_a_value_outside_it(p):
    """The offline configuration (the nodes validate through the same RunConfig) refuses each
    bounded parameter just outside its range, in its range's words."""
    with pytest.raises(ParameterError) as exc:
        RunConfig.from_parameters({p.name: _outside(p)})
    name = f"{p.name}[0]" if isinstance(p.default, tuple) else p.name
    assert str(exc.value).startswith(f"parameter '{name}': must be ")
    assert p.allowed.describe() in str(exc.value)


def test_the_range_words_are_the_ones_a_user_reads():
    assert CONTROLLER["dobc.k_z"].constraints() == "> 0 and <= 1e+06"
    assert HELICOPTER["disturbance.seed"].constraints() == "0 to 2147483647"
    assert HELICOPTER["helicopter.inertia_kg_m2"].constraints() == "3 values, each > 0"
    assert FAULTS["faults.gust_type"].constraints() == (
        "one of: none, step, one_minus_cos, dryden")
    assert CONTROLLER["dobc.k_z"].summary() == "k_z (1/s); eq. (44)"


def test_no_module_of_the_pure_folders_reads_a_file_when_imported():
    """Defaults come from the schemas, not from YAML files read at import: every pure module is
    imported in a fresh interpreter that records each file it opens."""
    pure = sorted(m for m in project_modules() if under(m, PURE))
    code = (
        "import json, sys\n"
        "opened = []\n"
        "sys.addaudithook(lambda ev, args: opened.append(str(args[0]))"
        " if ev == 'open' and isinstance(args[0], str) else None)\n"
        f"for m in {pure!r}:\n"
        "    __import__(m)\n"
        "print(json.dumps([f for f in opened if f.endswith(('.yaml', '.yml'))]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert len(pure) > 30
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


@pytest.mark.ros
def test_the_nodes_declare_the_schema_and_ros_refuses_what_it_refuses():
    """A controller-side node declares every parameter with the schema's description, allowed
    values and read-only flag; ROS enforces a closed range itself, the validator the rest."""
    import rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter as RosParameter

    from heli_control.nodes.common import declare_run_parameters
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    try:
        node = Node("schema_probe", context=ctx)
        cfg, _, names = declare_run_parameters(node)
        assert names == [p.name for p in (*TIMING, *HELICOPTER, *FAULTS, *SENSORS, *CONTROLLER)]
        assert cfg.dobc_gains.k_z == CONTROLLER["dobc.k_z"].default
        d = node.describe_parameter("dobc.k_z")
        assert (d.description, d.additional_constraints, d.read_only) == (
            "k_z (1/s); eq. (44)", "> 0 and <= 1e+06", False)
        d = node.describe_parameter("timing.duration_s")
        assert d.read_only and [(r.from_value, r.to_value) for r in d.floating_point_range] == [
            (0.001, 1e6)]
        d = node.describe_parameter("disturbance.seed")   # the plant's, read-only here
        assert d.read_only and [(r.from_value, r.to_value) for r in d.integer_range] == [
            (0, 2 ** 31 - 1)]
        refused = node.set_parameters([RosParameter("dobc.k_z", value=-1.0)])[0]
        assert not refused.successful
        assert refused.reason == "parameter 'dobc.k_z': must be > 0 and <= 1e+06, got -1.0"
        assert node.set_parameters([RosParameter("dobc.k_z", value=2.0)])[0].successful
        assert not node.set_parameters([RosParameter("corrections.tilt_limit_rad",
                                                     value=2.0)])[0].successful
        assert math.isclose(node.get_parameter("dobc.k_z").value, 2.0)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
