#!/usr/bin/env bash
# Lint, then run the test suite, in the project venv (created on first use).
#
#   scripts/test.sh                  ruff check, then every test (CI's command)
#   scripts/test.sh --quick          ruff check, then every test without DDS (not marked ros),
#                                    on every core (pytest-xdist; an idle core takes tests
#                                    from a busy one)
#   scripts/test.sh -k dobc -x       the same, extra arguments go to pytest
#   scripts/test.sh tests/test_x.py  only the named test files or node ids, without the lint
#
# The linter is ruff with the project's ruff.toml (ament_flake8's rules: 99 columns, pyflakes,
# import order, docstrings); a finding fails the command before any test runs.
set -euo pipefail
# shellcheck source=scripts/_env.sh
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
cd "$REPO"
named=0 quick=()
if [[ "${1:-}" == "--quick" ]]; then
    shift
    quick=(-m "not ros" -n auto --dist worksteal)
fi
for arg in "$@"; do
    [[ "$arg" == tests/* || "$arg" == ./tests/* ]] && named=1
done
if (( named )); then
    exec python -m pytest "${quick[@]}" "$@"
fi
echo "[heli_sil] $(ruff --version) check" >&2
ruff check --no-cache .
exec python -m pytest tests "${quick[@]}" "$@"
