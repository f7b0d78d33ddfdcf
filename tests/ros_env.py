"""The environment for ROS processes a test starts: loopback only, a domain of its own."""

from __future__ import annotations

import os
import socket

from heli_control.graph.processes import keep_dds_local


def domain(offset: int) -> int:
    """A ROS_DOMAIN_ID derived from the session's (tests/conftest.py) and an offset per test."""
    return 1 + (int(os.environ.get("ROS_DOMAIN_ID", "1")) + offset) % 100


def isolated_env(offset: int) -> dict:
    """os.environ with the loopback-only Fast DDS profile (as scripts/_env.sh) and
    domain(offset)."""
    env = dict(os.environ)
    keep_dds_local(env)
    env["ROS_DOMAIN_ID"] = str(domain(offset))
    return env


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now (for a server the test starts)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
