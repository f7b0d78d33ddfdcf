"""heli_control's launch files (launch/*.launch.py), checked without launch or launch_ros.

Those are not on PyPI, so the files are read with ast: every executable they start is an entry
point of its package, every parameter they set is a parameter file's (or one the node itself
declares), every launch argument has a default and a description, the run's overrides are the
launcher's (tools/launch_sil.py), and setup.py installs the folder as share/heli_control/launch.
"""

import ast
from pathlib import Path
import runpy
import xml.etree.ElementTree as ET

import pytest
import setuptools

from heli_control.graph import processes
from heli_control.sim.config import CONTROLLERS, SCENARIOS, VARIANTS
from heli_control.tools import launch_sil
from heli_msgs_py.params.param_file import ParameterError, load_parameter_file
from heli_msgs_py.params.stack_files import stack_file_paths
from heli_msgs_py.params.timing import MODES
from heli_msgs_py.runtime.node_runtime import STACK_FILES

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "ros2_ws" / "src"
LAUNCH_DIR = SRC / "heli_control" / "launch"
LAUNCH_FILES = sorted(LAUNCH_DIR.glob("*.launch.py"))
SIL = LAUNCH_DIR / "sil.launch.py"
VEHICLE = LAUNCH_DIR / "vehicle.launch.py"
#: Parameters ROS itself declares on every node.
ROS_PARAMETERS = {"use_sim_time"}
#: Per-run parameters a node declares itself (not in the parameter files).
NODE_OWN_PARAMETERS = {"monitor": {"output_dir"}, "recorder": {"bag_path", "overwrite"}}
RUN_OPTIONS = {"mode", "controller", "variant", "scenario", "seed", "duration",
               "control_rate_hz", "namespace", "record", "visualization", "estimator"}


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    def called(func):
        return func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call) and called(n.func) == name]


def _keyword(call: ast.Call, name: str):
    return next((k.value for k in call.keywords if k.arg == name), None)


def _literal(node):
    return ast.literal_eval(node) if node is not None else None


def _function(path: Path, name: str, **module_globals):
    """A module-level function of ``path``, compiled alone (the launch imports left out)."""
    fn = next(n for n in _tree(path).body if isinstance(n, ast.FunctionDef) and n.name == name)
    namespace = dict(module_globals)
    exec(compile(ast.Module(body=[fn], type_ignores=[]), str(path), "exec"), namespace)
    return namespace[name]


def _assigned(path: Path, name: str):
    """The literal value of a module-level assignment ``name = ...`` of ``path``."""
    for node in _tree(path).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == name
                                                for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{path.name}: no module-level {name}")


def _setup_kwargs(package: str, monkeypatch) -> dict:
    """The keyword arguments the package's setup.py passes to setuptools.setup."""
    captured = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kw: captured.update(kw))
    monkeypatch.chdir(SRC / package)
    runpy.run_path(str(SRC / package / "setup.py"), run_name="__main__")
    return captured


def _entry_points(package: str, monkeypatch) -> dict[str, str]:
    scripts = _setup_kwargs(package, monkeypatch)["entry_points"]["console_scripts"]
    return dict((s.strip() for s in line.split("=", 1)) for line in scripts)


def _yaml_parameters() -> dict:
    """Every parameter of the packages' parameter files (flattened), with its value."""
    params = {}
    for path in sorted(SRC.glob("*/config/*.yaml")):
        try:
            params.update(load_parameter_file(path))
        except ParameterError:   # not a parameter file (e.g. a waypoint mission)
            pass
    return params


def _nodes(path: Path) -> list[ast.Call]:
    return _calls(_tree(path), "Node")


def _arguments(path: Path) -> dict[str, ast.Call]:
    return {_literal(c.args[0]): c for c in _calls(_tree(path), "DeclareLaunchArgument")}


def test_the_launch_files_are_there_and_parse():
    assert SIL in LAUNCH_FILES and VEHICLE in LAUNCH_FILES
    for path in LAUNCH_FILES:
        assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
                   for n in _tree(path).body), path.name


def test_every_executable_is_an_entry_point_of_its_package(monkeypatch):
    started = set()
    for path in LAUNCH_FILES:
        for call in _nodes(path):
            package = _literal(_keyword(call, "package"))
            exe = _literal(_keyword(call, "executable"))
            assert isinstance(package, str) and isinstance(exe, str), \
                f"{path.name}:{call.lineno}: package and executable must be literal names"
            assert exe in _entry_points(package, monkeypatch), \
                f"{path.name}:{call.lineno}: {package} has no executable {exe!r}"
            started.add((package, exe))
    # sil.launch.py starts the launcher's graph: its nodes, the recorder, the visualization and
    # the estimator.
    assert started == {*processes.NODES, processes.RECORDER, processes.VISUALIZATION,
                       processes.ESTIMATOR}


