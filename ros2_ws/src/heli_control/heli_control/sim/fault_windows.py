"""Per-window fault metrics: the position error while each fault was on, and how long the run
took to recover after it.

A run's fault events (RunResult.fault_events, metrics.json's ``fault_events``: dicts of
heli_sim.physics.fault_schedule.FaultEvent) pair into windows:

* a scheduled fault (cause ``schedule``) runs from its onset to the next clearance of the same
  catalogue name (two windows of one name pair first in, first out);
* a commanded fault (cause ``command``) runs from an onset to the next clearance of any
  commanded fault; ``change`` events in between stay within the window (a change while no
  commanded window is open opens one: the faults changed then);
* a window without a clearance lasts to the end of the run (``end_s`` None).

Each window is measured on the metrics' own position error |P - P_ref| (P_ref the reference
the controller was given, as heli_control.sim.metrics.compute_metrics), see
:func:`fault_windows`. Nothing here imports ROS.
"""

from __future__ import annotations

import numpy as np

from heli_control.sim.metrics import finite_or_none

#: The error counts as recovered within this many times the pre-fault RMS ...
RECOVERY_FACTOR = 2.0
#: ... held for this long (s), or to the end of the run if that comes first.
RECOVERY_HOLD_S = 1.0
#: Round-off allowed between an event's stamp and a sample's time (s).
_STAMP_TOL_S = 1e-9


def pair_windows(events: list[dict]) -> list[dict]:
    """The windows of ``events`` (in time order): dicts with ``fault``, ``cause``, ``start_s``
    and ``end_s`` (None while open at the end), ordered by onset."""
    windows: list[dict] = []
    open_schedule: list[dict] = []
    open_command: dict | None = None
    for e in events:
        kind, cause, t = e["kind"], e["cause"], float(e["t_s"])
        if cause == "command":
            if kind == "clear":
                if open_command is not None:
                    open_command["end_s"] = t
                open_command = None
            elif open_command is None:          # an onset, or a change with nothing open
                open_command = {"fault": e["fault"], "cause": cause, "start_s": t,
                                "end_s": None}
                windows.append(open_command)
            continue
        if kind == "onset":
            w = {"fault": e["fault"], "cause": cause, "start_s": t, "end_s": None}
            windows.append(w)
            open_schedule.append(w)
        elif kind == "clear":
            match = next((w for w in open_schedule if w["fault"] == e["fault"]), None)
            if match is not None:
                match["end_s"] = t
                open_schedule.remove(match)
    return sorted(windows, key=lambda w: w["start_s"])


def _rms(v: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(v ** 2))) if v.size else None


def recovery_time(t: np.ndarray, err: np.ndarray, end_s: float, threshold: float,
                  hold_s: float = RECOVERY_HOLD_S) -> float | None:
    """t_r - ``end_s`` for the first sample t_r >= end_s from which every sample t_i with
    t_r <= t_i < t_r + hold_s has err_i <= ``threshold`` (the hold cut short by the end of the
    run: every sample from t_r to the last one); None if there is no such sample. 0.0 when the
    error is already within at the window's end."""
    first = int(np.searchsorted(t, end_s - _STAMP_TOL_S, side="left"))
    if first >= len(t):
        return None
    bad = ~(err[first:] <= threshold)                  # NaN counts as not recovered
    n = bad.size
    # next_bad[j]: the first bad sample at or after j (n if none)
    idx = np.where(bad, np.arange(n), n)
    next_bad = np.minimum.accumulate(idx[::-1])[::-1]
    tt = t[first:]
    hold_end = np.searchsorted(tt, tt + hold_s - _STAMP_TOL_S, side="left")
    ok = np.flatnonzero(~bad & (next_bad >= hold_end))
    return float(tt[ok[0]] - end_s) if ok.size else None


def window_metrics(window: dict, t: np.ndarray, err: np.ndarray,
                   metrics_from_s: float) -> dict:
    """One window's metrics (see :func:`fault_windows`)."""
    start, end = window["start_s"], window["end_s"]
    in_window = t >= start - _STAMP_TOL_S
    if end is not None:
        in_window &= t < end - _STAMP_TOL_S
    pre_from = metrics_from_s if start > metrics_from_s else 0.0
    pre = (t >= pre_from - _STAMP_TOL_S) & (t < start - _STAMP_TOL_S)
    e = err[in_window]
    pre_rms = _rms(err[pre])
    recovery = None
    if end is not None and pre_rms is not None:
        recovery = recovery_time(t, err, end, RECOVERY_FACTOR * pre_rms)
    return finite_or_none({
        **window,
        "rms_pos_error_m": _rms(e),
        "max_pos_error_m": float(np.max(e)) if e.size else None,
        "pre_fault_rms_pos_error_m": pre_rms,
        "recovery_s": recovery,
    })


def fault_windows(events: list[dict], t: np.ndarray, pos_err: np.ndarray,
                  metrics_from_s: float = 5.0) -> list[dict]:
    """Each fault window of ``events`` (:func:`pair_windows`) measured on the run's samples
    ``t`` (s, increasing) and position error ``pos_err`` = |P - P_ref| (m, one per sample):

    * ``fault``, ``cause``, ``start_s``, ``end_s`` (None: on to the end of the run);
    * ``rms_pos_error_m``, ``max_pos_error_m``: over the samples in [start_s, end_s);
    * ``pre_fault_rms_pos_error_m``: the RMS over the samples in [metrics_from_s, start_s)
      (from t = 0 instead if the window starts at or before metrics_from_s), earlier windows
      included; None if there are no such samples;
    * ``recovery_s``: from ``end_s`` to the first sample t_r >= end_s from which the error
      stays within RECOVERY_FACTOR x the pre-fault RMS for RECOVERY_HOLD_S (every sample in
      [t_r, t_r + hold), or up to the last sample if the run ends sooner): t_r - end_s, 0.0
      if it is within at the end. None if it never recovers, the window never ends, or there
      is no pre-fault RMS.

    Values that cannot be computed (NaN after a divergence) are None.
    """
    t = np.asarray(t, dtype=float)
    err = np.asarray(pos_err, dtype=float)
    return [window_metrics(w, t, err, metrics_from_s) for w in pair_windows(events)]
