"""Offline closed loop: plant, observer, trajectory and controller (Section 5 scenario), short
runs.

Expectations come from the paper (R_1 is a column of a rotation matrix, so
|r13|, |r23| <= 1; the DOBC should track better and chatter less than the
BSMC) and from independent recomputation (R_1d at t = 0 from (68), the thrust
tilt the path needs from (13)), not from earlier outputs of the code.
"""

import json
import math

import numpy as np
import pytest

from heli_control.control.trajectories import smooth_slalom
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.metrics import compute_metrics, row_distances
from heli_control.sim.run_result import required_thrust_tilt
from heli_control.tools import offline_sim as offline_cli

G = 9.81
Z_COL = -131.4125


def _rms(v):
    return float(np.sqrt(np.mean(np.asarray(v) ** 2)))


@pytest.fixture(scope="module")
def paper_run():
    return simulate(RunConfig(variant="paper", duration_s=3.0))


@pytest.fixture(scope="module")
def dobc_run():
    return simulate(RunConfig(controller="dobc", duration_s=8.0, metrics_from_s=5.0))


@pytest.fixture(scope="module")
def bsmc_run():
    return simulate(RunConfig(controller="bsmc", duration_s=8.0, metrics_from_s=5.0))


def _metrics(r, with_observer):
    return compute_metrics(r.t, r.x, r.u, r.ref, r.ref_paper, r.d_true,
                           r.d_hat if with_observer else None,
                           metrics_from_s=r.config.metrics_from_s)


# ---------------------------------------------------------------------------
# The paper as written

def test_paper_variant_diverges_early(paper_run):
    r = paper_run
    assert r.diverged is True
    assert r.end_reason.startswith("diverged")
    assert 1.0 <= r.t[-1] <= 2.0
    # It really lost attitude (not merely drifted): tilt beyond 85 deg.
    assert np.max(np.abs(r.x[-1, 6:8])) > math.radians(85)


def test_paper_variant_demands_impossible_orientation_at_t0(paper_run):
    """R_1d = [r13 r23]_d of (68) at t = 0 exceeds 1: no rotation matrix has such a column."""
    r = paper_run
    r1d = r.virtual[0, :2]
    assert np.max(np.abs(r1d)) > 1.0
    # Independent evaluation of (68) at t = 0: P_d = [0 0 0] (95), Ṗ_d = 0, P̈_d = [2 0 0];
    # P0 = [8 2 1], V0 = 0, d̂ = 0 (the observer starts with e = 0); Table 2 gains.
    e_p1 = np.array([0.0, 0.0]) - np.array([8.0, 2.0])
    v1d = 0.0 + 1.0 * e_p1                      # (63)
    e_v1 = v1d - 0.0                            # (60)
    v1d_dot = np.array([2.0, 0.0]) + 1.0 * (0.0 - 0.0)
    num = v1d_dot - 0.0 + 3.0 * e_v1 + e_p1
    # δ_col(0) from (44), (48), (47), (80) and (85) with z = 0: e_z = -1, e_w = -1,
    # δ_col,equ = 0, v_w = -λ_w e_w/|e_w|^½ = 0.15, δ_col = -v_w/(r33 Z_col).
    d_col = -0.15 / Z_COL
    assert r.u[0, 0] == pytest.approx(d_col, rel=1e-9)
    thrust = -G + Z_COL * d_col                 # w = 0
    np.testing.assert_allclose(r1d, num / thrust, rtol=1e-9)


# ---------------------------------------------------------------------------
# Corrected DOBC and the BSMC baseline

def test_corrected_dobc_tracks(dobc_run):
    r = dobc_run
    assert r.diverged is False
    assert r.end_reason == "completed"
    assert r.t[-1] == pytest.approx(8.0)
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.u))
    win = r.t >= 5.0
    err = np.linalg.norm(r.x[win, 0:3] - r.ref[win, 0:3], axis=1)
    assert _rms(err) < 0.0012          # measured 0.38 mm
    # The reference it tracks is the slalom: by t = 8 s it has travelled tens of metres.
    assert r.ref[-1, 0] > 25.0
    # It starts at the vehicle (corrected reference) and stays level within Assumption 5.
    np.testing.assert_allclose(r.ref[0, 0:3], [8.0, 2.0, 1.0], atol=1e-9)
    assert np.max(np.abs(r.x[:, 6:8])) < math.radians(60)


