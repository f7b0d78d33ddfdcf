"""The vectorised batch engine against N single runs of the offline closed loop.

The batch calls the same column equations as the scalar classes, on (N,)
arrays; each of its runs must equal ``engines.simulate`` of the same
configuration (without the wire round trip, which the batch does not do) to
1e-9 on the state and command series, and end at the same sample for the
same reason; with faults (each of the catalogue's), to the last bit.
"""

from dataclasses import replace

import numpy as np
import pytest

from heli_control.sim.batch import group_key, simulate_batch
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import FAULTS, config_for
from heli_control.sim.metrics import compute_metrics
from heli_control.sim.run_result import SIGNALS
from heli_sim.numerics.columns import BATCH, SCALAR
from heli_sim.physics.faults import FaultConfig
from heli_sim.physics.model import (
    HelicopterParams,
    ModelCoefficients,
    derivative_columns,
    derivatives,
)

DURATION_S = 1.2


def _configs():
    base = RunConfig.from_files(duration_s=DURATION_S, wire_roundtrip=False, metrics_from_s=0.6)
    nom = base.plant_params
    return [
        base.with_(seed=0),
        base.with_(seed=3, wind_scale=2.0),
        base.with_(controller="bsmc", seed=1),
        base.with_(controller="bsmc", seed=2, plant_params=nom.with_mass_factor(1.2),
                   model_params=nom),
        base.with_(seed=4, plant_params=nom.with_mass_factor(0.8), model_params=nom),
        base.with_(seed=5, wind_scale=200.0),      # diverges (roll) at t ≈ 0.68 s
        # the explicit discretization (the others: the default, implicit), a group of its own
        base.with_(seed=0, discretization="explicit"),
        base.with_(seed=6, discretization="explicit"),
        base.with_(controller="bsmc", seed=1, discretization="explicit"),
        # the plant's gate with actuator limits that clamp lon
        base.with_(seed=3, wind_scale=2.0, plant_actuator_limits_enabled=True,
                   plant_actuator_limits_rad=(0.35, 0.02, 0.02, 0.26)),
    ]


@pytest.fixture(scope="module")
def batch_and_single():
    cfgs = _configs()
    return cfgs, simulate_batch(cfgs), [simulate(c) for c in cfgs]


def test_batch_equals_single_runs(batch_and_single):
    _, batch, single = batch_and_single
    for b, s in zip(batch, single):
        assert b.end_reason == s.end_reason and b.diverged == s.diverged
        assert b.t.shape == s.t.shape
        np.testing.assert_array_equal(b.t, s.t)
        for name in ("x", "u", "d_true", "d_hat", "virtual", "ref", "ref_paper"):
            np.testing.assert_allclose(getattr(b, name), getattr(s, name), rtol=1e-9, atol=1e-9,
                                       err_msg=name)
        assert b.saturation_counts == s.saturation_counts
        assert b.fault_counts == s.fault_counts
    # the limited run clamped (and so flew otherwise than its unlimited twin)
    assert batch[-1].fault_counts["commands_clamped"].get("delta_lon", 0) > 0


def test_batch_covers_both_controllers_and_an_early_end(batch_and_single):
    cfgs, batch, _ = batch_and_single
    assert {c.controller for c in cfgs} == {"dobc", "bsmc"}
    ended = [r for r in batch if r.end_reason != "completed"]
    assert len(ended) == 1 and ended[0].end_reason.startswith("diverged")
    assert ended[0].t[-1] == pytest.approx(0.68, abs=0.01)    # the roll limit, as above
    # the others ran the full duration
    assert all(len(r.t) == int(DURATION_S * 1000) + 1
               for r in batch if r.end_reason == "completed")
    # mass and wind really change the runs
    assert not np.allclose(batch[0].x, batch[4].x, atol=1e-3)


