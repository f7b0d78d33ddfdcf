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
* model mismatch: the plant's mass and inertia are scaled by ``plant_mass_factor``
  and ``plant_inertia_factor``; the controller and observer keep the nominal
  Table 1 (helicopter.yaml).

Nothing here imports ROS.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math
from typing import Any, Callable, Mapping

import numpy as np

from heli_msgs_py.params.param_file import (
    as_choice,
    as_int,
    as_vector,
    check_unknown,
)
from heli_msgs_py.params.ranges import Range
from heli_msgs_py.wire.frames import INPUT_NAMES

CHANNELS = ("none", *INPUT_NAMES)
GUST_TYPES = ("none", "step", "one_minus_cos", "dryden")
NOISE_GROUPS = ("position_m", "velocity_m_s", "attitude_rad", "rate_rad_s")

# One random stream per fault (SeedSequence entropy [seed, stream]): switching
# one fault on does not change the draws of another.
_STREAM_NOISE, _STREAM_ODOM_DROP, _STREAM_CMD_DROP, _STREAM_GUST = 1, 2, 3, 4

PARAMETER_NAMES = (
    "seed", "odometry_noise_std", "odometry_bias", "odometry_drop_rate", "odometry_delay_s",
    "command_drop_rate", "command_delay_s", "actuator_stuck_channel", "actuator_stuck_at_s",
    "actuator_saturated_channel", "actuator_saturation_rad", "gust_type", "gust_start_s",
    "gust_duration_s", "gust_amplitude_m_s2", "gust_length_scale_m", "gust_airspeed_m_s",
    "plant_mass_factor", "plant_inertia_factor")


#: Allowed range of every numeric ``faults.*`` parameter (each entry of a vector alike): the one
#: definition the offline configuration checks and the plant node declares. Wider than any
#: sensible fault, narrow enough that every accepted value keeps the plant's arithmetic finite
#: and a delay's buffer small (10 s at 1 kHz: 10 000 samples).
RANGES: dict[str, Range] = {
    "odometry_noise_std": Range(0.0, 100.0),
    "odometry_bias": Range(-1e3, 1e3),
    "odometry_drop_rate": Range(0.0, 0.999),
    "odometry_delay_s": Range(0.0, 10.0),
    "command_drop_rate": Range(0.0, 0.999),
    "command_delay_s": Range(0.0, 10.0),
    "actuator_stuck_at_s": Range(0.0, 1e6),
    "actuator_saturation_rad": Range(0.0, 10.0),
    "gust_start_s": Range(0.0, 1e6),
    "gust_duration_s": Range(1e-3, 1e6),
    "gust_amplitude_m_s2": Range(-1e3, 1e3),
    "gust_length_scale_m": Range(1e-3, 1e6),
    "gust_airspeed_m_s": Range(1e-3, 1e4),
    "plant_mass_factor": Range(0.01, 100.0),
    "plant_inertia_factor": Range(0.01, 100.0),
}
VECTOR_LENGTHS = {"odometry_noise_std": 4, "odometry_bias": 12, "gust_amplitude_m_s2": 3}
SCALAR_NAMES = tuple(k for k in RANGES if k not in VECTOR_LENGTHS)


