#!/usr/bin/env bash
# Analyse recorded runs: scripts/analyze.sh BAG [BAG2 ...] --out DIR [--labels A B ...]
# Decodes each bag (rosbag2 MCAP, e.g. runs/<run>/bag), recomputes the
# metrics.json keys from the recorded messages, draws the paper's Figures 3-6
# (one curve per bag), Figure 7 (a run's sensors) and Figure 8 (the state estimate's error,
# for runs flown on it), and writes DIR/report.md with metrics and timing.
set -euo pipefail
# shellcheck source=scripts/_env.sh
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
exec python -m heli_control.tools.heli_analyze "$@"
