"""Fault injection: what goes wrong between the helicopter and its software, as the plant sees it.

One implementation for the plant node and the offline simulator, so a run with
faults is as deterministic as one without (every random draw comes from
``faults.seed``, one stream per fault, drawn once per control sample in order).

Where each fault acts (the plant is the "world"; it owns the sensors, the link
and the actuators):

* sensor: the odometry the plant publishes is ``x + bias + noise`` (state order
  and frames of the core: NED/FRD, m, m/s, rad, rad/s), with white Gaussian noise
  of the given standard deviation per group (position, velocity, attitude, rate);
* link (odometry): a dropped sample is not delivered, so the consumers keep the
  last one delivered; a delay of n control periods delivers x(t_{k-n}). Both are
  emulated at the sender with stamps kept on the control grid, so lockstep stays
  deterministic and never waits for a message that will not come;
* link (command): a dropped command is replaced by the last one applied; a delay
  of n periods applies u_{k-n} (trim, δ = 0, before the first one);
* actuator: stuck (one channel frozen from ``stuck_at_s`` at the value it had),
  saturated (one channel limited to ±``saturation_rad``);
* gust: an extra d_V (m/s², world NED) on top of Section 5's d: ``step``
  (constant over [start, start+duration)), ``one_minus_cos`` (the discrete gust
  shape (A/2)(1 - cos(2π(t - start)/duration))), ``dryden`` (coloured noise from a
  first-order Dryden-like shaping filter with time constant L/V per axis, RMS
  ``amplitude`` per axis, precomputed on a grid and interpolated linearly so RK4
  sees a continuous d(t));
* servo (:mod:`heli_sim.physics.servos`, applied after the actuator faults): the servos'
  time constants scaled, one servo running away to its +travel, the tail rotor's
  effectiveness scaled; a servo fault switches the servo model on;
* model mismatch: the plant's mass and inertia are scaled by ``plant_mass_factor``
  and ``plant_inertia_factor``; the controller and observer keep the nominal
  Table 1 (helicopter.yaml).

Nothing here imports ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any, Callable, Mapping

import numpy as np

from heli_msgs_py.params.param_file import ParameterError
from heli_sim.physics.fault_catalogue import parse_schedule
from heli_sim.physics.parameters import CHANNELS, FAULTS, GUST_TYPES

NOISE_GROUPS = ("position_m", "velocity_m_s", "attitude_rad", "rate_rad_s")

# One random stream per fault (SeedSequence entropy [seed, stream]): switching
# one fault on does not change the draws of another.
_STREAM_NOISE, _STREAM_ODOM_DROP, _STREAM_CMD_DROP, _STREAM_GUST = 1, 2, 3, 4

#: The ``faults.*`` names without the prefix (heli_sim/physics/parameters.py FAULTS).
PARAMETER_NAMES = tuple(FAULTS.defaults("faults."))
_DEFAULTS = FAULTS.defaults("faults.")


@dataclass(frozen=True)
class FaultConfig:
    """The ``faults.*`` parameters (:data:`~heli_sim.physics.parameters.FAULTS`). All off by
    default."""

    seed: int = _DEFAULTS["seed"]
    #: One standard deviation per NOISE_GROUPS entry.
    odometry_noise_std: tuple[float, float, float, float] = _DEFAULTS["odometry_noise_std"]
    odometry_bias: tuple[float, ...] = _DEFAULTS["odometry_bias"]     # state order, NED/FRD
    odometry_drop_rate: float = _DEFAULTS["odometry_drop_rate"]
    odometry_delay_s: float = _DEFAULTS["odometry_delay_s"]
    command_drop_rate: float = _DEFAULTS["command_drop_rate"]
    command_delay_s: float = _DEFAULTS["command_delay_s"]
    actuator_stuck_channel: str = _DEFAULTS["actuator_stuck_channel"]
    actuator_stuck_at_s: float = _DEFAULTS["actuator_stuck_at_s"]
    actuator_saturated_channel: str = _DEFAULTS["actuator_saturated_channel"]
    actuator_saturation_rad: float = _DEFAULTS["actuator_saturation_rad"]
    servo_time_constant_factor: float = _DEFAULTS["servo_time_constant_factor"]
    servo_runaway_channel: str = _DEFAULTS["servo_runaway_channel"]
    tail_rotor_effectiveness: float = _DEFAULTS["tail_rotor_effectiveness"]
    gust_type: str = _DEFAULTS["gust_type"]
    gust_start_s: float = _DEFAULTS["gust_start_s"]
    gust_duration_s: float = _DEFAULTS["gust_duration_s"]
    gust_amplitude_m_s2: tuple[float, float, float] = _DEFAULTS["gust_amplitude_m_s2"]   # NED
    gust_length_scale_m: float = _DEFAULTS["gust_length_scale_m"]
    gust_airspeed_m_s: float = _DEFAULTS["gust_airspeed_m_s"]
    plant_mass_factor: float = _DEFAULTS["plant_mass_factor"]
    plant_inertia_factor: float = _DEFAULTS["plant_inertia_factor"]
    #: catalogue faults on for windows of time (heli_sim.physics.fault_schedule)
    schedule: str = _DEFAULTS["schedule"]
    #: the truth published (and the metrics on it) whatever the faults: one may be commanded
    publish_truth: bool = _DEFAULTS["publish_truth"]

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any]) -> "FaultConfig":
        """From flattened parameters (``faults.*``; other names are ignored), each checked."""
        cfg = cls(**FAULTS.checked(params, "faults."))
        try:
            parse_schedule(cfg.schedule)
        except ValueError as exc:
            raise ParameterError(f"parameter 'faults.schedule': {exc}") from None
        return cfg

    # -- what is on ----------------------------------------------------------
    def active(self) -> dict[str, str]:
        """The faults that are on, each described in one line (for logs, diagnostics, the bag)."""
        on: dict[str, str] = {}
        if any(self.odometry_noise_std):
            on["odometry_noise"] = "std " + ", ".join(
                f"{g} {s:g}" for g, s in zip(NOISE_GROUPS, self.odometry_noise_std))
        if any(self.odometry_bias):
            on["odometry_bias"] = "bias (NED/FRD state order) " + str(list(self.odometry_bias))
        if self.odometry_drop_rate > 0:
            on["odometry_drop"] = f"rate {self.odometry_drop_rate:g}"
        if self.odometry_delay_s > 0:
            on["odometry_delay"] = f"{self.odometry_delay_s:g} s"
        if self.command_drop_rate > 0:
            on["command_drop"] = f"rate {self.command_drop_rate:g}"
        if self.command_delay_s > 0:
            on["command_delay"] = f"{self.command_delay_s:g} s"
        if self.actuator_stuck_channel != "none":
            on["actuator_stuck"] = (f"{self.actuator_stuck_channel} "
                                    f"from t={self.actuator_stuck_at_s:g} s")
        if self.actuator_saturated_channel != "none":
            on["actuator_saturated"] = (f"{self.actuator_saturated_channel} "
                                        f"at +-{self.actuator_saturation_rad:g} rad")
        if self.servo_time_constant_factor != 1.0:
            on["servo_slow"] = f"servo time constants x{self.servo_time_constant_factor:g}"
        if self.servo_runaway_channel != "none":
            on["servo_runaway"] = f"{self.servo_runaway_channel} servo runs to its +travel"
        if self.tail_rotor_effectiveness != 1.0:
            on["tail_rotor"] = f"pedal effectiveness x{self.tail_rotor_effectiveness:g}"
        if self.gust_type != "none":
            on["gust"] = (f"{self.gust_type}, "
                          f"amplitude NED {list(self.gust_amplitude_m_s2)} m/s^2, "
                          f"start {self.gust_start_s:g} s, duration {self.gust_duration_s:g} s")
        if self.plant_mass_factor != 1.0 or self.plant_inertia_factor != 1.0:
            on["model_mismatch"] = (f"plant mass x{self.plant_mass_factor:g}, "
                                    f"inertia x{self.plant_inertia_factor:g}")
        return on

    @property
    def draws(self) -> tuple[bool, bool, bool]:
        """Which random streams these faults use: (odometry noise, odometry drop, command
        drop)."""
        noisy = any(self.odometry_noise_std) or any(self.odometry_bias)
        return noisy, self.odometry_drop_rate > 0, self.command_drop_rate > 0

    @property
    def affects_measurement(self) -> bool:
        """True if the published odometry differs from the true state (then the plant also
        publishes the truth on ground_truth/odometry, for the monitor and the analysis)."""
        return (any(self.odometry_noise_std) or any(self.odometry_bias)
                or self.odometry_drop_rate > 0 or self.odometry_delay_s > 0)

    def delay_steps(self, delay_s: float, period_s: float) -> int:
        return int(round(delay_s / period_s))


# ---------------------------------------------------------------------------
class Gust:
    """The gust d_V(t) (3,), world NED (m/s²); zero when ``gust_type`` is none."""

    def __init__(self, cfg: FaultConfig):
        self.kind = cfg.gust_type
        self.start, self.duration = cfg.gust_start_s, cfg.gust_duration_s
        self.amp = np.asarray(cfg.gust_amplitude_m_s2, dtype=float)
        if self.kind == "dryden":
            # First-order shaping filter x' = -x/τ + sqrt(2/τ) σ w, τ = L/V: stationary RMS σ,
            # exact discretisation.
            self.grid_dt = 0.01
            tau = cfg.gust_length_scale_m / cfg.gust_airspeed_m_s
            n = int(math.ceil((self.start + self.duration) / self.grid_dt)) + 2
            rng = np.random.default_rng([cfg.seed, _STREAM_GUST])
            a = math.exp(-self.grid_dt / tau)
            seq = np.empty((n, 3))
            seq[0] = rng.standard_normal(3)   # start in the stationary distribution
            w = rng.standard_normal((n, 3)) * math.sqrt(1.0 - a * a)
            for i in range(1, n):
                seq[i] = a * seq[i - 1] + w[i]
            self.samples = seq * self.amp

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(the gust as numbers: [kind (index in GUST_TYPES), start, duration, amplitude (3), grid
        step], the Dryden samples (m, 3), or one row of zeros) for the compiled loop, which
        computes :meth:`__call__`'s values from them with the same operations."""
        dryden = self.kind == "dryden"
        head = np.array([float(GUST_TYPES.index(self.kind)), self.start, self.duration,
                         *self.amp.tolist(), self.grid_dt if dryden else 0.0])
        return head, (np.ascontiguousarray(self.samples) if dryden else np.zeros((2, 3)))

    def __call__(self, t: float) -> np.ndarray:
        """d_V of the gust at t (3,)."""
        out = np.zeros(3)
        if self.kind != "none":
            gust_add(t, *self.as_arrays(), out)
        return out


