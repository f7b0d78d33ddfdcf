"""Super-twisting law (85), observer (31)/(32) and differentiator (89), in closed loop with known
signals.

Gains are chosen from the paper's conditions, computed in the test: (23) of
Theorem 2 for the law, (36)/(39) of Theorem 6 for the observer; the
differentiator is Levant's, which needs k2 above the Lipschitz bound of the
signal's derivative.
"""

import math
import warnings

import numpy as np
import pytest

from heli_control.control.super_twisting import (
    SignLaw,
    StaDifferentiator,
    SuperTwistingLaw,
    SuperTwistingObserver,
    implicit_step_columns,
    sqrt_unit,
    unit,
)
from heli_sim.numerics.columns import SCALAR

# ---------------------------------------------------------------------------
# unit vectors

@pytest.mark.parametrize("dim", [1, 2, 3])
def test_unit_and_sqrt_unit_at_zero(dim):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(all="raise"):
            a = unit(np.zeros(dim))
            b = sqrt_unit(np.zeros(dim))
    np.testing.assert_array_equal(a, np.zeros(dim))
    np.testing.assert_array_equal(b, np.zeros(dim))
    assert a.shape == (dim,) and b.shape == (dim,)


def test_unit_and_sqrt_unit_norms():
    rng = np.random.default_rng(0)
    for _ in range(50):
        s = rng.normal(size=3) * 10 ** rng.uniform(-8, 3)
        n = np.linalg.norm(s)
        assert np.linalg.norm(unit(s)) == pytest.approx(1.0, rel=1e-12)
        assert np.linalg.norm(sqrt_unit(s)) == pytest.approx(math.sqrt(n), rel=1e-12)
        np.testing.assert_allclose(unit(s) * n, s, rtol=1e-12)


def test_laws_finite_at_zero_sliding_variable():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(all="raise"):
            law = SuperTwistingLaw(2, 1.0, 2.0, 3.0)
            v = law(np.zeros(2), 1e-3)
            obs = SuperTwistingObserver(3, 1.0, 2.0)
            d = obs.estimate(np.ones(3))  # first call: e = 0
            obs.propagate(np.zeros(3), 1e-3)
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(d, 0.0)


@pytest.mark.parametrize("cls,args", [
    (SuperTwistingLaw, (2, 0.0, 1.0)), (SuperTwistingLaw, (2, 1.0, -1.0)),
    (SuperTwistingLaw, (2, 1.0, 1.0, -1.0)),
    (SuperTwistingObserver, (3, 0.0, 1.0)), (SuperTwistingObserver, (3, 1.0, 0.0)),
    (StaDifferentiator, (1, 0.0, 1.0)), (StaDifferentiator, (1, 1.0, -2.0)),
    (SignLaw, (1, 0.0)), (SignLaw, (1, 1.0, -1.0)),
])
def test_invalid_gains_rejected(cls, args):
    with pytest.raises(ValueError):
        cls(*args)


# ---------------------------------------------------------------------------
# Super-twisting law (85) in the loop ṡ = v + ρ(t)

H_LAW = 1e-4
LAM, ALPHA = 1.5, 2.0
RHO_AMP = 0.3


def _rho(t):
    return np.array([RHO_AMP * math.sin(t), RHO_AMP * math.sin(t + 1.0)])


def _theorem2_condition(lam, alpha, d1, d2):
    lam_min = max(2 * d1, 0.5 * d1 + math.sqrt(0.25 * d1 ** 2 + 2 * d2))
    alpha_min = ((2 * d1 * lam ** 3 + (1.125 * d1 ** 2 + 3 * d2) * lam ** 2
                  + 3 * d1 * d2 * lam + 2 * d2 ** 2)
                 / (lam * (lam - 2 * d1)))
    return lam > lam_min and alpha > alpha_min


def _lyapunov_P_Q(lam, alpha, d1, d2):
    """P of V = ξᵀPξ in (24) (ξ = [x1/‖x1‖^½, x2]) and Q of (26)."""
    P = np.array([[2 * alpha + lam ** 2 / 2, -lam / 2], [-lam / 2, 1.0]])
    q12 = -(lam ** 2 / 2 + 0.75 * lam * d1 + d2)
    q11 = lam * alpha + lam ** 3 / 2 - (2 * alpha + lam ** 2 / 2) * d1 - lam * d2
    Q = np.array([[q11, q12], [q12, lam / 2]])
    return P, Q


