"""When a run ends: end_condition decides and words it; end_candidates_columns, the check every
vectorised and compiled engine stops on, must never miss a sample where end_condition fires.

States are drawn around each threshold (attitude, position error, speed, distance) and at
references the seed's disturbance makes infeasible; the candidate check on floats, on arrays
and as the compiled loop's traced program must agree, and must hold whenever end_condition
fires.
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np

from heli_control.control.trajectories import ReferenceSample
from heli_control.sim.config import RunConfig
from heli_control.sim.run_result import (
    end_candidates_columns,
    end_condition,
    end_limits,
    path_state,
)
from heli_sim.numerics import column_compiler
from heli_sim.numerics.columns import BATCH, SCALAR

CFG = RunConfig.from_files(seed=7)      # seed 7's slalom turns infeasible near t = 12 s
DIST = CFG.plant_config().disturbance()
TRAJ = CFG.paper_trajectory()
LIMITS = end_limits(CFG)
TRACED = column_compiler.load_module("test_run_end", [column_compiler.trace(
    lambda *a: (end_candidates_columns(*a),), ([0.0] * 12, [0.0] * 12, [0.0] * 6, [0.0] * 7),
    "end_candidates", flag_results=(0,)).source], [], jit=False)

near = st.floats(0.9, 1.1)


@st.composite
def samples(draw):
    """(t, x, ref) with each of x's thresholded quantities drawn around its limit."""
    t = draw(st.floats(0.0, 25.0))
    ref = TRAJ.sample(t)
    x = np.zeros(12)
    x[0:3] = ref.pos
    direction = np.array(draw(st.tuples(*[st.floats(-1, 1)] * 3))) + 1e-3
    direction /= np.linalg.norm(direction)
    which = draw(st.sampled_from(["tilt", "error", "speed", "distance", "none", "nan"]))
    scale = draw(near)
    if which == "tilt":
        x[draw(st.sampled_from([6, 7]))] = scale * LIMITS[0] * draw(st.sampled_from([-1, 1]))
    elif which == "error":
        x[0:3] = ref.pos + scale * LIMITS[1] * direction
    elif which == "speed":
        x[3:6] = scale * LIMITS[2] * direction
    elif which == "distance":
        x[0:3] = scale * LIMITS[3] * direction
    elif which == "nan":
        x[draw(st.integers(0, 11))] = draw(st.sampled_from([math.nan, math.inf]))
    return t, x, ref


def _candidate(t, x, ref: ReferenceSample) -> bool:
    d_path = DIST(t, path_state(ref)).tolist()
    return bool(end_candidates_columns(SCALAR, x.tolist(), ref.as_array().tolist(), d_path,
                                       LIMITS))


@settings(max_examples=400, deadline=None)
@given(sample=samples())
def test_the_candidates_hold_every_end_and_agree_on_every_back_end(sample):
    t, x, ref = sample
    may = _candidate(t, x, ref)
    if end_condition(CFG, t, x, ref, DIST) is not None:
        assert may
    d_path = DIST(t, path_state(ref))
    b = end_candidates_columns(BATCH, [np.array([v, v]) for v in x], ref.as_array().tolist(),
                               [np.array([v, v]) for v in d_path], LIMITS)
    assert b.tolist() == [may, may]
    flag = np.zeros(1)
    TRACED.end_candidates(x, ref.as_array(), d_path, np.array(LIMITS), flag)
    assert bool(flag[0]) == may


def test_a_quiet_sample_is_no_candidate_and_the_infeasible_path_is():
    ref = TRAJ.sample(1.0)
    x = path_state(ref)
    assert not _candidate(1.0, x, ref) and end_condition(CFG, 1.0, x, ref, DIST) is None
    # seed 7: the first sample end_condition calls infeasible is a candidate
    for k in range(11000, 13000):
        t = k * 1e-3
        ref = TRAJ.sample(t)
        x = path_state(ref)
        why = end_condition(CFG, t, x, ref, DIST)
        if why is not None:
            assert why[0].startswith("infeasible") and _candidate(t, x, ref)
            break
    else:
        raise AssertionError("seed 7's path never turned infeasible in 11-13 s")
