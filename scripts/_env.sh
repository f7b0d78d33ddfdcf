# shellcheck shell=bash
# Common environment for the heli_sil scripts.  Source it, don't run it:
#
#     source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
#
# Safe under `set -euo pipefail`.  On first use (or whenever requirements.txt,
# one of the package setup.py files or scripts/build_tf2_msgs.sh changed) it
# creates/updates $REPO/.venv, installs requirements.txt and `pip install -e` of
# the three ros2_ws packages, and builds tf2_msgs into it (scripts/build_tf2_msgs.sh:
# not on PyPI; skipped when it already imports; without gcc, g++ or cmake the
# stack runs without /tf).  It then exports the ROS / Python environment and
# puts .venv/bin first on PATH and .venv/lib on LD_LIBRARY_PATH.
#
# DDS stays on this machine: FASTRTPS_DEFAULT_PROFILES_FILE points at the Fast DDS
# profile ros2_ws/src/heli_msgs_py/config/fastdds_localhost.xml (every transport on
# loopback or shared memory) and ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT lets
# it decide (LOCALHOST would make rmw_fastrtps add a transport on every interface).
#
# Variables honoured:
#   ROS_DOMAIN_ID        kept if already set, else derived from the PID (1..100)
#   HELI_SIL_PYTHON      interpreter used to create the venv (default: python3)
#   HELI_SIL_MULTI_HOST  1: the one switch for multi-host use: no loopback profile;
#                        discovery as ROS_AUTOMATIC_DISCOVERY_RANGE says (default
#                        LOCALHOST: other hosts via ROS_STATIC_PEERS; or SUBNET)

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
export REPO

_heli_venv="$REPO/.venv"
_heli_stamp="$_heli_venv/.requirements.sha"
_heli_pkgs=(heli_msgs_py heli_sim heli_control)   # install order matters

_heli_log() { printf '[heli_sil] %s\n' "$*" >&2; }

_heli_req_sha() {
    local files=("$REPO/requirements.txt" "$REPO/scripts/build_tf2_msgs.sh") p
    for p in "${_heli_pkgs[@]}"; do
        files+=("$REPO/ros2_ws/src/$p/setup.py")
    done
    cat "${files[@]}" | sha256sum | cut -d' ' -f1
}

_heli_ensure_venv() {
    local want have="" lock_fd="" p
    local -a editable=()
    want="$(_heli_req_sha)"
    if [[ -x "$_heli_venv/bin/python" && -f "$_heli_stamp" ]]; then
        have="$(cat "$_heli_stamp")"
    fi
    [[ "$want" == "$have" ]] && return 0

    mkdir -p "$_heli_venv"
    # Serialise concurrent first runs (e.g. two scripts started together).
    if command -v flock >/dev/null 2>&1; then
        exec {lock_fd}>"$_heli_venv/.lock"
        flock "$lock_fd"
        # Someone else may have finished the job while we waited.
        if [[ -x "$_heli_venv/bin/python" && -f "$_heli_stamp" \
              && "$(cat "$_heli_stamp")" == "$want" ]]; then
            flock -u "$lock_fd"; exec {lock_fd}>&-
            return 0
        fi
    fi

    if [[ ! -x "$_heli_venv/bin/python" ]]; then
        _heli_log "creating virtual environment (first run, ~1-2 min)..."
        "${HELI_SIL_PYTHON:-python3}" -m venv "$_heli_venv" || return 1
    else
        _heli_log "requirements changed: updating virtual environment..."
    fi
    rm -f "$_heli_stamp"

    local -a pip=("$_heli_venv/bin/python" -m pip --disable-pip-version-check -q)
    _heli_log "installing requirements.txt..."
    "${pip[@]}" install -r "$REPO/requirements.txt" || return 1
    for p in "${_heli_pkgs[@]}"; do
        editable+=(-e "$REPO/ros2_ws/src/$p")
    done
    _heli_log "installing packages (editable): ${_heli_pkgs[*]}..."
    "${pip[@]}" install "${editable[@]}" || return 1
    # Exit status 2 (a tool missing) and 1 (build failed) both leave a venv that runs
    # everything but /tf; the script said which in one line.
    bash "$REPO/scripts/build_tf2_msgs.sh" "$_heli_venv" || true

    printf '%s\n' "$want" >"$_heli_stamp"
    _heli_log "virtual environment ready."
    if [[ -n "$lock_fd" ]]; then
        flock -u "$lock_fd"; exec {lock_fd}>&-
    fi
}

