"""One definition of the run options for scripts/run_sil.sh, the offline tool and the launcher.

The parsers of both tools are the same (every mode's options); the help lists every mode,
controller, variant and scenario with its default; a value out of its range is one argparse
error line naming the argument, the value and the range (exit 2) before anything starts.
"""

import os
from pathlib import Path
import subprocess

import pytest

from heli_control.graph.processes import DEFAULT_RT_PRIORITY
from heli_control.sim import run_options
from heli_control.sim.config import CONTROLLERS, SCENARIOS, VARIANTS, RunConfig
from heli_control.sim.engines import ENGINES
from heli_control.tools import launch_sil, offline_sim
from heli_msgs_py.params.timing import TIMING, TimingConfig
from heli_sim.physics.parameters import HELICOPTER

REPO = Path(__file__).resolve().parents[1]


def _options(parser):
    return {a.dest: a for a in parser._actions if a.option_strings}


def test_both_tools_parse_the_same_options():
    offline, graph = offline_sim.build_parser(), launch_sil.build_parser()
    assert set(_options(offline)) == set(_options(graph))
    assert offline.get_default("mode") == "offline"
    assert graph.get_default("mode") == run_options.DEFAULT_MODE == TimingConfig.mode


def test_the_help_lists_every_choice_and_each_default(monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    text = " ".join(launch_sil.build_parser().format_help().split())
    for name in (*run_options.MODES, *CONTROLLERS, *VARIANTS, *SCENARIOS, *ENGINES,
                 *run_options.FAULT_NAMES):
        assert name in text, name
    for flag, default in [("--mode", "lockstep"), ("--controller", RunConfig.controller),
                          ("--variant", RunConfig.variant), ("--scenario", RunConfig.scenario),
                          ("--seed", RunConfig.seed), ("--duration", "25"),
                          ("--control-rate-hz", "1000"), ("--engine", "auto"),
                          ("--realtime-priority", DEFAULT_RT_PRIORITY)]:
        assert f"(default: {default}" in text, flag
    for action in _options(launch_sil.build_parser()).values():
        if action.nargs != 0 and action.dest != "help" and action.dest != "params_file":
            assert "(default:" in action.help, action.option_strings


def test_run_sil_help_is_the_parsers(monkeypatch):
    env = dict(os.environ, COLUMNS="100")
    out = subprocess.run([str(REPO / "scripts" / "run_sil.sh"), "--help"], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    monkeypatch.setenv("COLUMNS", "100")
    assert out.stdout == launch_sil.build_parser().format_help()


def test_the_ranges_are_the_parameter_checks():
    opts = _options(launch_sil.build_parser())
    assert opts["duration"].type.range is TIMING["timing.duration_s"].allowed
    assert opts["control_rate_hz"].type.range is TIMING["timing.control_rate_hz"].allowed
    assert opts["seed"].type.range is HELICOPTER["disturbance.seed"].allowed
    assert opts["integration_step"].type.range is HELICOPTER["plant.integration_step_s"].allowed
    assert RunConfig.RANGES["seed"] is HELICOPTER["disturbance.seed"].allowed
    assert run_options.REALTIME_PRIORITY_RANGE.problem(DEFAULT_RT_PRIORITY) is None


BAD = [
    (["--duration", "0"], "--duration", "0", "0.001 to 1e+06"),
    (["--duration", "-1"], "--duration", "-1", "0.001 to 1e+06"),
    (["--duration", "nan"], "--duration", "nan", "finite number 0.001 to 1e+06"),
    (["--control-rate-hz", "0"], "--control-rate-hz", "0", "1 to 10000"),
    (["--seed", "-1"], "--seed", "-1", "0 to 2147483647"),
    (["--seed", "1.5"], "--seed", "1.5", "integer"),
    (["--mode", "offline", "--integration-step", "0"], "--integration-step", "0",
     "1e-06 to 0.1"),
    (["--timeout", "0"], "--timeout", "0", "> 0"),
    (["--realtime-priority", "100"], "--realtime-priority", "100", "0 to 99"),
    (["--scenario", "loop"], "--scenario", "loop", "external"),
    (["--controller", "pid"], "--controller", "pid", "bsmc"),
]


@pytest.mark.parametrize("argv,flag,value,allowed", BAD, ids=[" ".join(b[0]) for b in BAD])
def test_a_bad_value_is_one_argparse_error_line(tmp_path, capsys, argv, flag, value, allowed):
    tool = offline_sim if "offline" in argv else launch_sil
    with pytest.raises(SystemExit) as exc:
        tool.main([*argv, "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("run_sil.sh: error: argument " + flag)
    assert value in err and allowed in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("tool,argv,words", [
    (offline_sim, ["--namespace", "/h1"], ["--namespace", "lockstep|realtime"]),
    (offline_sim, ["--no-record"], ["--no-record", "lockstep|realtime"]),
    (launch_sil, ["--engine", "python"], ["--engine", "offline"]),
    (launch_sil, ["--quiet"], ["--quiet", "offline"]),
    (offline_sim, ["--mode", "lockstep"], ["--mode", "run_sil.sh --mode lockstep"]),
    (launch_sil, ["--mode", "offline"], ["--mode", "run_sil.sh --mode offline"]),
])
def test_an_option_of_another_mode_is_refused(tmp_path, capsys, tool, argv, words):
    with pytest.raises(SystemExit) as exc:
        tool.main([*argv, "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(w in err for w in words), err


def test_options_of_the_mode_get_their_defaults():
    args = run_options.parse_args(launch_sil.build_parser(), [], run_options.GRAPH_MODES)
    assert args.mode == "lockstep" and args.realtime_priority == DEFAULT_RT_PRIORITY
    assert args.namespace == "" and args.engine == run_options.DEFAULT_ENGINE
    assert args.duration is None and args.seed is None   # the parameter files decide
    args = run_options.parse_args(offline_sim.build_parser(), ["--seed", "3"], ("offline",))
    assert args.seed == 3 and isinstance(args.seed, int) and args.engine == "auto"


def test_defaults_derived_from_the_files():
    assert run_options.REALTIME_CONTROL_RATE_HZ == 200.0     # realtime.yaml
    assert run_options.wall_timeout_s("lockstep", None) == 60.0 + 20.0 * RunConfig.duration_s
    assert run_options.wall_timeout_s("realtime", 10.0) == 80.0
    assert run_options.default_out("lockstep", None, None) == "runs/lockstep-dobc-seed0"
    assert run_options.default_out("realtime", "bsmc", 4) == "runs/realtime-bsmc-seed4"


def test_run_sil_refuses_a_bad_value_before_starting(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run([str(REPO / "scripts" / "run_sil.sh"), "--mode", "offline", "--duration",
                        "-2", "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "run_sil.sh: error: argument --duration: -2 is out of range: must be 0.001 to 1e+06 "
        "(--help lists the options)"]
    assert not out.exists()
