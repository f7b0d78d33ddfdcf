"""The paper's Figures 3-6 from analysed bags (matplotlib, Agg backend, PNG).

One colour per bag (e.g. DOBC and BSMC side by side); the reference the
controller was given (as recorded on the ``reference`` topic) dashed black,
the raw eq. (95) path dotted grey. Paper frames: NED world (x north, y east,
z down), FRD body; SI units, Euler angles in degrees.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLORS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown")
DPI = 120


def _color(i: int) -> str:
    return COLORS[i % len(COLORS)]


def _style(i: int, n: int) -> dict:
    """Bag i of n: its colour, the first bag drawn on top (a chattering second bag does not hide
    it)."""
    return {"color": _color(i), "zorder": 2 + n - i, "alpha": 1.0 if i == 0 else 0.75}


#: What the last drawing of each file shows, per axis: title, axis labels, legend entries
#: (for tests and for anyone checking a figure without looking at it).
DRAWN: dict[str, dict] = {}


def _finish(fig, axes, title: str, path: Path) -> Path:
    flat = list(np.ravel(axes))
    bottom = flat[-2:] if np.ndim(axes) > 1 else flat[-1:]
    for ax in flat:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    for ax in bottom:
        ax.set_xlabel("time t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    DRAWN[Path(path).name] = {"title": title, "axes": [
        {"xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel(),
         "legend": ([t.get_text() for t in ax.get_legend().get_texts()]
                    if ax.get_legend() else []),
         "lines": len(ax.get_lines())} for ax in flat]}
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
    return _finish(fig, axes, "Figure 4: Euler angles", out / "fig4_euler.png")


def fig5_inputs(runs, out: Path) -> Path:
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    names = ("δ_col [rad]", "δ_lon [rad]", "δ_lat [rad]", "δ_ped [rad]")
    for k, ax in enumerate(axes):
        for i, r in enumerate(runs):
            ax.plot(r.result.t, r.result.u[:, k], lw=0.8, label=r.label, **_style(i, len(runs)))
        ax.set_ylabel(names[k])
    return _finish(fig, axes, "Figure 5: control inputs", out / "fig5_inputs.png")


def fig6_disturbance(runs, out: Path) -> Path:
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    names = (("d_V,x [m/s²]", "d_V,y [m/s²]", "d_V,z [m/s²]"),
             ("d_Ω,x [rad/s²]", "d_Ω,y [rad/s²]", "d_Ω,z [rad/s²]"))
    for col in range(2):
        for row in range(3):
            ax = axes[row, col]
            j = 3 * col + row
            for i, r in enumerate(runs):
                t = r.result.t
                est = r.result.d_hat[:, j]
                # (an offline BSMC run has no observer)
                if np.isfinite(est).any() and np.any(est != 0):
                    ax.plot(t, est, lw=1.2, label=f"estimated ({r.label})",
                            **_style(i, len(runs)))
                ax.plot(t, r.result.d_true[:, j], ls="--", lw=1.0, label=f"true ({r.label})",
                        **{**_style(i, len(runs)), "zorder": 10 + len(runs) - i})
            ax.set_ylabel(names[col][row])
    return _finish(fig, axes, "Figure 6: estimated and true compounded disturbances",
                   out / "fig6_disturbance.png")


def draw_all(runs, out: Path) -> list[Path]:
    out = Path(out)
    return [fig3_position(runs, out), fig4_euler(runs, out), fig5_inputs(runs, out),
            fig6_disturbance(runs, out)]
