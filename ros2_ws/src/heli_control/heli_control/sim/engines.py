"""One offline run on the engine asked for: the Python loop or the compiled one."""

from __future__ import annotations

from collections.abc import Callable

from heli_control.control.trajectories import Trajectory
from heli_control.sim.closed_loop import simulate_python
from heli_control.sim.config import RunConfig
from heli_control.sim.run_result import RunResult
from heli_msgs_py.params.param_file import ParameterError

ENGINES = ("auto", "compiled", "python")


def simulate(cfg: RunConfig, trajectory: Trajectory | None = None,
             progress: Callable[[float], None] | None = None, engine: str = "auto",
             paper_trajectory: Trajectory | None = None) -> RunResult:
    """Run ``cfg`` and return the time series; ``progress(t)`` is called once per simulated second.

    ``trajectory`` / ``paper_trajectory``: the reference given to the controller and the raw one
    the run is also compared with (default: ``cfg.trajectory(...)`` and
    ``cfg.paper_trajectory()``); a campaign passes each once for all the runs of a chunk.

    ``engine``: "python" runs the Python loop
    (:func:`heli_control.sim.closed_loop.simulate_python`); "compiled" runs the same loop and
    equations compiled (:mod:`heli_control.sim.compiled_loop`: the same RunResult to
    the last bit, many times faster; the first run on a machine compiles it, docs/performance.md
    says how long); "auto" (default) is the compiled one, which flies every configuration the
    Python loop flies (faults and actuator limits included), but a run on the state estimate
    (``state_source`` estimate: the estimator flies in the Python loop only).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if cfg.state_source == "estimate":     # the estimator flies in the Python loop only
        if engine == "compiled":
            raise ParameterError("state_source estimate flies on the Python loop "
                                 "(engine python or auto), not the compiled one")
        engine = "python"
    if engine != "python":
        from heli_control.sim import compiled_loop  # numba is imported only for this
        return compiled_loop.simulate_compiled(cfg, trajectory, progress,
                                               paper_trajectory=paper_trajectory)
    return simulate_python(cfg, trajectory, progress, paper_trajectory)