@dataclass(frozen=True)
class FaultConfig:
    """The ``faults.*`` parameters (heli_sim/config/faults.yaml). All off by default."""

    seed: int = 0
    #: One standard deviation per NOISE_GROUPS entry.
    odometry_noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    odometry_bias: tuple[float, ...] = (0.0,) * 12        # state order, NED/FRD
    odometry_drop_rate: float = 0.0
    odometry_delay_s: float = 0.0
    command_drop_rate: float = 0.0
    command_delay_s: float = 0.0
    actuator_stuck_channel: str = "none"
    actuator_stuck_at_s: float = 0.0
    actuator_saturated_channel: str = "none"
    actuator_saturation_rad: float = 0.0
    gust_type: str = "none"
    gust_start_s: float = 0.0
    gust_duration_s: float = 1.0
    gust_amplitude_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)   # NED
    gust_length_scale_m: float = 50.0
    gust_airspeed_m_s: float = 5.0
    plant_mass_factor: float = 1.0
    plant_inertia_factor: float = 1.0

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any], prefix: str = "faults.") -> "FaultConfig":
        mine = {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix)}
        check_unknown(mine, PARAMETER_NAMES, where=f"'{prefix}*': ")
        kw: dict[str, Any] = {}
        name = lambda k: prefix + k  # noqa: E731

        if "seed" in mine:
            kw["seed"] = as_int(name("seed"), mine["seed"], minimum=0)
        for k in VECTOR_LENGTHS:
            if k in mine:
                values = as_vector(name(k), mine[k], VECTOR_LENGTHS[k])
                kw[k] = tuple(RANGES[k].check(f"{name(k)}[{i}]", v)
                              for i, v in enumerate(values))
        for k in SCALAR_NAMES:
            if k in mine:
                kw[k] = RANGES[k].check(name(k), mine[k])
        for k in ("actuator_stuck_channel", "actuator_saturated_channel"):
            if k in mine:
                kw[k] = as_choice(name(k), mine[k], CHANNELS)
        if "gust_type" in mine:
            kw["gust_type"] = as_choice(name("gust_type"), mine["gust_type"], GUST_TYPES)
        return cls(**kw)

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
        if self.gust_type != "none":
            on["gust"] = (f"{self.gust_type}, "
                          f"amplitude NED {list(self.gust_amplitude_m_s2)} m/s^2, "
                          f"start {self.gust_start_s:g} s, duration {self.gust_duration_s:g} s")
        if self.plant_mass_factor != 1.0 or self.plant_inertia_factor != 1.0:
            on["model_mismatch"] = (f"plant mass x{self.plant_mass_factor:g}, "
                                    f"inertia x{self.plant_inertia_factor:g}")
        return on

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

    #: The gust kinds by number, as the compiled loop takes them (:meth:`as_arrays`).
    KINDS = ("none", "step", "one_minus_cos", "dryden")

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(the gust as numbers: [kind (index in KINDS), start, duration, amplitude (3), grid
        step], the Dryden samples (m, 3), or one row of zeros) for the compiled loop, which
        computes :meth:`__call__`'s values from them with the same operations."""
        dryden = self.kind == "dryden"
        head = np.array([float(self.KINDS.index(self.kind)), self.start, self.duration,
                         *self.amp.tolist(), self.grid_dt if dryden else 0.0])
        return head, (np.ascontiguousarray(self.samples) if dryden else np.zeros((2, 3)))

    def __call__(self, t: float) -> np.ndarray:
        s = t - self.start
        if self.kind == "none" or s < 0.0 or s >= self.duration:
            return np.zeros(3)
        if self.kind == "step":
            return self.amp.copy()
        if self.kind == "one_minus_cos":
            return self.amp * (0.5 * (1.0 - math.cos(2.0 * math.pi * s / self.duration)))
        i = t / self.grid_dt
        i0 = min(int(i), len(self.samples) - 2)
        f = i - i0
        return (1.0 - f) * self.samples[i0] + f * self.samples[i0 + 1]


@dataclass
class DisturbanceWithGust:
    """d(t, x) of Section 5 plus the gust on d_V: what the plant integrates and reports as true."""

    base: Callable[[float, np.ndarray], np.ndarray]
    gust: Gust

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        d = self.base(t, x)
        if self.gust.kind != "none":
            d = d.copy()
            d[:3] += self.gust(t)
        return d


# ---------------------------------------------------------------------------
@dataclass
class FaultCounters:
    """What the faults did so far: samples dropped, commands clamped per channel."""

    odometry_dropped: int = 0
    commands_dropped: int = 0
    commands_clamped: dict[str, int] = field(default_factory=dict)


@dataclass
class FaultArrays:
    """A FaultInjector's parameters and state as arrays (:meth:`FaultInjector.as_arrays`).

    ``params``: [measurement faulted, noisy, odometry drop rate, command drop rate, stuck
    channel index (-1 none), stuck from (s), saturated channel index (-1 none), its limit
    (rad), actuation faulted]; ``noise_model``: (2, 12) bias and noise std per state entry;
    ``noise``, ``odometry_drops``, ``command_drops``: the next samples' draws, row or entry i
    for the i-th sample from here; the delay lines' contents (oldest first) and how many they
    hold; the last odometry delivered (and whether there is one) and the last command applied.
    """

    params: np.ndarray
    noise_model: np.ndarray
    noise: np.ndarray
    odometry_drops: np.ndarray
    command_drops: np.ndarray
    odometry_line: np.ndarray
    odometry_count: int
    command_line: np.ndarray
    command_count: int
    last_delivered: np.ndarray
    delivered_once: bool
    last_applied: np.ndarray