def _lyapunov_V(s, x2, lam, alpha):
    """V of (24) for s and x2, or for rows of them (the last axis is the vector)."""
    n = np.linalg.norm(s, axis=-1, keepdims=True)
    xi1 = np.divide(s, np.sqrt(n), out=np.zeros_like(s), where=n > 0)
    return (2 * alpha * n[..., 0] + 0.5 * np.sum(x2 * x2, axis=-1)
            + 0.5 * np.sum((lam * xi1 - x2) ** 2, axis=-1))


def _run_law(k_lin, duration=4.0):
    law = SuperTwistingLaw(2, LAM, ALPHA, k_lin)
    s = np.array([1.0, -0.5])
    n = int(round(duration / H_LAW))
    s_rows, z_rows = np.empty((n, 2)), np.empty((n, 2))
    t = 0.0
    for k in range(n):
        v = law(s, H_LAW)
        s = s + H_LAW * (v + _rho(t))
        t = (k + 1) * H_LAW
        s_rows[k], z_rows[k] = s, law.z
    t_rows = np.arange(1, n + 1) * H_LAW
    rho = RHO_AMP * np.sin(np.stack([t_rows, t_rows + 1.0], axis=1))    # _rho(t) per row
    return np.linalg.norm(s_rows, axis=1), _lyapunov_V(s_rows, z_rows + rho, LAM, ALPHA)


@pytest.fixture(scope="module")
def law_runs():
    return {k: _run_law(k) for k in (0.0, 2.0)}


def test_gains_satisfy_theorem2():
    # With x2 = z + ρ, the loop is (21) with ρ1 = 0 and ρ2 = ρ̇: δ1 = 0,
    # δ2 = sup‖ρ̇‖ = 0.3·√2 at most.
    d2 = RHO_AMP * math.sqrt(2)
    assert _theorem2_condition(LAM, ALPHA, 0.0, d2)
    P, Q = _lyapunov_P_Q(LAM, ALPHA, 0.0, d2)
    assert np.all(np.linalg.eigvalsh(P) > 0) and np.all(np.linalg.eigvalsh(Q) > 0)


@pytest.mark.parametrize("k_lin", [0.0, 2.0])
def test_super_twisting_law_converges_in_finite_time(law_runs, k_lin):
    norms, _ = law_runs[k_lin]
    eps = 10 * H_LAW  # 1e-3
    above = np.nonzero(norms >= eps)[0]
    t_reach = (above[-1] + 1) * H_LAW
    # Lyapunov bound T <= 2 V0^½ / γ of (28), γ = λmin(Q) λmin(P)^½ / λmax(P).
    d2 = RHO_AMP * math.sqrt(2)
    P, Q = _lyapunov_P_Q(LAM, ALPHA, 0.0, d2)
    pe = np.linalg.eigvalsh(P)
    gamma = np.linalg.eigvalsh(Q)[0] * math.sqrt(pe[0]) / pe[-1]
    V0 = _lyapunov_V(np.array([1.0, -0.5]), _rho(0.0), LAM, ALPHA)
    assert t_reach < 2 * math.sqrt(V0) / gamma
    # And a practical bound: well inside 3 s from ‖s0‖ = 1.1.
    assert t_reach < 3.0
    # Once there it stays, at the O(h²) accuracy of the Euler-discretised algorithm
    # (‖s‖ ~ (λh)² = 2.25e-8), although ρ keeps pushing at 0.3.
    tail = norms[int(3.0 / H_LAW):]
    assert tail.max() < 1e-3
    assert tail.max() < 20 * (LAM * H_LAW) ** 2


def test_lyapunov_function_decreases(law_runs):
    _, V = law_runs[0.0]
    V0 = _lyapunov_V(np.array([1.0, -0.5]), _rho(0.0), LAM, ALPHA)
    assert V[0] < V0
    # Nonincreasing during the reaching phase (before discretisation chatter dominates).
    reach = V[: int(1.5 / H_LAW)]
    assert np.all(np.diff(reach) <= 1e-6 * V0)
    assert V[-1] < 1e-5 * V0


