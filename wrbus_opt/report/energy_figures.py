"""Figures of the energy validation (paper figure ``fig:ep_validation``).

Reads the result tables written by :func:`wrbus_opt.energy.validation.validate.validate_energy`; never
touches a model.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from wrbus_opt.io import save_figure_atomic

LABELS = {
    "physics_uncalibrated": "Physics, uncalibrated",
    "physics_calibrated": "Physics, calibrated",
    "physics_fitted": "Physics, fitted",
    "ml_linear": "ML linear",
    "ml_gbm": "ML GBM",
    "ml_rf": "ML random forest",
    "ml_mlp": "ML MLP",
    "sciml": "Sci-ML ensemble",
}


def plot_cold_tail_validation(cold: pd.DataFrame, table: pd.DataFrame, path: Path) -> Path:
    """Predicted vs EnergyPlus heating in the cold tail, and cold-tail RMSE with 95 % CIs.

    Parameters
    ----------
    cold : pandas.DataFrame
        Cold-tail hours: ``reference_kwh``, one column per model name, ``sciml_pi90_low``,
        ``sciml_pi90_high`` (file ``energy_validation_cold_tail.csv``).
    table : pandas.DataFrame
        Metrics (``energy_validation.csv``): ``model``, ``split``, ``rmse_kwh``,
        ``rmse_ci_low``, ``rmse_ci_high``.
    path : Path
        PNG written atomically.
    """
    models = [m for m in LABELS if m in cold.columns]
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 5))
    ref = cold["reference_kwh"].to_numpy(float)
    cmap = plt.get_cmap("tab10")
    for k, name in enumerate(models):
        pred = cold[name].to_numpy(float)
        if name == "sciml":
            err = np.vstack([pred - cold["sciml_pi90_low"], cold["sciml_pi90_high"] - pred])
            ax0.errorbar(ref, pred, yerr=err, fmt="o", ms=3, color="k", ecolor="0.6",
                         elinewidth=0.8, label=f"{LABELS[name]} (90% PI)", zorder=5)  # fmt: skip
        else:
            ax0.plot(ref, pred, ".", ms=4, color=cmap(k), alpha=0.7, label=LABELS[name])
    lim = [0.0, 1.05 * float(np.nanmax([ref.max(), *(cold[m].max() for m in models)]))]
    ax0.plot(lim, lim, "k--", lw=0.8)
    ax0.set(xlim=lim, ylim=lim, xlabel="EnergyPlus heating (kWh/h)",
            ylabel="Predicted heating (kWh/h)", title=f"Cold tail (n = {len(cold)})")  # fmt: skip
    ax0.legend(fontsize=7, loc="upper left")

    tail = table[table["split"] == "cold_tail"].set_index("model")
    tail = tail.loc[[m for m in models if m in tail.index]]
    x = np.arange(len(tail))
    rmse = tail["rmse_kwh"].to_numpy(float)
    yerr = np.vstack([rmse - tail["rmse_ci_low"], tail["rmse_ci_high"] - rmse])
    colors = ["k" if m == "sciml" else cmap(models.index(m)) for m in tail.index]
    ax1.bar(x, rmse, yerr=yerr, capsize=4, color=colors, alpha=0.8)
    ax1.set_xticks(x, [LABELS[m] for m in tail.index], rotation=35, ha="right", fontsize=8)
    ax1.set(ylabel="Cold-tail RMSE (kWh), bootstrap 95% CI", title="Cold-tail RMSE")
    fig.tight_layout()
    path = Path(path)
    try:
        save_figure_atomic(fig, path, dpi=150)
    finally:
        plt.close(fig)
    return path


def calibration_figure(doc: dict[str, Any], path: Path) -> Path:
    """Bar chart of kWh/km by temperature band: observed, model before and after
    (``wrbus energy calibrate``'s ``calibration.png``; ``doc``: its calibration.json)."""
    bands = doc["bands"]
    x = np.arange(len(bands))
    fig, ax = plt.subplots(figsize=(7, 4))
    series = [("kwh_per_km_observed", "observed", "k"),
              ("kwh_per_km_model_before", "model before", "tab:gray"),
              ("kwh_per_km_model_after", "model after", "tab:blue")]  # fmt: skip
    width = 0.27
    for i, (key, label, color) in enumerate(series):
        vals = [b[key] if b[key] is not None else np.nan for b in bands]
        if key == "kwh_per_km_observed" and doc["mode"] == "fleet_figure":
            continue
        ax.bar(x + (i - 1) * width, vals, width, label=label, color=color)
    if doc["mode"] == "fleet_figure":
        ax.axhline(doc["kwh_per_km_observed"], color="k", ls="--",
                   label=f"fleet figure {doc['kwh_per_km_observed']:g} (period mean)")  # fmt: skip
    ax.set_xticks(x, [f"{b['band_c']} degC\n(n={b['n_rows']})" for b in bands])
    ax.set_ylabel("kWh/km")
    ax.set_title(f"Calibration ({doc['mode']}, {doc['evaluated_on']})", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    try:
        return save_figure_atomic(fig, path, dpi=120)
    finally:
        plt.close(fig)
