#!/usr/bin/env bash
# Run the test suite in the project venv (created on first use).
# Extra arguments go to pytest, e.g.:  scripts/test.sh -k dobc -x
set -euo pipefail
# shellcheck source=scripts/_env.sh
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
cd "$REPO"
exec python -m pytest tests "$@"
