"""Figures of the analyst's report, as PNG ``data:`` URIs (embedded; Agg backend).

Each figure is drawn from result tables only. Bytes are deterministic: the PNG metadata is fixed
(:data:`PNG_METADATA`: no software string) and matplotlib writes no time stamp into a PNG.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from wrbus_opt.report.frontier_figure import annotate_levers  # noqa: E402

PNG_METADATA: dict[str, str | None] = {"Software": None}
"""PNG text chunks: none (matplotlib would write its version)."""

DPI = 110
OK_STATUSES = ("optimal", "time_limit")
MARKERS = "sD^v<>"


def png_data_uri(fig: Any, dpi: int = DPI) -> str:
    """``data:image/png;base64,...`` of ``fig`` (closed afterwards)."""
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi, metadata=PNG_METADATA)
    finally:
        plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def frontier_figure(frontier: pd.DataFrame, fixed: pd.DataFrame | None) -> str:
    """Cost against out-of-sample failure of the optimised plans (with the one-sided 95 %
    bound and the worst held-out winter) and the seed's fixed policies."""
    fig, ax = plt.subplots(figsize=(9.6, 4.6))
    ok = frontier[frontier["status"].isin(OK_STATUSES)].sort_values("cost_usd_per_day")
    cost = ok["cost_usd_per_day"].astype(float)
    oos = ok["out_of_sample_failure"].astype(float)
    ax.plot(cost, oos, "o-", color="k", label="optimised plans (out of sample)")
    hi = (ok["out_of_sample_ci_high"].astype(float) - oos).fillna(0.0).clip(lower=0.0)
    ax.errorbar(cost, oos, yerr=[[0.0] * len(hi), list(hi)], fmt="none", ecolor="0.5",
                capsize=2, label="one-sided 95 % bound")  # fmt: skip
    annotate_levers(ax, ok, oos)
    if "winter_cv_failure_max" in ok and ok["winter_cv_failure_max"].notna().any():
        cv = ok[ok["winter_cv_failure_max"].notna()]
        ax.plot(cv["cost_usd_per_day"], cv["winter_cv_failure_max"].astype(float), "s",
                mfc="none", color="tab:blue", label="worst held-out winter")  # fmt: skip
    for (_, r), marker in zip((fixed if fixed is not None else pd.DataFrame()).iterrows(),
                              MARKERS, strict=False):  # fmt: skip
        y = r["out_of_sample_failure"] if "out_of_sample_failure" in r else r["in_sample_failure"]
        ax.plot(float(r["cost_usd_per_day"]), float(y), marker, ms=8,
                label=f"seed policy: {r['policy']}")  # fmt: skip
    ax.set_xlabel("cost [USD/day]")
    ax.set_ylabel("failure probability (risk measure)")
    ax.set_title("Cost-risk frontier")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    return png_data_uri(fig)


def winter_figure(winter_cv: Sequence[Mapping[str, Any]], alpha: float) -> str:
    """Each held-out winter's failure and one-sided 95 % bound against the target."""
    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    rows = [c for c in winter_cv if c.get("failure") is not None]
    x = range(len(rows))
    colours = ["tab:green" if c["meets_target"] else "tab:red" for c in rows]
    ax.bar(list(x), [float(c["failure"]) for c in rows], color=colours, alpha=0.8)
    ax.plot(list(x), [float(c["ci_high"]) for c in rows], "_", ms=18, color="k",
            label="one-sided 95 % bound")  # fmt: skip
    ax.axhline(alpha, color="0.3", ls="--", lw=1, label=f"alpha = {alpha:g}")
    ax.set_xticks(list(x), [str(c["winter"]) for c in rows])
    ax.set_ylabel("failure (held-out winter)")
    ax.set_title("Leave-one-winter-out check (green: meets, red: misses)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return png_data_uri(fig)


def terminal_map_figure(terminals: pd.DataFrame, chargers: Mapping[str, int],
                        used: Mapping[str, int]) -> str:  # fmt: skip
    """The terminals' coordinates (lon, lat), each marker's area proportional to its chargers:
    filled where some block charges (labelled ``id (chargers)``), hollow where none does, a
    small grey dot without a charger."""
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    lat = terminals["lat"].astype(float)
    lon = terminals["lon"].astype(float)
    ids = terminals["terminal_id"].astype(str)
    n = ids.map(lambda t: int(chargers.get(t, 0)))
    busy = ids.map(lambda t: int(used.get(t, 0)) > 0) & (n > 0)
    idle = (n > 0) & ~busy
    off = n == 0
    ax.scatter(lon[off], lat[off], s=12, color="0.6", label="no charger")
    ax.scatter(lon[idle], lat[idle], s=120 * n[idle], facecolor="none", edgecolor="0.45",
               label="charger, no block charges")  # fmt: skip
    ax.scatter(lon[busy], lat[busy], s=120 * n[busy], color="tab:orange", edgecolor="k",
               alpha=0.85, label="charger used by blocks (area ~ chargers)")  # fmt: skip
    for t, x, y, k in zip(ids[busy], lon[busy], lat[busy], n[busy], strict=True):
        ax.annotate(f"{t} ({k})", (x, y), xytext=(5, 5), textcoords="offset points", fontsize=7)
    mid = float(lat.mean()) if len(lat) else 0.0
    ax.set_aspect(1.0 / max(math.cos(math.radians(mid)), 1e-6), adjustable="datalim")
    ax.set_xlabel("longitude [deg]")
    ax.set_ylabel("latitude [deg]")
    ax.set_title("Terminals and their opportunity chargers")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return png_data_uri(fig)
