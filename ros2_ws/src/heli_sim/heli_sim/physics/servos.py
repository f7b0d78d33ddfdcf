"""Servo dynamics between the command and the rotor: a first-order lag, a rate and a travel limit.

The plant of the paper applies a command to the rotor the instant it is sent; a helicopter's
servos do not. With ``plant.servo_enabled`` (off by default), or a servo fault
(``faults.servo_time_constant_factor`` != 1, ``faults.servo_runaway_channel``), each channel's
blade angle s follows the command u it is sent. The servo is a zero-order-hold servo at the
control rate: over one control period h, with the command held, it moves by the exact step of
a first-order lag of time constant tau toward u, s + (u - s)(1 - exp(-h/tau)), that step held
to +-rate*h (the rate limit), and the position then held to +-travel; the rotor flies the new
position over the period. A runaway channel's target is its +travel, reached at the rate limit
whatever is commanded. ``faults.tail_rotor_effectiveness`` scales the pedal channel's effect
on the rotor (the servo's position stays what it is), with or without servo dynamics.

The stage sits after the link and actuator faults (:func:`heli_sim.physics.faults.actuate_into`)
and before the plant's actuator limits (:mod:`heli_sim.physics.command_gate`). The rule
:func:`servo_columns` is written once on columns (:mod:`heli_sim.numerics.columns`): floats
for the plant node and the Python loop (:class:`ServoModel`), (N,) arrays for the batch,
symbols for the compiled loop (traced). Nothing here imports ROS.
"""

from __future__ import annotations

import math

import numpy as np

from heli_sim.numerics.columns import SCALAR
from heli_sim.physics.fault_schedule import initial_faults
from heli_sim.physics.parameters import CHANNELS

#: Entries of the rule's parameters (:attr:`ServoModel.params`): servo dynamics on (1/0); per
#: channel, from these offsets, the lag's step fraction 1 - exp(-h/tau), the largest step
#: rate*h, the travel, the runaway flag (1/0) and the gain to the rotor (the pedal's
#: effectiveness, 1 elsewhere); last, the stage active (1/0: dynamics or a gain below 1; the
#: engines pass the command by when it is not).
SV_DYNAMIC, SV_ALPHA, SV_STEP, SV_TRAVEL, SV_RUNAWAY, SV_GAIN, SV_ACTIVE = 0, 1, 5, 9, 13, 17, 21
SV_SIZE = 22


def servo_columns(xp, p, s, u):
    """(the servos' new positions, what the rotor gets) after one control period from the
    positions s with the command u held (4 columns each; ``p``: :attr:`ServoModel.params`).
    Without servo dynamics the positions are u itself."""
    pos, rotor = [], []
    for i in range(4):
        travel, top = p[SV_TRAVEL + i], p[SV_STEP + i]
        lag = xp.where(p[SV_RUNAWAY + i] != 0.0, travel - s[i], (u[i] - s[i]) * p[SV_ALPHA + i])
        moved = xp.clip(s[i] + xp.clip(lag, -top, top), -travel, travel)
        new = xp.where(p[SV_DYNAMIC] != 0.0, moved, u[i])
        pos.append(new)
        rotor.append(new * p[SV_GAIN + i])
    return pos, rotor


def servo_dynamics_on(enabled: bool, faults) -> bool:
    """True when the servos move as servos: ``plant.servo_enabled``, or a servo fault (a time
    constant factor other than 1, a runaway channel) in ``faults`` (a FaultConfig)."""
    return (enabled or faults.servo_time_constant_factor != 1.0
            or faults.servo_runaway_channel != "none")


def servo_parameters(enabled: bool, time_constant_s, rate_limit_rad_s, travel_rad, faults,
                     period_s: float) -> np.ndarray:
    """:attr:`ServoModel.params` for the plant's servo parameters (``plant.servo_*``), the
    faults (a FaultConfig: its servo and tail-rotor fields) and the control period."""
    runaway = CHANNELS.index(faults.servo_runaway_channel) - 1
    dynamic = servo_dynamics_on(enabled, faults)
    p = np.zeros(SV_SIZE)
    p[SV_DYNAMIC] = 1.0 if dynamic else 0.0
    for i in range(4):
        tau = time_constant_s[i] * faults.servo_time_constant_factor
        p[SV_ALPHA + i] = 1.0 - math.exp(-period_s / tau)
        p[SV_STEP + i] = rate_limit_rad_s[i] * period_s
        p[SV_TRAVEL + i] = travel_rad[i]
        p[SV_RUNAWAY + i] = 1.0 if i == runaway else 0.0
        p[SV_GAIN + i] = faults.tail_rotor_effectiveness if i == 3 else 1.0
    p[SV_ACTIVE] = 1.0 if dynamic or faults.tail_rotor_effectiveness != 1.0 else 0.0
    return p


def servo_parameters_of(plant_config, period_s: float, faults=None) -> np.ndarray:
    """:func:`servo_parameters` of a PlantConfig with ``faults`` (a FaultConfig; default: the
    plant's, at sample 0 of its schedule)."""
    c = plant_config
    faults = initial_faults(c.faults) if faults is None else faults
    return servo_parameters(c.servo_enabled, c.servo_time_constant_s, c.servo_rate_limit_rad_s,
                            c.servo_travel_rad, faults, period_s)


def servos_move_in(plant_config, fault_configs) -> bool:
    """True when the servos move as servos at some time of a run whose faults are
    ``fault_configs`` (FaultTimeline.configs): their positions are then a signal."""
    return any(servo_dynamics_on(plant_config.servo_enabled, f) for f in fault_configs)


class ServoModel:
    """One vehicle's servos: the rule's parameters and the four positions (trim, 0, at the
    start), stepped once per control period on floats."""

    def __init__(self, params: np.ndarray) -> None:
        #: The rule's parameters (SV_* entries).
        self.params = np.asarray(params, dtype=float)
        #: The servos' positions (rad), [col lon lat ped].
        self.positions = np.zeros(4)
        self._p = self.params.tolist()

    @classmethod
    def of(cls, plant_config, period_s: float, faults=None) -> "ServoModel":
        """The servos of a PlantConfig (its ``servo_*`` fields) at this control period, with
        ``faults`` (a FaultConfig; default: the plant's, at sample 0 of its schedule)."""
        return cls(servo_parameters_of(plant_config, period_s, faults))

    def switch_faults(self, plant_config, period_s: float, faults) -> None:
        """The servos under ``faults`` from now on (a fault timeline's change); the positions
        go on from where they are."""
        self.params = servo_parameters_of(plant_config, period_s, faults)
        self._p = self.params.tolist()

    @property
    def dynamic(self) -> bool:
        """True when the servos move as servos (plant.servo_enabled or a servo fault): their
        positions are then a signal of their own."""
        return self.params[SV_DYNAMIC] != 0.0

    @property
    def active(self) -> bool:
        """True when the stage changes what the rotor gets (servo dynamics, or the pedal's
        effectiveness below 1); otherwise the command passes as it is."""
        return self.params[SV_ACTIVE] != 0.0

    def step(self, u: np.ndarray) -> np.ndarray:
        """What the rotor gets over the next period for the command u (4,); the positions
        move. u itself when the stage is not active."""
        if not self.active:    # the positions follow the command
            self.positions = u
            return u
        pos, rotor = servo_columns(SCALAR, self._p, self.positions.tolist(), u.tolist())
        self.positions = np.array(pos)
        return np.array(rotor)

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(the parameters, a copy of the positions) for the compiled loop; the batch takes
        the same parameters and the positions as columns per run."""
        return self.params.copy(), self.positions.copy()