if ! _heli_ensure_venv; then
    _heli_log "ERROR: setting up $REPO/.venv failed (see pip output above)"
    # shellcheck disable=SC2317  # exit only if executed rather than sourced
    return 1 2>/dev/null || exit 1
fi

export VIRTUAL_ENV="$_heli_venv"
# pip -e honours the packages' setup.cfg (ament layout): the nodes' executables
# land in .venv/lib/<pkg>/, as colcon puts them in install/<pkg>/lib/<pkg>/.
export PATH="$_heli_venv/bin:$_heli_venv/lib/heli_control:$_heli_venv/lib/heli_sim:$PATH"
unset PYTHONHOME
# The libraries of the interfaces built into the venv (tf2_msgs), as the ROS wheels'
# bootstrapper adds for Python processes; exported for every other process too.
case ":${LD_LIBRARY_PATH:-}:" in
    *":$_heli_venv/lib:"*) ;;
    *) export LD_LIBRARY_PATH="$_heli_venv/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" ;;
esac
# Let the ROS wheels' bootstrapper set LD_LIBRARY_PATH for *this* venv even if
# we were started from another ROS-wheels Python process.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE
export PYTHONUNBUFFERED=1
# Python's bytecode cache on, where the environment turned it off (container images often set
# PYTHONDONTWRITEBYTECODE=1): without it every process compiles the project's modules anew
# (measured: collecting the test suite 12.8 s -> 5.1 s, in each pytest worker).
unset PYTHONDONTWRITEBYTECODE
_heli_dds_profile="$REPO/ros2_ws/src/heli_msgs_py/config/fastdds_localhost.xml"
if [[ "${HELI_SIL_MULTI_HOST:-}" == 1 ]]; then
    if [[ "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" == "$_heli_dds_profile" ]]; then
        # inherited from an earlier `source _env.sh`: back to the range without profile
        unset FASTRTPS_DEFAULT_PROFILES_FILE
        if [[ "${ROS_AUTOMATIC_DISCOVERY_RANGE:-}" == SYSTEM_DEFAULT ]]; then
            unset ROS_AUTOMATIC_DISCOVERY_RANGE
        fi
    fi
    export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
    _heli_log "HELI_SIL_MULTI_HOST=1: DDS not restricted to loopback (no Fast DDS profile of ours; ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS=${ROS_STATIC_PEERS:-})"
elif [[ -f "$_heli_dds_profile" ]]; then
    export FASTRTPS_DEFAULT_PROFILES_FILE="$_heli_dds_profile"   # Fast DDS 2.x reads this one
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
else    # never SYSTEM_DEFAULT without the profile: that is Fast DDS' multicast on every interface
    _heli_log "WARNING: $_heli_dds_profile missing; DDS falls back to ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"
    unset FASTRTPS_DEFAULT_PROFILES_FILE
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
fi
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( $$ % 100 + 1 ))}"
# Fast DDS publishes in the caller's thread (no sender thread per sample): lower latency and CPU
# per hop (launcher.keep_dds_local says the same, with the measurement).
export RMW_FASTRTPS_PUBLICATION_MODE="${RMW_FASTRTPS_PUBLICATION_MODE:-SYNCHRONOUS}"

unset _heli_venv _heli_stamp _heli_pkgs _heli_dds_profile
unset -f _heli_log _heli_req_sha _heli_ensure_venv
