"""Reading and checking ROS 2 parameter YAML files without rclpy.

The files use the layout ``ros2 run ... --ros-args --params-file`` expects::

    /**:
      ros__parameters:
        mass_kg: 8.2
        inertia_kg_m2: [0.18, 0.34, 0.28]

Nested dictionaries below ``ros__parameters`` become dotted names
(``dobc.k_z``), exactly as rclpy flattens them, so the offline simulator and
the nodes see the same parameter names.

Every check raises :class:`ParameterError` naming the file (when known), the
parameter and the reason, so a bad value never reaches the mathematics.
"""

from __future__ import annotations

import math
from pathlib import Path
import re
from typing import Any, Iterable, Mapping

import yaml


class ParameterError(ValueError):
    """A parameter is missing, unknown, of the wrong type or out of range."""


class _RosYamlLoader(yaml.SafeLoader):
    """YAML 1.1 reads ``1e-3`` (no dot in the mantissa) as a string; ROS's
    ``--params-file`` parser reads it as a double. Read it as ROS does."""


_RosYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+][0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def _flatten(prefix: str, tree: Mapping[str, Any], out: dict[str, Any]) -> None:
    for key, value in tree.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            _flatten(name, value, out)
        else:
            out[name] = value


def load_parameter_file(path: str | Path, node_name: str | None = None, *,
                        missing_ok: bool = False) -> dict[str, Any]:
    """Return the flattened ``ros__parameters`` of ``path``.

    The ``/**`` section applies to every node; a section named after
    ``node_name`` (with or without leading slash) overrides it, as in ROS.
    ``missing_ok``: a file with neither section gives ``{}`` (it sets nothing of that
    node's, as ROS reads a file of other nodes' sections) instead of a ParameterError.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read parameter file: {exc.strerror}") from exc
    try:
        doc = yaml.load(text, Loader=_RosYamlLoader)
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: YAML syntax error: {exc}") from exc
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{path}: expected a mapping of node names to 'ros__parameters'")
    params: dict[str, Any] = {}
    wanted = ["/**", "**"]
    if node_name:
        wanted += [node_name, "/" + node_name.lstrip("/")]
    found = False
    for section in wanted:
        if section in doc:
            body = doc[section]
            if not isinstance(body, Mapping) or "ros__parameters" not in body:
                raise ParameterError(f"{path}: section '{section}' has no 'ros__parameters' "
                                     "mapping")
            if not isinstance(body["ros__parameters"], Mapping):
                raise ParameterError(f"{path}: '{section}.ros__parameters' is not a mapping")
            _flatten("", body["ros__parameters"], params)
            found = True
    if not found and not missing_ok:
        raise ParameterError(f"{path}: no '/**' section (nor one for node '{node_name}')")
    return params


def config_dir(package: str) -> Path:
    """``share/<package>/config`` when installed with colcon (ament index), else the source
    tree's ``config``."""
    try:
        from ament_index_python.packages import get_package_share_directory
        d = Path(get_package_share_directory(package)) / "config"
        if d.is_dir():
            return d
    except Exception:  # no ament index (pip -e install): fall back to the source tree
        pass
    return Path(__file__).resolve().parents[3] / package / "config"


def merge_parameter_files(paths: Iterable[str | Path], node_name: str | None = None, *,
                          missing_ok: bool = False) -> dict[str, Any]:
    """Later files override earlier ones, as repeated ``--params-file`` do (``missing_ok``:
    as :func:`load_parameter_file`'s)."""
    merged: dict[str, Any] = {}
    for p in paths:
        merged.update(load_parameter_file(p, node_name, missing_ok=missing_ok))
    return merged


def check_unknown(params: Mapping[str, Any], known: Iterable[str], where: str = "") -> None:
    """Refuse names nobody reads: a typo must not silently fall back to a default."""
    known = set(known)
    unknown = sorted(k for k in params if k not in known)
    if unknown:
        raise ParameterError(f"{where}unknown parameter(s): {', '.join(unknown)}")


def as_float(name: str, value: Any, *, positive: bool = False, nonnegative: bool = False,
             nonzero: bool = False) -> float:
    """A finite float; optionally > 0, >= 0 or != 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter '{name}': expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"parameter '{name}': must be finite, got {v}")
    if positive and not v > 0.0:
        raise ParameterError(f"parameter '{name}': must be > 0, got {v}")
    if nonnegative and not v >= 0.0:
        raise ParameterError(f"parameter '{name}': must be >= 0, got {v}")
    if nonzero and v == 0.0:
        raise ParameterError(f"parameter '{name}': must be non-zero")
    return v


def as_vector(name: str, value: Any, length: int, *, positive: bool = False,
              nonnegative: bool = False) -> list[float]:
    """A list of ``length`` finite floats (ROS double_array)."""
    if not isinstance(value, (list, tuple)):
        raise ParameterError(f"parameter '{name}': expected a list of {length} numbers, "
                             f"got {value!r}")
    if len(value) != length:
        raise ParameterError(f"parameter '{name}': expected {length} values, got {len(value)}")
    return [as_float(f"{name}[{i}]", v, positive=positive, nonnegative=nonnegative)
            for i, v in enumerate(value)]


def as_bool(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ParameterError(f"parameter '{name}': expected true or false, got {value!r}")
    return value


def as_choice(name: str, value: Any, choices: Iterable[str]) -> str:
    choices = tuple(choices)
    if value not in choices:
        raise ParameterError(f"parameter '{name}': expected one of {', '.join(choices)}, "
                             f"got {value!r}")
    return value


def as_int(name: str, value: Any, *, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ParameterError(f"parameter '{name}': expected an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise ParameterError(f"parameter '{name}': must be >= {minimum}, got {value}")
    return value
