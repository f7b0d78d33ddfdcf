"""Generates the packages' parameter files (config/*.yaml) from their schemas.

Run ``python -m heli_control.tools.parameter_files`` after editing a schema. Each YAML file
under a package's ``config`` folder that the stack declares (heli_msgs_py.params.stack_files),
and the sensor models' sensors.yaml, is generated from one schema; ``--check`` compares
instead (exit 1 if a committed file differs), and :func:`parameter_table` gives the docs'
table of a file's parameters.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from heli_control.control.parameters import CONTROLLER
from heli_msgs_py.params.schema import Schema
from heli_msgs_py.params.stack_files import REALTIME_FILE, STACK_FILES
from heli_msgs_py.params.timing import REALTIME, REALTIME_TITLE, TIMING
from heli_sim.physics.parameters import FAULTS, HELICOPTER, SENSORS

SRC = Path(__file__).resolve().parents[3]

#: ``(package, file)`` of STACK_FILES -> (its schema, the module declaring it).
SCHEMAS: dict[tuple[str, str], tuple[Schema, str]] = dict(zip(STACK_FILES, (
    (TIMING, "heli_msgs_py/params/timing.py"),
    (HELICOPTER, "heli_sim/physics/parameters.py"),
    (FAULTS, "heli_sim/physics/parameters.py"),
    (SENSORS, "heli_sim/physics/parameters.py"),
    (CONTROLLER, "heli_control/control/parameters.py"),
), strict=True))


def source_path(package: str, name: str) -> Path:
    """The file in the source tree (the one committed)."""
    return SRC / package / "config" / name


def generated() -> dict[tuple[str, str], str]:
    """``(package, file)`` -> the text the schemas give, the realtime overrides included."""
    files = {key: schema.yaml(source) for key, (schema, source) in SCHEMAS.items()}
    files[REALTIME_FILE] = TIMING.yaml("heli_msgs_py/params/timing.py (REALTIME)", REALTIME,
                                       REALTIME_TITLE)
    return files


def parameter_table(schema: Schema) -> str:
    """A Markdown table of ``schema``: name, default, unit, allowed values, meaning."""
    rows = ["| parameter | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for p in schema:
        default = (", ".join(f"{v:g}" for v in p.default) if isinstance(p.default, tuple)
                   else str(p.default).lower() if isinstance(p.default, bool)
                   else f'"{p.default}"' if p.default == "" else f"{p.default}")
        meaning = p.description + (f", {p.equation}" if p.equation else "")
        meaning += "" if p.read_only else " (may change while flying)"
        rows.append(f"| `{p.name}` | {default} | {p.unit} | {p.constraints()} | "
                    f"{meaning.replace('|', '&#124;')} |")
    return "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m heli_control.tools.parameter_files",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="compare only: exit 1 if a committed file differs from its schema's")
    args = ap.parse_args(argv)
    stale = []
    for (package, name), text in generated().items():
        path = source_path(package, name)
        if path.exists() and path.read_text() == text:
            continue
        stale.append(f"{package}/config/{name}")
        if not args.check:
            path.write_text(text)
    verb = "out of date" if args.check else "written"
    print("\n".join(f"{verb}: {s}" for s in stale) or "every parameter file is up to date")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