def test_linear_term_speeds_up_reaching(law_runs):
    t0 = np.argmax(law_runs[0.0][0] < 1e-6)
    t2 = np.argmax(law_runs[2.0][0] < 1e-6)
    assert 0 < t2 < t0


def test_super_twisting_integral_term_learns_the_perturbation():
    """z of (85) learns -ρ: after convergence, v ≈ -ρ(t) continuously (no switching)."""
    law = SuperTwistingLaw(2, LAM, ALPHA)
    s = np.array([0.2, 0.1])
    vs, rhos = [], []
    for k in range(int(4.0 / H_LAW)):
        t = k * H_LAW
        v = law(s, H_LAW)
        s = s + H_LAW * (v + _rho(t))
        if t > 3.0:
            vs.append(v)
            rhos.append(_rho(t))
    err = np.array(vs) + np.array(rhos)
    assert np.max(np.linalg.norm(err, axis=1)) < 0.01
    # Increments of v stay O(h), i.e. v is practically continuous.
    assert np.max(np.abs(np.diff(np.array(vs), axis=0))) < 0.01


# ---------------------------------------------------------------------------
# Observer (31)/(32) on ẋ = f(t) + d(t)

H_OBS = 1e-3


def _f(t):
    return np.array([math.cos(t), -1.0, 0.5 * t])


def _d(t):
    return np.array([math.sin(t), 0.5 * math.cos(2 * t), 0.2])


def _x(t):
    # x(0) = [1, 2, -1]; x = x0 + ∫(f + d)
    return np.array([1 + math.sin(t) + (1 - math.cos(t)),
                     2 - t + 0.25 * math.sin(2 * t),
                     -1 + 0.25 * t * t + 0.2 * t])


def _run_observer(lam, alpha, h, duration=6.0):
    obs = SuperTwistingObserver(3, lam, alpha)
    n = int(round(duration / h))
    err = np.empty(n)
    for k in range(n):
        t = k * h
        d_hat = obs.estimate(_x(t))
        err[k] = np.linalg.norm(d_hat - _d(t))
        obs.propagate(_f(t), h)
    return err


def test_observer_analytic_plant_is_consistent():
    t, eps = 1.3, 1e-6
    np.testing.assert_allclose((_x(t + eps) - _x(t - eps)) / (2 * eps), _f(t) + _d(t), atol=1e-8)


def test_observer_converges_in_finite_time():
    D = math.sqrt(2.0)  # ‖ḋ‖ = ‖[cos t, -sin 2t, 0]‖ <= √2
    lam, alpha = 3.0, 6.0
    assert lam >= math.sqrt(2 * D) and alpha >= 3 * D + 2 * D ** 2 / lam ** 2  # (36)
    err = _run_observer(lam, alpha, H_OBS)
    assert err[0] > 0.5  # d̂ starts at 0, d(0) = [0, 0.5, 0.2]
    after = err[int(1.0 / H_OBS):]
    assert after.max() < 0.02
    assert np.sqrt(np.mean(err[int(3.0 / H_OBS):] ** 2)) < 0.01


def test_observer_error_is_first_order_in_the_period():
    """What remains after convergence is the discretisation: it halves with h."""
    e1 = _run_observer(3.0, 6.0, 1e-3, 4.0)[int(2.0 / 1e-3):].max()
    e2 = _run_observer(3.0, 6.0, 5e-4, 4.0)[int(2.0 / 5e-4):].max()
    assert 1.5 < e1 / e2 < 2.7


def test_observer_tracks_constant_disturbance():
    obs = SuperTwistingObserver(1, 1.0, 3.0)
    # ẋ = 0 + d with d = 2 constant: x(t) = 2t
    for k in range(5000):
        d_hat = obs.estimate(np.array([2.0 * k * 1e-3]))
        obs.propagate(np.zeros(1), 1e-3)
    assert d_hat[0] == pytest.approx(2.0, abs=0.01)


def test_observer_propagate_before_estimate_raises():
    with pytest.raises(RuntimeError):
        SuperTwistingObserver(3, 1.0, 1.0).propagate(np.zeros(3), 1e-3)


# ---------------------------------------------------------------------------
# Differentiator (89)

