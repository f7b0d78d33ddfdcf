#!/usr/bin/env bash
# Run the benchmark CLI (python -m heli_control.tools.bench) in the project venv.
# All arguments are passed through; see `scripts/bench.sh --help`.
set -euo pipefail
# shellcheck source=scripts/_env.sh
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
exec python -m heli_control.tools.bench "$@"
