"""Servo dynamics (heli_sim.physics.servos): the rule against an independent computation, and
every engine flying it to the same bits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from heli_control.sim.batch import simulate_batch
from heli_control.sim.compiled_loop import simulate_compiled
from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.fault_catalogue import fault_config
from heli_control.sim.run_files import write_outputs
from heli_control.sim.run_result import SIGNALS
from heli_sim.numerics.columns import BATCH, SCALAR
from heli_sim.physics.faults import FaultConfig
from heli_sim.physics.plant_config import PlantConfig
from heli_sim.physics.servos import ServoModel, servo_columns, servo_parameters

H = 1e-3
TAU, RATE, TRAVEL = (0.02, 0.02, 0.02, 0.01), (4.0, 4.0, 4.0, 8.0), (0.35, 0.26, 0.26, 0.26)


def servos(tau=TAU, rate=RATE, travel=TRAVEL, **faults) -> ServoModel:
    return ServoModel(servo_parameters(True, tau, rate, travel, FaultConfig(**faults), H))


def response(model: ServoModel, u, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(positions after each step, what the rotor got at each step) for u held."""
    pos, rotor = [], []
    for _ in range(steps):
        rotor.append(model.step(np.asarray(u, dtype=float)))
        pos.append(model.positions)
    return np.array(pos), np.array(rotor)


