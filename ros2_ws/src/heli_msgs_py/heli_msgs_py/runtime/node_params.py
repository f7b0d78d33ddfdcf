"""Declaring ROS parameters from the packages' schemas: descriptions, ranges, validation.

Each node declares every parameter of the schemas it reads (so ``ros2 param list`` and
``ros2 param describe`` show them with their meaning, unit, allowed values and whether they
may change), reads them back as the flat dictionary the core builders take, and refuses a
``set_parameters`` call whose result would not pass the same validation, with the
validator's reason.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Iterable

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)

from heli_msgs_py.params.param_file import ParameterError
from heli_msgs_py.params.schema import Parameter


def descriptor(p: Parameter, read_only: bool) -> ParameterDescriptor:
    """The ROS descriptor of ``p``: its summary, its allowed values in words and, for a scalar
    number with closed bounds, the range ROS itself enforces."""
    d = ParameterDescriptor(name=p.name, description=p.summary(),
                            additional_constraints=p.constraints(), read_only=read_only)
    r = p.allowed
    closed = (r is not None and r.minimum is not None and r.maximum is not None
              and not r.exclusive_minimum)
    if closed and isinstance(p.default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(r.minimum),
                                                     to_value=float(r.maximum), step=0.0)]
    elif closed and isinstance(p.default, int) and not isinstance(p.default, bool):
        d.integer_range = [IntegerRange(from_value=int(r.minimum), to_value=int(r.maximum),
                                        step=1)]
    return d


def declare_parameters(node, parameters: Iterable[Parameter],
                       own: Iterable[Parameter] | None = None) -> list[str]:
    """Declare ``parameters`` in order; returns their names.

    ``own``: the parameters this node owns (default: all), read-only as their schema says; the
    others are parameters of other nodes this one reads to know the run, always read-only.
    """
    parameters = list(parameters)
    owned = {p.name for p in (parameters if own is None else own)}
    for p in parameters:
        value = list(p.default) if isinstance(p.default, tuple) else p.default
        node.declare_parameter(p.name, value, descriptor(p, p.read_only or p.name not in owned))
    return [p.name for p in parameters]


def current_values(node, names) -> dict[str, Any]:
    out = {}
    for name in names:
        v = node.get_parameter(name).value
        out[name] = list(v) if isinstance(v, (list, tuple)) or hasattr(v, "tolist") else v
    return out


def install_validator(node, names, validate: Callable[[dict[str, Any]], Any],
                      on_accept: Callable[[dict[str, Any]], None] | None = None) -> None:
    """Refuse parameter changes that ``validate`` (raising ParameterError) does not accept."""
    known = set(names)

    def callback(params) -> SetParametersResult:
        mine = [p for p in params if p.name in known]
        if not mine:
            return SetParametersResult(successful=True)  # not ours (e.g. use_sim_time)
        merged = current_values(node, names)
        for p in mine:
            v = p.value
            if isinstance(v, float) and not math.isfinite(v):
                return SetParametersResult(successful=False,
                                           reason=f"parameter '{p.name}': must be finite")
            merged[p.name] = list(v) if hasattr(v, "tolist") or isinstance(v, tuple) else v
        try:
            validate(merged)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if on_accept is not None:
            on_accept(merged)
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(callback)