def gust_add(t, gust, tab, out):
    """out[:3] += the gust at t (``gust``, ``tab``: Gust.as_arrays): zero outside its window,
    the step, the 1 - cos pulse, or the Dryden samples interpolated. The one definition, for
    the Python plant (DisturbanceWithGust) and the compiled loop (a copy in its module)."""
    s = t - gust[1]
    if s < 0.0 or s >= gust[2]:
        for i in range(3):
            out[i] = out[i] + 0.0
    elif gust[0] == 1.0:
        for i in range(3):
            out[i] = out[i] + gust[3 + i]
    elif gust[0] == 2.0:
        c = 0.5 * (1.0 - math.cos(2.0 * math.pi * s / gust[2]))
        for i in range(3):
            out[i] = out[i] + gust[3 + i] * c
    else:
        g = t / gust[6]
        i0 = min(int(g), tab.shape[0] - 2)
        f = g - i0
        for i in range(3):
            out[i] = out[i] + ((1.0 - f) * tab[i0, i] + f * tab[i0 + 1, i])


@dataclass
class DisturbanceWithGust:
    """d(t, x) of Section 5 plus the gust on d_V: what the plant integrates and reports as true."""

    base: Callable[[float, np.ndarray], np.ndarray]
    gust: Gust

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        d = self.base(t, x)
        if self.gust.kind != "none":
            d = d.copy()
            gust_add(t, self._head, self._tab, d)
        return d

    def __post_init__(self) -> None:
        self._head, self._tab = self.gust.as_arrays()


