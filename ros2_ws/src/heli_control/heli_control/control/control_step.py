"""One step of the controller around its law: rejoining the reference when it starts mid-run,
and a gain change taking effect at the next sample.

The controller node calls it on every sample it answers; the offline studies of a restart call
the same object, so what a restarted controller does is tested where it is written.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from heli_control.control.trajectories import ReferenceSample, Rejoin, rejoin_width_s

#: A first sample later than this (s) means the controller (re)started mid-run: it rejoins the
#: reference smoothly instead of meeting the whole tracking error at once.
REJOIN_AFTER_S = 0.5


@dataclass
class Started:
    """How the first sample was met: ``rejoin`` when the controller started mid-run."""

    t_s: float
    rejoin: Rejoin | None
    offset_m: float


class ControlStep:
    """The law of ``cfg`` (its ``build_controller()``) with the rules of a step around it.

    ``may_rejoin``: a first sample after :data:`REJOIN_AFTER_S` blends the reference from the
    vehicle's own motion (:class:`Rejoin`, width from :func:`rejoin_width_s`); lockstep runs
    start at t = 0 and never need it.
    """

    def __init__(self, cfg, may_rejoin: bool = True) -> None:
        self.cfg = cfg
        self.law = cfg.build_controller()
        self.may_rejoin = may_rejoin
        self.started: Started | None = None
        self._pending = None

    def rebuild(self, cfg) -> None:
        """New parameters: a fresh law (integrators and differentiators reset) at the next
        sample."""
        self._pending = cfg

    def compute(self, t_s: float, x: np.ndarray, ref_row: np.ndarray,
                d_hat: np.ndarray) -> np.ndarray:
        """The command for the sample at ``t_s``: state ``x``, reference row ``ref_row``
        (:meth:`ReferenceSample.as_array`), disturbance estimate ``d_hat``; a non-finite input
        holds the last command (the law's :mod:`heli_control.control.step_guard`)."""
        if self._pending is not None:
            self.cfg, self._pending = self._pending, None
            self.law = self.cfg.build_controller()
        sample = ReferenceSample.from_array(t_s, ref_row)
        if self.started is None:
            rejoin = None
            if self.may_rejoin and t_s > REJOIN_AFTER_S:
                rejoin = Rejoin(t_s, x, rejoin_width_s(x, sample,
                                                       self.cfg.reference_start_blend_s))
            self.started = Started(t_s, rejoin, float(np.linalg.norm(x[0:3] - sample.pos)))
        if self.started.rejoin is not None:
            sample = self.started.rejoin(sample)
        return self.law.compute(x, sample, d_hat)