def _run_diff(amp, omega, h, duration=3.0, k1=20.0, k2=30.0):
    dif = StaDifferentiator(1, k1, k2)
    n = int(round(duration / h))
    err = np.empty(n)
    for k in range(n):
        t = k * h
        v = dif(np.array([amp * math.sin(omega * t) + 0.5 * t]), h)
        err[k] = v[0] - (amp * omega * math.cos(omega * t) + 0.5)
    return err


def test_differentiator_recovers_derivative():
    # x = sin 2t + 0.5 t: |ẍ| <= 4 < k2 = 30.
    err = _run_diff(1.0, 2.0, 1e-3)
    assert abs(err[0]) == pytest.approx(2.5)  # v̂ starts at 0
    tail = np.abs(err[int(1.0 / 1e-3):])
    # Euler-discretised (89) is exact only up to O(k2 h) chatter: k2 h = 0.03 per step.
    assert tail.max() < 5 * 30.0 * 1e-3
    assert np.sqrt(np.mean(tail ** 2)) < 0.08


def test_differentiator_accuracy_is_first_order_in_h():
    e1 = np.abs(_run_diff(1.0, 2.0, 1e-3, 2.0)[1000:]).max()
    e2 = np.abs(_run_diff(1.0, 2.0, 5e-4, 2.0)[2000:]).max()
    assert 1.6 < e1 / e2 < 2.5
    assert e2 < 0.06


def test_differentiator_cannot_follow_when_second_derivative_exceeds_k2():
    """2 sin(10 t): |ẍ| reaches 200 > k2 = 30. v̂ moves at most k2 per second, ẋ swings ±20 in
    0.31 s.

    This is the limitation of (89) with Table 2's k2: the derivative of a fast
    virtual control is not recovered.
    """
    err = _run_diff(2.0, 10.0, 1e-3)
    tail = np.abs(err[int(1.0 / 1e-3):])
    # v̂ can change by at most k2·π/10 ≈ 9.4 over a half period in which ẋ changes by 40.
    assert tail.max() > 10.0
    assert np.sqrt(np.mean(tail ** 2)) > 5.0


def test_differentiator_rate_of_change_is_bounded_by_k2():
    dif = StaDifferentiator(2, 20.0, 30.0)
    h = 1e-3
    prev = dif(np.array([0.0, 1.0]), h)
    for k in range(1, 500):
        v = dif(np.array([math.sin(50 * k * h), 5 * k * h]), h)
        assert np.all(np.abs(v - prev) <= 30.0 * h + 1e-12)
        prev = v


def test_sign_law():
    law = SignLaw(3, 2.0, 0.5)
    np.testing.assert_allclose(law(np.array([0.1, -3.0, 0.0]), 1e-3), [-2.05, 3.5, 0.0])


# ---------------------------------------------------------------------------
# Implicit (backward Euler) discretisation

@pytest.mark.parametrize("dim", [1, 2, 3])
def test_the_implicit_step_solves_its_generalized_equation(dim):
    """a·s + b·s/‖s‖^½ + c·n = w with n ∈ Sgn(s): on the sliding set (‖w‖ <= c) s = 0 and
    ‖n‖ <= 1, elsewhere n = s/‖s‖; the residual is round-off."""
    rng = np.random.default_rng(dim)
    for _ in range(500):
        w = list(rng.normal(scale=10.0 ** rng.uniform(-6, 1), size=dim))
        a, b = 1.0 + rng.uniform(0, 0.5), 10.0 ** rng.uniform(-5, -1)
        c = 10.0 ** rng.uniform(-8, -2)
        root, n = implicit_step_columns(SCALAR, w, a, b, c)
        s = root * root * np.array(n)
        resid = a * s + b * root * np.array(n) + c * np.array(n) - np.array(w)
        assert np.linalg.norm(resid) <= 1e-12 * (np.linalg.norm(w) + c)
        if np.linalg.norm(w) <= c:
            assert root == 0.0 and np.linalg.norm(n) <= 1.0 + 1e-15
        else:
            assert root > 0.0 and np.linalg.norm(n) == pytest.approx(1.0, abs=1e-15)


