"""The paper's Figures 3-6 from analysed bags (matplotlib, Agg backend, PNG), and Figures 7
(the sensors) and 8 (the state estimate's error) of the runs that have them.

One colour per bag (e.g. DOBC and BSMC side by side); the reference the
controller was given (as recorded on the ``reference`` topic) dashed black,
the raw eq. (95) path dotted grey; the true disturbance dashed black under the
estimates, with the estimates' errors below; the inputs' amplitude spectra
beside them. Each fault window of the runs (their ``fault_windows``) is a light shaded span
on every time axis, named once in the top axis' legend. Paper frames: NED world (x north,
y east, z down), FRD body; SI units, Euler angles in degrees.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from heli_control.sim.state_estimate import estimate_error  # noqa: E402
from heli_sim.physics.model import rotation_matrix  # noqa: E402
from heli_sim.physics.sensors import isa_altitude  # noqa: E402

COLORS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown")
DPI = 120


#: The fault windows' shades, one per fault name (light: the curves stay readable over them).
WINDOW_COLORS = ("#fdb863", "#b2abd2", "#a6dba0", "#f4a6a6", "#92c5de", "#dfc27d")
#: The gid of a fault window's span (to find them among an axis' patches).
WINDOW_GID = "fault_window"


def _color(i: int) -> str:
    return COLORS[i % len(COLORS)]


def _style(i: int, n: int) -> dict:
    """Bag i of n: its colour, the first bag drawn on top (a chattering second bag does not hide
    it)."""
    return {"color": _color(i), "zorder": 2 + n - i, "alpha": 1.0 if i == 0 else 0.75}


#: What the last drawing of each file shows, per axis: title, axis labels, legend entries
#: (for tests and for anyone checking a figure without looking at it).
DRAWN: dict[str, dict] = {}


def _windows(runs) -> list[dict]:
    """The runs' fault windows, each (fault, cause, start, end) once, open ones ended at the
    last sample drawn."""
    t_end = max((float(r.result.t[-1]) for r in runs if len(r.result.t)), default=0.0)
    seen, out = set(), []
    for r in runs:
        for w in getattr(r, "fault_windows", None) or []:
            end = t_end if w.get("end_s") is None else float(w["end_s"])
            key = (w["fault"], w.get("cause"), float(w["start_s"]), end)
            if key not in seen and end > key[2]:
                seen.add(key)
                out.append({"fault": w["fault"], "start_s": key[2], "end_s": end})
    return out


def _shade_windows(runs, time_axes) -> None:
    """Each fault window of ``runs`` shaded on every axis of ``time_axes`` (a time axis each),
    behind the curves; the first axis' legend names each fault once."""
    windows = _windows(runs)
    shades = {}
    for w in windows:
        shades.setdefault(w["fault"], WINDOW_COLORS[len(shades) % len(WINDOW_COLORS)])
    for n, ax in enumerate(time_axes):
        named = set()
        for w in windows:
            label = None
            if n == 0 and w["fault"] not in named:
                named.add(w["fault"])
                label = f"fault: {w['fault']}"
            ax.axvspan(w["start_s"], w["end_s"], color=shades[w["fault"]], alpha=0.35, lw=0,
                       zorder=0, label=label, gid=WINDOW_GID)


def _finish(fig, axes, title: str, path: Path,
            bottom_labels: tuple[str, ...] = ("time t [s]", "time t [s]")) -> Path:
    flat = list(np.ravel(axes))
    bottom = flat[-2:] if np.ndim(axes) > 1 else flat[-1:]
    for ax in flat:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    for ax, label in zip(bottom, bottom_labels[-len(bottom):]):
        ax.set_xlabel(label)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    DRAWN[Path(path).name] = {"title": title, "axes": [
        {"xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel(),
         "legend": ([t.get_text() for t in ax.get_legend().get_texts()]
                    if ax.get_legend() else []),
         "lines": len(ax.get_lines()),
         "fault_spans": sum(p.get_gid() == WINDOW_GID for p in ax.patches)} for ax in flat]}
    plt.close(fig)
    return path