def test_streaming_metrics_equal_compute_metrics(batch_and_single):
    cfgs, batch, _ = batch_and_single
    streamed = simulate_batch(cfgs, record=False)
    for r, o in zip(batch, streamed):
        m = compute_metrics(r.t, r.x, r.u, r.ref, r.ref_paper, r.d_true,
                            r.d_hat if r.config.controller == "dobc" else None,
                            metrics_from_s=r.config.metrics_from_s)
        assert o.end_reason == r.end_reason and o.t_end_s == pytest.approx(r.t[-1])
        assert m.keys() == o.metrics.keys()
        for k, v in m.items():
            for kk, vv in (v.items() if isinstance(v, dict) else [(None, v)]):
                got = o.metrics[k][kk] if kk is not None else o.metrics[k]
                if vv is None:
                    assert got is None, (k, kk)
                else:
                    assert got == pytest.approx(vv, rel=1e-9, abs=1e-12), (k, kk, got, vv)
        assert (o.metrics["observer_rms_error"] is None) == (r.config.controller == "bsmc")


def test_group_key_separates_what_cannot_share_a_batch():
    base = RunConfig()
    assert group_key(base.with_(seed=1, wind_scale=3.0)) == group_key(base)
    heavier = base.with_(plant_params=HelicopterParams().with_mass_factor(1.3))
    assert group_key(heavier) == group_key(base)
    assert group_key(base.with_(controller="bsmc")) != group_key(base)
    assert group_key(base.with_(control_rate_hz=200.0)) != group_key(base)


def test_column_model_on_batches_equals_scalar_model():
    rng = np.random.default_rng(7)
    params = [HelicopterParams().with_mass_factor(f) for f in (0.7, 1.0, 1.6)]
    x, u, d = (rng.normal(size=(12, 3)) * 0.3, rng.normal(size=(4, 3)) * 0.01,
               rng.normal(size=(6, 3)))
    cols = np.array(derivative_columns(BATCH, ModelCoefficients.stack(params), list(x), list(u),
                                       list(d)))
    for i, p in enumerate(params):
        np.testing.assert_array_equal(cols[:, i], derivatives(p, x[:, i], u[:, i], d[:, i]))
        np.testing.assert_array_equal(
            cols[:, i], derivative_columns(SCALAR, p.coefficients, x[:, i].tolist(),
                                           u[:, i].tolist(), d[:, i].tolist()))


def test_mass_factor_scales_per_unit_mass_coefficients():
    p = HelicopterParams()
    q = p.with_mass_factor(2.0)
    assert q.mass_kg == pytest.approx(2 * p.mass_kg)
    assert q.z_col == pytest.approx(p.z_col / 2) and q.z_w == pytest.approx(p.z_w / 2)
    np.testing.assert_allclose(q.J, 2 * p.J)
    np.testing.assert_allclose(q.B, p.B / 2)
    np.testing.assert_allclose(q.A, p.A / 2)
    # the hover collective doubles: Z_col δ = g with half the gain
    assert q.gravity_m_s2 / -q.z_col == pytest.approx(2 * p.gravity_m_s2 / -p.z_col)
    with pytest.raises(ValueError, match="mass factor"):
        p.with_mass_factor(0.0)


#: Each catalogue fault 0.6 s at 500 Hz, onsets moved into the run and a saturation that bites
#: in it (as tests/test_compiled_loop.py flies them, shorter).
FAULT_ONSETS = {"gust_start_s": 0.3, "actuator_stuck_at_s": 0.3, "actuator_saturation_rad": 0.005}


