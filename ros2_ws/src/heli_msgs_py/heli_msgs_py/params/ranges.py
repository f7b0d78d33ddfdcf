"""Allowed ranges of numeric parameters, stated once for the parameter checks and the command line.

A :class:`Range` checks a value read from a parameter file (raising
:class:`~heli_msgs_py.params.param_file.ParameterError`, as the other checks do) and
a value given on the command line (the same bounds, the same words).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

from heli_msgs_py.params.param_file import ParameterError, as_float, as_int


@dataclass(frozen=True)
class Range:
    """Bounds of a finite number: ``minimum``, ``maximum`` (None: unbounded), both inclusive
    unless ``exclusive_minimum``.

    ``integer``: the value must be an integer (a ROS integer parameter).
    """

    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: bool = False
    integer: bool = False

    def describe(self) -> str:
        """The allowed values in words: ``> 0``, ``>= 0``, ``0 to 99``."""
        low, high = self.minimum, self.maximum
        word = (lambda v: str(int(v))) if self.integer else (lambda v: f"{v:g}")
        if low is not None and high is not None and not self.exclusive_minimum:
            return f"{word(low)} to {word(high)}"
        parts = []
        if low is not None:
            parts.append(f"{'>' if self.exclusive_minimum else '>='} {word(low)}")
        if high is not None:
            parts.append(f"<= {word(high)}")
        return " and ".join(parts) or "finite"

    def problem(self, value: float) -> str | None:
        """Why the number ``value`` is outside the range (``must be > 0``), or None."""
        if not math.isfinite(value):
            bounds = self.describe()
            return "must be finite" if bounds == "finite" else f"must be a finite number {bounds}"
        low, high = self.minimum, self.maximum
        if low is not None and (value <= low if self.exclusive_minimum else value < low):
            return f"must be {self.describe()}"
        if high is not None and value > high:
            return f"must be {self.describe()}"
        return None

    def check(self, name: str, value: Any) -> float | int:
        """``value`` of parameter ``name`` as a float (int if ``integer``), or ParameterError."""
        v = as_int(name, value) if self.integer else as_float(name, value)
        why = self.problem(v)
        if why:
            raise ParameterError(f"parameter '{name}': {why}, got {v}")
        return v


#: A rate, a duration, a step: > 0.
POSITIVE = Range(0.0, exclusive_minimum=True)
#: A count: an integer >= 0.
NON_NEGATIVE_INT = Range(0, integer=True)
#: A seed: what numpy's SeedSequence and a ROS integer parameter both take.
SEED = Range(0, 2 ** 31 - 1, integer=True)