def _reference_differs(runs, col) -> bool:
    a = runs[0]
    for r in runs[1:]:
        n = min(len(a.result.t), len(r.result.t))
        if n and not np.allclose(a.result.ref[:n, col], r.result.ref[:n, col], atol=1e-6,
                                 equal_nan=True):
            return True
    return False


def fig3_position(runs, out: Path) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    names = ("x (north) [m]", "y (east) [m]", "z (down) [m]")
    for k, ax in enumerate(axes):
        per_bag_ref = _reference_differs(runs, k)
        for i, r in enumerate(runs):
            t = r.result.t
            ax.plot(t, r.result.x[:, k], lw=1.2, label=r.label, **_style(i, len(runs)))
            ref = r.ref_rx[:, k] if np.isfinite(r.ref_rx[:, k]).any() else r.result.ref[:, k]
            if i == 0 or per_bag_ref:
                lab = "reference" + (f" ({r.label})" if per_bag_ref else "")
                ax.plot(t, ref, color="black" if not per_bag_ref else _color(i), ls="--", lw=1.0,
                        label=lab, zorder=10)
        r0 = runs[0]
        ax.plot(r0.result.t, r0.result.ref_paper[:, k], color="0.5", ls=":", lw=1.0,
                label="eq. (95)")
        ax.set_ylabel(names[k])
    _shade_windows(runs, axes)
    return _finish(fig, axes, "Figure 3: position tracking", out / "fig3_position.png")


def fig4_euler(runs, out: Path) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    names = ("roll φ [deg]", "pitch θ [deg]", "yaw ψ [deg]")
    for k, ax in enumerate(axes):
        for i, r in enumerate(runs):
            ax.plot(r.result.t, np.degrees(r.result.x[:, 6 + k]), lw=1.2, label=r.label,
                    **_style(i, len(runs)))
        if k == 2:
            r0 = runs[0]
            yaw = r0.ref_rx[:, 9] if np.isfinite(r0.ref_rx[:, 9]).any() else r0.result.ref[:, 9]
            ax.plot(r0.result.t, np.degrees(yaw), color="black", ls="--", lw=1.0,
                    label="reference ψ_d")
        ax.set_ylabel(names[k])
    _shade_windows(runs, axes)
    return _finish(fig, axes, "Figure 4: Euler angles", out / "fig4_euler.png")


#: Where the inputs' spectra start (s): after the start transient, as the metrics.
SPECTRUM_FROM_S = 5.0


