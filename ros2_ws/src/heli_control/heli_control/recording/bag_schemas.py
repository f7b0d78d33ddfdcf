"""Message definitions, type hashes and classes of the bags' channels, from the installed
interface files.

A schema of encoding ``ros2msg`` holds the full concatenated message definition: the type's .msg
text, then every dependency after a line of 80 ``=`` and ``MSG: pkg/Type``, as rosbag2's
LocalMessageDefinitionSource writes it, generated from the .msg files installed with the message
packages.
"""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path
import re
import sys

from heli_control.recording.bag_format import BagError

SEPARATOR = "=" * 80

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}


def _share_dirs() -> list[Path]:
    dirs = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    dirs.append(Path(sys.prefix) / "share")
    dirs.extend(sorted(Path("/opt/ros").glob("*/share")))
    seen, out = set(), []
    for d in dirs:
        if d not in seen and d.is_dir():
            seen.add(d)
            out.append(d)
    return out


def _split_type(msgtype: str) -> tuple[str, str]:
    """'pkg/msg/Name' or 'pkg/Name' → ('pkg', 'Name')."""
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise BagError(f"not a message type name: '{msgtype}' (expected pkg/msg/Name)")


def _interface_file(pkg: str, name: str, ext: str) -> Path | None:
    for share in _share_dirs():
        p = share / pkg / "msg" / f"{name}.{ext}"
        if p.is_file():
            return p
    return None


def _msg_dependencies(pkg: str, text: str) -> list[str]:
    """'pkg/Name' of every non-primitive field type of a .msg text, in order."""
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        token = line.split()[0]
        if "=" in line and len(line.split("=", 1)[0].split()) == 2:
            continue  # constant: TYPE NAME=VALUE
        base = re.sub(r"\[.*\]$", "", token)
        base = re.sub(r"<=\d+$", "", base)
        if base in _PRIMITIVES:
            continue
        if "/" in base:
            dep_pkg, dep_name = _split_type(base)
        elif base == "Header":
            dep_pkg, dep_name = "std_msgs", "Header"
        else:
            dep_pkg, dep_name = pkg, base
        deps.append(f"{dep_pkg}/{dep_name}")
    return deps


@functools.lru_cache(maxsize=None)
def message_definition(msgtype: str) -> str:
    """The full ``ros2msg`` definition of ``msgtype`` (e.g. 'nav_msgs/msg/Odometry')."""
    pkg, name = _split_type(msgtype)
    root = _interface_file(pkg, name, "msg")
    if root is None:
        return _definition_from_rosbags(msgtype)
    text = root.read_text()
    out = [text]
    seen: set[str] = set()
    stack = list(reversed(_msg_dependencies(pkg, text)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        dpkg, dname = dep.split("/")
        f = _interface_file(dpkg, dname, "msg")
        if f is None:
            raise BagError(f"message definition of '{dep}' (needed by {msgtype}) not found under "
                           f"{', '.join(str(d) for d in _share_dirs())}")
        dtext = f.read_text()
        out.append(f"\n{SEPARATOR}\nMSG: {dep}\n{dtext}")
        stack.extend(reversed(_msg_dependencies(dpkg, dtext)))
    return "".join(out)


def _definition_from_rosbags(msgtype: str) -> str:
    try:
        from rosbags.typesys import Stores, get_typestore
        store = get_typestore(Stores.ROS2_JAZZY)
        pkg, name = _split_type(msgtype)
        return store.generate_msgdef(f"{pkg}/msg/{name}", ros_version=2)[0]
    except Exception as exc:  # pragma: no cover - every type of this stack is installed
        raise BagError(f"no message definition for '{msgtype}': {exc}") from exc


@functools.lru_cache(maxsize=None)
def type_hash(msgtype: str) -> str:
    """RIHS01 type hash from the installed ``.json`` type description ('' if unknown)."""
    pkg, name = _split_type(msgtype)
    f = _interface_file(pkg, name, "json")
    if f is None:
        return ""
    try:
        for h in json.loads(f.read_text()).get("type_hashes", []):
            if h.get("type_name") == f"{pkg}/msg/{name}":
                return h.get("hash_string", "")
    except ValueError:
        pass
    return ""


def message_class(msgtype: str):
    """The Python class of 'pkg/msg/Name'."""
    import importlib
    pkg, name = _split_type(msgtype)
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"message type '{msgtype}' is not installed: {exc}") from exc


def type_name_of(cls) -> str:
    """'pkg/msg/Name' of a generated message class."""
    mod = cls.__module__.split(".")
    return f"{mod[0]}/msg/{cls.__name__}"
