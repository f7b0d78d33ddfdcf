"""Parameter schemas: each parameter declared once, with its type, default, unit, range, meaning.

A :class:`Parameter` is what generate_parameter_library's YAML entries hold (``type``,
``default_value``, ``description``, ``validation``, ``read_only``) plus the unit and the
paper's equation. A :class:`Schema` is the ordered parameters of one YAML file of a package.
Everything else is derived from it: the dataclasses' defaults, the checks of a parameter set
(:meth:`Schema.checked`), the ROS declarations (``heli_msgs_py.runtime.node_params``), the
command line's ranges, the committed YAML files (:meth:`Schema.yaml`, compared by a test) and
the docs' parameter tables. Nothing here reads a file.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
from typing import Any, Iterable, Iterator, Mapping

import yaml

from heli_msgs_py.params.param_file import (
    ParameterError,
    as_bool,
    as_choice,
    check_unknown,
)
from heli_msgs_py.params.ranges import Range


@dataclass(frozen=True)
class Parameter:
    """One ROS parameter: ``name`` (dotted, as ``ros2 param list`` shows it) and its ``default``
    (bool, int, float, str, or a tuple of floats: a double_array of that length), which gives
    its ROS type.

    ``allowed`` bounds a number (each entry of an array alike); ``choices`` lists a string's
    values; ``read_only`` parameters are fixed for a run (structure), the others may change while
    the node runs. ``equation`` cites the paper ("(44)", "Table 1").
    """

    name: str
    default: Any
    description: str
    unit: str = ""
    allowed: Range | None = None
    equation: str = ""
    choices: tuple[str, ...] | None = None
    read_only: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.default, list):
            object.__setattr__(self, "default", tuple(self.default))
        if self.choices and not isinstance(self.default, str):
            raise ValueError(f"parameter {self.name}: only a string has choices")
        self.check(self.default)   # a schema whose default it would refuse is a bug

    def constraints(self) -> str:
        """The allowed values in words: ``> 0``, ``0 to 10``, ``one of: none, step``,
        ``3 values, each > 0``."""
        words = []
        if self.choices:
            words.append("one of: " + ", ".join(self.choices))
        if self.allowed is not None:
            words.append(self.allowed.describe())
        text = "; ".join(words)
        if isinstance(self.default, tuple):
            return f"{len(self.default)} values" + (f", each {text}" if text else "")
        return text

    def summary(self) -> str:
        """The description with unit and equation, as ROS shows it and the YAML comments it:
        ``k_z (1/s); eq. (44)``."""
        text = f"{self.description} ({self.unit})" if self.unit else self.description
        if self.equation:
            text += f"; {'eq. ' if self.equation.startswith('(') else ''}{self.equation}"
        return text

    def check(self, value: Any) -> Any:
        """``value`` as this parameter's type (a tuple for an array), or ParameterError."""
        if isinstance(self.default, bool):
            return as_bool(self.name, value)
        if isinstance(self.default, str):
            if self.choices:
                return as_choice(self.name, value, self.choices)
            if not isinstance(value, str):
                raise ParameterError(f"parameter '{self.name}': expected a string, got {value!r}")
            return value
        allowed = self.allowed or Range(integer=isinstance(self.default, int))
        if not isinstance(self.default, tuple):
            return allowed.check(self.name, value)
        n = len(self.default)
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"parameter '{self.name}': expected a list of {n} numbers, "
                                 f"got {value!r}")
        if len(value) != n:
            raise ParameterError(f"parameter '{self.name}': expected {n} values, got {len(value)}")
        return tuple(allowed.check(f"{self.name}[{i}]", v) for i, v in enumerate(value))


class Schema:
    """The parameters of one parameter file, in the file's order.

    ``title`` heads the file; ``notes`` comment a section's line (``{"dobc": "Table 2"}``).
    """

    def __init__(self, title: str, parameters: Iterable[Parameter],
                 notes: Mapping[str, str] | None = None) -> None:
        self.title = title
        self.notes = dict(notes or {})
        self.parameters: dict[str, Parameter] = {}
        for p in parameters:
            if p.name in self.parameters:
                raise ValueError(f"parameter {p.name} declared twice")
            self.parameters[p.name] = p

    def __getitem__(self, name: str) -> Parameter:
        return self.parameters[name]

    def __iter__(self) -> Iterator[Parameter]:
        return iter(self.parameters.values())

    def __contains__(self, name: str) -> bool:
        return name in self.parameters

    def defaults(self, prefix: str = "") -> dict[str, Any]:
        """``{name without prefix: default}`` of the parameters whose name starts with
        ``prefix``."""
        return {p.name[len(prefix):]: p.default for p in self if p.name.startswith(prefix)}

    def checked(self, params: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
        """The ``prefix*`` entries of ``params`` present, each checked, without the prefix.

        An unknown name under the prefix is refused (a typo must not fall back to a default).
        """
        mine = {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix)}
        known = self.defaults(prefix)
        check_unknown(mine, known, where=f"'{prefix}*': " if prefix else "")
        return {k: self[prefix + k].check(v) for k, v in mine.items()}

    def yaml(self, source: str, values: Mapping[str, Any] | None = None,
             title: str | None = None) -> str:
        """The ROS parameter file of this schema (``/**: ros__parameters:``), each parameter's
        summary as its comment; ``source`` names the schema's module in the header.

        ``values``: a file of overrides instead, only these parameters with these values.
        """
        title = self.title if title is None else title
        lines = [f"# {line}" if line else "#" for line in title.splitlines()]
        lines += [f"# Generated from {source}: edit the schema there, then run",
                  "#   python -m heli_control.tools.parameter_files",
                  "/**:", "  ros__parameters:"]
        opened: list[str] = []
        for p in self:
            if values is not None and p.name not in values:
                continue
            value = p.default if values is None else p.check(values[p.name])
            *sections, leaf = p.name.split(".")
            common = 0
            while common < min(len(opened), len(sections)) and opened[common] == sections[common]:
                common += 1
            for depth in range(common, len(sections)):
                line = "    " + "  " * depth + sections[depth] + ":"
                note = self.notes.get(".".join(sections[:depth + 1]))
                lines.append(f"{line:<44} # {note}" if note else line)
            opened = sections
            entry = "    " + "  " * len(sections) + f"{leaf}: {yaml_value(value)}"
            lines.append(f"{entry:<44} # {p.summary()}")
        return "\n".join(lines) + "\n"


def yaml_value(value: Any) -> str:
    """A default as ROS's parameter-file parser reads it back with the same type (a float keeps
    its point: ``1.0e-06``, not ``1e-06``, which YAML 1.1 reads as a string)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = repr(value)
        mantissa, _, exponent = text.partition("e")
        if "." not in mantissa and mantissa not in ("inf", "-inf", "nan"):
            mantissa += ".0"
        return mantissa + ("e" + exponent if exponent else "")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, tuple):
        return "[" + ", ".join(yaml_value(float(v)) for v in value) + "]"
    if value == "" or yaml.safe_load(value) != value:   # "", "on", "1.0", "a: b"
        return json.dumps(value)
    return value
