"""The offline closed loop compiled: one run at native speed, the same equations and bits.

:func:`simulate_compiled` runs what the Python loop
:func:`heli_control.sim.closed_loop.simulate_python` runs, in the same order,
with the loop itself in machine code:

* the observer (31)-(32), the DOBC/BSMC step (40)-(89) and the plant's
  right-hand side (12)-(15) are the core's own column functions
  (:meth:`DisturbanceObserver.update_columns`, :meth:`BacksteppingController.compute_columns`
  behind :func:`heli_control.control.step_guard.guarded_step_columns`,
  :func:`heli_sim.physics.model.derivative_columns`), traced into straight-line
  programs by :mod:`heli_sim.numerics.column_compiler`;
* the loop below (:func:`run_steps`) and its RK4 (:func:`rk4_held`) are the
  closed loop's and :mod:`heli_sim.numerics.integrator`'s, written on arrays;
  numba compiles them together with the traced programs in one cached module;
* the command gate (a refused command leaves the last valid one flying; the plant's actuator
  limits) is :mod:`heli_sim.physics.command_gate`'s, and the servos
  :mod:`heli_sim.physics.servos`', traced as well;
* the disturbance d = Δx + d_wind is :class:`CompoundedDisturbance`'s
  expression, Δx summed in its fixed order (no BLAS call, whose order is its own);
* the reference and the paper's reference are sampled by the trajectory
  objects before the loop (they depend on time only);
* the end of the run is decided by :func:`run_result.end_condition` itself:
  the loop stops at every sample where it may fire
  (:func:`run_result.end_candidates_columns`, traced) and resumes if it does not;
* with ``wire_roundtrip`` (the default) the observer and controller see the
  state and reference through :mod:`heli_msgs_py.wire.frames`' conversions,
  those functions compiled from their own source.

A run equals ``closed_loop.simulate_python(cfg)`` to the last bit (the tests).
:func:`fly_for_metrics` flies the same run without keeping its time series, reduced to
``metrics.compute_metrics``' values as it goes (a campaign's run).
The faults are heli_sim.physics.faults' own: the first sample measured by the
run's FaultInjector, the rest by the functions it calls (faults.measure_into,
actuate_into, copied into the module) on its arrays (FaultInjector.as_arrays:
the same delay lines and the same seeded draws, taken ahead), and the gust by
faults.gust_add, as the Python plant adds it. Gains, rates,
coefficients, actuator limits and faults are run-time inputs, so there is one
module per controller structure; the first run on a machine compiles it,
later processes load it from the cache
(:func:`heli_sim.numerics.column_compiler.kernel_cache_dir`); the times are in
docs/performance.md.
"""

from __future__ import annotations

from collections.abc import Callable
import dataclasses
from dataclasses import dataclass
import inspect
import math
import time

import numpy as np

from heli_control.control.step_guard import guarded_step_columns
from heli_control.control.trajectories import ReferenceSample
from heli_control.sim.config import RunConfig
from heli_control.sim.metrics import SUMS, initial_sums, metrics_of_sums, metrics_step_columns
from heli_control.sim.run_result import (
    RunResult,
    end_candidates_columns,
    end_condition,
    end_limits,
    fault_counts,
)
from heli_msgs_py.wire import frames
from heli_msgs_py.wire.frames import (  # the loop calls them (compiled copies)
    INPUT_NAMES,
    reference_through_wire_into,
    state_through_wire_into,
)
from heli_sim.numerics import column_compiler
from heli_sim.physics import faults
from heli_sim.physics.command_gate import clamp_columns, gate_columns
from heli_sim.physics.disturbance import WIND_AMPLITUDE, WIND_OMEGA_RAD_S
from heli_sim.physics.fault_schedule import FaultTimeline
from heli_sim.physics.faults import P_ACTUATED, actuate_into, gust_add, measure_into  # copied
from heli_sim.physics.model import derivative_columns
from heli_sim.physics.servos import (
    SV_ACTIVE,
    SV_SIZE,
    ServoModel,
    servo_columns,
    servo_parameters_of,
    servos_move_in,
)

# Index of the scalars the loop keeps between calls (array ``scal``): the plant's time, the
# commands refused, the samples clamped to the actuator limits per channel (4).
T_PLANT, REJECTED, CLAMPED = 0, 1, 2
SCAL_SIZE = 6
#: Rows of run_steps' scratch array ``room``.
ROOM_ROWS = 15
# What stopped run_steps.
DONE, MAY_END = 0, 1


# -- the loop: compiled by numba together with the traced programs ---------------
# These functions are copied into the generated module (inspect.getsource), where
# observer_first/next, controller_first/next and plant_rhs are the traced programs.


def _traced(name: str):
    def placeholder(*args):
        raise RuntimeError(f"{name} is a traced program: it exists in the module "
                           "compiled_loop.build generates")
    return placeholder


