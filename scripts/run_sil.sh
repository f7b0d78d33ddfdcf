#!/usr/bin/env bash
# Run one software-in-the-loop helicopter simulation.
set -euo pipefail

usage() {
    cat <<'USAGE'
Usage: scripts/run_sil.sh [OPTIONS]

Run one software-in-the-loop simulation of the helicopter stack.

Options:
  --mode offline|lockstep|realtime
                         lockstep (default): the ROS 2 node graph, one process
                         per node, stepping in lockstep (deterministic);
                         realtime: the same nodes on wall-clock timers;
                         offline: one process, no DDS (same numbers as lockstep)
  --controller dobc|bsmc controller to fly with
  --variant paper|corrected
                         controller/model variant: as published, or corrected
  --scenario slalom|hover
                         reference trajectory
  --seed N               random seed (disturbances, noise)
  --duration S           simulated duration in seconds
  --control-rate-hz HZ   controller update rate
  --no-disturbance       disable the external disturbance
  --out DIR              directory for results (default runs/<mode>-<controller>-seed<N>)
  -h, --help             show this help and exit

  --params-file YAML     extra ROS parameter file for every node (repeatable)
  --namespace NS         (lockstep/realtime) ROS namespace of the vehicle
  --no-record            (lockstep/realtime) do not record the run to DIR/bag (MCAP)
  --no-analysis          (lockstep/realtime) do not analyse the bag into DIR/analysis
  --engine auto|compiled|python
                         (offline) compiled: the loop compiled with numba, the
                         same numbers (~40x faster; its first run on a machine
                         compiles it, ~15 s); auto (default): compiled unless
                         faults or plant actuator limits are on

offline:  python -m heli_control.tools.offline_sim   (one process, no DDS)
lockstep: python -m heli_control.tools.launch_sil      (plant, observer, trajectory,
realtime:                                       controller, monitor processes)
Both write DIR/metrics.json and DIR/timeseries.npz.
USAGE
}

mode=lockstep
args=("$@")
i=0
while (( i < ${#args[@]} )); do
    a="${args[i]}"
    case "$a" in
        -h|--help) usage; exit 0 ;;
        --mode=*) mode="${a#--mode=}" ;;
        --mode)
            if (( i + 1 >= ${#args[@]} )); then
                echo "run_sil.sh: --mode needs a value (offline|lockstep|realtime)" >&2
                exit 2
            fi
            mode="${args[i+1]}"; i=$((i + 1)) ;;
        --) break ;;
    esac
    i=$((i + 1))
done

case "$mode" in
    offline) ;;
    lockstep|realtime) ;;
    *)
        echo "run_sil.sh: unknown --mode '$mode' (expected offline|lockstep|realtime)" >&2
        usage >&2
        exit 2 ;;
esac

# shellcheck source=scripts/_env.sh
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
if [[ "$mode" == offline ]]; then
    exec python -m heli_control.tools.offline_sim "$@"
fi
# Node graph: separate processes over DDS, kept on this machine (_env.sh sets
# the loopback-only Fast DDS profile and a ROS_DOMAIN_ID for this run).
exec python -m heli_control.tools.launch_sil "$@"
