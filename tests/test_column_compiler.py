"""The traced back end (heli_sim.numerics.column_compiler) against the scalar one it must
reproduce bit for bit.

A traced program is the column function's own arithmetic, recorded on symbols;
compiled by numba it must give exactly what the function gives on floats
(``SCALAR``), including at the edges where the ternaries of ``xp.where``,
``sign`` and ``clip`` decide (0, -0, ±inf, NaN).
"""

import math
from typing import NamedTuple

from hypothesis import given, reject, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from heli_sim.numerics import column_compiler as cc
from heli_sim.numerics.columns import SCALAR
from heli_sim.physics.model import HelicopterParams, ModelCoefficients, derivative_columns

EDGES = [0.0, -0.0, 1.5, -2.25, 1e-300, -1e300, math.inf, -math.inf, math.nan]


def mixed(xp, a, b, c):
    """Every operation the tracer knows, with constants mixed in."""
    s = a * b + 2 * c - 0.5 / (abs(b) + 1.0) ** 2
    big = (xp.abs(a) > 1.0) | (c < -1.0)
    both = (a >= 0.0) & (b <= 0.0)
    r = xp.where(big, xp.sqrt(xp.abs(s)), -s)
    r = r + xp.atan2(a, b) + xp.sin(c) * xp.cos(a) + xp.copysign(1.0, b)
    return ([r, xp.sign(a), xp.clip(b, -1.0, 2.0), 3.0 - a, xp.nonfinite(c), xp.isfinite(a), big,
             both, xp.where(True, a, b), 1.0 / 3.0],)


@pytest.fixture(scope="module")
def mixed_module():
    f = cc.trace(mixed, (0.0, 0.0, 0.0), "mixed")
    return (f, cc.load_module("test", [f.source], ["mixed"]),
            cc.load_module("test", [f.source], ["mixed"], jit=False))


def _run(mod, a, b, c):
    out = np.zeros(10)
    if mod.__dict__.get("numba") is None:     # uncompiled: Python floats in, as the scalar path
        mod.mixed([a], [b], [c], out)
    else:
        mod.mixed(np.array([a]), np.array([b]), np.array([c]), out)
    return out


def _same(x, y):
    return ((math.isnan(x) and math.isnan(y))
            or (x == y and math.copysign(1.0, x) == math.copysign(1.0, y)))


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(EDGES),
       st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(EDGES),
       st.floats(min_value=-1e6, max_value=1e6) | st.sampled_from(EDGES))
def test_compiled_program_gives_the_scalar_bits(mixed_module, a, b, c):
    f, jitted, plain = mixed_module
    try:
        want = mixed(SCALAR, a, b, c)[0]
    except (ValueError, ZeroDivisionError, OverflowError):
        # The scalar path raises here (math.sqrt(-1), 1/0); the compiled one gives NaN or inf,
        # which the loops check. Not an example of equal bits: rejected, and hypothesis counts it.
        reject()
    want = [float(v) for v in want]
    for mod in (jitted, plain):
        got = _run(mod, a, b, c)
        for i, (w, g) in enumerate(zip(want, got)):
            assert _same(w, g), (i, a, b, c, w, g)
    # flags come back as bools through unpack
    unpacked = f.unpack(0, _run(jitted, a, b, c))
    assert len(unpacked) == 10


def test_model_derivative_traced_equals_scalar(mixed_module):
    pc = HelicopterParams().scaled(1.1, 0.9).coefficients
    f = cc.trace(
        lambda xp, x, u, d: (list(derivative_columns(xp, pc, list(x), list(u), list(d))),),
        ([0.0] * 12, [0.0] * 4, [0.0] * 6), "rhs")
    mod = cc.load_module("test", [f.source], ["rhs"])
    rng = np.random.default_rng(3)
    for _ in range(200):
        x, u, d = rng.normal(size=12), rng.normal(size=4) * 0.1, rng.normal(size=6)
        out = np.zeros(12)
        mod.rhs(x, u, d, out)
        want = np.array(derivative_columns(SCALAR, pc, x.tolist(), u.tolist(), d.tolist()))
        np.testing.assert_array_equal(out, want)


def test_python_branch_on_a_traced_value_is_refused():
    def branchy(xp, a):
        return ([a if a[0] > 0.0 else -a[0]],)

    with pytest.raises(cc.TraceError, match="xp.where"):
        cc.trace(branchy, ([0.0],), "branchy")
    with pytest.raises(cc.TraceError, match="float"):
        cc.trace(lambda xp, a: ([float(a[0])],), ([0.0],), "f")
    with pytest.raises(cc.TraceError, match="numpy"):
        cc.trace(lambda xp, a: ([np.sin(a[0])],), ([0.0],), "g")


def test_constants_are_folded_by_python_and_written_exactly():
    third = 1.0 / 3.0
    f = cc.trace(lambda xp, a: ([a[0] * third + xp.sin(0.3), xp.where(False, a[0], 0.1)],),
                 ([0.0],), "c")
    assert repr(third) in f.source and repr(math.sin(0.3)) in f.source   # folded, not traced
    ns: dict = {"math": math}
    exec(f.source, ns)
    out = np.zeros(2)
    ns["c"](np.array([3.0]), out)
    assert out[0] == 3.0 * third + math.sin(0.3) and out[1] == 0.1


class Pair(NamedTuple):
    a: float
    b: tuple


def test_templates_flatten_and_rebuild_with_structure():
    tree = (Pair(1.0, (2.0, 3.0)), None, [4.0, [5.0]], ())
    leaves = cc.flatten(tree)
    assert leaves == [1.0, 2.0, 3.0, 4.0, 5.0]
    back, used = cc.rebuild(tree, [10.0, 20.0, 30.0, 40.0, 50.0])
    assert used == 5 and isinstance(back[0], Pair) and back[0].b == (20.0, 30.0)
    assert back[1] is None and back[2] == [40.0, [50.0]] and back[3] == ()


def test_module_file_is_named_by_its_text(tmp_path, monkeypatch):
    monkeypatch.setenv("HELI_KERNEL_CACHE", str(tmp_path))
    src = "def one(o0):\n    o0[0] = 1.0\n    return 0\n"
    m1 = cc.load_module("t", [src], ["one"], jit=False)
    m2 = cc.load_module("t", [src], ["one"], jit=False)
    m3 = cc.load_module("t", [src.replace("1.0", "2.0")], ["one"], jit=False)
    assert m1 is m2 and m1 is not m3
    assert len(list(tmp_path.glob("heli_kernels_t_*.py"))) == 2
    assert ModelCoefficients.of(HelicopterParams()).g == 9.81
