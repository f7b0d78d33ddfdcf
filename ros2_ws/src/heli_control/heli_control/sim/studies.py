"""The studies behind docs/paper-study.md: seeds 0-9, DOBC vs BSMC, corrections, control rates.

``python -m heli_control.tools.study --out DIR [--what seeds,ablation,rates]``
runs them in parallel (one process per core) and writes ``DIR/study.json`` and
``DIR/study.md`` (its Markdown tables; scripts/make_docs.sh writes them into docs/).
"""

from __future__ import annotations

from dataclasses import replace

from heli_control.sim.config import RunConfig
from heli_control.sim.engines import simulate
from heli_control.sim.run_files import run_metrics

SEEDS = tuple(range(10))
DISCRETIZATIONS = ("explicit", "implicit")
#: The rates of the discretization study.
DISCRETIZATION_RATES_HZ = (1000.0, 500.0, 200.0, 100.0, 50.0)
#: The seeds and control periods of the precision study: 1 ms changed by k ns (k·1e-6).
PRECISION_SEEDS = (0, 1, 3)
PRECISION_OFFSETS_NS = (-3, -2, -1, 0, 1, 2, 3)


def run_job(job: tuple[str, dict]) -> tuple[str, dict]:
    name, kw = job
    corr = kw.pop("corrections", None)
    cfg = RunConfig.from_files(**kw)
    if corr is not None:
        cfg = replace(cfg, corrections=replace(cfg.corrections, **corr))
    res = simulate(cfg)
    m = run_metrics(res)
    m["virtual_at_t0"] = res.virtual[0].tolist()
    return name, m


def jobs_for(what: set[str]) -> list[tuple[str, dict]]:
    jobs: list[tuple[str, dict]] = []
    if "seeds" in what:
        for c in ("dobc", "bsmc"):
            for s in SEEDS:
                jobs.append((f"seeds/{c}/{s}", {"controller": c, "seed": s}))
    if "ablation" in what:
        variants = {
            "paper": {"variant": "paper"},
            "paper_no_disturbance": {"variant": "paper", "disturbance_enabled": False},
            "paper_200hz": {"variant": "paper", "control_rate_hz": 200.0},
            "paper_100hz": {"variant": "paper", "control_rate_hz": 100.0},
            "smooth_reference_only": {"smooth_reference": True,
                                      "corrections": {"omega1_linear_gain": 0.0,
                                                      "cross_term_scale": 1.0}},
            "linear_term_only": {"smooth_reference": False,
                                 "corrections": {"cross_term_scale": 1.0}},
            "cross_term_only": {"smooth_reference": False,
                                "corrections": {"omega1_linear_gain": 0.0}},
            "smooth_and_linear_c1": {"corrections": {"cross_term_scale": 1.0}},
            "all_three_k50": {"corrections": {"omega1_linear_gain": 50.0}},
            "corrected_default": {},
        }
        for name, kw in variants.items():
            for s in (0, 1, 9):
                jobs.append((f"ablation/{name}/{s}", {"controller": "dobc", "seed": s, **kw}))
    if "discretization" in what:
        for disc in DISCRETIZATIONS:
            for rate in DISCRETIZATION_RATES_HZ:
                for s in SEEDS:
                    jobs.append((f"discretization/{disc}/{rate:g}/{s}",
                                 {"controller": "dobc", "seed": s, "control_rate_hz": rate,
                                  "discretization": disc}))
    if "precision" in what:
        for disc in DISCRETIZATIONS:
            for s in PRECISION_SEEDS:
                for k in PRECISION_OFFSETS_NS:
                    jobs.append((f"precision/{disc}/{s}/{k}",
                                 {"controller": "dobc", "seed": s, "discretization": disc,
                                  "control_rate_hz": 1e9 / (1_000_000 + k)}))
    if "rates" in what:
        for rate in (500.0, 200.0, 100.0, 50.0, 20.0):
            for s in SEEDS:
                jobs.append((f"rates/{rate:g}/{s}",
                             {"controller": "dobc", "seed": s, "control_rate_hz": rate}))
    return jobs


def _fmt(v, digits=4):
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def markdown(results: dict[str, dict]) -> str:
    lines = []
    seeds = {k: v for k, v in results.items() if k.startswith("seeds/")}
    if seeds:
        lines += ["### Seeds 0-9, corrected variant, 1 kHz, disturbances on", "",
                  "| seed | DOBC end | DOBC RMS pos (m) | BSMC end | BSMC RMS pos (m) "
                  "| TV col D/B | TV lon D/B | TV lat D/B | TV ped D/B "
                  "| observer RMS dV / dΩ |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for s in SEEDS:
            d, b = seeds.get(f"seeds/dobc/{s}"), seeds.get(f"seeds/bsmc/{s}")
            if not d or not b:
                continue
            tv = [f"{_fmt(d['control_total_variation'][c], 3)} / "
                  f"{_fmt(b['control_total_variation'][c], 3)}"
                  for c in ("col", "lon", "lat", "ped")]
            obs = d["observer_rms_error"] or {}
            lines.append(f"| {s} | {d['end_reason']} | {_fmt(d['rms_pos_error_m'])} | "
                         f"{b['end_reason']} | {_fmt(b['rms_pos_error_m'])} | " + " | ".join(tv) +
                         f" | {_fmt(obs.get('dV'), 3)} / {_fmt(obs.get('dOmega'), 3)} |")
        lines.append("")
    abl = {k: v for k, v in results.items() if k.startswith("ablation/")}
    if abl:
        lines += ["### Corrections, one at a time (DOBC, seeds 0, 1, 9)", "",
                  "| configuration | seed | end | t_end (s) | RMS pos (m) | R_1d(0) "
                  "| Ω_1d(0) (rad/s) |",
                  "|---|---|---|---|---|---|---|"]
        for k, v in abl.items():
            _, name, s = k.split("/")
            vt = v["virtual_at_t0"]
            lines.append(f"| {name} | {s} | {v['end_reason']} | {v['t_end_s']:.2f} | "
                         f"{_fmt(v['rms_pos_error_m'])} | "
                         f"[{vt[0]:.2f}, {vt[1]:.2f}] | [{vt[2]:.1f}, {vt[3]:.1f}] |")
        lines.append("")
    rates = {k: v for k, v in results.items() if k.startswith("rates/")}
    if rates:
        lines += ["### DOBC control rate (corrected, seeds 0-9)", "",
                  "| rate (Hz) | " + " | ".join(f"seed {s}" for s in SEEDS) + " |",
                  "|---|" + "---|" * len(SEEDS)]
        for rate in sorted({k.split("/")[1] for k in rates}, key=float, reverse=True):
            cells = []
            for s in SEEDS:
                v = rates.get(f"rates/{rate}/{s}")
                if v is None:
                    cells.append("")
                elif v["end_reason"] == "completed":
                    cells.append(f"{_fmt(v['rms_pos_error_m'], 2)} m")
                else:
                    cells.append(v["end_reason"].split(":")[0] + f" {v['t_end_s']:.1f} s")
            lines.append(f"| {rate} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)