# ---------------------------------------------------------------------------
@dataclass
class FaultCounters:
    """What the faults did so far: samples dropped, commands clamped per channel."""

    odometry_dropped: int = 0
    commands_dropped: int = 0
    commands_clamped: dict[str, int] = field(default_factory=dict)


# -- the per-sample effect, on arrays: one definition for FaultInjector (the plant node, the
# Python loop) and the compiled loop, which copies these functions into its module. ``params``:
# FaultInjector.params; ``state``: the slots below; the delay lines hold their samples in a ring.

#: FaultInjector.params' entries.
(P_MEASURED, P_NOISY, P_ODOM_DROP, P_CMD_DROP, P_STUCK, P_STUCK_AT, P_SATURATED, P_SATURATION,
 P_ACTUATED) = range(9)
#: State slots: samples the delay lines took, an odometry sample delivered yet (1/0), the stuck
#: channel's value set (1/0) and that value, samples dropped.
S_ODOM_COUNT, S_CMD_COUNT, S_DELIVERED, S_STUCK_SET, S_STUCK_VALUE, S_ODOM_DROPPED, \
    S_CMD_DROPPED = range(7)


def measure_into(x, params, model, z, drop_draw, line, state, last, out):
    """out = the state delivered as odometry for the true state x: plus bias and noise
    (``model`` (2, 12) bias and std, ``z`` this sample's 12 normal draws), through the delay
    line, and lost (the last delivered kept) when this sample's uniform ``drop_draw`` is under
    the drop rate."""
    if params[P_MEASURED] == 0.0:      # delivered as it is (the last one delivered)
        for i in range(12):
            out[i] = x[i]
            last[i] = x[i]
        return
    size = line.shape[0]
    m = line[int(state[S_ODOM_COUNT]) % size]
    for i in range(12):
        m[i] = (x[i] + model[0, i]) + model[1, i] * z[i] if params[P_NOISY] != 0.0 else x[i]
    state[S_ODOM_COUNT] += 1.0
    count = int(state[S_ODOM_COUNT])
    delivered = line[count % size if count >= size else 0]   # delayed by size - 1 samples
    if (params[P_ODOM_DROP] > 0.0 and drop_draw < params[P_ODOM_DROP]
            and state[S_DELIVERED] != 0.0):
        state[S_ODOM_DROPPED] += 1.0
        for i in range(12):
            out[i] = last[i]
        return
    for i in range(12):
        last[i] = delivered[i]
        out[i] = delivered[i]
    state[S_DELIVERED] = 1.0


