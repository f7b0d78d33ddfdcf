"""A waypoint mission file (``reference.scenario: waypoints``): YAML in REP 103 ENU, read into the
core's NED."""

from __future__ import annotations

from pathlib import Path

from heli_control.control import trajectories
from heli_msgs_py.params.param_file import ParameterError, as_vector
from heli_msgs_py.wire.frames import enu_to_ned, yaw_enu_to_ned


def load_waypoints(path: str) -> list[tuple[float, float, float, float, float]]:
    """A waypoint mission: YAML ``waypoints: [[t, east, north, up, yaw_enu], ...]`` (REP 103
    ENU, s, m, rad), returned as (t, x, y, z, ψ) in the core's NED (heli_msgs_py.wire.frames'
    conversions); every problem a ParameterError naming the file and the entry."""
    import yaml
    if not path:
        raise ParameterError("parameter 'reference.waypoints_file': required for scenario "
                             "'waypoints'")
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ParameterError(f"parameter 'reference.waypoints_file': cannot read {path}: "
                             f"{exc}") from exc
    pts = doc.get("waypoints") if isinstance(doc, dict) else None
    if not isinstance(pts, list) or not pts:
        raise ParameterError(f"{path}: expected 'waypoints: [[t, east, north, up, yaw], ...]'")
    out = []
    for i, p in enumerate(pts):
        t, *enu, yaw = as_vector(f"{path}: waypoints[{i}]", p, 5)
        north, east, down = enu_to_ned(enu).tolist()
        out.append((t, north, east, down, yaw_enu_to_ned(yaw)))
    try:
        trajectories.waypoints(out)
    except ValueError as exc:
        raise ParameterError(f"{path}: {exc}") from exc
    return out
