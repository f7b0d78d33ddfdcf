"""Run configuration from the packages' YAML files: defaults are Tables 1/2, bad values are
refused."""

import math
import textwrap

import numpy as np
import pytest

from heli_control.sim.config import RunConfig, default_parameter_files
from heli_control.tools import offline_sim as offline_cli
from heli_msgs_py.params.param_file import ParameterError, merge_parameter_files

TABLE2 = dict(k_z=1.0, k_psi=5.0, k_p1=(1.0, 1.0), k_v1=(3.0, 3.0), k_r1=(5.0, 5.0), lam_w=0.15,
              alpha_w=0.05, lam_r=0.5, alpha_r=1.5, lam_omega1=0.5, alpha_omega1=1.5, lam_v=1.0,
              alpha_v=3.0, lam_omega=2.0,
              alpha_omega=10.0, k1_68=20.0, k2_68=30.0, k1_73=20.0, k2_73=30.0)


def _yaml(tmp_path, body, name="bad.yaml"):
    """A parameter file in the ``/**: ros__parameters:`` layout; ``body`` is indented below it."""
    p = tmp_path / name
    p.write_text("/**:\n  ros__parameters:\n" + textwrap.indent(textwrap.dedent(body), "    "))
    return p


def _load(tmp_path, body):
    return RunConfig.from_files([*default_parameter_files(), _yaml(tmp_path, body)])


# ---------------------------------------------------------------------------
# defaults

@pytest.fixture(scope="module")
def default_cfg():
    return RunConfig.from_files()


def test_default_files_exist():
    files = default_parameter_files()
    names = [f.name for f in files]
    assert "helicopter.yaml" in names and "controller.yaml" in names
    assert all(f.is_file() for f in files)


def test_defaults_are_table1(default_cfg):
    p = default_cfg.plant_params
    assert p.mass_kg == 8.2 and p.gravity_m_s2 == 9.81
    assert p.z_w == -0.7615 and p.z_col == -131.4125
    np.testing.assert_array_equal(p.J, [0.18, 0.34, 0.28])
    np.testing.assert_array_equal(np.diag(p.A), [-48.1757, -25.5048, -0.9808])
    np.testing.assert_array_equal(p.B, [[0, 0, 1689.5, 0],
                                        [0, 894.5, 0, 0],
                                        [-0.3705, 0, 0, 135.8]])


def test_defaults_are_table2(default_cfg):
    g = default_cfg.dobc_gains
    for name, value in TABLE2.items():
        assert getattr(g, name) == value, name


def test_defaults_are_section5_scenario(default_cfg):
    c = default_cfg
    assert (c.controller, c.variant, c.scenario, c.seed) == ("dobc", "corrected", "slalom", 0)
    assert c.x0_position_m == (8.0, 2.0, 1.0) and c.x0_euler_rad == (0.0, 0.0, 0.2)
    assert c.disturbance_enabled and c.uncertainty_scale == 1.0 and c.wind_scale == 1.0
    assert c.control_rate_hz == 1000.0 and c.integration_step_s == 0.001
    assert c.divergence_tilt_rad == pytest.approx(math.radians(85), abs=1e-4)
    assert c.feasibility_max_tilt_rad == pytest.approx(math.radians(80), abs=1e-4)
    assert c.actuator_limit_rad == 0.0


def test_file_values_override_defaults(tmp_path):
    cfg = _load(tmp_path, """\
        dobc:
          k_z: 2.0
          k_p1: [0.5, 0.7]
        disturbance:
          seed: 4
          enabled: false
        controller:
          variant: paper
        helicopter:
          mass_kg: 9
        """)
    assert cfg.dobc_gains.k_z == 2.0 and cfg.dobc_gains.k_p1 == (0.5, 0.7)
    assert cfg.dobc_gains.k_psi == 5.0  # untouched
    assert cfg.seed == 4 and cfg.disturbance_enabled is False
    assert cfg.variant == "paper"
    assert cfg.plant_params.mass_kg == 9.0


def test_keyword_overrides_win_over_files():
    cfg = RunConfig.from_files(seed=7, duration_s=3.0)
    assert cfg.seed == 7 and cfg.duration_s == 3.0


# ---------------------------------------------------------------------------
# bad configurations: ParameterError naming the parameter