def test_dobc_smoother_and_more_accurate_than_bsmc(dobc_run, bsmc_run):
    assert not dobc_run.diverged and not bsmc_run.diverged
    md, mb = _metrics(dobc_run, True), _metrics(bsmc_run, False)
    for ch in ("col", "lon", "lat", "ped"):
        assert md["control_total_variation"][ch] < mb["control_total_variation"][ch], ch
    # measured 1.3 mm against 0.254 m: 194 times smaller
    assert md["rms_pos_error_m"] * 90 < mb["rms_pos_error_m"]
    # The BSMC chatters: its collective reverses direction on most samples.
    du = np.diff(bsmc_run.u[:, 0])
    reversals = np.mean(np.sign(du[1:]) * np.sign(du[:-1]) < 0)
    assert reversals > 0.5


def test_observer_estimates_converge(dobc_run):
    r = dobc_run
    win = r.t >= 3.0
    err_v = np.linalg.norm(r.d_hat[win, 0:3] - r.d_true[win, 0:3], axis=1)
    assert _rms(err_v) < 0.018         # measured 0.0058 m/s²
    # At t = 0 the estimate is 0 while d is not: the error really shrank.
    assert np.linalg.norm(r.d_true[0, 0:3]) > 0.1
    err_om = np.linalg.norm(r.d_hat[win, 3:6] - r.d_true[win, 3:6], axis=1)
    assert _rms(err_om) < 0.3          # measured 0.122 rad/s²
    # d_true is the Section 5 disturbance at the recorded state (independent recomputation).
    delta = np.random.default_rng(0).uniform(-0.1, 0.1, (6, 12))
    k = len(r.t) // 2
    wind = np.array([1, 2, 0.5, 0, 0, 0]) * math.sin(0.1 * r.t[k])
    np.testing.assert_allclose(r.d_true[k], delta @ r.x[k] + wind, atol=1e-12)


def test_hover_under_disturbance_tilts_as_physics_requires():
    """Hover at the origin with seed 0: to stand still, the thrust must cancel g e3 + d_V (13),
    so the body z axis (down) points along g e3 + d_V, tilted away from the vertical."""
    from heli_sim.physics.model import rotation_matrix

    r = simulate(RunConfig(scenario="hover", duration_s=6.0))
    assert r.end_reason == "completed"
    assert np.linalg.norm(r.x[-1, 0:3]) < 0.0025      # measured 0.84 mm
    angles, tilts = [], []
    for k in np.nonzero(r.t >= 5.0)[0]:
        z_body = rotation_matrix(r.x[k, 6:9])[:, 2]
        need = np.array([0.0, 0.0, G]) + r.d_true[k, 0:3]
        angles.append(math.acos(np.clip(z_body @ need / np.linalg.norm(need), -1, 1)))
        tilts.append(math.acos(np.clip(z_body[2], -1, 1)))
    assert min(tilts) > 0.05          # the disturbance really needs a tilt...
    assert max(angles) < 0.02         # ...and the vehicle holds the one physics asks for


# ---------------------------------------------------------------------------
# Determinism

def test_runs_are_deterministic():
    a = simulate(RunConfig(duration_s=2.0, seed=0))
    b = simulate(RunConfig(duration_s=2.0, seed=0))
    c = simulate(RunConfig(duration_s=2.0, seed=1))
    assert np.array_equal(a.x, b.x)
    assert np.array_equal(a.u, b.u)
    assert np.array_equal(a.d_hat, b.d_hat)
    assert a.x.shape == c.x.shape
    assert not np.array_equal(a.x, c.x)


# ---------------------------------------------------------------------------
# Feasibility of the path for a seed

