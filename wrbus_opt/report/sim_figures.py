"""Figures of the operational experiments (read result tables only; Agg backend).

``envelope.png`` (failure probability and deficit vs daily minimum, with/without heater),
``decision.png`` (the four-policy benchmark), ``ablation.png`` (2^3 levers on the coldest day),
``cost_robustness.png`` (daily cost vs failure probability of every evaluated policy).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from wrbus_opt.io import save_figure_atomic  # noqa: E402


def _save(fig: plt.Figure, path: Path) -> None:
    try:
        save_figure_atomic(fig, path, dpi=130, bbox_inches="tight")
    finally:
        plt.close(fig)


def envelope_figure(envelope: pd.DataFrame, path: Path) -> None:
    """Failure probability and deficit km against daily minimum temperature."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for heater, grp in envelope.groupby("heater"):
        g = grp.sort_values("daily_min_c")
        label = "heater on all blocks" if heater else "no heater"
        a1.plot(g["daily_min_c"], g["failure_probability"], "o-", label=label)
        a2.plot(g["daily_min_c"], g["deficit_km"], "o-", label=label)
    a1.set(xlabel="daily minimum temperature [degC]", ylabel="block failure probability")
    a2.set(xlabel="daily minimum temperature [degC]", ylabel="fleet deficit [km/day]")
    a1.invert_xaxis()
    a2.invert_xaxis()
    a1.legend()
    _save(fig, path)


def decision_figure(policies: pd.DataFrame, path: Path) -> None:
    """Mean failure probability (+- SD over days) of the benchmark policies."""
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.bar(policies["policy"], policies["failure_probability_mean"],
           yerr=policies["failure_probability_sd"], capsize=4, color="tab:blue")  # fmt: skip
    ax.set(ylabel="mean block failure probability", ylim=(0, 1))
    ax.tick_params(axis="x", labelrotation=20)
    _save(fig, path)


def ablation_figure(ablation: pd.DataFrame, path: Path) -> None:
    """Failure probability of every lever combination on the coldest day, with 95 % CI."""
    labels = [
        "+".join(n for n, on in (("FFH", r.ffh_fraction > 0), ("buffer", r.buffer > 1),
                                 ("OC", r.opportunity_charging)) if on) or "none"
        for r in ablation.itertuples()
    ]  # fmt: skip
    fp = ablation["failure_probability"]
    err = [fp - ablation["failure_ci_low"], ablation["failure_ci_high"] - fp]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.bar(labels, fp, yerr=err, capsize=4, color="tab:orange")
    ax.set(ylabel="block failure probability (coldest day)", ylim=(0, 1))
    ax.tick_params(axis="x", labelrotation=30)
    _save(fig, path)


def cost_figure(policies: pd.DataFrame, ablation: pd.DataFrame, path: Path) -> None:
    """Daily cost against failure probability (benchmark and ablation policies)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.scatter(ablation["cost_usd_per_day"], ablation["failure_probability"],
               label="ablation (coldest day)", marker="s", alpha=0.7)  # fmt: skip
    ax.scatter(policies["cost_usd_per_day"], policies["failure_probability_mean"],
               label="benchmark (mean over days)", marker="o")  # fmt: skip
    for r in policies.itertuples():
        ax.annotate(r.policy, (r.cost_usd_per_day, r.failure_probability_mean), fontsize=7)
    ax.set(xlabel="daily cost [USD/day]", ylabel="block failure probability")
    ax.legend()
    _save(fig, path)


def write_figures(
    policies: pd.DataFrame, ablation: pd.DataFrame, envelope: pd.DataFrame, out: Path
) -> list[Path]:
    """Write the four PNGs into ``out``; return their paths."""
    out = Path(out)
    paths = [
        out / n for n in ("envelope.png", "decision.png", "ablation.png", "cost_robustness.png")
    ]
    envelope_figure(envelope, paths[0])
    decision_figure(policies, paths[1])
    ablation_figure(ablation, paths[2])
    cost_figure(policies, ablation, paths[3])
    return paths