BAD = [
    ("dobc:\n  k_p1: [1.0, 1.0, 1.0]\n", ["dobc.k_p1", "2 values"]),
    ("dobc:\n  lam_w: .nan\n", ["dobc.lam_w", "finite"]),
    ("dobc:\n  k_v1: [3.0, .nan]\n", ["dobc.k_v1", "finite"]),
    ("dobc:\n  alpha_v: -3.0\n", ["dobc.alpha_v", "> 0"]),
    ("dobc:\n  k_z: 0\n", ["dobc.k_z", "> 0"]),
    ("bsmc:\n  k_sw_w: -1.0\n", ["bsmc.k_sw_w", "> 0"]),
    ("dobc:\n  k_zz: 1.0\n", ["dobc", "k_zz", "unknown"]),
    ("dobcc:\n  k_z: 1.0\n", ["dobcc.k_z", "unknown"]),
    ("helicopter:\n  masss_kg: 8.2\n", ["helicopter", "masss_kg", "unknown"]),
    ("dobc:\n  k_z: fast\n", ["dobc.k_z", "number"]),
    ("dobc:\n  k_z: \"1.0\"\n", ["dobc.k_z", "number"]),
    ("dobc:\n  k_z: true\n", ["dobc.k_z", "number"]),
    ("dobc:\n  k_p1: 1.0\n", ["dobc.k_p1", "list"]),
    ("helicopter:\n  inertia_kg_m2: [0.18, 0.0, 0.28]\n", ["helicopter.inertia_kg_m2", "> 0"]),
    ("helicopter:\n  z_col: 0.0\n", ["helicopter.z_col", "non-zero"]),
    ("helicopter:\n  b_matrix: [0, 0, 0, 0, 0, 894.5, 0, 0, -0.37, 0, 0, 135.8]\n",
     ["helicopter.b_matrix", "singular"]),
    ("helicopter:\n  b_matrix: [1, 2, 3]\n", ["helicopter.b_matrix", "12 values"]),
    ("disturbance:\n  seed: 1.5\n", ["disturbance.seed", "integer"]),
    ("disturbance:\n  seed: -1\n", ["disturbance.seed", "0 to 2147483647"]),
    ("disturbance:\n  enabled: 1\n", ["disturbance.enabled", "true or false"]),
    ("controller:\n  variant: fixed\n", ["controller.variant", "corrected"]),
    ("controller:\n  rate: 10.0\n", ["controller", "rate", "unknown"]),
    ("timing:\n  control_rate_hz: 0.0\n", ["timing.control_rate_hz", "1 to 10000"]),
    ("initial_state:\n  euler_rad: [0.0, 1.6, 0.0]\n", ["initial_state.euler_rad", "pi/2"]),
    ("corrections:\n  tilt_limit_rad: 2.0\n", ["corrections.tilt_limit_rad", "0 to 1.57"]),
    ("reference:\n  scenario: loop\n", ["reference.scenario", "slalom"]),
    ("plant:\n  integration_step_s: -0.001\n", ["plant.integration_step_s", "1e-06 to 0.1"]),
]


@pytest.mark.parametrize("body,words", BAD, ids=[w[0] + ":" + w[1] for _, w in BAD])
def test_bad_configuration_rejected(tmp_path, body, words):
    with pytest.raises(ParameterError) as exc:
        _load(tmp_path, body)
    msg = str(exc.value)
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"


def test_bad_values_via_from_parameters_directly():
    base = merge_parameter_files(default_parameter_files())
    for key, value, word in [("dobc.k_r1", [5.0, float("nan")], "finite"),
                             ("dobc.lam_v", float("inf"), "finite"),
                             ("dobc.k1_68", -20.0, "> 0"),
                             ("safety.divergence_tilt_rad", "high", "number")]:
        params = dict(base, **{key: value})
        with pytest.raises(ParameterError) as exc:
            RunConfig.from_parameters(params)
        assert key in str(exc.value) and word in str(exc.value)


def test_yaml_syntax_error(tmp_path):
    p = tmp_path / "syntax.yaml"
    p.write_text("/**:\n  ros__parameters:\n    dobc: [k_z: 1.0\n")
    with pytest.raises(ParameterError) as exc:
        RunConfig.from_files([*default_parameter_files(), p])
    assert "YAML syntax error" in str(exc.value) and "syntax.yaml" in str(exc.value)


def test_missing_ros_parameters(tmp_path):
    p = tmp_path / "nor.yaml"
    p.write_text("/**:\n  dobc:\n    k_z: 1.0\n")
    with pytest.raises(ParameterError) as exc:
        RunConfig.from_files([*default_parameter_files(), p])
    assert "ros__parameters" in str(exc.value) and "nor.yaml" in str(exc.value)


@pytest.mark.parametrize("kw,name", [({"controller": "pid"}, "controller"),
                                     ({"variant": "x"}, "variant"),
                                     ({"seed": -1}, "seed"), ({"duration_s": 0.0}, "duration_s"),
                                     ({"control_rate_hz": float("nan")}, "control_rate_hz")])
def test_runconfig_constructor_validates(kw, name):
    with pytest.raises(ParameterError, match=name):
        RunConfig(**kw)


# ---------------------------------------------------------------------------
# offline CLI

def test_offline_cli_bad_params_file_exits_2(tmp_path, capsys):
    bad = _yaml(tmp_path, "dobc:\n  k_p1: [1.0, 1.0, 1.0]\n")
    out = tmp_path / "out"
    rc = offline_cli.main(["--params-file", str(bad), "--out", str(out), "--duration", "1",
                           "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "error" in err and "dobc.k_p1" in err
    assert not out.exists()  # nothing was run, nothing written


def test_offline_cli_missing_params_file_exits_2(tmp_path, capsys):
    rc = offline_cli.main(["--params-file", str(tmp_path / "missing.yaml"),
                           "--out", str(tmp_path / "o"),
                           "--quiet"])
    assert rc == 2
    assert "missing.yaml" in capsys.readouterr().err


def test_offline_cli_bad_choice_is_argparse_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        offline_cli.main(["--controller", "pid", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "pid" in capsys.readouterr().err


@pytest.mark.parametrize("rate_hz,duration_s,count,period_ns", [
    (1000.0, 25.0, 25001, 1_000_000), (300.0, 2.0, 601, 3_333_333), (50.0, 0.5, 26, 20_000_000)])
def test_sample_stamps_are_the_wire_stamps_in_seconds(rate_hz, duration_s, count, period_ns):
    """Sample k is stamped k·period_ns (integer ns, as on the wire) and read as the nodes read a
    stamp; every offline engine samples its references there."""
    cfg = RunConfig(control_rate_hz=rate_hz, duration_s=duration_s)
    assert cfg.control_period_ns == period_ns and cfg.sample_count == count
    stamps = cfg.sample_stamps_s()
    assert stamps.shape == (count,)
    assert stamps.tolist() == [(k * period_ns) * 1e-9 for k in range(count)]