def amplitude_spectrum(t: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(f, |U(f)|): the one-sided amplitude spectrum of ``u`` (mean removed, Hann window) on
    the samples' median spacing; a sine of amplitude A shows as a peak of height about A."""
    dt = float(np.median(np.diff(t)))
    v = (u - np.mean(u)) * np.hanning(len(u))
    amp = 2.0 * np.abs(np.fft.rfft(v)) / max(np.sum(np.hanning(len(u))), 1e-300)
    return np.fft.rfftfreq(len(u), dt), amp


def fig5_inputs(runs, out: Path, cutoff_hz: float | None = None) -> Path:
    """The inputs over time (left) and their amplitude spectra after the start transient
    (right, log-log), the metrics' chattering cutoff marked."""
    fig, axes = plt.subplots(4, 2, figsize=(12, 9), gridspec_kw={"width_ratios": (3, 2)})
    names = ("δ_col [rad]", "δ_lon [rad]", "δ_lat [rad]", "δ_ped [rad]")
    for k in range(4):
        ax, spec = axes[k, 0], axes[k, 1]
        for i, r in enumerate(runs):
            style = _style(i, len(runs))
            ax.plot(r.result.t, r.result.u[:, k], lw=0.8, label=r.label, **style)
            keep = r.result.t >= SPECTRUM_FROM_S
            if np.count_nonzero(keep) > 8 and np.all(np.isfinite(r.result.u[keep, k])):
                f, amp = amplitude_spectrum(r.result.t[keep], r.result.u[keep, k])
                spec.loglog(f[1:], np.maximum(amp[1:], 1e-12), lw=0.7, label=r.label, **style)
        if cutoff_hz:
            spec.axvline(cutoff_hz, color="black", ls=":", lw=1.0,
                         label=f"{cutoff_hz:g} Hz (chattering above)")
        ax.set_ylabel(names[k])
        spec.set_ylabel(f"|{names[k].split(' ')[0]}(f)| [rad]")
        ax.sharex(axes[0, 0])
        spec.sharex(axes[0, 1])
    _shade_windows(runs, axes[:, 0])    # the time axes (not the spectra)
    return _finish(fig, axes, "Figure 5: control inputs and their spectra",
                   out / "fig5_inputs.png", ("time t [s]", "frequency f [Hz]"))


def fig6_disturbance(runs, out: Path) -> Path:
    """Each run's estimate d̂ in its colour over the truth d (the first run's black dashed, the
    others' grey dotted), and below each component the estimate's error d̂ - d. A run without
    an observer (an offline BSMC) is left out; if no run has one, the first run's truth
    alone."""
    observed = [(i, r) for i, r in enumerate(runs)
                if np.isfinite(r.result.d_hat).any() and np.any(r.result.d_hat != 0)]
    fig, axes = plt.subplots(6, 2, figsize=(11, 12), sharex=True,
                             gridspec_kw={"height_ratios": (2, 1) * 3})
    names = (("d_V,x [m/s²]", "d_V,y [m/s²]", "d_V,z [m/s²]"),
             ("d_Ω,x [rad/s²]", "d_Ω,y [rad/s²]", "d_Ω,z [rad/s²]"))
    for col in range(2):
        for row in range(3):
            ax, err = axes[2 * row, col], axes[2 * row + 1, col]
            j = 3 * col + row
            for i, r in observed:
                t, style = r.result.t, _style(i, len(runs))
                ax.plot(t, r.result.d_hat[:, j], lw=1.2, label=f"estimated ({r.label})", **style)
                err.plot(t, r.result.d_hat[:, j] - r.result.d_true[:, j], lw=0.8,
                         label=f"estimated - true ({r.label})", **style)
            for n, (i, r) in enumerate(observed or [(0, runs[0])]):
                # the first run's truth black dashed, the others' (their own paths') grey dotted
                ax.plot(r.result.t, r.result.d_true[:, j], color="black" if n == 0 else "0.45",
                        ls="--" if n == 0 else ":", lw=1.0, label=f"true ({r.label})",
                        zorder=20 - n)
            ax.set_ylabel(names[col][row])
            unit = names[col][row].split(" ")[1]
            err.set_ylabel(f"error {unit}")
    _shade_windows(runs, np.ravel(axes))
    return _finish(fig, axes, "Figure 6: estimated and true compounded disturbances",
                   out / "fig6_disturbance.png")


def fig7_sensors(run, out: Path) -> Path:
    """One run's sensors against its truth: the gyroscope's rates over the body rates, the GNSS
    and barometric heights over the true height above the origin, the magnetometer's field
    over the Earth's field rotated into the body by the true attitude (R^T m_NED, FRD)."""
    s, x, t = run.sensors, run.result.x, run.result.t
    origin_alt = run.cfg.sensors.gnss.origin[2]
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    if "imu" in s:
        for j, name in enumerate(("p", "q", "r")):
            line, = axes[0].plot(t, x[:, 9 + j], lw=1.0, label=f"{name} true")
            axes[0].plot(s["imu"][:, 0], s["imu"][:, 1 + j], ".", ms=1.5, color=line.get_color(),
                         label=f"{name} gyroscope")
    axes[0].set_ylabel("body rates FRD [rad/s]")
    axes[1].plot(t, -x[:, 2], color="black", lw=1.0, label="true height")
    if "gnss_fix" in s:
        axes[1].plot(s["gnss_fix"][:, 0], s["gnss_fix"][:, 3] - origin_alt, ".", ms=3,
                     label="GNSS")
    if "barometer" in s:
        heights = [isa_altitude(p) - origin_alt for p in s["barometer"][:, 1]]
        axes[1].plot(s["barometer"][:, 0], heights, ".", ms=2, label="barometer (ISA)")
    axes[1].set_ylabel("height above origin [m]")
    if "magnetometer" in s:
        field = np.asarray(run.cfg.sensors.magnetometer.field_ned)
        expected = np.array([rotation_matrix(th).T @ field for th in x[:, 6:9]]) * 1e6
        for j, name in enumerate(("x", "y", "z")):
            line, = axes[2].plot(t, expected[:, j], lw=1.0, label=f"{name} true")
            axes[2].plot(s["magnetometer"][:, 0], s["magnetometer"][:, 1 + j] * 1e6, ".", ms=1.5,
                         color=line.get_color(), label=f"{name} magnetometer")
    axes[2].set_ylabel("field FRD [µT]")
    _shade_windows([run], axes)
    return _finish(fig, axes, f"Figure 7: sensors against the truth ({run.label})",
                   out / "fig7_sensors.png")


def fig8_estimate_error(runs, out: Path) -> Path:
    """Each run's state estimate (flown on: ``state_source`` estimate) against its truth: the
    error estimate - true of the position and the velocity (NED), the Euler angles (wrapped, in
    degrees) and the body rates (FRD), a gap where a sample had no estimate. Runs without an
    estimate are left out."""
    names = (("x (north) [m]", "y (east) [m]", "z (down) [m]"),
             ("u (north) [m/s]", "v (east) [m/s]", "w (down) [m/s]"),
             ("roll φ [deg]", "pitch θ [deg]", "yaw ψ [deg]"),
             ("p [rad/s]", "q [rad/s]", "r [rad/s]"))
    fig, axes = plt.subplots(4, 3, figsize=(13, 10), sharex=True)
    estimated = [(i, r) for i, r in enumerate(runs)
                 if getattr(r.result, "x_estimate", None) is not None]
    for i, r in estimated:
        err = estimate_error(r.result.x_estimate, r.result.x)
        err[:, 6:9] = np.degrees(err[:, 6:9])
        for j in range(12):
            axes[j // 3, j % 3].plot(r.result.t, err[:, j], lw=0.9, label=r.label,
                                     **_style(i, len(runs)))
    for j in range(12):
        axes[j // 3, j % 3].set_ylabel(f"error {names[j // 3][j % 3]}")
    _shade_windows([r for _, r in estimated], np.ravel(axes))
    axes[-1, 0].set_xlabel("time t [s]")
    return _finish(fig, axes, "Figure 8: state estimate error (estimate - true)",
                   out / "fig8_estimate_error.png")


def draw_all(runs, out: Path, cutoff_hz: float | None = None) -> list[Path]:
    """Figures 3-6 of every run, Figure 7 of the first run that recorded sensors, and Figure 8
    of the runs flown on the state estimate."""
    out = Path(out)
    figures = [fig3_position(runs, out), fig4_euler(runs, out),
               fig5_inputs(runs, out, cutoff_hz), fig6_disturbance(runs, out)]
    with_sensors = [r for r in runs if getattr(r, "sensors", None)]
    if with_sensors:
        figures.append(fig7_sensors(with_sensors[0], out))
    estimated = [r for r in runs if getattr(r.result, "x_estimate", None) is not None]
    if estimated:
        figures.append(fig8_estimate_error(runs, out))
    return figures
