"""Declaring ROS parameters from the packages' YAML defaults: descriptions, ranges, validation.

Each node declares every parameter of its YAML files (so ``ros2 param list``
shows them with descriptions), reads them back as the flat dictionary the core
builders take, and refuses a ``set_parameters`` call whose result would not
pass the same validation, with the validator's reason.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)

from heli_msgs_py.params.param_file import ParameterError

#: (description, (low, high) or None). Lookup by full name, then by last component.
Docs = Mapping[str, tuple[str, tuple[float, float] | None]]


def declare_from_defaults(node, defaults: Mapping[str, Any], docs: Docs,
                          read_only: Callable[[str], bool] = lambda name: False) -> None:
    for name, value in defaults.items():
        desc, rng = (docs.get(name) or docs.get(name.rsplit(".", 1)[-1])
                     or ("see the package's config YAML", None))
        d = ParameterDescriptor(name=name, description=desc, read_only=read_only(name))
        if rng is not None and isinstance(value, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(rng[0]),
                                                         to_value=float(rng[1]), step=0.0)]
        elif rng is not None and isinstance(value, int) and not isinstance(value, bool):
            d.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]), step=1)]
        node.declare_parameter(name, value, d)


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
