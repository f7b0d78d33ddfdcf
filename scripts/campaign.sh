#!/usr/bin/env bash
# Run the Monte Carlo campaign CLI (python -m heli_control.tools.campaign) in the project venv.
# All arguments are passed through; see `scripts/campaign.sh --help`.
set -euo pipefail
# shellcheck source=scripts/_env.sh
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
exec python -m heli_control.tools.campaign "$@"