def actuate_into(t, u, params, drop_draw, line, state, last_applied, out):
    """out = what the rotor gets over the next period for the command u at time t: lost (the
    last applied kept) when ``drop_draw`` is under the drop rate, delayed, a channel stuck from
    its onset, a channel saturated."""
    size = line.shape[0]
    pos = int(state[S_CMD_COUNT]) % size
    dropped = params[P_CMD_DROP] > 0.0 and drop_draw < params[P_CMD_DROP]
    if dropped:
        state[S_CMD_DROPPED] += 1.0
    for i in range(4):
        line[pos, i] = last_applied[i] if dropped else u[i]
    state[S_CMD_COUNT] += 1.0
    count = int(state[S_CMD_COUNT])
    oldest = count % size if count >= size else 0
    for i in range(4):
        out[i] = line[oldest, i]
        last_applied[i] = line[pos, i]
    j = int(params[P_STUCK])
    if j >= 0 and t >= params[P_STUCK_AT] - 1e-12:
        if state[S_STUCK_SET] == 0.0:
            state[S_STUCK_VALUE], state[S_STUCK_SET] = out[j], 1.0
        out[j] = state[S_STUCK_VALUE]
    j = int(params[P_SATURATED])
    if j >= 0:
        out[j] = saturated(out[j], params[P_SATURATION])


