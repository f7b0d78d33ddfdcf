"""Compounded disturbance of Section 5: d = Δ x + d_wind."""

import math

import numpy as np
import pytest

from heli_sim.physics.disturbance import (
    CompoundedDisturbance,
    draw_uncertainty,
    uncertainty_product,
    wind,
)


@pytest.mark.parametrize("seed", [0, 1, 8, 12345])
def test_draw_uncertainty_is_the_documented_generator(seed):
    delta = draw_uncertainty(seed)
    expected = np.random.default_rng(seed).uniform(-0.1, 0.1, (6, 12))
    np.testing.assert_array_equal(delta, expected)
    assert delta.shape == (6, 12)
    assert np.all(delta > -0.1) and np.all(delta < 0.1)


def test_different_seeds_give_different_delta():
    assert not np.array_equal(draw_uncertainty(0), draw_uncertainty(1))
    np.testing.assert_array_equal(draw_uncertainty(3), draw_uncertainty(3))


@pytest.mark.parametrize("t", [0.0, 1.0, 7.5, 15.7, 31.4159, 100.0])
def test_wind_profile(t):
    s = math.sin(0.1 * t)
    np.testing.assert_allclose(wind(t), [s, 2 * s, 0.5 * s, 0, 0, 0], atol=1e-15)


def test_wind_period_and_amplitude():
    ts = np.linspace(0, 20 * math.pi, 2001)
    w = np.array([wind(t) for t in ts])
    assert np.max(w[:, 1]) == pytest.approx(2.0, abs=1e-6)   # at t = 5π
    assert np.min(w[:, 2]) == pytest.approx(-0.5, abs=1e-6)  # at t = 15π
    np.testing.assert_allclose(w[-1], 0.0, atol=1e-12)       # period 20π s
    np.testing.assert_array_equal(w[:, 3:], 0.0)


def _state():
    return np.random.default_rng(99).uniform(-3, 3, 12)


def test_compounded_disturbance_formula():
    d = CompoundedDisturbance.from_seed(5)
    x, t = _state(), 4.2
    delta = np.random.default_rng(5).uniform(-0.1, 0.1, (6, 12))
    s = math.sin(0.42)
    np.testing.assert_allclose(d(t, x), delta @ x + np.array([s, 2 * s, 0.5 * s, 0, 0, 0]),
                               atol=1e-14)


def test_disabled_gives_zeros():
    d = CompoundedDisturbance.from_seed(5, enabled=False)
    out = d(3.0, _state())
    np.testing.assert_array_equal(out, np.zeros(6))
    assert out.shape == (6,)


def test_scales_act_linearly():
    x, t = _state(), 12.0
    unc = CompoundedDisturbance.from_seed(2, wind_scale=0.0)(t, x)      # Δ x only
    wnd = CompoundedDisturbance.from_seed(2, uncertainty_scale=0.0)(t, x)  # d_wind only
    np.testing.assert_allclose(wnd, wind(t), atol=1e-15)
    for a, b in [(0.5, 2.0), (3.0, 0.0), (0.0, 1.5), (1.0, 1.0)]:
        d = CompoundedDisturbance.from_seed(2, uncertainty_scale=a, wind_scale=b)
        np.testing.assert_allclose(d(t, x), a * unc + b * wnd, atol=1e-13)
    # Linear in the state: d(t, 2x) - d(t, x) = Δ x.
    d = CompoundedDisturbance.from_seed(2)
    np.testing.assert_allclose(d(t, 2 * x) - d(t, x), unc, atol=1e-13)


def test_call_has_the_bits_of_the_array_expression_the_batch_uses():
    """d(t, x) is summed element by element in floats; the batch engine computes
    us * uncertainty_product(Δ, x) + ws * wind(t) with arrays: the same bits, zeros' signs too."""
    rng = np.random.default_rng(11)
    for seed in range(8):
        us, ws = rng.uniform(0.0, 3.0, 2)
        d = CompoundedDisturbance.from_seed(seed, uncertainty_scale=us, wind_scale=ws)
        for _ in range(100):
            x = rng.normal(size=12) * 10.0 ** rng.uniform(-3, 2)
            x[rng.random(12) < 0.3] = 0.0
            t = rng.uniform(-100.0, 100.0)
            want = us * uncertainty_product(d.delta, x) + ws * wind(t)
            got = d(t, x)
            np.testing.assert_array_equal(got, want)
            np.testing.assert_array_equal(np.signbit(got), np.signbit(want))
    # where the sums are zeros of either sign: zero states, zero scales, t = -0, a list state
    x = rng.normal(size=12)
    for us, ws, t, x in [(1.0, 1.0, 0.0, np.zeros(12)), (1.0, 1.0, -0.0, -np.zeros(12)),
                         (0.0, 1.0, -3.0, x), (1.0, 0.0, 2.0, -x), (-0.0, -0.0, -0.0, -x),
                         (2.0, 0.5, 1.5, list(x))]:
        d = CompoundedDisturbance.from_seed(3, uncertainty_scale=us, wind_scale=ws)
        want = us * uncertainty_product(d.delta, np.asarray(x)) + ws * wind(t)
        got = d(t, x)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(np.signbit(got), np.signbit(want))


def test_uncertainty_matrix_of_another_shape_is_refused():
    with pytest.raises(ValueError, match=r"\(6, 12\), got \(7, 12\)"):
        CompoundedDisturbance(np.zeros((7, 12)))