observer_first, observer_next = _traced("observer_first"), _traced("observer_next")
controller_first, controller_next = _traced("controller_first"), _traced("controller_next")
plant_rhs = _traced("plant_rhs")
command_gate, actuator_clamp = _traced("command_gate"), _traced("actuator_clamp")
servo_step = _traced("servo_step")
end_candidates, metrics_step = _traced("end_candidates"), _traced("metrics_step")


def copy_into(dst, src):
    """dst[:] = src, element by element."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


def disturbance_into(t, x, delta, us, ws, amp, omega, gust, gust_tab, out):
    """out = d(t, x) = us·Δx + ws·d_wind(t), CompoundedDisturbance.__call__'s expression,
    element by element (Δx summed left to right, as disturbance.uncertainty_product); ``amp``
    is None when off. With a gust (``gust``, ``gust_tab``: faults.Gust.as_arrays), its d_V
    added by faults.gust_add, as faults.DisturbanceWithGust adds it."""
    if amp is None:
        for i in range(6):
            out[i] = 0.0
    else:
        s = math.sin(omega * t)
        for i in range(6):
            acc = delta[i, 0] * x[0]
            for j in range(1, 12):
                acc += delta[i, j] * x[j]
            out[i] = us * acc + ws * (amp[i] * s)
    if gust[0] != 0.0:
        gust_add(t, gust, gust_tab, out)


def plant_f_into(t, x, u, p, delta, us, ws, amp, omega, gust, gust_tab, d, out):
    """out = ẋ of (12)-(15) with d(t, x) inside, as HelicopterPlant.rhs; ``p``: the plant's
    coefficients; ``d``: room for d(t, x)."""
    disturbance_into(t, x, delta, us, ws, amp, omega, gust, gust_tab, d)
    plant_rhs(p, x, u, d, out)


def rk4_held(t0, x, u, period_s, substeps, p, delta, us, ws, amp, omega, gust, gust_tab, work):
    """integrator.integrate_held of integrator.rk4_step on the plant, in place: x becomes
    the state at the end, the end time is returned. Each element is computed as numpy
    computes rk4_step's array expressions (the same operations in the same order), without
    allocating: ``work`` (6, 12) holds k1..k4, the stage state and room for d(t, x)."""
    dt = period_s / substeps
    t = t0
    k1, k2, k3, k4, xs, d = work[0], work[1], work[2], work[3], work[4], work[5, :6]
    for i in range(substeps):
        plant_f_into(t, x, u, p, delta, us, ws, amp, omega, gust, gust_tab, d, k1)
        for j in range(12):
            xs[j] = x[j] + (0.5 * dt) * k1[j]
        plant_f_into(t + 0.5 * dt, xs, u, p, delta, us, ws, amp, omega, gust, gust_tab, d,
                     k2)
        for j in range(12):
            xs[j] = x[j] + (0.5 * dt) * k2[j]
        plant_f_into(t + 0.5 * dt, xs, u, p, delta, us, ws, amp, omega, gust, gust_tab, d,
                     k3)
        for j in range(12):
            xs[j] = x[j] + dt * k3[j]
        plant_f_into(t + dt, xs, u, p, delta, us, ws, amp, omega, gust, gust_tab, d, k4)
        for j in range(12):
            x[j] = x[j] + (dt / 6.0) * (((k1[j] + 2.0 * k2[j]) + 2.0 * k3[j]) + k4[j])
        t = t0 + (i + 1) * dt
    return t


def run_steps(k0, k_stop, resume, n, period_ns, h, substeps, x, u, u_valid, u_prev, o_state,
              c_state, scal, p_ctrl, p_obs, p_plant, wire, ref_tab, delta, us, ws, amp, omega,
              gust, gust_tab, fa, servo, has_observer, ends, act_limits,
              out_x, out_u, out_d, out_dhat, out_virt, out_servo, out_flown, flag_counts, room,
              flags,
              record, paper_tab, k_from, acc):
    """Samples k0 .. k_stop-1 of closed_loop.simulate_python's loop; returns (status, k).

    ``resume``: sample k0's control part was done by the previous call (it stopped
    there with MAY_END and end_condition said no): only its plant step is left.
    ``ends``: end_condition's thresholds (run_result.end_limits); ``act_limits``: the
    plant's actuator limits (4,), +inf where off; ``gust``, ``gust_tab``: the gust
    (faults.Gust.as_arrays); ``fa``: the sensor, link and actuator faults
    (faults.FaultArrays' fields, after the first sample's measurement, whose result the caller
    leaves in room[13]); ``servo``: the servos' parameters and positions
    (servos.ServoModel.as_arrays); ``wire``:
    observer and controller see the state and reference through the ROS frame
    conversions (heli_msgs_py.wire.frames). ``room`` (ROOM_ROWS, 12) and ``flags`` are the
    loop's scratch, allocated by the caller: the module is compiled without numba's runtime
    (column_compiler.load_module), and only the runtime allocates arrays.
    ``record``: sample k goes to row k of out_*; else every sample goes to row 0 (the newest
    sample) and its part of the run's metrics is added to ``acc`` (metrics_step, with the
    paper's reference ``paper_tab`` and the first sample of the metrics' window ``k_from``).
    """
    work = room[:6]    # rk4_held's and disturbance_into's
    d_hat, virt, x_path = room[6, :6], room[7, :4], room[8]    # x_path: feasibility check's
    x_wire, ref_wire = room[9], room[10]                        # as decoded from the wire
    # the gate's; u_fly a whole row, so that the plant's programs read it as a contiguous array
    u_fly, clamped, accepted = room[12], room[11, 4:8], room[11, 8:9]
    may_end, d_path, m_flags = room[11, 9:10], work[5, :6], room[11, 10:12]
    x_meas, u_act = room[13], room[14]     # the odometry as the faults deliver it; the rotor's
    for k in range(k0, k_stop):
        t = (k * period_ns) * 1e-9
        if not (resume and k == k0):
            row = k if record else 0
            ref = ref_tab[k]
            disturbance_into(t, x, delta, us, ws, amp, omega, gust, gust_tab, out_d[row])
            if k > 0:      # faults.measure_into, with sample k's draws
                fp, model, noise, odom_drops, _, odom_line, _, f_state, last, _ = fa
                measure_into(x, fp, model, noise[min(k - 1, noise.shape[0] - 1)],
                             odom_drops[min(k - 1, odom_drops.shape[0] - 1)], odom_line,
                             f_state, last, x_meas)
            if wire:    # what the nodes decode from Odometry and MultiDOFJointTrajectory
                state_through_wire_into(x_meas, x_wire)
                reference_through_wire_into(ref, ref_wire)
                x_in, ref_in = x_wire, ref_wire
            else:
                x_in, ref_in = x_meas, ref
            control_sample(k, p_ctrl, p_obs, has_observer, x_in, ref_in, u, u_valid, u_prev,
                           o_state, c_state, d_hat, flags, virt, flag_counts)
            if not record:   # row 0 still holds sample k-1's command
                m_flags[0] = 1.0 if k > 0 else 0.0
                m_flags[1] = 1.0 if k >= k_from else 0.0
                metrics_step(acc, x, ref, paper_tab[k], u, out_u[0], out_d[0], d_hat, m_flags,
                             acc)
            copy_into(out_x[row], x)
            copy_into(out_u[row], u)
            copy_into(out_dhat[row], d_hat)
            copy_into(out_virt[row], virt)
            copy_into(out_servo[row], servo[1])
            for i in range(4):     # what the rotor flew over the period ending here
                out_flown[row, i] = u_fly[i]
            # run_result.end_condition may fire here (end_candidates): let it decide
            if may_end_at(t, x, ref, delta, us, ws, amp, omega, gust, gust_tab, ends, x_path,
                          d_path, may_end):
                return MAY_END, k
        # the plant's gate: a refused command leaves the last valid one flying
        command_gate(u, u_valid, u_valid, accepted)
        if accepted[0] == 0.0:
            scal[REJECTED] += 1.0
        if k < n - 1:
            plant_input(k, t, u_valid, fa, servo, act_limits, u_act, u_fly, clamped, scal)
            scal[T_PLANT] = rk4_held(scal[T_PLANT], x, u_fly, h, substeps, p_plant, delta,
                                     us, ws, amp, omega, gust, gust_tab, work)
    return DONE, k_stop


def plant_input(k, t, u_valid, fa, servo, act_limits, u_act, u_fly, clamped, scal):
    """u_fly = what the rotor flies over the period after sample k for the command u_valid:
    through the link and actuator faults (faults.actuate_into, with sample k's draw), the
    servos (servos.servo_columns, traced) and the actuator limits, each clamped channel
    counted. ``u_act``: room for the command between them."""
    u_in = u_valid
    if fa[0][P_ACTUATED] != 0.0:
        fp, _, _, _, cmd_drops, _, cmd_line, f_state, _, last_applied = fa
        actuate_into(t, u_valid, fp, cmd_drops[min(k, cmd_drops.shape[0] - 1)], cmd_line,
                     f_state, last_applied, u_act)
        u_in = u_act
    else:     # applied as it is: the last one applied (a fault timeline may delay it next)
        for i in range(4):
            fa[9][i] = u_valid[i]
    if servo[0][SV_ACTIVE] != 0.0:
        servo_step(servo[0], servo[1], u_in, servo[1], u_act)
        u_in = u_act
    else:     # the positions follow the command (a fault timeline may switch servos on)
        for i in range(4):
            servo[1][i] = u_in[i]
    actuator_clamp(u_in, act_limits, u_fly, clamped)
    for i in range(4):
        if clamped[i] != 0.0:
            scal[CLAMPED + i] += 1.0


def control_sample(k, p_ctrl, p_obs, has_observer, x_in, ref_in, u, u_valid, u_prev, o_state,
                   c_state, d_hat, flags, virt, flag_counts):
    """The observer and the controller (behind step_guard's rule, traced with it) at sample k:
    u, d_hat, virt and the states in place."""
    if has_observer:
        if k == 0:
            observer_first(p_obs, x_in, u_valid, d_hat, o_state)
        else:
            observer_next(p_obs, o_state, x_in, u_valid, d_hat, o_state)
    if k == 0:
        controller_first(p_ctrl, x_in, ref_in, d_hat, u_prev, u, c_state, flags, virt)
    else:
        controller_next(p_ctrl, c_state, x_in, ref_in, d_hat, u_prev, u, c_state, flags, virt)
    for i in range(flags.shape[0]):
        if flags[i] != 0.0:
            flag_counts[i] += 1
    copy_into(u_prev, u)


def may_end_at(t, x, ref, delta, us, ws, amp, omega, gust, gust_tab, ends, x_path, d_path,
               may_end):
    """Whether run_result.end_condition may fire at (t, x): end_candidates, with the
    disturbance along the path as end_condition takes it when feasibility is checked."""
    if ends[6] != 0.0:
        for i in range(6):
            x_path[i] = ref[i]
        x_path[8] = ref[9]
        disturbance_into(t, x_path, delta, us, ws, amp, omega, gust, gust_tab, d_path)
    else:
        for i in range(6):
            d_path[i] = 0.0
    end_candidates(x, ref, d_path, ends, may_end)
    return may_end[0] != 0.0


LOOP_FUNCTIONS = (copy_into, disturbance_into, gust_add, measure_into, actuate_into,
                  faults.saturated, plant_f_into, rk4_held, control_sample, may_end_at,
                  plant_input, run_steps)
#: Small functions called in the hot loop, inlined by numba.
INLINED = ("copy_into", "disturbance_into", "gust_add", "saturated", "plant_f_into",
           "command_gate", "actuator_clamp", "servo_step", "end_candidates", "metrics_step",
           "control_sample", "may_end_at", "plant_input")
#: The ROS wire conversions the loop calls, heli_msgs_py.wire.frames' own functions (copied
#: into the module): on scalars, so a step allocates no array for them.
FRAME_FUNCTIONS = ("rotation_of_euler_zyx_scalars", "euler_zyx_of_matrix_scalars",
                   "quaternion_of_matrix_scalars", "rotation_of_quaternion_scalars",
                   "quaternion_yaw_scalars", "yaw_ned_to_enu", "state_to_wire_scalars",
                   "wire_to_state_into", "state_through_wire_into", "reference_through_wire_into")
FRAME_ALIASES = {"yaw_enu_to_ned": "yaw_ned_to_enu"}


def _frames_source() -> list[str]:
    for alias, name in FRAME_ALIASES.items():
        assert getattr(frames, alias) is getattr(frames, name)
    return [*(inspect.getsource(getattr(frames, f)) for f in FRAME_FUNCTIONS),
            "".join(f"{a} = {n}\n" for a, n in FRAME_ALIASES.items())]


LOOP_CONSTANTS = {"T_PLANT": T_PLANT, "REJECTED": REJECTED, "CLAMPED": CLAMPED, "DONE": DONE,
                  "MAY_END": MAY_END, "SV_ACTIVE": SV_ACTIVE,
                  # the slots faults.measure_into and actuate_into read and write
                  **{name: getattr(faults, name) for name in dir(faults)
                     if name[:2] in ("P_", "S_") and name[2:].isupper()}}


# -- building the module for a configuration -----------------------------------------
# Gains, periods, guard values and Table 1 coefficients are *inputs* of the traced
# programs (array p), read at run time from the very attributes the Python classes
# use: a module depends only on the structure of the controller (law types, which
# guards exist), so it is compiled once per machine and serves every gain, rate and
# mass. A number left out of these lists would be traced as a constant: still
# right (the module's text, and so its name, would hold the value), only compiled
# again.

LAW_PARAMETERS = {"SuperTwistingLaw": ("lam", "alpha", "k_lin"), "SignLaw": ("k", "k_lin")}
CONTROLLER_PARAMETERS = ("h", "k_z", "k_psi", "k_p1", "k_v1", "k_r1",
                         "guards.max_abs_tilt_rad", "guards.min_abs_r33",
                         "guards.min_abs_thrust_m_s2", "corrections.cross_term_scale",
                         "diff_r1d.k1", "diff_r1d.k2", "diff_omega1d.k1", "diff_omega1d.k2")
OBSERVER_PARAMETERS = ("h", "obs_v.lam", "obs_v.alpha", "obs_omega.lam", "obs_omega.alpha")


def controller_parameter_paths(controller) -> tuple[str, ...]:
    laws = tuple(f"{name}.{p}" for name in ("altitude_law", "yaw_law", "omega1_law")
                 for p in LAW_PARAMETERS[type(getattr(controller, name)).__name__])
    limit = ("actuator_limit_rad",) if controller.actuator_limit_rad is not None else ()
    return CONTROLLER_PARAMETERS + laws + limit


def _owner(obj, path: str):
    *parents, name = path.split(".")
    for p in parents:
        obj = getattr(obj, p)
    return obj, name


def parameter_values(obj, paths) -> list[float]:
    """The numbers at ``paths`` of ``obj`` (vectors expanded), in order."""
    out: list[float] = []
    for path in paths:
        owner, name = _owner(obj, path)
        v = getattr(owner, name)
        out += [float(a) for a in v.tolist()] if isinstance(v, np.ndarray) else [float(v)]
    return out


class _Listed(list):
    """A traced vector where the code calls ``.tolist()`` on a gain array."""

    def tolist(self):
        return list(self)


def with_symbols(obj, paths, symbols):
    """A deep copy of ``obj`` with the numbers at ``paths`` replaced by ``symbols`` (in
    order)."""
    import copy
    c = copy.deepcopy(obj)
    it = iter(symbols)
    for path in paths:
        owner, name = _owner(c, path)
        v = getattr(owner, name)
        setattr(owner, name,
                _Listed(next(it) for _ in v.tolist()) if isinstance(v, np.ndarray) else next(it))
    return c


@dataclass
class CompiledLoop:
    """The generated module of one configuration and the run-time inputs of its programs."""

    module: object
    flag_names: list[str]
    o_state_size: int
    c_state_size: int
    has_observer: bool
    p_controller: np.ndarray
    p_observer: np.ndarray
    p_plant: np.ndarray


_CACHE: dict[str, CompiledLoop] = {}


def _zeros_like(template):
    return column_compiler.rebuild(template, [0.0] * len(column_compiler.flatten(template)))[0]


def flatten_plant(cfg: RunConfig) -> list[float]:
    """The plant's coefficients as plant_rhs takes them (p_plant)."""
    return column_compiler.flatten(cfg.plant_config().true_params.coefficients)


def build(cfg: RunConfig, jit: bool = True) -> CompiledLoop:
    """The compiled loop of ``cfg``'s controller, observer and plant (cached per process and on
    disk)."""
    # The plant's Table 1 is not in the key: its coefficients are inputs of plant_rhs (p_plant,
    # read below for every call), so runs that differ only in the plant (a campaign's mass
    # draws) share one loop (tests/test_compiled_loop.py checks the module is the same).
    key = repr((cfg.controller, cfg.variant, cfg.active_discretization, cfg.control_period_ns,
                cfg.dobc_gains, cfg.bsmc_gains, cfg.active_corrections, cfg.actuator_limit_rad,
                cfg.divergence_tilt_rad, cfg.model_params or cfg.plant_params, jit))
    p_plant = np.array(flatten_plant(cfg))
    if key in _CACHE:
        return dataclasses.replace(_CACHE[key], p_plant=p_plant)
    controller, observer = cfg.build_controller(), cfg.build_observer()
    c_sources, p_controller, flag_names, c_size = _trace_controller(controller)
    o_sources, p_observer, o_size = _trace_observer(observer)
    sources = [*c_sources, *o_sources, *_trace_step_rules(cfg, observer is not None),
               "\n".join(f"{k} = {v!r}" for k, v in LOOP_CONSTANTS.items()) + "\n",
               *(inspect.getsource(f) for f in LOOP_FUNCTIONS), *_frames_source()]
    jit_names = [*TRACED_PROGRAMS, *(f.__name__ for f in LOOP_FUNCTIONS), *FRAME_FUNCTIONS,
                 *FRAME_ALIASES]
    module = column_compiler.load_module(cfg.controller, sources, jit_names, jit=jit,
                                         inline_names=INLINED)
    out = CompiledLoop(module, flag_names, o_size, c_size, observer is not None,
                       np.array(p_controller), np.array(p_observer), p_plant)
    _CACHE[key] = out
    return out


#: The traced programs of a module, by name.
TRACED_PROGRAMS = ("controller_first", "controller_next", "observer_first", "observer_next",
                   "plant_rhs", "command_gate", "actuator_clamp", "servo_step", "end_candidates",
                   "metrics_step")
X12, R12, D6, U4 = [0.0] * 12, [0.0] * 12, [0.0] * 6, [0.0] * 4


def _trace_controller(controller) -> tuple[list[str], list[float], list[str], int]:
    """controller_first/next, the step (40)-(89) with p = [gains..., BacksteppingCoefficients...]:
    (sources, p, the guard flags' names, the state's size)."""
    c_paths = controller_parameter_paths(controller)
    c_coeff = controller.coefficients
    flat = column_compiler.flatten(c_coeff)
    p_controller = parameter_values(controller, c_paths) + flat
    n_c = len(p_controller) - len(flat)
    names: list[str] = []

    def c_step(xp, p, state, x, ref, d_hat, u_prev):
        ctrl = with_symbols(controller, c_paths, p[:n_c])
        coeff = column_compiler.rebuild(c_coeff, p[n_c:])[0]
        state = ctrl.initial_state(0.0) if state is None else state
        u, state2, flags, r1d, om1d = guarded_step_columns(xp, ctrl, coeff, state, list(x),
                                                           list(ref), list(d_hat), list(u_prev))
        names[:] = [nm for nm, _ in flags]
        return u, state2, [f for _, f in flags], [*r1d, *om1d]

    c_first = column_compiler.trace(
        lambda xp, p, x, ref, d_hat, u_prev: c_step(xp, p, None, x, ref, d_hat, u_prev),
        (p_controller, X12, R12, D6, U4), "controller_first", flag_results=(2,))
    c_state0 = _zeros_like(c_first.result_templates[1])
    c_next = column_compiler.trace(c_step, (p_controller, c_state0, X12, R12, D6, U4),
                                   "controller_next", flag_results=(2,))
    return [c_first.source, c_next.source], p_controller, list(names), c_first.result_sizes[1]


def _trace_observer(observer) -> tuple[list[str], list[float], int]:
    """observer_first/next, (31)-(32) with p = [h, gains..., ModelCoefficients...]: (sources, p,
    the state's size); for the BSMC (no observer, d̂ = 0) stubs the loop never calls."""
    if observer is None:
        return (["def observer_first(a0, a1, a2, o0, o1):\n    return 0\n",
                 "def observer_next(a0, a1, a2, a3, o0, o1):\n    return 0\n"], [0.0], 1)
    o_coeff = observer.params.coefficients
    p_observer = parameter_values(observer, OBSERVER_PARAMETERS) + column_compiler.flatten(o_coeff)
    n_o = len(OBSERVER_PARAMETERS)

    def o_step(xp, p, state, x, u_prev):
        obs = with_symbols(observer, OBSERVER_PARAMETERS, p[:n_o])
        return obs.update_columns(xp, column_compiler.rebuild(o_coeff, p[n_o:])[0], state,
                                  list(x), list(u_prev))

    o_first = column_compiler.trace(lambda xp, p, x, u_prev: o_step(xp, p, None, x, u_prev),
                                    (p_observer, X12, U4), "observer_first")
    o_next = column_compiler.trace(
        o_step, (p_observer, _zeros_like(o_first.result_templates[1]), X12, U4), "observer_next")
    return [o_first.source, o_next.source], p_observer, o_first.result_sizes[1]


def _trace_step_rules(cfg: RunConfig, with_observer: bool) -> list[str]:
    """The other rules of a step, each the core's own on columns: the plant (12)-(15) with p =
    its ModelCoefficients, its command gate and actuator limits, when the run may end, and a
    run's metrics as it flies (the loop records every sample)."""
    trace, rebuild = column_compiler.trace, column_compiler.rebuild
    p_coeff = cfg.plant_config().build().params.coefficients

    def rhs(xp, p, x, u, d):
        return (list(derivative_columns(xp, rebuild(p_coeff, p)[0], list(x), list(u),
                                        list(d))),)

    def m_step(xp, acc, x, ref, paper, u, u_before, d_true, d_hat, f):
        return (metrics_step_columns(xp, acc, x, ref, paper, u, u_before, d_true, d_hat,
                                     (True, f[0] != 0.0, f[1] != 0.0), with_observer),)

    return [trace(rhs, (column_compiler.flatten(p_coeff), X12, U4, D6), "plant_rhs").source,
            trace(gate_columns, (U4, U4), "command_gate", flag_results=(1,)).source,
            trace(clamp_columns, (U4, U4), "actuator_clamp", flag_results=(1,)).source,
            trace(servo_columns, ([0.0] * SV_SIZE, U4, U4), "servo_step").source,
            trace(lambda *a: (end_candidates_columns(*a),), (X12, R12, D6, [0.0] * 7),
                  "end_candidates", flag_results=(0,)).source,
            trace(m_step, ([0.0] * len(SUMS), X12, R12, R12, U4, U4, D6, D6, [0.0] * 2),
                  "metrics_step").source]


def simulate_compiled(cfg: RunConfig, trajectory=None,
                      progress: Callable[[float], None] | None = None,
                      jit: bool = True, paper_trajectory=None) -> RunResult:
    """``closed_loop.simulate_python(cfg)``, compiled; the same RunResult, the same bits.

    ``trajectory`` and ``paper_trajectory`` as for ``engines.simulate``. ``jit=False`` runs the
    generated module uncompiled (slow; for tests of the generator itself).
    """
    run = _CompiledRun(cfg, trajectory, paper_trajectory, jit, record=True)
    end_reason, diverged, m_, wall = run.fly(progress)
    out_x, out_u, out_d, out_dhat, out_virt, out_servo, out_flown = run.out
    return RunResult(cfg, run.ts[:m_].copy(), out_x[:m_], out_u[:m_], out_d[:m_], out_dhat[:m_],
                     run.ref_tab[:m_], run.paper_tab[:m_], out_virt[:m_], end_reason, diverged,
                     wall, run.saturation_counts(), run.fault_counts(), engine="compiled",
                     fault_events=run.fault_events(),
                     servo=out_servo[:m_] if servos_move_in(cfg.plant_config(),
                                                            run.timeline.configs) else None,
                     u_flown=out_flown[:m_])


@dataclass(frozen=True)
class CompiledOutcome:
    """What a run without its time series ends with (:func:`fly_for_metrics`)."""

    end_reason: str
    diverged: bool
    t_end_s: float
    metrics: dict
    saturation_counts: dict
    fault_counts: dict


def fly_for_metrics(cfg: RunConfig, trajectory=None, paper_trajectory=None,
                    jit: bool = True) -> CompiledOutcome:
    """The run of :func:`simulate_compiled` reduced to ``metrics.compute_metrics``' keys as it
    flies, without keeping its time series (a campaign's run: no 11 MB of arrays per 25 s at
    1 kHz, no pass over them afterwards).

    The same samples and bits as simulate_compiled's run; the sums of the root-mean-square
    metrics are taken in time order instead of numpy's pairwise order, so those metrics agree
    with compute_metrics of the recorded run to about 1e-15 relative (the tests), the maxima,
    the final error and the end exactly.
    """
    run = _CompiledRun(cfg, trajectory, paper_trajectory, jit, record=False)
    end_reason, diverged, m_, _ = run.fly(None)
    return CompiledOutcome(end_reason, diverged, float(run.ts[m_ - 1]),
                           metrics_of_sums(run.acc, has_observer=run.loop.has_observer),
                           run.saturation_counts(), run.fault_counts())


class _CompiledRun:
    """One run's inputs, outputs and scratch for run_steps, and its loop of calls."""

    def __init__(self, cfg: RunConfig, trajectory, paper_trajectory, jit: bool, record: bool):
        self.cfg, self.record = cfg, record
        self.loop = loop = build(cfg, jit)
        self.wall0 = time.perf_counter()
        plant = cfg.plant_config().build()
        self.dist = plant.disturbance
        n = cfg.sample_count
        self.timeline = FaultTimeline(cfg.faults, cfg.control_period_ns)
        self.injector = faults.FaultInjector(self.timeline.initial, cfg.control_period_s,
                                             self.timeline.draws)
        x_first, gust, gust_tab, fa = _fault_inputs(self.injector, plant, n)
        #: what run_steps takes that a fault timeline's change replaces
        self.live = live = [fa, gust, gust_tab, loop.p_plant]
        dist = plant.disturbance.base if gust[0] != 0.0 else plant.disturbance
        # The corrected reference starts at the state as the trajectory node decodes it.
        traj = trajectory or cfg.trajectory(frames.state_through_wire(x_first)
                                            if cfg.wire_roundtrip else x_first)
        paper = paper_trajectory or cfg.paper_trajectory()
        period_ns, h = cfg.control_period_ns, cfg.control_period_s
        self.ts = ts = cfg.sample_stamps_s()
        self.ref_tab = ref_tab = traj.sample_array(ts)
        self.paper_tab = paper_tab = paper.sample_array(ts)
        delta = np.ascontiguousarray(dist.delta, dtype=float)
        us, ws = float(dist.uncertainty_scale), float(dist.wind_scale)
        amp = np.array(WIND_AMPLITUDE, dtype=float) if dist.enabled else None
        x = plant.x.copy()
        u, u_valid, u_prev = np.zeros(4), np.zeros(4), np.zeros(4)
        o_state, c_state = np.zeros(loop.o_state_size), np.zeros(loop.c_state_size)
        self.scal = scal = np.zeros(SCAL_SIZE)
        scal[T_PLANT] = plant.t
        act_limits = np.full(4, math.inf)    # clip(v, -inf, inf) is v, to the bit
        if cfg.plant_config().actuator_limits is not None:
            act_limits[:] = cfg.plant_config().actuator_limits
        ends = np.array(end_limits(cfg))
        rows = n if record else 1
        self.out = out_x, out_u, out_d, out_dhat, out_virt, out_servo, out_flown = (
            np.zeros((rows, 12)), np.zeros((rows, 4)), np.zeros((rows, 6)), np.zeros((rows, 6)),
            np.zeros((rows, 4)), np.zeros((rows, 4)), np.zeros((rows, 4)))
        self.servos = ServoModel.of(cfg.plant_config(), h, self.timeline.initial)
        live.append(self.servos.as_arrays())     # after the faults
        self.flag_counts = flag_counts = np.zeros(len(loop.flag_names), dtype=np.int64)
        substeps = plant.substeps_for(h)
        room = np.zeros((ROOM_ROWS, 12))
        room[13] = x_first    # the first sample's odometry, as the faults deliver it
        flags = np.zeros(len(loop.flag_names))
        self.acc = acc = np.array(initial_sums(0.0, cfg))
        # compute_metrics' window t >= metrics_from_s, on the same sample times
        k_from = int(np.searchsorted(ts, cfg.metrics_from_s, side="left"))
        m = loop.module

        # a closure of the locals, not of self (a cycle would keep a run's arrays until the
        # garbage collector's next full pass)
        def steps(k0: int, k_stop: int, resume: bool):
            fa, gust, gust_tab, p_plant, servo = live
            return m.run_steps(k0, k_stop, resume, n, period_ns, h, substeps, x, u, u_valid,
                               u_prev, o_state, c_state, scal, loop.p_controller,
                               loop.p_observer, p_plant, cfg.wire_roundtrip, ref_tab,
                               delta, us, ws, amp, WIND_OMEGA_RAD_S, gust, gust_tab, fa,
                               servo, loop.has_observer, ends,
                               act_limits, out_x, out_u, out_d, out_dhat, out_virt, out_servo,
                               out_flown,
                               flag_counts, room, flags, record, paper_tab, k_from, acc)
        self.steps = steps

    def fly(self, progress) -> tuple[str, bool, int, float]:
        """Run to the end: (end reason, diverged, samples flown, wall time of the run)."""
        cfg, ts, steps = self.cfg, self.ts, self.steps
        n = cfg.sample_count
        # No step: numba compiles the loop for these argument types, or loads it from its
        # cache, here (seconds the first time), so that the run's wall time is the run's.
        t_load = time.perf_counter()
        steps(0, 0, False)
        load_s = time.perf_counter() - t_load
        every = max(1, int(round(1e9 / cfg.control_period_ns)))
        end_reason, diverged, k_end = "completed", False, n - 1
        k, resume = 0, False
        changes = [c for c in self.timeline.changes if c.k < n]
        while k < n:
            if changes and changes[0].k == k and not resume:
                self._switch_faults(changes.pop(0).config)
            # with progress: stop after each sample k % every == 0, where
            # closed_loop.simulate_python reports; and before each change of the faults
            k_stop = min(n, -(-k // every) * every + 1) if progress is not None else n
            k_stop = min(k_stop, changes[0].k) if changes else k_stop
            status, k = steps(k, k_stop, resume)
            resume = False
            if status == MAY_END:
                x_k = self.out[0][k if self.record else 0].copy()
                why = end_condition(cfg, float(ts[k]), x_k,
                                    ReferenceSample.from_array(ts[k], self.ref_tab[k]),
                                    self.dist)
                if why is not None:
                    (end_reason, diverged), k_end = why, k
                    break
                resume = True  # the control part of sample k is done; its plant step is not
                continue
            if progress is not None and (k - 1) % every == 0:
                progress(float(ts[k - 1]))
        wall = time.perf_counter() - self.wall0 - load_s
        self.k_end = k_end
        return end_reason, diverged, k_end + 1, wall

    def _switch_faults(self, config) -> None:
        """From this sample on, the faults ``config`` (a timeline's change): the injector goes
        on from the loop's fault state, and the loop from its new arrays, with the run's draws;
        the plant from its new Table 1 and gust."""
        fa, _, _, _, servo = self.live
        self.injector.take_state(faults.FaultArrays(*fa))
        self.injector.reconfigure(config)
        a = self.injector.as_arrays(0)   # draws none: the run's are in fa
        new_fa = (a.params, a.noise_model, *fa[2:5], a.odometry_line, a.command_line, a.state,
                  a.last_delivered, a.last_applied)
        plant_cfg = dataclasses.replace(self.cfg.plant_config(), faults=config)
        self.dist = plant_cfg.disturbance()
        gust, gust_tab = _gust_arrays(self.dist)
        self.live[:] = [new_fa, gust, gust_tab,
                        np.array(column_compiler.flatten(plant_cfg.true_params.coefficients)),
                        (servo_parameters_of(plant_cfg, self.cfg.control_period_s, config),
                         servo[1])]

    def saturation_counts(self) -> dict[str, int]:
        return {name: int(c) for name, c in
                zip(self.loop.flag_names, self.flag_counts) if c}

    def fault_counts(self) -> dict:
        scal = self.scal
        clamped = {name: int(c) for name, c in zip(INPUT_NAMES, scal[CLAMPED:CLAMPED + 4]) if c}
        fs = self.live[0][7]
        counters = faults.FaultCounters(int(fs[faults.S_ODOM_DROPPED]),
                                        int(fs[faults.S_CMD_DROPPED]))
        return fault_counts(self.cfg.faults, counters, clamped, int(scal[REJECTED]))

    def fault_events(self) -> list[dict]:
        """The fault timeline's events up to the run's last sample."""
        return [e.as_dict() for e in self.timeline.events_until(self.k_end)]


def _gust_arrays(dist) -> tuple[np.ndarray, np.ndarray]:
    """The gust of the plant's d(t, x) as the loop takes it (faults.Gust.as_arrays), or
    zeros."""
    return (dist.gust.as_arrays() if isinstance(dist, faults.DisturbanceWithGust)
            else (np.zeros(7), np.zeros((2, 3))))


def _fault_inputs(injector, plant, samples: int):
    """The faults of sample 0 as the loop takes them: (the first sample's odometry, measured by
    the run's FaultInjector, the gust's arrays, the injector's arrays after that measurement:
    faults.FaultArrays' fields in order)."""
    x_first = injector.measure(plant.x)
    gust, gust_tab = _gust_arrays(plant.disturbance)
    a = injector.as_arrays(samples)
    fa = tuple(getattr(a, f.name) for f in dataclasses.fields(a))
    return np.array(x_first, dtype=float), gust, gust_tab, fa
