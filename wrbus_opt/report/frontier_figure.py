"""``frontier.png``: the cost-risk frontier and the winter check (reads result tables only).

Left: every plan's out-of-sample failure against its cost (one-sided 95 % bound as error bar,
with ``--bus-types`` / ``--spare-buses`` the packs and spares it buys beside it), the seed's
fixed policies and the quantile-padding baseline on the same draws. Right: each
plan's out-of-sample bound minus its target alpha and, where checked, the held-out winters'
spread (above 0 = missed).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from wrbus_opt.io import save_figure_atomic  # noqa: E402


def lever_labels(table: pd.DataFrame) -> list[str]:
    """Per row of ``frontier.csv``'s ``table``, what its levers bought (formulations/plan.md,
    "frontier.csv"): the blocks on each type but the reference (the first ``blocks_``
    column) with a count, ``440kwh:35 525kwh:13``, and the spares, ``3 spares``; empty
    without those columns or a plan."""
    types = [c for c in table.columns if c.startswith("blocks_")]
    out = []
    for _, r in table.iterrows():
        parts = [f"{c[len('blocks_'):]}:{int(r[c])}" for c in types[1:]
                 if pd.notna(r[c]) and int(r[c]) > 0]  # fmt: skip
        if "spare_buses" in table.columns and pd.notna(r["spare_buses"]):
            parts.append(f"{int(r['spare_buses'])} spares")
        out.append(" ".join(parts))
    return out


def annotate_levers(ax: Any, ok: pd.DataFrame, y: pd.Series) -> None:
    """Write :func:`lever_labels` beside each plotted plan (bus types, spares), once per
    distinct point (alphas with the same plan share it)."""
    labels = lever_labels(ok)
    if any(labels):
        ax.plot([], [], " ", color="tab:green",
                label="green: blocks per bigger pack (type:count), spares")
    seen = set()
    for label, x, yy in zip(labels, ok["cost_usd_per_day"], y, strict=True):
        if label and pd.notna(x) and pd.notna(yy) and (label, x, yy) not in seen:
            seen.add((label, x, yy))
            ax.annotate(label, (float(x), float(yy)), fontsize=6, color="tab:green",
                        xytext=(4, -8), textcoords="offset points")  # fmt: skip


def write_frontier_figure(out: Path) -> Path:
    """``out/frontier.png`` of a ``wrbus frontier`` folder, from the tables written beside it
    (``frontier.csv``, ``fixed_policies.csv`` and, when there, ``baselines.csv``)."""
    out = Path(out)
    baselines = out / "baselines.csv"
    frontier_figure(out / "frontier.png", pd.read_csv(out / "frontier.csv"),
                    pd.read_csv(out / "fixed_policies.csv"),
                    pd.read_csv(baselines) if baselines.is_file() else None)  # fmt: skip
    return out / "frontier.png"


def frontier_figure(path: Path, table: pd.DataFrame, fixed: pd.DataFrame,
                    baselines: pd.DataFrame | None = None) -> None:  # fmt: skip
    """Write ``path`` (PNG) from ``frontier.csv``'s ``table``, ``fixed_policies.csv``'s ``fixed``
    and, when given, ``baselines.csv``'s ``baselines``."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11.5, 4.2))
    ok = table[table["status"].isin(["optimal", "time_limit"])]
    have_oos = ok["out_of_sample_failure"].notna()
    y = ok["out_of_sample_failure"].where(have_oos, ok["in_sample_failure"])
    ax.plot(ok["cost_usd_per_day"], y, "o-", color="k", label="optimised plans (out of sample)")
    if have_oos.any():
        hi = ok["out_of_sample_ci_high"] - y
        ax.errorbar(ok["cost_usd_per_day"], y, yerr=[np.zeros(len(y)), hi.fillna(0)],
                    fmt="none", ecolor="0.5", capsize=2, label="one-sided 95 % bound")  # fmt: skip
    annotate_levers(ax, ok, y)
    col = "out_of_sample_failure" if "out_of_sample_failure" in fixed else "in_sample_failure"
    for (_, r), marker in zip(fixed.iterrows(), "sD^v", strict=False):
        ax.plot(r["cost_usd_per_day"], r[col], marker, ms=8, label=f"seed policy: {r['policy']}")
    if baselines is not None and len(baselines):
        ax.plot(baselines["cost_usd_per_day"], baselines["out_of_sample_failure"], "x--",
                color="tab:red", ms=7, label="quantile padding (q-quantile trip energies)")  # fmt: skip
        for _, r in baselines.iloc[[0, -1]].iterrows():  # the sweep's ends (the rest crowd)
            ax.annotate(f"q={r['q']:g}", (r["cost_usd_per_day"], r["out_of_sample_failure"]),
                        fontsize=6, color="tab:red", xytext=(3, 3), textcoords="offset points")  # fmt: skip
    ax.set_xlabel("cost [USD/day]")
    ax.set_ylabel("failure probability (risk measure)")
    ax.set_title("Cost-risk frontier")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    _target_panel(ax2, ok)
    fig.tight_layout()
    try:
        save_figure_atomic(fig, path, dpi=120)
    finally:
        plt.close(fig)


def _target_panel(ax: Any, ok: pd.DataFrame) -> None:
    """Failure minus the target: the plans' out-of-sample bound and, where checked, the spread
    of the leave-one-winter-out folds (min to max over held-out winters); above 0 = missed."""
    a = ok["alpha"].astype(float)
    ax.axhline(0.0, color="0.4", lw=1, ls="--", label="failure = alpha")
    ax.plot(a, 100 * (ok["out_of_sample_ci_high"] - a), "o-", color="k", ms=4,
            label="same days, fresh draws (95 % bound)")  # fmt: skip
    cv = ok["winter_cv_failure_max"].notna()
    if cv.any():
        lo = 100 * (ok.loc[cv, "winter_cv_failure_min"].astype(float) - a[cv])
        hi = 100 * (ok.loc[cv, "winter_cv_failure_max"].astype(float) - a[cv])
        ax.fill_between(a[cv], lo, hi, color="tab:blue", alpha=0.25,
                        label="held-out winters (min-max)")  # fmt: skip
        ax.plot(a[cv], hi, "s-", color="tab:blue", ms=4, label="worst held-out winter")
    ax.set_xlabel("risk target alpha")
    ax.set_ylabel("failure - alpha [percentage points]")
    ax.set_title("Does the plan hold in a winter it has not seen?")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
