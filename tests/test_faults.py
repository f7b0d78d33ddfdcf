"""Fault injection core (heli_sim.physics.faults): each fault checked against its definition, and
in the closed loop."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import FAULTS, config_for
from heli_msgs_py.params.param_file import ParameterError
from heli_sim.physics.command_gate import CommandGate
from heli_sim.physics.faults import (
    PARAMETER_NAMES,
    FaultConfig,
    FaultInjector,
    Gust,
)
from heli_sim.physics.model import HelicopterParams, derivatives, initial_state
from heli_sim.physics.plant_config import PlantConfig
from heli_sim.physics.safety import command_problem, vehicle_lost
from heli_sim.physics.servos import ServoModel


def faults(**kw) -> FaultConfig:
    return FaultConfig.from_parameters({f"faults.{k}": v for k, v in kw.items()})


# --- configuration ----------------------------------------------------------
@pytest.mark.parametrize("key,value,needle", [
    ("odometry_drop_rate", 1.0, "must be 0 to 0.999, got 1.0"),
    ("odometry_noise_std", [0.1, 0.1, 0.1], "expected 4 values"),
    ("odometry_noise_std", [0.1, -0.1, 0.1, 0.1], "std[1]': must be 0 to 100, got -0.1"),
    ("command_delay_s", 2.7e10, "must be 0 to 10, got 27000000000.0"),
    ("actuator_stuck_channel", "rotor", "one of"),
    ("gust_type", "hurricane", "one of"),
    ("plant_mass_factor", 0.0, "must be 0.01 to 100, got 0.0"),
    ("odometry_delay_s", float("nan"), "finite"),
])
def test_bad_fault_parameter_names_key_and_reason(key, value, needle):
    with pytest.raises(ParameterError) as e:
        faults(**{key: value})
    assert f"faults.{key}" in str(e.value) and needle in str(e.value)


def test_unknown_fault_key_refused():
    with pytest.raises(ParameterError, match="odometry_nosie"):
        FaultConfig.from_parameters({"faults.odometry_nosie": 1.0})


def test_defaults_file_has_every_fault_off():
    cfg = RunConfig.from_files()
    assert cfg.faults == FaultConfig() and cfg.faults.active() == {}
    assert not cfg.plant_actuator_limits_enabled


# --- gusts ------------------------------------------------------------------
def test_step_and_one_minus_cos_gust_shapes():
    step = Gust(faults(gust_type="step", gust_start_s=2.0, gust_duration_s=1.0,
                       gust_amplitude_m_s2=[1.0, -2.0, 0.5]))
    assert np.all(step(1.999) == 0) and np.all(step(3.0) == 0)
    np.testing.assert_array_equal(step(2.0), [1.0, -2.0, 0.5])
    np.testing.assert_array_equal(step(2.9), [1.0, -2.0, 0.5])
    g = Gust(faults(gust_type="one_minus_cos", gust_start_s=1.0, gust_duration_s=2.0,
                    gust_amplitude_m_s2=[0, 3, 0]))
    assert g(1.0)[1] == 0.0 and g(0.5)[1] == 0.0
    assert g(2.0)[1] == pytest.approx(3.0)                       # peak at mid-gust
    assert g(1.5)[1] == pytest.approx(1.5)                       # (A/2)(1 - cos(pi/2))
    assert g(2.999)[1] == pytest.approx(0.0, abs=1e-4)          # back to zero, continuously


def test_dryden_turbulence_rms_and_correlation_time():
    # tau = L/V = 2 s; 2000 s of samples: RMS and lag-tau autocorrelation (e^-1) within sampling
    # error.
    g = Gust(faults(gust_type="dryden", gust_duration_s=2000.0,
                    gust_amplitude_m_s2=[1.5, 1.0, 0.5], gust_length_scale_m=10.0,
                    gust_airspeed_m_s=5.0, seed=3))
    t = np.arange(0.0, 2000.0, 0.01)
    s = np.array([g(ti) for ti in t[::10]])
    rms = np.sqrt(np.mean(s ** 2, axis=0))
    np.testing.assert_allclose(rms, [1.5, 1.0, 0.5], rtol=0.15)
    x = s[:, 0] / 1.5
    lag = 20  # samples of 0.1 s: 2 s
    rho = np.mean(x[:-lag] * x[lag:]) / np.mean(x * x)
    assert rho == pytest.approx(math.exp(-1.0), abs=0.1)
    # Continuous between grid points (RK4 evaluates mid-step).
    assert np.linalg.norm(g(10.005) - 0.5 * (g(10.0) + g(10.01))) < 1e-12


def test_gust_enters_the_plant_as_d_v():
    pc = PlantConfig(faults=faults(gust_type="step", gust_start_s=0.0, gust_duration_s=5.0,
                                   gust_amplitude_m_s2=[1.0, 0.0, 0.0]), disturbance_enabled=False)
    d = pc.disturbance()(1.0, initial_state())
    np.testing.assert_array_equal(d, [1.0, 0, 0, 0, 0, 0])


# --- model mismatch -----------------------------------------------------------
def test_mass_and_inertia_scaling_keeps_rotor_forces_and_moments():
    p = HelicopterParams()
    q = p.scaled(1.25, 2.0)
    x = initial_state()
    x[5], x[9:12] = 0.3, [0.1, -0.2, 0.05]
    u = np.array([0.05, 0.01, -0.02, 0.03])
    zero = np.zeros(6)
    xd_p, xd_q = derivatives(p, x, u, zero), derivatives(q, x, u, zero)
    # Level attitude (cos(phi) cos(theta) = 1): w_dot = g + T, T + g = Z_w w + Z_col delta_col.
    # The same rotor force on 1.25 x the mass gives 1/1.25 the specific force.
    assert x[6] == 0 and x[7] == 0
    thrust_p = xd_p[5] - p.gravity_m_s2 - (-p.gravity_m_s2)
    thrust_q = xd_q[5] - p.gravity_m_s2 - (-p.gravity_m_s2)
    assert thrust_q * 1.25 == pytest.approx(thrust_p, rel=1e-12)

    # Moments A Omega + B u are the same, the inertia doubled: half the angular acceleration
    # (the gyroscopic term depends only on inertia ratios).
    def gyro(prm):
        return derivatives(prm, x, np.zeros(4), zero)[9:12] - np.asarray(prm.a_diag) * x[9:12]
    np.testing.assert_allclose(gyro(q), gyro(p), rtol=1e-12)
    np.testing.assert_allclose((xd_q[9:12] - gyro(q)) * 2.0, xd_p[9:12] - gyro(p), rtol=1e-12)


# --- sensor, link and actuator faults --------------------------------------------
def _states(n):
    return [np.full(12, float(k)) for k in range(n)]


def test_odometry_delay_delivers_the_state_n_samples_old():
    inj = FaultInjector(faults(odometry_delay_s=0.003), 0.001)
    out = [inj.measure(x)[0] for x in _states(8)]
    assert out == [0, 0, 0, 0, 1, 2, 3, 4]


def test_odometry_drop_repeats_the_last_delivered_sample_at_the_drop_rate():
    inj = FaultInjector(faults(odometry_drop_rate=0.3, seed=5), 0.001)
    out = np.array([inj.measure(x)[0] for x in _states(20000)])
    repeated = np.sum(out[1:] != np.arange(1, 20000))
    assert repeated == inj.counters.odometry_dropped
    assert repeated / 20000 == pytest.approx(0.3, abs=0.015)
    # A dropped sample is the last delivered one, never a future or invented one.
    assert np.all(np.diff(out) >= 0) and np.all(out <= np.arange(20000))


def test_odometry_noise_and_bias_statistics():
    std = [0.02, 0.05, 0.005, 0.01]
    bias = np.arange(12) * 0.01
    inj = FaultInjector(faults(odometry_noise_std=std, odometry_bias=bias.tolist(), seed=2), 0.001)
    x = np.ones(12)
    e = np.array([inj.measure(x) - x for _ in range(20000)])
    np.testing.assert_allclose(e.mean(axis=0), bias, atol=4 * 0.05 / math.sqrt(20000))
    np.testing.assert_allclose(e.std(axis=0), np.repeat(std, 3), rtol=0.03)


def test_fault_streams_are_independent_and_seeded():
    a = FaultInjector(faults(odometry_noise_std=[0.1, 0, 0, 0], seed=1), 0.001)
    b = FaultInjector(faults(odometry_noise_std=[0.1, 0, 0, 0], command_drop_rate=0.5, seed=1),
                      0.001)
    c = FaultInjector(faults(odometry_noise_std=[0.1, 0, 0, 0], seed=2), 0.001)
    x = np.zeros(12)
    na = [a.measure(x)[0] for _ in range(50)]
    nb = []
    for _ in range(50):
        nb.append(b.measure(x)[0])
        b.actuate(0.0, np.ones(4))
    assert na == nb                                   # another fault on: same noise draws
    assert na != [c.measure(x)[0] for _ in range(50)]  # another seed: other draws


def test_command_delay_drop_stuck_and_saturation():
    inj = FaultInjector(faults(command_delay_s=0.002), 0.001)
    got = [inj.actuate(k * 1e-3, np.full(4, k + 1.0))[0] for k in range(5)]
    assert got == [0.0, 0.0, 1.0, 2.0, 3.0]          # trim before the first delayed command
    inj = FaultInjector(faults(command_drop_rate=0.5, seed=4), 0.001)
    got = np.array([inj.actuate(0.0, np.full(4, k + 1.0))[0] for k in range(2000)])
    held = np.sum(got != np.arange(1, 2001))
    assert held == inj.counters.commands_dropped and 0.45 < held / 2000 < 0.55
    inj = FaultInjector(faults(actuator_stuck_channel="delta_lat", actuator_stuck_at_s=0.5,
                               actuator_saturated_channel="delta_col",
                               actuator_saturation_rad=0.1), 0.01)
    u = [inj.actuate(t, np.array([0.3 * math.sin(t), 0.0, t, -1.0]))
         for t in np.arange(0.0, 1.0, 0.01)]
    lat = np.array([v[2] for v in u])
    col = np.array([v[0] for v in u])
    assert np.all(lat[50:] == pytest.approx(0.5)) and lat[49] == pytest.approx(0.49)
    assert (np.max(np.abs(col)) == pytest.approx(0.1)
            and np.all(np.array([v[3] for v in u]) == -1.0))


def test_vehicle_lost_on_speed_and_distance_bounds():
    x = initial_state()
    assert vehicle_lost(x) is None
    x[3] = 60.0
    assert "speed 60.0 m/s > 50" in vehicle_lost(x)
    x = initial_state()
    x[0] = 2000.0
    assert "distance" in vehicle_lost(x)


# --- closed loop ---------------------------------------------------------------------
#: The catalogue's faults flown 3 s at 500 Hz under seed 1: h = 2 ms, 1501 samples.
RATE_HZ, DURATION_S = 500.0, 3.0
H = 1.0 / RATE_HZ
N = int(DURATION_S * RATE_HZ) + 1
#: Onsets moved into the short run (s), and a saturation that bites in it (|delta_col| stays
#: below 0.06 rad in the first 3 s).
SHORT = {"gust_start_s": 1.0, "actuator_stuck_at_s": 1.0, "actuator_saturation_rad": 0.005}


def _binomial_bounds(n: int, p: float) -> tuple[float, float]:
    """n p -+ 5 sigma: a count outside is a wrong rate, not bad luck (p ~ 6e-7)."""
    sigma = math.sqrt(n * p * (1.0 - p))
    return n * p - 5.0 * sigma, n * p + 5.0 * sigma


def _fly(fault: str, monkeypatch):
    """The fault's catalogue run (DOBC), its onset moved into the run, flown by the Python loop
    with what the controller receives recorded: (cfg, result, odometry as received (n, 12))."""
    cfg = config_for(fault, "dobc", seed=1, duration_s=DURATION_S, control_rate_hz=RATE_HZ,
                     metrics_from_s=0.0)
    f = cfg.faults.__dict__
    moved = {k: v for k, v in SHORT.items() if k in f and f[k] > v
             and (k != "actuator_saturation_rad" or f["actuator_saturated_channel"] != "none")}
    cfg = cfg.with_(faults=FaultConfig(**{**f, **moved}))
    received = []
    build = RunConfig.build

    def build_recording(self):
        parts = build(self)
        compute = parts.controller.compute

        def compute_recorded(x, ref, d_hat):
            received.append(np.array(x, dtype=float))
            return compute(x, ref, d_hat)
        parts.controller.compute = compute_recorded
        return parts
    monkeypatch.setattr(RunConfig, "build", build_recording)
    res = simulate(cfg, engine="python")
    assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.x))
    assert res.fault_counts["active"] == cfg.faults.active()
    return cfg, res, np.array(received)


def _replay(cfg: RunConfig, x: np.ndarray, applied: np.ndarray, **plant_changes) -> np.ndarray:
    """The states a fresh plant (``cfg``'s, with ``plant_changes`` to its faults) reaches from
    x_0 when it integrates ``applied[k]`` over [t_k, t_k+1]: an open-loop replay."""
    if plant_changes:
        cfg = cfg.with_(faults=FaultConfig(**{**cfg.faults.__dict__, **plant_changes}))
    pcfg = cfg.plant_config()
    plant = pcfg.build()
    out = [plant.x.copy()]
    for k in range(len(x) - 1):
        plant.step(CommandGate(pcfg.actuator_limits).clamp(applied[k]), H)
        out.append(plant.x.copy())
    return np.array(out)


def _wire(x: np.ndarray) -> np.ndarray:
    """A state as the controller decodes it from Odometry (ENU/FLU and back: round-off)."""
    from heli_msgs_py.wire import frames
    return np.array([frames.state_through_wire(s) for s in x])


def _without_gust(cfg: RunConfig, res) -> np.ndarray:
    """d(t_k, x_k) of the same states without the gust (Section 5's d = Delta x + d_wind)."""
    calm = cfg.with_(faults=FaultConfig(**{**cfg.faults.__dict__, "gust_type": "none"}))
    d = calm.plant_config().build().disturbance
    return np.array([d(t, x) for t, x in zip(res.t, res.x)])


@pytest.mark.parametrize("fault", [f for f in FAULTS if f != "none"])
def test_each_fault_in_the_closed_loop_does_what_it_is_defined_to_do(fault, monkeypatch):
    """Each catalogue fault flown by the closed loop, its effect checked against its definition:
    the odometry the controller received (noise statistics, bias, drops at the rate, the lag),
    the commands the rotor integrated (an open-loop replay of the plant with the delayed,
    dropped, stuck or saturated commands reproduces the run's states exactly), the gust added
    to d_V, the heavier plant."""
    cfg, res, got = _fly(fault, monkeypatch)
    c, x, u = cfg.faults, res.x, res.u
    n = len(x)
    # every fault of the catalogue is flown for 3 s, but the runaway servo, which rolls the
    # vehicle over at once
    assert n == N or fault == "servo_runaway", res.end_reason
    truth = _wire(x)
    if fault == "odometry_noise":
        e = (got - truth).reshape(n, 4, 3)
        for g, std in enumerate(c.odometry_noise_std):
            # 4503 draws per group: the sample std within 5 % (5 sigma of its 1.05 %), the mean
            # within 5 sigma
            assert np.std(e[:, g]) == pytest.approx(std, rel=0.05), g
            assert abs(np.mean(e[:, g])) < 5 * std / math.sqrt(3 * n), g
    elif fault == "odometry_bias":
        np.testing.assert_allclose(got - truth, np.tile(c.odometry_bias, (n, 1)), atol=1e-9)
    elif fault == "odometry_drop_20pct":
        repeated = [k for k in range(1, n) if np.array_equal(got[k], got[k - 1])]
        # a dropped sample is the last delivered one, every other one is this sample's truth
        assert len(repeated) == res.fault_counts["odometry_dropped"]
        lo, hi = _binomial_bounds(n - 1, c.odometry_drop_rate)
        assert lo < len(repeated) < hi, (len(repeated), lo, hi)
        fresh = [k for k in range(n) if k not in set(repeated)]
        np.testing.assert_allclose(got[fresh], truth[fresh], atol=1e-9)
    elif fault == "odometry_delay_10ms":
        lag = 5                                         # 10 ms at 2 ms
        assert c.delay_steps(c.odometry_delay_s, H) == lag
        np.testing.assert_allclose(got[lag:], truth[:-lag], atol=1e-9)
        np.testing.assert_allclose(got[:lag], np.tile(truth[0], (lag, 1)), atol=1e-9)
    elif fault == "command_drop_20pct":
        # Step by step: the rotor got either this command or the one it had (never another);
        # which one is the one whose step reaches the recorded next state.
        plant = cfg.plant_config().build()
        held, kept = np.zeros(4), 0
        for k in range(n - 1):
            before = plant.x.copy(), plant.t
            plant.step(u[k], H)
            if not np.array_equal(plant.x, x[k + 1]):
                plant.x, plant.t = before[0].copy(), before[1]
                plant.step(held, H)
                assert np.array_equal(plant.x, x[k + 1]), k
                kept += 1
            else:
                held = u[k]
        assert kept == res.fault_counts["commands_dropped"]
        lo, hi = _binomial_bounds(n - 1, c.command_drop_rate)
        assert lo < kept < hi, (kept, lo, hi)
    elif fault == "command_delay_10ms":
        applied = np.vstack([np.zeros((5, 4)), u[:-5]])   # u(t - 10 ms), zero before
        np.testing.assert_array_equal(_replay(cfg, x, applied), x)
    elif fault == "lateral_cyclic_stuck":
        k0 = int(round(c.actuator_stuck_at_s / H))
        # the controller winds delta_lat up past pi/2: the plant's gate refuses those commands
        # and keeps the last valid one, before the fault freezes delta_lat from t = 1 s
        gate = CommandGate()
        applied = np.array([gate.admit(uk)[0] for uk in u])
        assert res.fault_counts["rejected_commands"] == sum(
            np.max(np.abs(uk)) > math.pi / 2 for uk in u)
        applied[k0:, 2] = applied[k0, 2]
        np.testing.assert_array_equal(_replay(cfg, x, applied), x)
        assert np.ptp(u[k0:, 2]) > 1e-3                    # the controller asked for more
    elif fault == "collective_saturated":
        lim = c.actuator_saturation_rad
        applied = u.copy()
        applied[:, 0] = np.clip(u[:, 0], -lim, lim)
        np.testing.assert_array_equal(_replay(cfg, x, applied), x)
        assert np.sum(np.abs(u[:, 0]) > lim) > n // 10     # it bites
    elif fault in ("gust_step", "gust_1_cos", "turbulence_dryden"):
        added = res.d_true - _without_gust(cfg, res)
        np.testing.assert_allclose(added[:, 3:], 0.0, atol=1e-12)    # on d_V only
        s = res.t - c.gust_start_s
        on = (s >= 0) & (s < c.gust_duration_s)
        amp = np.asarray(c.gust_amplitude_m_s2)
        if fault == "gust_step":
            want = np.where(on[:, None], amp, 0.0)
        elif fault == "gust_1_cos":
            shape = 0.5 * (1.0 - np.cos(2.0 * np.pi * s / c.gust_duration_s))
            want = np.where(on[:, None], amp * shape[:, None], 0.0)
        else:
            gust = Gust(c)      # the shaping filter's seeded sequence (its statistics above)
            want = np.array([gust(t) for t in res.t])
            assert np.all(np.abs(want).max(axis=0) > 0.1 * amp)   # turbulence on every axis
        np.testing.assert_allclose(added[:, :3], want, atol=1e-12)
    elif fault == "mass_plus_20pct":
        # The run's commands through the heavier plant reproduce it; through Table 1's plant not.
        np.testing.assert_array_equal(_replay(cfg, x, u), x)
        nominal = _replay(cfg, x, u, plant_mass_factor=1.0, plant_inertia_factor=1.0)
        assert np.linalg.norm(nominal[-1, :3] - x[-1, :3]) > 0.1
    elif fault in ("servo_slow", "servo_runaway", "tail_rotor_loss"):
        # the servos fed the commands the gate let through; their positions (row k + 1: after
        # sample k's period), the pedal scaled, reproduce the run
        gate, model = CommandGate(), ServoModel.of(cfg.plant_config(), H)
        rotor = np.array([model.step(gate.admit(uk)[0]) for uk in u])
        if fault == "tail_rotor_loss":
            assert res.servo is None
            np.testing.assert_array_equal(rotor[:, :3], u[:, :3])
            np.testing.assert_array_equal(rotor[:, 3], 0.0)
        else:
            np.testing.assert_array_equal(res.servo, _servo_positions(cfg, u))
        if fault == "servo_runaway":    # delta_lat at the rate limit up to its +travel
            top, travel = 4.0 * H, cfg.plant_servo_travel_rad[2]
            want = np.minimum(top * np.arange(n), travel)
            np.testing.assert_allclose(res.servo[:, 2], want, rtol=1e-9, atol=1e-15)
        np.testing.assert_array_equal(_replay(cfg, x, rotor), x)
    else:
        pytest.fail(f"no check for fault {fault!r}")


def _servo_positions(cfg: RunConfig, u: np.ndarray) -> np.ndarray:
    """The servos' positions at each sample for the commands u, gated as the plant does."""
    gate, model = CommandGate(), ServoModel.of(cfg.plant_config(), H)
    out = []
    for uk in u:
        out.append(model.positions)
        model.step(gate.admit(uk)[0])
    return np.array(out)


def test_violent_gust_ends_the_run_with_a_report_not_nan():
    cfg = RunConfig.from_files(seed=0, duration_s=5.0, control_rate_hz=500.0,
                               disturbance_enabled=False,
                               faults=faults(gust_type="step", gust_start_s=1.0,
                                             gust_duration_s=4.0,
                                             gust_amplitude_m_s2=[0.0, 0.0, -40.0]))
    res = simulate(cfg)
    # measured: the roll passes 85 deg at t = 1.196 s, 0.2 s into the gust
    assert res.end_reason.startswith("diverged: |roll| = "), res.end_reason
    assert res.t[-1] == pytest.approx(1.196, abs=0.01) and np.all(np.isfinite(res.u))


# --- property: the validators never fail with anything but ParameterError -------------
_values = st.one_of(st.none(), st.booleans(), st.integers(-10, 10),
                    st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=8), st.lists(st.floats(allow_nan=True), max_size=13),
                    st.sampled_from(["none", "delta_col", "step", "dryden", "one_minus_cos"]))


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(PARAMETER_NAMES + ("typo_key",)), _values, max_size=6))
def test_fault_validator_accepts_or_names_the_problem(params):
    try:
        cfg = FaultConfig.from_parameters({f"faults.{k}": v for k, v in params.items()})
    except ParameterError as exc:
        assert "faults." in str(exc)
        return
    # Accepted: every number finite and in its documented range, and the injector runs on it.
    assert 0.0 <= cfg.odometry_drop_rate < 1.0 and 0.0 <= cfg.command_drop_rate < 1.0
    assert all(math.isfinite(v) for v in (*cfg.odometry_noise_std, *cfg.odometry_bias,
                                          *cfg.gust_amplitude_m_s2))
    inj = FaultInjector(cfg, 0.01)
    assert np.all(np.isfinite(inj.measure(np.zeros(12))))
    assert np.all(np.isfinite(inj.actuate(0.0, np.zeros(4))))


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=4, max_size=4))
def test_command_check_refuses_exactly_the_non_finite_and_out_of_range(u):
    u = np.array(u)
    bad = command_problem(u)
    ok = bool(np.all(np.isfinite(u)) and np.max(np.abs(u)) <= math.pi / 2)
    assert (bad is None) == ok