class FaultInjector:
    """The sensor, link and actuator faults of one run, applied once per control sample k.

    Call :meth:`measure` with the true state at sample k (what the plant
    publishes), and :meth:`actuate` with the command answering sample k
    (what the plant integrates over [t_k, t_k+1]).
    """

    def __init__(self, cfg: FaultConfig, period_s: float):
        self.cfg = cfg
        self.period_s = period_s
        self.counters = FaultCounters()
        self._noise_std = np.repeat(np.asarray(cfg.odometry_noise_std, dtype=float), 3)
        self._bias = np.asarray(cfg.odometry_bias, dtype=float)
        self._noisy = bool(np.any(self._noise_std)) or bool(np.any(self._bias))
        self._rng_noise = np.random.default_rng([cfg.seed, _STREAM_NOISE])
        self._rng_odom_drop = np.random.default_rng([cfg.seed, _STREAM_ODOM_DROP])
        self._rng_cmd_drop = np.random.default_rng([cfg.seed, _STREAM_CMD_DROP])
        n_od = cfg.delay_steps(cfg.odometry_delay_s, period_s)
        n_cd = cfg.delay_steps(cfg.command_delay_s, period_s)
        self._odom_hist: deque[np.ndarray] = deque(maxlen=n_od + 1)
        self._cmd_hist: deque[np.ndarray] = deque([np.zeros(4)] * n_cd, maxlen=n_cd + 1)
        self._last_delivered: np.ndarray | None = None
        self._last_applied = np.zeros(4)
        self._stuck_idx = CHANNELS.index(cfg.actuator_stuck_channel) - 1
        self._stuck_value: float | None = None
        self._sat_idx = CHANNELS.index(cfg.actuator_saturated_channel) - 1

    def as_arrays(self, samples: int) -> "FaultArrays":
        """Everything the compiled loop needs to go on from here as :meth:`measure` and
        :meth:`actuate` would, for the next ``samples`` samples: the parameters as numbers,
        the delay lines' contents, and each random stream's next draws (taken from the same
        generators in the same order: a block of draws equals the draws one at a time)."""
        c = self.cfg
        params = np.array([
            1.0 if c.affects_measurement else 0.0, 1.0 if self._noisy else 0.0,
            c.odometry_drop_rate, c.command_drop_rate, float(self._stuck_idx),
            c.actuator_stuck_at_s, float(self._sat_idx), c.actuator_saturation_rad,
            1.0 if (c.command_drop_rate > 0 or self._cmd_hist.maxlen > 1 or self._stuck_idx >= 0
                    or self._sat_idx >= 0) else 0.0])
        odom = np.zeros((self._odom_hist.maxlen, 12))
        for i, m in enumerate(self._odom_hist):
            odom[i] = m
        cmd = np.zeros((self._cmd_hist.maxlen, 4))
        for i, u in enumerate(self._cmd_hist):
            cmd[i] = u
        noise = (self._rng_noise.standard_normal((samples, 12)) if self._noisy
                 else np.zeros((1, 12)))
        odom_drops = (self._rng_odom_drop.random(samples) if c.odometry_drop_rate > 0
                      else np.zeros(1))
        cmd_drops = self._rng_cmd_drop.random(samples) if c.command_drop_rate > 0 else np.zeros(1)
        last = self._last_delivered
        return FaultArrays(params, np.stack([self._bias, self._noise_std]), noise, odom_drops,
                           cmd_drops, odom, len(self._odom_hist), cmd, len(self._cmd_hist),
                           np.zeros(12) if last is None else last.copy(), last is not None,
                           np.array(self._last_applied, dtype=float))

    def measure(self, x: np.ndarray) -> np.ndarray:
        """The state delivered as odometry for this sample."""
        if not self.cfg.affects_measurement:
            return x
        m = x.copy()
        if self._noisy:
            m = m + self._bias + self._noise_std * self._rng_noise.standard_normal(12)
        self._odom_hist.append(m)
        m = self._odom_hist[0]   # delayed by len-1 samples (until full: the first)
        if self.cfg.odometry_drop_rate > 0:
            dropped = self._rng_odom_drop.random() < self.cfg.odometry_drop_rate
            if dropped and self._last_delivered is not None:
                self.counters.odometry_dropped += 1
                return self._last_delivered
        self._last_delivered = m
        return m

    def actuate(self, t: float, u: np.ndarray) -> np.ndarray:
        """The command the rotor actually gets over the next period."""
        c = self.cfg
        if c.command_drop_rate > 0 and self._rng_cmd_drop.random() < c.command_drop_rate:
            self.counters.commands_dropped += 1
            u = self._last_applied
        self._cmd_hist.append(np.array(u, dtype=float))
        u = self._cmd_hist[0].copy()
        self._last_applied = self._cmd_hist[-1]
        if self._stuck_idx >= 0 and t >= c.actuator_stuck_at_s - 1e-12:
            if self._stuck_value is None:
                self._stuck_value = float(u[self._stuck_idx])
            u[self._stuck_idx] = self._stuck_value
        if self._sat_idx >= 0:
            lim = c.actuator_saturation_rad
            u[self._sat_idx] = min(lim, max(-lim, u[self._sat_idx]))
        return u