def saturated(v, lim):
    """v held to ±lim, min(lim, max(-lim, v)): the saturated actuator's rule (actuate_into's last
    step; the batch maps it over its runs)."""
    v = v if v > -lim else -lim
    return v if v < lim else lim


@dataclass
class FaultArrays:
    """What the compiled loop takes to go on as a FaultInjector would
    (:meth:`FaultInjector.as_arrays`): its parameters, noise model, delay lines, state, last
    odometry delivered and last command applied (copies), and each random stream's next draws:
    row or entry i for the i-th sample from here (one row of zeros for a stream not drawn)."""

    params: np.ndarray
    noise_model: np.ndarray
    noise: np.ndarray
    odometry_drops: np.ndarray
    command_drops: np.ndarray
    odometry_line: np.ndarray
    command_line: np.ndarray
    state: np.ndarray
    last_delivered: np.ndarray
    last_applied: np.ndarray

    def for_runs(self, n_runs: int) -> "FaultArrays":
        """These arrays for ``n_runs`` runs with these faults, so these draws (the batch): the
        delay lines and last samples with a trailing run axis, the state's slots Python objects
        (a stuck channel's value is then a column of the runs' own). measure_into and
        actuate_into take them so, but for the saturation, a ternary on one float."""
        def per_run(a):
            return np.repeat(a[..., None], n_runs, axis=-1)
        return replace(self, odometry_line=per_run(self.odometry_line),
                       command_line=per_run(self.command_line), state=self.state.astype(object),
                       last_delivered=per_run(self.last_delivered),
                       last_applied=per_run(self.last_applied))


