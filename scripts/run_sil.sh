#!/usr/bin/env bash
# Run one software-in-the-loop helicopter simulation.
#
# --mode offline runs python -m heli_control.tools.offline_sim (one process, no DDS); lockstep
# (the default) and realtime run the launcher heli_control.tools.launch_sil (the node graph). Both
# parse the same options (heli_control/sim/run_options.py), so --help, the checks of every
# value and the error messages are theirs; this script only picks the tool.
set -euo pipefail

mode=""
args=("$@")
for (( i = 0; i < ${#args[@]}; i++ )); do
    case "${args[i]}" in
        --mode=*) mode="${args[i]#--mode=}" ;;
        --mode) if (( i + 1 < ${#args[@]} )); then mode="${args[i+1]}"; fi ;;
        --) break ;;
    esac
done

# shellcheck source=scripts/_env.sh
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
if [[ "$mode" == offline ]]; then
    exec python -m heli_control.tools.offline_sim "$@"
fi
# Node graph: separate processes over DDS, kept on this machine (_env.sh sets
# the loopback-only Fast DDS profile and a ROS_DOMAIN_ID for this run).
# With --help (or a bad --mode) its parser prints the options of every mode.
exec python -m heli_control.executables launch_sil "$@"