def _path_tilt(seed, t_end, step=1e-3, max_tilt=math.radians(80)):
    """Thrust tilt the smoothed slalom needs under seed's d, from (13), independent of
    closed_loop."""
    traj = smooth_slalom(np.array([8.0, 2.0, 1.0, 0.2]), 2.0, 4.0)
    delta = np.random.default_rng(seed).uniform(-0.1, 0.1, (6, 12))
    ts = np.arange(0.0, t_end + step / 2, step)
    tilt = np.empty(len(ts))
    for i, t in enumerate(ts):
        d = traj.derivatives(t)
        x_path = np.zeros(12)
        x_path[0:3], x_path[3:6], x_path[8] = d[0, :3], d[1, :3], d[0, 3]
        d_v = delta[:3] @ x_path + np.array([1.0, 2.0, 0.5]) * math.sin(0.1 * t)
        a = d[2, :3] - np.array([0.0, 0.0, G]) - d_v     # = R e3 T
        # T < 0 (thrust up the body z axis): body z = -a/|a|, angle to the world down axis.
        tilt[i] = math.acos(np.clip(-a[2] / np.linalg.norm(a), -1, 1))
    return ts, tilt


def test_required_thrust_tilt_formula():
    assert required_thrust_tilt(np.zeros(3), np.zeros(3), G) == pytest.approx((0.0, G))
    tilt, mag = required_thrust_tilt(np.array([G, 0.0, 0.0]), np.zeros(3), G)
    assert tilt == pytest.approx(math.pi / 4) and mag == pytest.approx(G * math.sqrt(2))
    # A disturbance pushing up harder than g needs the thrust pointing down.
    tilt, _ = required_thrust_tilt(np.zeros(3), np.array([0.0, 0.0, -2 * G]), G)
    assert tilt == pytest.approx(math.pi)


def test_seed0_path_is_feasible_throughout():
    _, tilt = _path_tilt(0, 25.0, step=5e-3)
    assert np.max(tilt) < math.radians(80)


def test_infeasible_seed_ends_run_as_infeasible_not_diverged():
    ts, tilt = _path_tilt(8, 12.0)
    bad = np.nonzero(tilt > math.radians(80))[0]
    assert len(bad) > 0
    t_first = ts[bad[0]]
    assert 10.0 < t_first < 12.0

    r = simulate(RunConfig(seed=8, duration_s=14.0))
    assert r.end_reason.startswith("infeasible"), r.end_reason
    assert r.diverged is False
    assert r.t[-1] == pytest.approx(t_first, abs=2e-3)
    # Still on the path when stopped: the stop is the path's fault, not the controller's.
    assert np.linalg.norm(r.x[-1, 0:3] - r.ref[-1, 0:3]) < 0.1


# ---------------------------------------------------------------------------
# No NaN reaches the plant

@pytest.mark.parametrize("controller", ["dobc", "bsmc"])
@pytest.mark.parametrize("variant", ["paper", "corrected"])
@pytest.mark.parametrize("roll_deg,pitch_deg",
                         [(89, 0), (-89, 0), (0, 89), (89, 89), (90, 0), (0, -90), (180, 0)])
def test_controller_output_finite_at_extreme_attitude(controller, variant, roll_deg, pitch_deg):
    cfg = RunConfig(controller=controller, variant=variant, duration_s=1.0)
    parts = cfg.build()
    x = np.zeros(12)
    x[0:3] = [1.0, -2.0, 0.5]
    x[3:6] = [1.0, 2.0, -3.0]
    x[6], x[7] = math.radians(roll_deg), math.radians(pitch_deg)
    x[9:12] = [3.0, -2.0, 1.0]
    ref = cfg.trajectory().sample(0.5)
    d_hat = np.array([0.1, 0.2, -0.3, 1.0, -1.0, 0.5])
    for _ in range(5):
        u = parts.controller.compute(x, ref, d_hat)
        assert u.shape == (4,)
        assert np.all(np.isfinite(u))


# ---------------------------------------------------------------------------
# Offline CLI

METRIC_KEYS = {"variant", "diverged", "end_reason", "t_end_s", "rms_pos_error_m",
               "rms_pos_error_vs_paper_m", "max_pos_error_m", "final_pos_error_m",
               "rms_yaw_error_rad", "max_abs_roll_rad", "max_abs_pitch_rad",
               "control_total_variation", "max_abs_control", "observer_rms_error",
               "sim_time_s", "wall_time_s", "real_time_factor", "controller", "mode", "seed",
               "control_rate_hz"}


