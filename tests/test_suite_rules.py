"""Rules the test suite keeps: no sleep stands for an event another process must have reached."""

from __future__ import annotations

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent
#: Calls that act on another process: a sleep just before one guesses that process's state.
ACTIONS = {"kill", "killpg", "send_signal", "terminate"}


def sleeps_before_actions(source: str) -> list[int]:
    """Lines of ``time.sleep(...)`` statements followed, within the next two statements of the
    same block, by a signal sent to another process."""
    hits = []
    for node in ast.walk(ast.parse(source)):
        for field in ("body", "orelse", "finalbody"):
            body = getattr(node, field, None)
            if not isinstance(body, list):
                continue
            for i, stmt in enumerate(body):
                if not (isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Call)
                        and getattr(stmt.value.func, "attr", "") == "sleep"):
                    continue
                later = {getattr(n, "attr", getattr(n, "id", ""))
                         for b in body[i + 1:i + 3] for n in ast.walk(b)}
                if later & ACTIONS:
                    hits.append(stmt.lineno)
    return hits


def test_the_check_finds_a_sleep_before_a_signal():
    assert sleeps_before_actions(
        "import os, time\ntime.sleep(1.0)\nx = 1\nos.killpg(5, 2)\n") == [2]
    assert sleeps_before_actions(
        "def f(p):\n    while p.poll() is None:\n        time.sleep(0.1)\n    p.terminate()\n"
    ) == []


def test_no_test_sleeps_before_signalling_another_process():
    found = {str(p.relative_to(TESTS)): lines for p in sorted(TESTS.rglob("*.py"))
             if (lines := sleeps_before_actions(p.read_text()))}
    assert not found, f"wait for the state instead (a log line, matched endpoints): {found}"