def test_the_lag_of_a_step_reaches_1_minus_1_over_e_after_tau():
    # no rate or travel limit in the way: the exact first-order response 1 - exp(-t/tau)
    model = servos(rate=(1e3,) * 4, travel=(10.0,) * 4)
    pos, rotor = response(model, [0.1, 0.2, -0.3, 0.4], 200)
    t = H * np.arange(1, 201)
    want = np.array([0.1, 0.2, -0.3, 0.4]) * (1.0 - np.exp(-t[:, None] / np.array(TAU)))
    np.testing.assert_allclose(pos, want, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(rotor, pos)
    for i, tau in enumerate(TAU):       # the first sample past 1 - 1/e is within a period of tau
        frac = pos[:, i] / [0.1, 0.2, -0.3, 0.4][i]
        first = t[np.argmax(frac >= 1.0 - math.exp(-1.0))]
        assert abs(first - tau) <= H + 1e-12, (i, first)


def test_the_rate_limit_bounds_each_step():
    model = servos(travel=(10.0,) * 4)
    pos, _ = response(model, [1.0, -1.0, 0.5, 2.0], 800)
    steps = np.diff(np.vstack([np.zeros(4), pos]), axis=0)
    assert np.all(np.abs(steps) <= np.array(RATE) * H * (1.0 + 1e-12))
    # a big step moves at the rate limit, then the lag takes over near the command
    np.testing.assert_allclose(steps[:50], np.tile(np.array(RATE) * H * [1, -1, 1, 1], (50, 1)),
                               rtol=1e-12)
    np.testing.assert_allclose(pos[-1], [1.0, -1.0, 0.5, 2.0], atol=1e-6)


def test_the_travel_clamp_holds_the_position():
    model = servos()
    pos, _ = response(model, [1.0, -1.0, 1.0, -1.0], 1000)
    assert np.all(np.abs(pos) <= np.array(TRAVEL))
    np.testing.assert_array_equal(pos[-1], np.array(TRAVEL) * [1, -1, 1, -1])


def test_a_runaway_servo_reaches_its_travel_at_the_rate_limit_whatever_is_commanded():
    model = servos(servo_runaway_channel="delta_lat")
    pos, _ = response(model, [0.01, 0.0, -0.2, 0.0], 200)
    lat, top = pos[:, 2], RATE[2] * H
    n = math.ceil(TRAVEL[2] / top - 1e-9)       # steps to +travel at the rate limit
    np.testing.assert_allclose(lat[:n - 1], top * np.arange(1, n), rtol=1e-9)
    np.testing.assert_array_equal(lat[n - 1:], TRAVEL[2])
    assert np.all(np.abs(pos[:, 0] - 0.01) < 0.011)        # the other channels follow


def test_tail_rotor_effectiveness_scales_the_pedal_with_or_without_servo_dynamics():
    model = servos(tail_rotor_effectiveness=0.0)
    pos, rotor = response(model, [0.1, 0.1, 0.1, 0.1], 50)
    np.testing.assert_array_equal(rotor[:, 3], 0.0)
    assert pos[-1, 3] > 0.09
    np.testing.assert_array_equal(rotor[:, :3], pos[:, :3])
    # servos off: the positions are the commands, the pedal scaled
    half = ServoModel.of(PlantConfig(faults=FaultConfig(tail_rotor_effectiveness=0.5)), H)
    assert half.active and not half.dynamic
    u = np.array([0.1, -0.2, 0.3, 0.3])
    np.testing.assert_array_equal(half.step(u), [0.1, -0.2, 0.3, 0.15])


def test_servos_off_pass_the_command_by():
    model = ServoModel.of(PlantConfig(), H)
    assert not model.active and not model.dynamic
    u = np.array([0.1, 0.2, 0.3, 0.4])
    assert model.step(u) is u
    assert not PlantConfig().servos_on and PlantConfig(servo_enabled=True).servos_on
    assert PlantConfig(faults=fault_config("servo_slow")).servos_on
    assert PlantConfig(faults=fault_config("servo_runaway")).servos_on
    assert not PlantConfig(faults=fault_config("tail_rotor_loss")).servos_on


def test_the_rule_on_columns_is_the_rule_on_floats():
    rng = np.random.default_rng(0)
    p = servo_parameters(True, TAU, RATE, TRAVEL, FaultConfig(servo_runaway_channel="delta_lon",
                                                              tail_rotor_effectiveness=0.3), H)
    s, u = rng.uniform(-0.4, 0.4, (4, 50)), rng.uniform(-0.5, 0.5, (4, 50))
    pos, rotor = servo_columns(BATCH, p.tolist(), list(s), list(u))
    for j in range(50):
        ps, rs = servo_columns(SCALAR, p.tolist(), s[:, j].tolist(), u[:, j].tolist())
        np.testing.assert_array_equal(np.array(pos)[:, j], ps)
        np.testing.assert_array_equal(np.array(rotor)[:, j], rs)


def test_servo_faults_are_described_as_active():
    assert set(fault_config("servo_slow").active()) == {"servo_slow"}
    assert set(fault_config("servo_runaway").active()) == {"servo_runaway"}
    assert set(fault_config("tail_rotor_loss").active()) == {"tail_rotor"}


def test_plant_servo_parameters_come_from_the_files():
    cfg = RunConfig.from_parameters({"plant.servo_enabled": True,
                                     "plant.servo_rate_limit_rad_s": [1.0, 2.0, 3.0, 4.0]})
    assert cfg.plant_servo_enabled and cfg.plant_config().servo_rate_limit_rad_s == (
        1.0, 2.0, 3.0, 4.0)


BASE = RunConfig.from_files(seed=1, duration_s=1.5, control_rate_hz=500.0,
                            plant_servo_enabled=True)


@pytest.mark.parametrize("cfg", [
    BASE,
    BASE.with_(plant_servo_time_constant_s=(0.05, 0.04, 0.06, 0.03),
               plant_servo_rate_limit_rad_s=(0.6, 0.5, 0.5, 1.0),
               plant_actuator_limits_enabled=True,
               faults=FaultConfig(command_delay_s=0.004, tail_rotor_effectiveness=0.5)),
], ids=["defaults", "slow-limited-delayed"])
def test_python_batch_and_compiled_fly_the_servos_to_the_same_bits(cfg, tmp_path):
    py, jit = simulate(cfg, engine="python"), simulate_compiled(cfg)
    assert py.servo is not None and py.servo.shape == (len(py.t), 4)
    np.testing.assert_array_equal(py.servo[0], 0.0)
    assert np.ptp(py.servo[:, 0]) > 1e-3
    for signal in SIGNALS:
        np.testing.assert_array_equal(getattr(jit, signal), getattr(py, signal), err_msg=signal)
    assert jit.fault_counts == py.fault_counts
    flat = cfg.with_(wire_roundtrip=False)
    cfgs = [flat, flat.with_(seed=2, wind_scale=2.0)]
    for b, p in zip(simulate_batch(cfgs), [simulate(c, engine="python") for c in cfgs]):
        for signal in SIGNALS:
            np.testing.assert_array_equal(getattr(b, signal), getattr(p, signal), err_msg=signal)
    # the servos change the flight; the run's file has their positions
    off = simulate(cfg.with_(plant_servo_enabled=False), engine="python")
    assert off.servo is None and not np.array_equal(off.x, py.x)
    write_outputs(py, tmp_path / "on")
    write_outputs(off, tmp_path / "off")
    np.testing.assert_array_equal(np.load(tmp_path / "on" / "timeseries.npz")["servo"], py.servo)
    assert "servo" not in np.load(tmp_path / "off" / "timeseries.npz")


def test_the_servo_positions_encode_as_a_command():
    from heli_msgs_py.wire import codecs
    s = np.array([0.01, -0.02, 0.03, -0.04])
    stamp, back = codecs.decode_command(codecs.encode_servo_positions_cdr(s, 42_000_000))
    assert stamp == 42_000_000 and np.array_equal(back, s)