def _strict_json(path):
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(path.read_text(), parse_constant=refuse)


def test_offline_cli_writes_metrics_and_timeseries(tmp_path):
    out = tmp_path / "run"
    assert offline_cli.main(["--duration", "6", "--out", str(out), "--quiet"]) == 0
    m = _strict_json(out / "metrics.json")
    missing = METRIC_KEYS - set(m)
    assert not missing, missing
    for k in ("control_total_variation", "max_abs_control"):
        assert set(m[k]) == {"col", "lon", "lat", "ped"}
        assert all(isinstance(v, float) for v in m[k].values())
    assert set(m["observer_rms_error"]) == {"dV", "dOmega"}
    assert m["controller"] == "dobc" and m["variant"] == "corrected" and m["mode"] == "offline"
    assert m["seed"] == 0 and m["control_rate_hz"] == 1000.0
    assert m["diverged"] is False and m["end_reason"] == "completed"
    assert m["t_end_s"] == pytest.approx(6.0) and m["sim_time_s"] == pytest.approx(6.0)
    assert m["wall_time_s"] > 0 and m["real_time_factor"] == pytest.approx(6.0 / m["wall_time_s"])

    ts = np.load(out / "timeseries.npz")
    n = len(ts["t"])
    assert n == 6001
    for name, width in (("x", 12), ("u", 4), ("d_true", 6), ("d_hat", 6), ("ref", 12),
                        ("ref_paper", 12), ("virtual", 4)):
        assert ts[name].shape == (n, width), name
    # metrics.json is what the time series say (recomputed here over t >= 5 s).
    win = ts["t"] >= 5.0
    err = np.linalg.norm(ts["x"][win, 0:3] - ts["ref"][win, 0:3], axis=1)
    assert m["rms_pos_error_m"] == pytest.approx(_rms(err), rel=1e-9)
    assert m["max_abs_roll_rad"] == pytest.approx(np.max(np.abs(ts["x"][:, 6])), rel=1e-12)
    tv = np.sum(np.abs(np.diff(ts["u"], axis=0)), axis=0)
    assert ([m["control_total_variation"][c] for c in ("col", "lon", "lat", "ped")]
            == pytest.approx(tv, rel=1e-9))
    obs_err = np.linalg.norm(ts["d_hat"][win, 0:3] - ts["d_true"][win, 0:3], axis=1)
    assert m["observer_rms_error"]["dV"] == pytest.approx(_rms(obs_err), rel=1e-9)