class FaultInjector:
    """The sensor, link and actuator faults of one run, applied once per control sample k.

    Call :meth:`measure` with the true state at sample k (what the plant
    publishes), and :meth:`actuate` with the command answering sample k
    (what the plant integrates over [t_k, t_k+1]). Both take this sample's draws from their
    seeded streams and call the array functions above.

    ``draws`` (odometry noise, odometry drop, command drop; default: the streams ``cfg``
    uses) says which streams are drawn once per sample, used or not: a run whose faults
    change (:meth:`reconfigure`) draws every stream any of its faults uses, so that the draw
    of sample k is the same whenever the fault comes on.
    """

    def __init__(self, cfg: FaultConfig, period_s: float,
                 draws: tuple[bool, bool, bool] | None = None):
        self.period_s = period_s
        self.counters = FaultCounters()
        self.draws = tuple(bool(d) for d in (cfg.draws if draws is None else draws))
        self._rng_noise = np.random.default_rng([cfg.seed, _STREAM_NOISE])
        self._rng_odom_drop = np.random.default_rng([cfg.seed, _STREAM_ODOM_DROP])
        self._rng_cmd_drop = np.random.default_rng([cfg.seed, _STREAM_CMD_DROP])
        self._state = np.zeros(7)
        self._last_delivered, self._last_applied = np.zeros(12), np.zeros(4)
        self._no_draws = np.zeros(12)
        self.cfg = None
        self.reconfigure(cfg)

    def reconfigure(self, cfg: FaultConfig) -> None:
        """Apply ``cfg`` from the next call on, keeping the streams, the counts, the last
        odometry delivered and command applied. A delay line whose length changes starts
        again: the odometry's delivers its first sample until the new delay has passed, the
        command's the last command applied. A stuck actuator whose channel or onset changes
        takes its value again."""
        old, period_s = self.cfg, self.period_s
        if old is not None and old.seed != cfg.seed:
            raise ValueError("faults.seed cannot change during a run")
        self.cfg = cfg
        noise_std = np.repeat(np.asarray(cfg.odometry_noise_std, dtype=float), 3)
        bias = np.asarray(cfg.odometry_bias, dtype=float)
        self._noisy = bool(np.any(noise_std)) or bool(np.any(bias))
        self._model = np.stack([bias, noise_std])
        n_od = cfg.delay_steps(cfg.odometry_delay_s, period_s)
        n_cd = cfg.delay_steps(cfg.command_delay_s, period_s)
        stuck = CHANNELS.index(cfg.actuator_stuck_channel) - 1
        saturated = CHANNELS.index(cfg.actuator_saturated_channel) - 1
        #: The parameters as numbers (P_* entries).
        self.params = np.array([
            1.0 if cfg.affects_measurement else 0.0, 1.0 if self._noisy else 0.0,
            cfg.odometry_drop_rate, cfg.command_drop_rate, float(stuck), cfg.actuator_stuck_at_s,
            float(saturated), cfg.actuator_saturation_rad,
            1.0 if (cfg.command_drop_rate > 0 or n_cd > 0 or stuck >= 0 or saturated >= 0)
            else 0.0])
        # the delay lines: n + 1 samples, the command's filled with n of the last applied
        # (trims at the start)
        # (the last samples may have a trailing run axis: FaultArrays.for_runs, take_state)
        if old is None or self._odom_line.shape[0] != n_od + 1:
            self._odom_line = np.repeat(self._last_delivered[None], n_od + 1, axis=0)
            self._state[S_ODOM_COUNT] = 0.0
        if old is None or self._cmd_line.shape[0] != n_cd + 1:
            self._cmd_line = np.repeat(self._last_applied[None], n_cd + 1, axis=0)
            self._state[S_CMD_COUNT] = n_cd
        if old is not None and (old.actuator_stuck_channel, old.actuator_stuck_at_s) != (
                cfg.actuator_stuck_channel, cfg.actuator_stuck_at_s):
            self._state[S_STUCK_SET] = 0.0

    def take_state(self, arrays: "FaultArrays") -> None:
        """Go on from the state the compiled loop left in ``arrays`` (from :meth:`as_arrays`)."""
        self._odom_line, self._cmd_line = arrays.odometry_line, arrays.command_line
        self._state = arrays.state
        self._last_delivered, self._last_applied = arrays.last_delivered, arrays.last_applied

    def as_arrays(self, samples: int) -> FaultArrays:
        """Its arrays and state, and the next ``samples`` samples' draws of each stream, taken
        from the same generators (a block of draws equals the same draws one at a time)."""
        noisy, odom_drop, cmd_drop = self.draws
        noise = self._rng_noise.standard_normal((samples, 12)) if noisy else np.zeros((1, 12))
        odom_drops = self._rng_odom_drop.random(samples) if odom_drop else np.zeros(1)
        cmd_drops = self._rng_cmd_drop.random(samples) if cmd_drop else np.zeros(1)
        return FaultArrays(self.params, self._model, noise, odom_drops, cmd_drops,
                           self._odom_line.copy(), self._cmd_line.copy(), self._state.copy(),
                           self._last_delivered.copy(), self._last_applied.copy())

    def measure(self, x: np.ndarray) -> np.ndarray:
        """The state delivered as odometry for this sample."""
        noisy, odom_drop, _ = self.draws
        z = self._rng_noise.standard_normal(12) if noisy else self._no_draws
        drop = self._rng_odom_drop.random() if odom_drop else 1.0
        out = np.empty(12)
        measure_into(np.asarray(x, dtype=float), self.params, self._model, z, drop,
                     self._odom_line, self._state, self._last_delivered, out)
        self.counters.odometry_dropped = int(self._state[S_ODOM_DROPPED])
        return out

    def actuate(self, t: float, u: np.ndarray) -> np.ndarray:
        """The command the rotor actually gets over the next period."""
        drop = self._rng_cmd_drop.random() if self.draws[2] else 1.0
        if self.params[P_ACTUATED] == 0.0:     # applied as it is (the last one applied)
            self._last_applied = np.array(u, dtype=float)
            return np.array(u, dtype=float)
        out = np.empty(4)
        actuate_into(t, np.asarray(u, dtype=float), self.params, drop, self._cmd_line,
                     self._state, self._last_applied, out)
        self.counters.commands_dropped = int(self._state[S_CMD_DROPPED])
        return out