# --- a controller restarted mid-run: control_step.ControlStep, as the node runs it ----------
def _restart_run(outage_s: float, rejoin: bool, seed: int = 1, end_s: float = 14.0):
    """Slalom at 200 Hz until ``end_s``; the controller dies at 2 s, the plant holds trim
    (delta = 0) for ``outage_s``, and a fresh controller takes over (the observer goes on, its
    input model on trim, as the nodes do): the controller node's own step
    (:class:`ControlStep`, rejoining or, for comparison, not)."""
    from heli_control.control.control_step import ControlStep
    cfg = RunConfig.from_files(seed=seed, duration_s=end_s, control_rate_hz=200.0)
    parts = cfg.build()
    plant, obs = parts.plant, parts.observer
    traj = cfg.trajectory(plant.x)
    h, kill, back = cfg.control_period_s, 2.0, 2.0 + outage_s
    step, u = ControlStep(cfg, may_rejoin=False), np.zeros(4)
    n = int(round(end_s / h)) + 1
    rows = traj.sample_array(np.arange(n) * h)      # row k: traj.sample(k h), to the bit
    for k in range(n):
        t, x = k * h, plant.x
        if vehicle_lost(x):
            return None
        d_hat = obs.update(x)
        if kill <= t < back - 1e-9:
            u = np.zeros(4)
        else:
            if t >= back - 1e-9 and step.started.t_s < kill:   # the restarted controller
                step = ControlStep(cfg, may_rejoin=rejoin)
            u = step.compute(t, x, rows[k], d_hat)
            if command_problem(u) is not None:
                return None                      # the plant would refuse it: as good as lost
        obs.set_command(u)
        plant.step(u, h)
    assert step.started.t_s == pytest.approx(back, abs=h)
    assert (step.started.rejoin is not None) == rejoin
    return float(np.linalg.norm(plant.x[0:3] - traj.sample(end_s).pos))