def _law_loop(implicit, h=1e-3, duration=3.0):
    """ṡ = v + ρ(t) integrated exactly over each held v: (s, v) rows."""
    law = SuperTwistingLaw(2, LAM, ALPHA, implicit=implicit)
    s = np.array([1.0, -0.5])
    rows_s, rows_v = [], []
    for k in range(int(round(duration / h))):
        t = k * h
        v = law(s, h)
        # ∫ ρ over [t, t + h] of ρ = 0.3 sin(t + φ)
        drift = RHO_AMP * np.array([math.cos(t) - math.cos(t + h),
                                    math.cos(t + 1.0) - math.cos(t + h + 1.0)])
        s = s + h * v + drift
        rows_s.append(s)
        rows_v.append(v)
    return np.array(rows_s), np.array(rows_v)


def test_the_implicit_law_slides_without_numerical_chattering():
    """At h = 1 ms the explicit law chatters on the sliding set (v jumps by up to ~hα a step);
    the implicit one reaches the set and stays with v ≈ -ρ, its increments those of ρ itself
    (the same sign from step to step). Its price: it is deadbeat on s, so the perturbation
    leaves s at h·ρ after each period (O(h)), where the explicit law's chatter keeps it at
    O(h²)."""
    h = 1e-3
    s_exp, v_exp = _law_loop(False, h)
    s_imp, v_imp = _law_loop(True, h)
    tail = slice(int(2.0 / h), None)
    t = np.arange(len(v_imp))[tail] * h
    rho = RHO_AMP * np.stack([np.sin(t), np.sin(t + 1.0)], axis=1)
    dv_imp, dv_exp = np.diff(v_imp[tail, 0]), np.diff(v_exp[tail, 0])
    lag1 = lambda d: np.corrcoef(d[:-1], d[1:])[0, 1]  # noqa: E731
    assert lag1(dv_imp) > 0.99 > lag1(dv_exp)
    assert np.max(np.abs(dv_imp)) < 1.01 * RHO_AMP * h     # |dρ/dt| h at most: no switching
    assert np.max(np.abs(dv_exp)) > 5 * np.max(np.abs(dv_imp))
    assert np.max(np.linalg.norm(v_imp[tail] + rho, axis=1)) < 2 * RHO_AMP * h
    s_tail = np.linalg.norm(s_imp[tail], axis=1)
    assert np.max(s_tail) == pytest.approx(RHO_AMP * h, rel=0.1)   # ‖ρ‖ <= 0.3 (two phases)
    assert np.max(np.linalg.norm(s_exp[tail], axis=1)) < 0.1 * RHO_AMP * h


def test_the_implicit_observer_and_differentiator_converge_without_chattering():
    h = 1e-3
    obs = SuperTwistingObserver(3, 3.0, 6.0, implicit=True)
    with pytest.raises(ValueError, match="period"):
        obs.estimate(_x(0.0))
    err = []
    for k in range(int(4.0 / h)):
        t = k * h
        err.append(np.linalg.norm(obs.estimate(_x(t), h) - _d(t)))
        obs.propagate(_f(t), h)
    explicit_tail = _run_observer(3.0, 6.0, h, 4.0)[int(2.0 / h):]
    assert max(err[int(2.0 / h):]) < 0.5 * explicit_tail.max()

    dif, dif_exp = StaDifferentiator(1, 20.0, 30.0, implicit=True), StaDifferentiator(1, 20, 30)
    est, est_exp, truth = [], [], []
    for k in range(int(3.0 / h)):
        t = k * h
        x = np.array([math.sin(2 * t) + 0.5 * t])
        est.append(dif(x, h)[0])
        est_exp.append(dif_exp(x, h)[0])
        truth.append(2 * math.cos(2 * t) + 0.5)
    tail = slice(int(1.0 / h), None)
    e_imp = np.array(est)[tail] - np.array(truth)[tail]
    e_exp = np.array(est_exp)[tail] - np.array(truth)[tail]
    # v̂ trails ẋ by about half a step (x̂ sees the sample of the step's start): O(h) accuracy,
    # without the explicit one's ±k2 h switching.
    assert np.max(np.abs(e_imp)) < 0.5 * np.max(np.abs(e_exp))
    assert np.max(np.abs(np.diff(est[int(1.0 / h):]))) < 5 * 4.0 * h
