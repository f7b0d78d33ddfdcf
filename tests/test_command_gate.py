"""The plant's command gate, one rule on every back end.

A refused command (non-finite, or beyond ±π/2 rad) leaves the last valid command flying, trim
before the first; the actuator limits hold what flies to ±limit per channel. The rule is written
once on columns (``heli_sim.physics.command_gate``): on floats (the nodes, the Python loop), on
(N,) arrays (the batch) and traced into the compiled loop's program, the three must give the same
bits for any command, including NaN, ±inf, values at the bound and -0.0.
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from heli_sim.numerics import column_compiler
from heli_sim.numerics.columns import BATCH, SCALAR
from heli_sim.physics.command_gate import CommandGate, clamp_columns, gate_columns
from heli_sim.physics.safety import MAX_ABS_COMMAND_RAD

LIMITS = [0.35, 0.26, 0.26, 0.26]
entry = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                  st.sampled_from([MAX_ABS_COMMAND_RAD, -MAX_ABS_COMMAND_RAD,
                                   math.nextafter(MAX_ABS_COMMAND_RAD, 4.0), -0.0, 0.26, -0.26,
                                   math.nextafter(0.26, 1.0)]))
command = st.lists(entry, min_size=4, max_size=4)


def _traced_module():
    u4 = [0.0] * 4
    sources = [column_compiler.trace(lambda xp, u, v: gate_columns(xp, u, v), (u4, u4),
                                     "command_gate", flag_results=(1,)).source,
               column_compiler.trace(lambda xp, u, lim: clamp_columns(xp, u, lim), (u4, u4),
                                     "actuator_clamp", flag_results=(1,)).source]
    return column_compiler.load_module("test_gate", sources, [], jit=False)


TRACED = _traced_module()


def test_a_valid_command_flies_and_a_refused_one_leaves_the_last_valid_one():
    gate = CommandGate()
    u, why = gate.admit(np.array([0.1, 0.2, -0.3, 0.0]))
    assert why is None and u.tolist() == [0.1, 0.2, -0.3, 0.0]
    u, why = gate.admit(np.array([0.1, math.nan, 0.0, 0.0]))
    assert why == "non-finite command" and u.tolist() == [0.1, 0.2, -0.3, 0.0]
    u, why = gate.admit(np.array([2.0, 0.0, 0.0, 0.0]))
    assert why.startswith("out of range: |delta| = 2 rad") and u.tolist() == [0.1, 0.2, -0.3, 0.0]
    assert gate.refused == 2


def test_trim_flies_before_the_first_valid_command():
    u, why = CommandGate().admit(np.array([math.inf, 0.0, 0.0, 0.0]))
    assert why == "non-finite command" and u.tolist() == [0.0, 0.0, 0.0, 0.0]


def test_the_limits_hold_each_channel_and_count_it_by_name():
    gate = CommandGate(np.array(LIMITS))
    np.testing.assert_array_equal(gate.clamp(np.array([0.5, -0.3, 0.1, 0.0])),
                                  [0.35, -0.26, 0.1, 0.0])
    gate.clamp(np.array([0.0, -0.3, 0.0, 0.0]))
    assert gate.clamped == {"delta_col": 1, "delta_lon": 2}
    off = np.array([9.0, 0.0, 0.0, 0.0])
    assert CommandGate().clamp(off) is off     # no limits: what comes in flies


@settings(max_examples=300, deadline=None)
@given(u=command, u_valid=st.lists(st.floats(-1.5, 1.5), min_size=4, max_size=4))
def test_floats_arrays_and_the_traced_program_give_the_same_bits(u, u_valid):
    flies, ok = gate_columns(SCALAR, u, u_valid)
    assert ok == all(math.isfinite(v) and abs(v) <= MAX_ABS_COMMAND_RAD for v in u)
    assert np.array(flies).tobytes() == np.array(u if ok else u_valid).tobytes()
    # batch: a column of two runs, this command and its mirror image
    cols = [np.array([a, -a]) for a in u]
    b_flies, b_ok = gate_columns(BATCH, cols, [np.array([v, v]) for v in u_valid])
    assert bool(b_ok[0]) == ok
    assert np.array([f[0] for f in b_flies]).tobytes() == np.array(flies).tobytes()
    # the compiled loop's program
    out, flag = np.zeros(4), np.zeros(1)
    TRACED.command_gate(np.array(u), np.array(u_valid), out, flag)
    assert bool(flag[0]) == ok and out.tobytes() == np.array(flies).tobytes()
    if ok:
        held, hit = clamp_columns(SCALAR, u, LIMITS)
        assert held == [min(max(v, -lim), lim) for v, lim in zip(u, LIMITS)]
        assert hit == [abs(v) > lim for v, lim in zip(u, LIMITS)]
        b_held, _ = clamp_columns(BATCH, cols, LIMITS)
        assert np.array([h[0] for h in b_held]).tobytes() == np.array(held).tobytes()
        t_held, t_hit = np.zeros(4), np.zeros(4)
        TRACED.actuator_clamp(np.array(u), np.array(LIMITS), t_held, t_hit)
        assert t_held.tobytes() == np.array(held).tobytes()
        assert [bool(v) for v in t_hit] == hit


def test_no_limit_is_the_identity_to_the_bit():
    u = [-0.0, 1e-300, -1.2, MAX_ABS_COMMAND_RAD]
    held, hit = clamp_columns(SCALAR, u, [math.inf] * 4)
    assert np.array(held).tobytes() == np.array(u).tobytes() and not any(hit)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1.6])
def test_one_bad_channel_refuses_the_whole_command(bad):
    for i in range(4):
        u = [0.1, 0.1, 0.1, 0.1]
        u[i] = bad
        assert gate_columns(SCALAR, u, [0.0] * 4) == ([0.0] * 4, False)