def test_restarted_controller_rejoins_under_the_disturbance():
    # Measured: a fresh controller 2-5 m off the reference demands commands of radians at once and
    # the vehicle is lost; blending its reference from its own motion (Rejoin) brings it back to
    # centimetres.
    for outage in (1.5, 2.0):
        assert _restart_run(outage, rejoin=False) is None
        final = _restart_run(outage, rejoin=True)
        # the rejoin done by t = 14 s (lost without): measured 2.5 / 1.8 cm
        assert final is not None and final < 0.075, (outage, final)


def test_rejoin_width_keeps_the_blend_within_its_acceleration():
    """The width from trajectories.rejoin_width_s scales the blend's acceleration to
    REJOIN_MAX_ACCEL_M_S2 (checked by sampling the blended reference), and a short gap keeps the
    configured minimum."""
    from heli_control.control.trajectories import (
        REJOIN_MAX_ACCEL_M_S2,
        ReferenceSample,
        Rejoin,
        rejoin_width_s,
    )
    hover = ReferenceSample(0.0, np.array([0.0, 0.0, -1.0]), np.zeros(3), np.zeros(3),
                            0.0, 0.0, 0.0)
    for gap, speed in ((30.0, 0.0), (0.0, 6.0), (20.0, 5.0), (0.5, 0.2)):
        state = np.zeros(12)
        state[0:3] = hover.pos + np.array([gap, 0.0, 0.0])
        state[3] = speed
        width = rejoin_width_s(state, hover, minimum_s=4.0)
        rj = Rejoin(0.0, state, width)
        acc = [np.linalg.norm(rj(ReferenceSample(t, hover.pos, hover.vel, hover.acc,
                                                 0.0, 0.0, 0.0)).acc)
               for t in np.linspace(0.0, width, 4001)]
        # each term is sized at the start; the gap grows while the velocities differ (docstring):
        # 2.2x at most here
        assert max(acc) <= 2.5 * REJOIN_MAX_ACCEL_M_S2, (gap, speed, width, max(acc))
        if gap > 5 or speed > 2:
            assert width > 4.0 and max(acc) >= 0.3 * REJOIN_MAX_ACCEL_M_S2, (gap, speed, width,
                                                                              max(acc))
        else:
            assert width == 4.0