def test_every_parameter_set_is_a_parameter_files_or_the_nodes_own():
    known = set(_yaml_parameters()) | ROS_PARAMETERS
    overrides = _function(SIL, "run_parameters")("lockstep", "dobc", "corrected", "slalom", 0,
                                                  25.0, 1000.0, True, True)
    assert set(overrides) <= known, sorted(set(overrides) - known)
    for path in LAUNCH_FILES:
        for call in _nodes(path):
            exe = _literal(_keyword(call, "executable"))
            params = _keyword(call, "parameters")
            assert isinstance(params, ast.List), f"{path.name}:{call.lineno}: parameters=[...]"
            for item in params.elts:
                if isinstance(item, ast.Starred) or (isinstance(item, ast.Name)
                                                     and item.id == "overrides"):
                    continue   # the parameter files, run_parameters(): checked above
                assert isinstance(item, ast.Dict), \
                    f"{path.name}:{call.lineno}: a parameter dict must be written out"
                names = {_literal(k) for k in item.keys}
                own = NODE_OWN_PARAMETERS.get(exe, set())
                assert names <= known | own, (exe, sorted(names - known - own))


@pytest.mark.parametrize("exe", sorted(NODE_OWN_PARAMETERS))
def test_the_nodes_own_parameters_are_declared_by_the_node(exe):
    literals = set()
    for module in (SRC / "heli_control" / "heli_control" / "nodes").glob(f"{exe}*.py"):
        literals |= {n.value for n in ast.walk(_tree(module))
                     if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    assert NODE_OWN_PARAMETERS[exe] <= literals


def test_every_launch_argument_has_a_default_and_a_description():
    for path in LAUNCH_FILES:
        arguments = _calls(_tree(path), "DeclareLaunchArgument")
        assert arguments, path.name
        for call in arguments:
            name = _literal(call.args[0])
            assert _keyword(call, "default_value") is not None, f"{path.name}: {name}: no default"
            description = _literal(_keyword(call, "description"))
            assert isinstance(description, str) and description.strip(), \
                f"{path.name}: {name}: no description"
            choices = _keyword(call, "choices")
            default = _keyword(call, "default_value")
            if choices is not None and isinstance(default, ast.Constant):
                assert default.value in _literal(choices), f"{path.name}: {name}"


def test_sil_launch_arguments_are_the_run_options_with_the_files_defaults():
    args = _arguments(SIL)
    assert RUN_OPTIONS <= set(args), sorted(RUN_OPTIONS - set(args))
    choices = {name: _literal(_keyword(args[name], "choices"))
               for name in ("mode", "controller", "variant", "scenario")}
    assert choices == {"mode": list(MODES), "controller": list(CONTROLLERS),
                       "variant": list(VARIANTS), "scenario": list(SCENARIOS)}
    defaults = {name: _literal(_keyword(call, "default_value")) for name, call in args.items()
                if isinstance(_keyword(call, "default_value"), ast.Constant)}
    files = _yaml_parameters()
    assert defaults["mode"] == files["timing.mode"]
    assert defaults["controller"] == files["controller_type"]
    assert defaults["variant"] == files["controller.variant"]
    assert defaults["scenario"] == files["reference.scenario"]
    assert int(defaults["seed"]) == files["disturbance.seed"]
    assert float(defaults["duration"]) == files["timing.duration_s"]
    assert defaults["namespace"] == ""
    vehicle = _arguments(VEHICLE)
    assert _literal(_keyword(vehicle["namespace"], "default_value")), "a vehicle has a namespace"


@pytest.mark.parametrize("argv", [
    ["--mode", "lockstep", "--controller", "bsmc", "--variant", "paper", "--scenario", "hover",
     "--seed", "3", "--duration", "4", "--control-rate-hz", "500"],
    ["--mode", "lockstep", "--controller", "dobc", "--variant", "corrected", "--scenario",
     "slalom", "--seed", "0", "--duration", "25", "--visualization", "--no-record"],
    ["--mode", "lockstep", "--controller", "dobc", "--variant", "corrected", "--scenario",
     "circle", "--seed", "2", "--duration", "5", "--use-sim-time"],
    ["--mode", "realtime", "--controller", "dobc", "--variant", "corrected", "--scenario",
     "circle", "--seed", "7", "--duration", "10", "--control-rate-hz", "200"],
    ["--mode", "realtime", "--controller", "bsmc", "--variant", "paper", "--scenario", "step",
     "--seed", "1", "--duration", "2", "--control-rate-hz", "250", "--no-visualization"],
    ["--mode", "lockstep", "--controller", "dobc", "--variant", "corrected", "--scenario",
     "slalom", "--seed", "0", "--duration", "2", "--state-source", "estimate"],
    ["--mode", "lockstep", "--controller", "dobc", "--variant", "corrected", "--scenario",
     "hover", "--seed", "0", "--duration", "2", "--state-source", "truth", "--no-record"],
    ["--mode", "realtime", "--controller", "dobc", "--variant", "corrected", "--scenario",
     "slalom", "--seed", "0", "--duration", "6", "--state-source", "estimate",
     "--no-estimator"],
])
def test_run_parameters_are_the_launchers_overrides(argv):
    args = launch_sil.build_parser().parse_args(argv)
    expected = {}

    def flatten(prefix, tree):
        for key, value in tree.items():
            if isinstance(value, dict):
                flatten(f"{prefix}{key}.", value)
            else:
                expected[prefix + key] = value
    flatten("", launch_sil.overrides_from(args)["/**"]["ros__parameters"])
    run_parameters = _function(SIL, "run_parameters")
    rate = None if args.control_rate_hz is None else float(args.control_rate_hz)
    got = run_parameters(args.mode, args.controller, args.variant, args.scenario, args.seed,
                         float(args.duration), rate,
                         not args.no_record, launch_sil.visualization_wanted(args),
                         args.use_sim_time, args.state_source, not args.no_estimator)
    assert got == expected
    # The nodes' clocks follow /clock only when asked (lockstep's --use-sim-time).
    assert got["use_sim_time"] is ("--use-sim-time" in argv)


def test_a_file_of_other_nodes_sections_leaves_the_state_source_to_the_others(tmp_path):
    # sil.launch.py's state_source:=auto and launch_sil read the files through
    # processes.state_source; the nodes accept a file with no section for the controller.
    stack = [str(p) for p in stack_file_paths(STACK_FILES)]
    plant_only = tmp_path / "plant.yaml"
    plant_only.write_text("/plant:\n  ros__parameters:\n    sensors:\n      imu:\n"
                          "        rate_hz: 500.0\n")
    estimate = tmp_path / "estimate.yaml"
    estimate.write_text("/**:\n  ros__parameters:\n    controller:\n"
                        "      state_source: estimate\n")
    assert processes.state_source([*stack, plant_only], None) == "truth"
    assert processes.state_source([*stack, estimate, plant_only], None) == "estimate"
    args = launch_sil.build_parser().parse_args(["--params-file", str(plant_only)])
    assert processes.state_source(args.params_file, None) == "truth"


def test_nodes_get_the_stacks_parameter_files_in_the_launchers_order(monkeypatch):
    files = _assigned(SIL, "PARAMETER_FILES")
    assert [tuple(f) for f in files] == [tuple(f) for f in STACK_FILES]
    for package, name in [*files, _assigned(SIL, "REALTIME_FILE")]:
        assert (SRC / package / "config" / name).is_file()
        installed = dict(_setup_kwargs(package, monkeypatch)["data_files"])
        assert f"config/{name}" in installed[f"share/{package}/config"]


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
@pytest.mark.parametrize("rt_priority", [0, processes.DEFAULT_RT_PRIORITY])
def test_scheduling_prefix_gives_the_launchers_scheduling_classes(mode, rt_priority):
    prefix = _function(SIL, "_scheduling_prefix", processes=processes)
    for _, exe in [*processes.NODES, processes.RECORDER, processes.VISUALIZATION,
                   processes.ESTIMATOR]:
        p = prefix(exe, mode, rt_priority)
        assert (p is None) == (processes.scheduling(exe, mode, rt_priority) is None), exe
        if p is not None and p.startswith("chrt"):
            assert exe in (*processes.CRITICAL_PATH, *processes.EVERY_SAMPLE) and rt_priority
            assert p == f"chrt -f {processes.fifo_priority(exe, mode, rt_priority)}", exe
        elif p is not None:
            assert p == f"nice -n {processes.BACKGROUND_NICENESS}"
            assert exe in processes.OFF_CRITICAL_PATH


def test_setup_installs_the_launch_folder(monkeypatch):
    data_files = dict(_setup_kwargs("heli_control", monkeypatch)["data_files"])
    installed = data_files["share/heli_control/launch"]
    assert sorted(Path(f).name for f in installed) == [p.name for p in LAUNCH_FILES]
    assert all((SRC / "heli_control" / f).is_file() for f in installed)


def test_package_xml_declares_what_the_launch_files_run_with():
    root = ET.parse(SRC / "heli_control" / "package.xml").getroot()
    exec_depends = {e.text for e in root.iter("exec_depend")}
    assert {"launch", "launch_ros", "ros2launch", "ament_index_python",
            "tf2_msgs"} <= exec_depends
