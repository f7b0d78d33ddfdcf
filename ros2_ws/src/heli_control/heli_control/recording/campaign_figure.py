"""A campaign's figure, errors.png: position RMS distributions, run-by-run pairs, control activity.

Drawn from the campaign's :class:`~heli_control.sim.campaign.Tally` (eight values per run), with
matplotlib's Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from heli_control.sim.campaign import TV_COLUMNS, Tally


def plot_summary(tally: Tally, path: Path) -> None:
    """Position RMS histograms per controller (and fault), DOBC vs BSMC (or each fault against
    none) run by run, and control total variation."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = tally.by
    ctrls = sorted(by)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for c in ctrls:
        v = [r for r in by[c]["rms"] if r is not None]
        axes[0].hist(v, bins=40, alpha=0.6, label=f"{c.upper()} (n={len(v)})")
    axes[0].set(xlabel="position RMS error (m), t >= 5 s", ylabel="runs",
                title="Error distributions")
    axes[0].legend()
    # run by run, the same draw: DOBC against BSMC, or else each fault against no fault
    pairs = ([("bsmc", "dobc")] if {"dobc", "bsmc"} <= set(ctrls)
             else [(c.split("+")[0], c) for c in ctrls if "+" in c and c.split("+")[0] in by])
    hi = 0.0
    for x_group, y_group in pairs:
        rms = {c: dict(zip(by[c]["run"], by[c]["rms"])) for c in (x_group, y_group)}
        common = [i for i, v in rms[y_group].items()
                  if v is not None and rms[x_group].get(i) is not None]
        xs, ys = [rms[x_group][i] for i in common], [rms[y_group][i] for i in common]
        axes[1].scatter(xs, ys, s=6, label=y_group.upper())
        hi = max([hi, *xs, *ys])
    if pairs:
        axes[1].plot([0, hi or 1.0], [0, hi or 1.0], "k--", lw=0.8)
        faults = pairs[0] != ("bsmc", "dobc")
        axes[1].set(xlabel=f"{'without the fault' if faults else 'BSMC'}: position RMS (m)",
                    ylabel=f"{'with the fault' if faults else 'DOBC'}: position RMS (m)",
                    title="Same draw: " + ("with and without each fault" if faults
                                           else "DOBC vs BSMC"))
        if faults:
            axes[1].legend()
    else:
        axes[1].set_axis_off()
    width = 0.8 / max(len(ctrls), 1)
    for k, c in enumerate(ctrls):
        med = [np.nanmedian([np.nan if v is None else v for v in by[c][col]])
               for col in TV_COLUMNS]
        axes[2].bar(np.arange(4) + width * k, med, width=width, label=c.upper())
    axes[2].set_xticks(np.arange(4) + 0.4 - width / 2, [col[3:] for col in TV_COLUMNS])
    axes[2].set(yscale="log", ylabel="median total variation (rad)",
                title="Control activity (chattering)")
    axes[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