def test_offline_cli_bsmc_short_run_has_nulls_not_nan(tmp_path):
    out = tmp_path / "bsmc"
    assert offline_cli.main(["--controller", "bsmc", "--duration", "1", "--out", str(out),
                             "--quiet"]) == 0
    text = (out / "metrics.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    m = _strict_json(out / "metrics.json")
    assert m["controller"] == "bsmc"
    assert m["observer_rms_error"] is None
    # The run ended before metrics_from_s = 5 s: window metrics cannot be computed.
    assert (m["rms_pos_error_m"] is None and m["max_pos_error_m"] is None
            and m["rms_yaw_error_rad"] is None)
    assert isinstance(m["final_pos_error_m"], float)


# ---------------------------------------------------------------------------
# metrics on synthetic data with a known answer

def _synthetic(n=11):
    t = np.linspace(0.0, 10.0, n)
    ref = np.zeros((n, 12))
    ref[:, 0] = np.linspace(0, 50, n)
    x = np.zeros((n, 12))
    x[:, 0:3] = ref[:, 0:3] + [0.1, 0.0, 0.0]
    return t, x, ref


def test_row_distances_are_numpys_to_the_bit():
    # The metrics take distances column by column (faster); they must be np.linalg.norm's
    # values, at magnitudes from 1e-150 to 1e150 and with zeros, infinities and NaN.
    rng = np.random.default_rng(3)
    scale = 10.0 ** rng.integers(-150, 150, size=(20_000, 1))
    a, b = rng.normal(size=(20_000, 6)) * scale, rng.normal(size=(20_000, 6)) * scale
    a[:5, 3:6] = [[0.0, -0.0, 0.0], [np.inf, 1.0, 0.0], [np.nan, 0.0, 1.0], [1e300, 1e300, 0.0],
                  [-3.0, 4.0, 12.0]]
    b[:5, 3:6] = 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        for first in (0, 3):
            got = row_distances(a, b, first)
            want = np.linalg.norm(a[:, first:first + 3] - b[:, first:first + 3], axis=1)
            assert np.array_equal(got, want, equal_nan=True)
    assert got[4] == 13.0


def test_metrics_constant_offset():
    t, x, ref = _synthetic()
    u = np.zeros((len(t), 4))
    m = compute_metrics(t, x, u, ref, ref, None, None, metrics_from_s=5.0)
    assert m["rms_pos_error_m"] == pytest.approx(0.1)
    assert m["max_pos_error_m"] == pytest.approx(0.1)
    assert m["final_pos_error_m"] == pytest.approx(0.1)
    assert m["rms_pos_error_vs_paper_m"] == pytest.approx(0.1)
    assert m["rms_yaw_error_rad"] == 0.0
    assert m["observer_rms_error"] is None
    assert m["control_total_variation"] == {"col": 0.0, "lon": 0.0, "lat": 0.0, "ped": 0.0}


def test_metrics_window_and_paper_reference():
    t, x, ref = _synthetic()
    x[t < 5.0, 1] += 100.0  # a huge error before the window must not count
    paper = ref.copy()
    paper[:, 2] = 0.3       # 0.3 m vertical offset from the raw reference
    m = compute_metrics(t, x, np.zeros((len(t), 4)), ref, paper, None, None, metrics_from_s=5.0)
    assert m["rms_pos_error_m"] == pytest.approx(0.1)
    assert m["rms_pos_error_vs_paper_m"] == pytest.approx(math.hypot(0.1, 0.3))


def test_metrics_total_variation_and_max_control():
    t, x, ref = _synthetic(5)
    u = np.zeros((5, 4))
    u[:, 0] = [0.0, 1.0, -1.0, 2.0, 2.0]    # |Δ| = 1 + 2 + 3 + 0 = 6
    u[:, 1] = [0.5, 0.5, 0.5, 0.5, 0.5]     # 0
    u[:, 2] = [0.0, -0.1, 0.1, -0.1, 0.1]   # 0.1 + 0.2·3 = 0.7
    u[:, 3] = np.linspace(0, -4, 5)          # monotone: 4
    m = compute_metrics(t, x, u, ref, ref, None, None)
    tv = m["control_total_variation"]
    assert tv["col"] == pytest.approx(6.0) and tv["lon"] == 0.0
    assert tv["lat"] == pytest.approx(0.7) and tv["ped"] == pytest.approx(4.0)
    mx = m["max_abs_control"]
    assert (mx["col"], mx["lon"], mx["lat"], mx["ped"]) == pytest.approx((2.0, 0.5, 0.1, 4.0))


def test_metrics_yaw_error_wraps_and_attitude_maxima():
    t, x, ref = _synthetic()
    ref[:, 9] = math.pi - 0.01
    x[:, 8] = -math.pi + 0.01   # 0.02 rad away across the ±π seam, not 2π - 0.02
    x[:, 6] = np.linspace(-0.4, 0.2, len(t))
    x[:, 7] = 0.05
    m = compute_metrics(t, x, np.zeros((len(t), 4)), ref, ref, None, None, metrics_from_s=0.0)
    assert m["rms_yaw_error_rad"] == pytest.approx(0.02, rel=1e-9)
    assert m["max_abs_roll_rad"] == pytest.approx(0.4)
    assert m["max_abs_pitch_rad"] == pytest.approx(0.05)


def test_metrics_observer_error():
    t, x, ref = _synthetic()
    d_true = np.zeros((len(t), 6))
    d_hat = d_true.copy()
    d_hat[:, 0:3] = [0.3, 0.4, 0.0]    # |e_V| = 0.5
    d_hat[:, 3:6] = [0.0, 0.0, -2.0]   # |e_Ω| = 2
    m = compute_metrics(t, x, np.zeros((len(t), 4)), ref, ref, d_true, d_hat)
    assert m["observer_rms_error"]["dV"] == pytest.approx(0.5)
    assert m["observer_rms_error"]["dOmega"] == pytest.approx(2.0)


def test_metrics_empty_window_is_none_and_json_safe():
    t, x, ref = _synthetic()
    m = compute_metrics(t, x, np.zeros((len(t), 4)), ref, ref, np.zeros((len(t), 6)),
                        np.zeros((len(t), 6)), metrics_from_s=100.0)
    assert m["rms_pos_error_m"] is None and m["max_pos_error_m"] is None
    assert m["observer_rms_error"] == {"dV": None, "dOmega": None}
    json.dumps(m, allow_nan=False)


# ---------------------------------------------------------------------------
# The controller's algebra: with d = d̂ the equivalent controls (48), (56), (77)
# cancel the model, so each sliding variable obeys ṡ = v of (80)-(82) exactly.
# Checked on a fresh controller (law states z = 0, differentiators output 0 on
# their first sample), against the plant model and hand-written (52), (63),
# (68), (73).

def _wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def _expected_v(kind, s, lam, alpha_or_k, k_lin=0.0):
    """v of the law on its first call: super-twisting (85) with z = 0, or -k sign(s) for the
    BSMC."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    if kind == "dobc":
        n = np.linalg.norm(s)
        return -lam * s / math.sqrt(n) - k_lin * s
    return -alpha_or_k * np.sign(s) - k_lin * s


@pytest.mark.parametrize("controller", ["dobc", "bsmc"])
@pytest.mark.parametrize("variant", ["paper", "corrected"])
@pytest.mark.parametrize("case", range(4))
def test_equivalent_controls_cancel_the_model(controller, variant, case):
    from heli_control.control.trajectories import ReferenceSample
    from heli_sim.physics.model import (
        HelicopterParams,
        derivatives,
        euler_rate_matrix,
        rotation_matrix,
    )

    rng = np.random.default_rng(100 + case)
    # the laws' first output as (85) writes it: the explicit discretization (the implicit one's
    # first v also reaches ahead to the end of the period, tested in test_super_twisting.py)
    cfg = RunConfig(controller=controller, variant=variant, duration_s=1.0,
                    discretization="explicit")
    ctrl = cfg.build_controller()
    p = HelicopterParams()
    x = np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3),
                        rng.uniform([-0.5, -0.5, -math.pi], [0.5, 0.5, math.pi]),
                        rng.uniform(-1, 1, 3)])
    ref = ReferenceSample(0.7, rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3),
                          rng.uniform(-2, 2, 3), *rng.uniform(-1, 1, 3))
    d_hat = rng.uniform(-1, 1, 6) if controller == "dobc" else np.zeros(6)
    u = ctrl.compute(x, ref, d_hat)
    assert not ctrl.status.saturated
    # the model, with the disturbance the controller believes in
    xdot = derivatives(p, x, u, d_hat)
    g2 = cfg.dobc_gains
    sw = cfg.bsmc_gains
    k_lin = cfg.active_corrections.omega1_linear_gain
    c_cross = cfg.active_corrections.cross_term_scale
    w, V, Om = x[5], x[3:6], x[9:12]
    R = rotation_matrix(x[6:9])

    # Altitude (44), (50), (80): ė_w = ẇ_d - ẇ = v_w.
    e_z = ref.pos[2] - x[2]
    e_w = ref.vel[2] + g2.k_z * e_z - w
    w_d_dot = ref.acc[2] + g2.k_z * (ref.vel[2] - w)
    v_w = _expected_v(controller, e_w, g2.lam_w, sw.k_sw_w)
    assert w_d_dot - xdot[5] == pytest.approx(v_w[0], rel=1e-9, abs=1e-9)

    # Horizontal (59)-(68): R_1d from the thrust the controller uses.
    e_p1 = ref.pos[:2] - x[:2]
    e_v1 = ref.vel[:2] + np.asarray(g2.k_p1) * e_p1 - V[:2]
    v1d_dot = ref.acc[:2] + np.asarray(g2.k_p1) * (ref.vel[:2] - V[:2])
    if controller == "dobc":
        thrust = -G + p.z_w * w + p.z_col * u[0]
    else:  # the BSMC forms T with δ_col,equ = δ_col + v_w/(r33 Z_col)
        thrust = -G + p.z_w * w + p.z_col * (u[0] + v_w[0] / (R[2, 2] * p.z_col))
    r1d = (v1d_dot - d_hat[:2] + np.asarray(g2.k_v1) * e_v1 + e_p1) / thrust
    np.testing.assert_allclose(ctrl.status.r1d, r1d, rtol=1e-9, atol=1e-12)
    # (73) with Ṙ_1d = 0 (first differentiator sample); Π1 from R.
    Pi1 = np.array([[-R[0, 1], R[0, 0]], [-R[1, 1], R[1, 0]]])
    e_r1 = r1d - R[:2, 2]
    om1d = np.linalg.solve(Pi1, c_cross * e_v1 * thrust + np.asarray(g2.k_r1) * e_r1)
    np.testing.assert_allclose(ctrl.status.omega1d, om1d, rtol=1e-9, atol=1e-12)
    # (79), (82): ė_Ω1 = Ω̇_1d - Ω̇_1 = v_Ω1, with Ω̇_1d = 0 on the first sample.
    e_om1 = om1d - Om[:2]
    v_om1 = _expected_v(controller, e_om1, g2.lam_omega1, sw.k_sw_omega1, k_lin)
    np.testing.assert_allclose(0.0 - xdot[9:11], v_om1, rtol=1e-8, atol=1e-9)

    # Yaw (52), (58), (81): ė_r = ṙ_d - ṙ = v_r, ṙ_d the time derivative of (52)
    # along the motion (Θ̇ = ΠΩ, ψ_d, ψ̇_d from the reference), with q̇ taken as
    # Ω̇_1d,q = 0 as the controller does; here by central differences.
    def r_d(theta, psi_d, psi_d_dot):
        phi, th, psi = theta
        return (math.cos(th) / math.cos(phi)) * (psi_d_dot + g2.k_psi * _wrap(psi_d - psi)) \
            - (math.sin(phi) / math.cos(phi)) * Om[1]

    th_dot = euler_rate_matrix(x[6:9]) @ Om
    eps = 1e-6
    ahead = r_d(x[6:9] + eps * th_dot, ref.yaw + eps * ref.yaw_rate,
                ref.yaw_rate + eps * ref.yaw_acc)
    behind = r_d(x[6:9] - eps * th_dot, ref.yaw - eps * ref.yaw_rate,
                 ref.yaw_rate - eps * ref.yaw_acc)
    r_d_dot = (ahead - behind) / (2 * eps)
    e_r = r_d(x[6:9], ref.yaw, ref.yaw_rate) - Om[2]
    v_r = _expected_v(controller, e_r, g2.lam_r, sw.k_sw_r)
    assert r_d_dot - xdot[11] == pytest.approx(v_r[0], rel=1e-6, abs=1e-6)


def test_metrics_never_nan_even_with_a_non_finite_sample():
    """The run's last sample is recorded before the "non-finite state" end check (and a
    bag may hold a NaN sample): with NaN in d_hat/d_true inside the window,
    observer_rms_error.dV/dOmega must still be a number or None, never NaN, so that
    metrics.json stays valid JSON.
    """
    t, x, ref = _synthetic()
    d_true = np.zeros((len(t), 6))
    d_hat = np.full((len(t), 6), 0.1)
    x[-1, :] = np.nan
    d_true[-1, :] = np.nan
    d_hat[-1, :] = np.nan
    m = compute_metrics(t, x, np.zeros((len(t), 4)), ref, ref, d_true, d_hat, metrics_from_s=5.0)
    json.dumps(m, allow_nan=False)  # raises ValueError on NaN anywhere, nested dicts included
