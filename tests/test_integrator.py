"""RK4 plant with zero-order-hold input, against scipy's DOP853 and against rk4_step itself."""

import math

import numpy as np
import pytest

from heli_sim.numerics.integrator import HelicopterPlant, rk4_step
from heli_sim.physics.disturbance import CompoundedDisturbance
from heli_sim.physics.model import HelicopterParams, derivatives, initial_state

P = HelicopterParams()
U = np.array([0.002, 0.0004, -0.0003, 0.001])


def _x0():
    x0 = initial_state()
    x0[3:6] = [0.5, -0.3, 0.1]
    x0[9:12] = [0.05, -0.02, 0.03]
    return x0


@pytest.fixture(scope="module")
def reference_solution():
    """x(1 s) of the open-loop plant, constant δ plus the Section 5 disturbance of seed 3."""
    from scipy.integrate import solve_ivp  # (scipy only here: not at collection)
    dist = CompoundedDisturbance.from_seed(3)
    sol = solve_ivp(lambda t, x: derivatives(P, x, U, dist(t, x)), (0.0, 1.0), _x0(),
                    method="DOP853", rtol=1e-11, atol=1e-12)
    assert sol.success
    return sol.y[:, -1]


def _plant_error(dt, ref, period=0.1):
    plant = HelicopterPlant(P, CompoundedDisturbance.from_seed(3), _x0(), integration_step_s=dt)
    for _ in range(int(round(1.0 / period))):
        plant.step(U, period)
    assert plant.t == pytest.approx(1.0, abs=1e-12)
    return float(np.max(np.abs(plant.x - ref)))


def test_rk4_plant_matches_dop853(reference_solution):
    # The motion is not trivial over 1 s (so agreement means something).
    assert np.max(np.abs(reference_solution - _x0())) > 0.1
    assert _plant_error(1e-3, reference_solution) < 1e-8


def test_rk4_is_fourth_order(reference_solution):
    e1 = _plant_error(0.02, reference_solution)
    e2 = _plant_error(0.01, reference_solution)
    e3 = _plant_error(0.005, reference_solution)
    # Errors well above the reference's own accuracy, so the ratio is the method's.
    assert e3 > 1e-10
    for coarse, fine in ((e1, e2), (e2, e3)):
        order = math.log2(coarse / fine)
        assert 3.6 < order < 4.4, f"observed order {order:.2f} (errors {coarse:.3e} -> {fine:.3e})"


def test_rk4_step_exact_for_cubic():
    # Classical RK4 integrates x' = 3t^2 + 2t + 1 (a cubic x) exactly.
    f = lambda t, x: np.array([3 * t * t + 2 * t + 1])  # noqa: E731
    x = rk4_step(f, 0.5, np.array([2.0]), 0.3)
    exact = 2.0 + (0.8 ** 3 - 0.5 ** 3) + (0.8 ** 2 - 0.5 ** 2) + 0.3
    assert x[0] == pytest.approx(exact, rel=1e-14)


@pytest.mark.parametrize("period,n_sub", [(0.01, 10), (0.0105, 11), (0.001, 1), (0.0004, 1)])
def test_zero_order_hold_equals_repeated_rk4_steps(period, n_sub):
    dist = CompoundedDisturbance.from_seed(7)
    x0 = _x0()
    plant = HelicopterPlant(P, dist, x0, integration_step_s=1e-3, t0=2.0)
    plant.step(U, period)

    f = lambda t, x: derivatives(P, x, U, dist(t, x))  # noqa: E731
    dt = period / n_sub
    assert dt <= 1e-3 + 1e-15
    x, t = x0.copy(), 2.0
    for i in range(n_sub):
        x = rk4_step(f, t, x, dt)
        t = 2.0 + (i + 1) * dt
    # the plant's stages (floats, u taken once) are model.derivatives' arithmetic: the same bits
    np.testing.assert_array_equal(plant.x, x)
    assert plant.t == pytest.approx(2.0 + period, abs=1e-15)


def test_input_held_constant_across_the_period():
    """Holding u over 10 ms in 10 substeps equals 10 one-substep periods with the same u."""
    dist = CompoundedDisturbance.from_seed(2)
    a = HelicopterPlant(P, dist, _x0(), 1e-3)
    b = HelicopterPlant(P, dist, _x0(), 1e-3)
    a.step(U, 0.01)
    for _ in range(10):
        b.step(U, 0.001)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("bad,words", [
    (np.array([np.nan, 0, 0, 0]), ["command", "finite"]),
    (np.array([0, np.inf, 0, 0]), ["command", "finite"]),
    (np.zeros(3), ["command", "4"]),
    (np.zeros(5), ["command", "4"]),
    (np.zeros((4, 1)), ["command", "4"]),
])
def test_bad_command_rejected_and_state_unchanged(bad, words):
    plant = HelicopterPlant(P, CompoundedDisturbance.from_seed(0), _x0(), 1e-3)
    plant.step(U, 0.01)
    x_before, t_before = plant.x.copy(), plant.t
    with pytest.raises(ValueError) as exc:
        plant.step(bad, 0.01)
    msg = str(exc.value)
    for w in words:
        assert w in msg
    np.testing.assert_array_equal(plant.x, x_before)
    assert plant.t == t_before
    # The plant still works afterwards.
    plant.step(U, 0.01)
    assert plant.t == pytest.approx(t_before + 0.01)


@pytest.mark.parametrize("step", [0.0, -1e-3, float("nan")])
def test_bad_integration_step_rejected(step):
    with pytest.raises(ValueError, match="integration_step_s"):
        HelicopterPlant(P, CompoundedDisturbance.from_seed(0), _x0(), integration_step_s=step)


@pytest.mark.parametrize("x0", [np.zeros(11), np.full(12, np.nan)])
def test_bad_initial_state_rejected(x0):
    with pytest.raises(ValueError, match="initial state"):
        HelicopterPlant(P, CompoundedDisturbance.from_seed(0), x0)


def test_disturbance_now_is_d_at_current_state():
    dist = CompoundedDisturbance.from_seed(4)
    plant = HelicopterPlant(P, dist, _x0(), 1e-3)
    plant.step(U, 0.05)
    delta = np.random.default_rng(4).uniform(-0.1, 0.1, (6, 12))
    t = plant.t
    expected = delta @ plant.x + np.array([1, 2, 0.5, 0, 0, 0]) * math.sin(0.1 * t)
    np.testing.assert_allclose(plant.disturbance_now(), expected, atol=1e-14)