@pytest.mark.parametrize("fault", [f for f in FAULTS if f != "none"])
def test_every_catalogue_fault_flies_in_the_batch_as_in_python_bit_for_bit(fault):
    cfg = config_for(fault, "dobc", seed=1, duration_s=0.6, control_rate_hz=500.0,
                     wire_roundtrip=False)
    params, _ = FAULTS[fault]
    moved = {k: v for k, v in FAULT_ONSETS.items() if k in params or k == "gust_start_s"}
    cfg = cfg.with_(faults=replace(cfg.faults, **moved))
    cfgs = [cfg, cfg.with_(seed=2, wind_scale=3.0)]     # one group, two runs
    for b, py in zip(simulate_batch(cfgs), [simulate(c, engine="python") for c in cfgs]):
        assert (b.end_reason, b.diverged) == (py.end_reason, py.diverged)
        for signal in SIGNALS:
            np.testing.assert_array_equal(getattr(b, signal), getattr(py, signal),
                                          err_msg=f"{fault}: {signal}")
        assert b.fault_counts == py.fault_counts and b.saturation_counts == py.saturation_counts
        assert py.fault_counts["active"], fault


def test_faulted_groups_an_early_end_and_streamed_counts_as_in_python():
    base = RunConfig.from_files(duration_s=0.8, control_rate_hz=500.0, wire_roundtrip=False)
    drops = FaultConfig(seed=3, command_drop_rate=0.2, odometry_drop_rate=0.1,
                        odometry_delay_s=0.01)
    stuck = FaultConfig(command_delay_s=0.01, actuator_stuck_channel="delta_col",
                        actuator_stuck_at_s=0.5, actuator_saturated_channel="delta_col",
                        actuator_saturation_rad=0.01)
    cfgs = [base.with_(seed=5, wind_scale=200.0, faults=drops), base.with_(seed=1, faults=drops),
            base.with_(controller="bsmc", faults=stuck), base, base.with_(seed=2, faults=stuck)]
    py = [simulate(c, engine="python") for c in cfgs]
    for b, o, p in zip(simulate_batch(cfgs), simulate_batch(cfgs, record=False), py):
        assert b.end_reason == o.end_reason == p.end_reason
        for signal in SIGNALS:
            np.testing.assert_array_equal(getattr(b, signal), getattr(p, signal), err_msg=signal)
        assert b.fault_counts == o.fault_counts == p.fault_counts
        assert b.saturation_counts == p.saturation_counts
    # the first run diverged early: its drops are counted to its end, not to the group's
    assert py[0].diverged and py[0].t[-1] < 0.79
    assert 0 < py[0].fault_counts["commands_dropped"] < py[1].fault_counts["commands_dropped"]


def test_step_guard_holds_a_non_finite_sample_on_floats_and_on_columns():
    from heli_control.control.backstepping import BacksteppingCoefficients
    from heli_control.control.step_guard import guarded_step_columns
    cfg = RunConfig.from_files()
    one, cols = cfg.build_controller(), cfg.build_controller()
    x, ref, zero = cfg.x0(), cfg.trajectory().sample(0.0), np.zeros(6)
    u0 = one.compute(x, ref, zero)
    state0 = one._state
    bad = x.copy()
    bad[4] = np.nan
    # floats: the command held, the laws' states kept, only non_finite_input said
    np.testing.assert_array_equal(one.compute(bad, ref, zero), u0)
    assert one._state == state0 and one.status.saturated == ["non_finite_input"]
    assert not one.status.r1d.any() and not one.status.omega1d.any()
    # columns: a finite run and a non-finite one, from the same first step
    c = BacksteppingCoefficients.stack([cfg.plant_params] * 2)
    u, state, _, _, _ = guarded_step_columns(BATCH, cols, c, cols.initial_state(np.zeros(2)),
                                             [np.array([v, v]) for v in x],
                                             ref.as_array().tolist(), [np.zeros(2)] * 6,
                                             [np.zeros(2)] * 4)
    x2 = [np.array([v, w]) for v, w in zip(x, bad)]
    u2, _, flags, r1d, _ = guarded_step_columns(BATCH, cols, c, state, x2,
                                                ref.as_array().tolist(), [np.zeros(2)] * 6, u)
    np.testing.assert_array_equal([v[1] for v in u2], u0)
    assert dict(flags)["non_finite_input"].tolist() == [False, True]
    assert not any(f[1] for name, f in flags if name != "non_finite_input")
    assert [v[1] for v in r1d] == [0.0, 0.0]
