"""Energy validation against the EnergyPlus cabin-heating reference (paper table ``tab:ep``,
section "Evaluation protocol").

Protocol: every model is trained on the hours with ``T >= -2 degC`` (the training support);
the Sci-ML hyperparameters are chosen on a day-blocked validation split *inside* that support
(every fifth calendar day); the cold tail ``T <= -12 degC`` is never used for fitting or
selection. Metrics are reported for all 8,760 hours (``all_year``) and for the cold tail
(``cold_tail``): RMSE, MAE, MAPE (over hours whose reference exceeds ``MAPE_FLOOR_KWH``), a
seeded paired bootstrap 95 % interval of RMSE (hours resampled i.i.d., as in the paper; a
day-cluster interval is also in the JSON), and for the Sci-ML ensemble the seed stability of
its five members, the empirical coverage of its 90 % prediction interval and a label-free
monotonicity check (:func:`~wrbus_opt.energy.validation.checks.monotonicity_check`: does some
member's mean fall when an hour is made 1 K colder, or anywhere while it is cooled step by step
to -40 degC?).

The protocol's splits, metrics and the monotonicity check are in
:mod:`wrbus_opt.energy.validation.checks`; the reference backbone, the reference arrays and the
reference weather in :mod:`wrbus_opt.energy.validation.reference`.

Outputs (written atomically): ``energy_validation.csv``, ``energy_validation.json``,
``energy_validation_cold_tail.csv`` (cold-tail predictions) and
``energy_validation_cold_tail.png``.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from wrbus_opt.energy.sciml.features import hourly_features
from wrbus_opt.energy.sciml.fit import fit_sciml, select_hyperparameters
from wrbus_opt.energy.sciml.net import SciMLConfig
from wrbus_opt.energy.validation.baselines import (
    ML_MODELS,
    PhysicsFitter,
    fit_predict_ml,
    physics_baselines,
)
from wrbus_opt.energy.validation.checks import (
    COLD_TAIL_MAX_TEMP_C,
    MAPE_FLOOR_KWH,
    MONO_SWEEP_MIN_TEMP_C,
    MONO_SWEEP_STEP_K,
    TRAIN_MIN_TEMP_C,
    VAL_EVERY_NTH_DAY,
    bootstrap_rmse,
    error_metrics,
    monotonicity_check,
    perturbed_temp_c,
    protocol_splits,
)
from wrbus_opt.energy.validation.reference import (
    Backbone,
    ReferenceBackbone,
    casadi_fitter,
    reference_arrays,
)
from wrbus_opt.errors import InputError
from wrbus_opt.io import json_ready, write_with

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

N_BOOT = 1000
MODELS = (
    "physics_uncalibrated",
    "physics_calibrated",
    "physics_fitted",
    *ML_MODELS,
    "sciml",
)
SPLITS = ("all_year", "cold_tail")
CSV_NAME = "energy_validation.csv"
JSON_NAME = "energy_validation.json"
COLD_CSV_NAME = "energy_validation_cold_tail.csv"
FIGURE_NAME = "energy_validation_cold_tail.png"
TABLE_COLUMNS = (
    "model", "split", "rmse_kwh", "mae_kwh", "mape_pct", "bias_kwh", "n", "n_mape",
    "rmse_ci_low", "rmse_ci_high", "member_rmse_sd", "pi90_coverage",
)  # fmt: skip

#: Default Sci-ML grid (3 x 2 = 6 points, one member each; width 16, lr 2e-2 fixed). The
#: members are monotone in the heating degree by construction, so the eq. ``loss`` penalty
#: weight ``lambda_mono`` is inert and not searched; the cap axis reaches 0.9 because on the
#: training support ``y / f`` falls to ~0.1 in warm service hours, below ``1 - 0.75``.
DEFAULT_GRID: dict[str, tuple[Any, ...]] = {
    "residual_cap": (0.5, 0.75, 0.9),
    "n_layers": (1, 2),
}


@dataclass(frozen=True)
class ValidationResult:
    """Outcome of :func:`validate_energy`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per (model, split), columns :data:`TABLE_COLUMNS`.
    summary : dict
        The JSON record (provenance, Sci-ML stability and coverage, timings).
    csv_path, json_path, cold_csv_path : Path
    cold : pandas.DataFrame
        The cold-tail hours with every model's prediction (``cold_csv_path``'s table), from
        which :func:`wrbus_opt.report.energy_figures.plot_cold_tail_validation` draws the
        figure (``wrbus energy validate`` does; energy code draws no figures).
    """

    table: pd.DataFrame
    summary: dict[str, Any]
    csv_path: Path
    json_path: Path
    cold_csv_path: Path
    cold: pd.DataFrame


def grid_points(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """Cartesian product of a grid given as ``{name: values}``."""
    keys = list(grid)
    return [dict(zip(keys, vals, strict=True)) for vals in product(*(grid[k] for k in keys))]


def _versions() -> dict[str, str]:
    import sklearn
    import torch

    import wrbus_opt

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pandas": pd.__version__,
        "torch": torch.__version__,
        "scikit-learn": sklearn.__version__,
        "wrbus_opt": getattr(wrbus_opt, "__version__", "unknown"),
    }


def _finite_or_none(x: Any) -> Any:
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def validate_energy(
    reference: pd.DataFrame,
    params: Parameters,
    out: Path,
    seed: int = 20260101,
    *,
    weather: pd.DataFrame | None = None,
    backbone: Backbone | None = None,
    service_hours: tuple[int, int] | None = None,
    physics_fitter: PhysicsFitter | Callable[..., Any] | None = None,
    grid: Mapping[str, Sequence[Any]] | None = None,
    config: SciMLConfig | None = None,
    n_boot: int = N_BOOT,
    mape_floor_kwh: float = MAPE_FLOOR_KWH,
    model_dir: str | None = "sciml_model",
) -> ValidationResult:
    """Validate every cabin-energy model against the EnergyPlus hourly reference.

    Parameters
    ----------
    reference : pandas.DataFrame
        ``time_local_standard``, ``outdoor_temp_c`` [degC], ``heating_kwh`` [kWh] (optionally
        ``rh_pct`` [%], ``wind_ms`` [m/s]); typically 8,760 rows.
    params : Parameters
        Catalogue parameters of the backbone (``cabin_setpoint_c`` etc.).
    out : Path
        Output folder (created).
    seed : int
        Seeds the ensemble members (``seed + m``), the ML baselines and the bootstrap.
    weather : pandas.DataFrame, optional
        ``time_local_standard``, ``rh_pct``, ``wind_ms`` joined to the reference when the
        reference lacks them. Without either, RH and wind are not features (recorded).
    backbone : callable, optional
        ``f(temp_c, time_local) -> kWh``; default :class:`ReferenceBackbone`.
    service_hours : (start, end), optional
        Service schedule given to the default backbone.
    physics_fitter : callable, optional
        ``fitter(train_mask) -> (pred (N,), info)``; default with the default backbone:
        :func:`casadi_fitter`. With a custom backbone and no fitter, ``physics_fitted`` is
        skipped (recorded in the JSON).
    grid : mapping, optional
        Sci-ML grid ``{field: values}`` (default :data:`DEFAULT_GRID`; ``{}`` = no search).
    config : SciMLConfig, optional
        Base Sci-ML configuration (its ``seed`` is replaced by ``seed``).
    n_boot : int
        Bootstrap resamples.
    mape_floor_kwh : float [kWh]
        MAPE is averaged over hours whose reference exceeds this floor.
    model_dir : str or None
        Sub-folder of ``out`` receiving the trained ensemble (:meth:`SciMLEnsemble.save`);
        None = not saved.
    """
    timings: dict[str, float] = {}
    t_all = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    time_local, temp, y, rh, wind = reference_arrays(reference, weather)
    setpoint = float(params.cabin_setpoint_c)
    cfg = dataclasses.replace(config or SciMLConfig(), seed=int(seed))
    f_of = backbone or ReferenceBackbone(params, service_hours)
    f = np.asarray(f_of(temp, time_local), float)
    f_pert = np.asarray(f_of(perturbed_temp_c(temp, setpoint, cfg.mono_eps_k), time_local), float)
    sp = protocol_splits(temp, time_local)
    if sp.fit.sum() < 10 or sp.val.sum() < 5:
        raise InputError("EnergyPlus reference", "outdoor_temp_c", "too few hours >= -2 degC")
    feats = hourly_features(temp, rh, wind, time_local, setpoint_c=setpoint, train_mask=sp.train)

    t0 = time.perf_counter()
    fitter = physics_fitter
    if fitter is None and isinstance(f_of, ReferenceBackbone):
        fitter = casadi_fitter(f_of, temp, time_local, y)
    phys = physics_baselines(f, y, sp.train, fitter)
    timings["physics_s"] = time.perf_counter() - t0
    preds: dict[str, np.ndarray] = dict(phys.predictions)

    t0 = time.perf_counter()
    for name in ML_MODELS:
        t1 = time.perf_counter()
        preds[name] = fit_predict_ml(name, feats.z, y, sp.train, seed)
        timings[f"{name}_s"] = time.perf_counter() - t1
    timings["ml_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    points = grid_points(DEFAULT_GRID if grid is None else grid)
    best_cfg, grid_table = select_hyperparameters(feats, f, f_pert, y, sp.fit, sp.val, cfg, points)
    timings["sciml_grid_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ens = fit_sciml(feats, f, f_pert, y, sp.fit, sp.val, best_cfg)
    ens_pred = ens.predict(feats.z, f)
    timings["sciml_fit_s"] = time.perf_counter() - t0
    preds["sciml"] = ens_pred.mean
    lo90, hi90 = ens_pred.interval()
    # monotonicity diagnostic: does any member's mean fall when an hour is made colder
    # (1 K, and step by step down to MONO_SWEEP_MIN_TEMP_C)?
    t0 = time.perf_counter()

    def member_mean(t: np.ndarray) -> np.ndarray:
        z = hourly_features(t, rh, wind, time_local, scaling=feats.scaling).z
        return ens.predict(z, np.asarray(f_of(t, time_local), float)).member_mean

    mono = monotonicity_check(member_mean, temp)
    timings["monotonicity_s"] = time.perf_counter() - t0
    if model_dir is not None:
        ens.save(out / model_dir)

    t0 = time.perf_counter()
    rng = np.random.default_rng([int(seed), 7331])
    masks = {"all_year": np.ones_like(y, bool), "cold_tail": sp.cold}
    names = [m for m in MODELS if m in preds]
    rows: list[dict[str, Any]] = []
    stability: dict[str, Any] = {}
    day_ci: dict[str, Any] = {}
    for split, mask in masks.items():
        if not mask.any():
            continue
        sq = np.stack([(preds[m][mask] - y[mask]) ** 2 for m in names])
        boots = bootstrap_rmse(sq, rng, n_boot)
        boots_day = bootstrap_rmse(sq, rng, n_boot, groups=sp.day[mask])
        member_rmse = np.sqrt(np.mean((ens_pred.member_mean[:, mask] - y[mask]) ** 2, axis=1))
        cover = float(np.mean((y[mask] >= lo90[mask]) & (y[mask] <= hi90[mask])))
        stability[split] = {
            "member_rmse_kwh": member_rmse.tolist(),
            "member_rmse_min": float(member_rmse.min()),
            "member_rmse_max": float(member_rmse.max()),
            "member_rmse_sd": float(member_rmse.std(ddof=1)) if member_rmse.size > 1 else 0.0,
            "pi90_coverage": cover,
            "pi90_mean_width_kwh": float(np.mean(hi90[mask] - lo90[mask])),
            "mono_violation_frac_1k": float(np.mean(mono.falls_1k[mask])),
            "mono_violation_frac_sweep": float(np.mean(mono.falls_sweep[mask])),
        }
        for k, name in enumerate(names):
            row = {
                "model": name,
                "split": split,
                **error_metrics(preds[name][mask], y[mask], mape_floor_kwh),
            }
            row["rmse_ci_low"], row["rmse_ci_high"] = np.quantile(boots[k], [0.025, 0.975])
            day_ci.setdefault(split, {})[name] = np.quantile(boots_day[k], [0.025, 0.975]).tolist()
            is_sciml = name == "sciml"
            row["member_rmse_sd"] = stability[split]["member_rmse_sd"] if is_sciml else np.nan
            row["pi90_coverage"] = cover if is_sciml else np.nan
            rows.append(row)
    table = pd.DataFrame(rows, columns=list(TABLE_COLUMNS))
    timings["metrics_s"] = time.perf_counter() - t0

    cold = pd.DataFrame(
        {
            "time_local_standard": pd.to_datetime(time_local[sp.cold]),
            "outdoor_temp_c": temp[sp.cold],
            "reference_kwh": y[sp.cold],
            **{name: preds[name][sp.cold] for name in names},
            "sciml_pi90_low": lo90[sp.cold],
            "sciml_pi90_high": hi90[sp.cold],
        }
    )
    csv_path = write_with(
        out / CSV_NAME, lambda p: table.to_csv(p, index=False, float_format="%.6g")
    )
    cold_path = write_with(
        out / COLD_CSV_NAME, lambda p: cold.to_csv(p, index=False, float_format="%.6g")
    )
    timings["total_s"] = time.perf_counter() - t_all

    summary = {
        "protocol": {
            "train": f"outdoor_temp_c >= {TRAIN_MIN_TEMP_C} degC",
            "cold_tail": f"outdoor_temp_c <= {COLD_TAIL_MAX_TEMP_C} degC",
            "sciml_validation": (
                f"train hours on every {VAL_EVERY_NTH_DAY}th calendar day (days since 1970 % "
                f"{VAL_EVERY_NTH_DAY} == 0); early stopping and grid selection only"
            ),
            "mape": f"mean |err|/reference over hours with reference > {mape_floor_kwh} kWh",
            "rmse_ci": f"paired bootstrap, {n_boot} resamples, hours i.i.d., 2.5/97.5 %",
            "rmse_ci_day_cluster": "same, resampling whole calendar days (in 'rmse_ci_day')",
            "pi90": "ensemble mean -/+ 1.645 sigma (eq. ens_var), lower end truncated at 0",
            "member_rmse_sd": "sample sd (ddof=1) of the five members' RMSE",
            "mono_violation_frac_1k": (
                "share of hours where some member's mean falls when the hour is 1 K colder"
            ),
            "mono_violation_frac_sweep": (
                f"share of hours where some member's mean falls over a {MONO_SWEEP_STEP_K:g} K "
                f"step while the hour is cooled from its own temperature to "
                f"{MONO_SWEEP_MIN_TEMP_C:g} degC (other covariates fixed, backbone recomputed)"
            ),
            "ml_clip": "pure-ML predictions clipped at 0",
        },
        "seed": int(seed),
        "versions": _versions(),
        "n_all": int(y.size),
        "n_train": int(sp.train.sum()),
        "n_fit": int(sp.fit.sum()),
        "n_val": int(sp.val.sum()),
        "n_cold_tail": int(sp.cold.sum()),
        "features": list(feats.names),
        "backbone": repr(f_of) if backbone is None else "custom (caller-supplied)",
        "calibration_gain": phys.gain,
        "physics_fitted": {"skipped": dict(phys.skipped), "info": json_ready(phys.info)},
        "sciml": {
            "grid": {k: list(v) for k, v in (DEFAULT_GRID if grid is None else grid).items()},
            "grid_results": grid_table,
            "chosen": dataclasses.asdict(best_cfg),
            "training": json_ready(dict(ens.provenance)),
            "stability": stability,
            "monotonicity": {
                "sweep_min_temp_c": mono.min_temp_c,
                "sweep_step_k": mono.step_k,
                "worst_member_drop_kwh": mono.worst_drop_kwh,
            },
        },
        "rmse_ci_day": day_ci,
        "table": json.loads(table.to_json(orient="records")),
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
    }
    text = json.dumps(json_ready(summary), indent=2, sort_keys=False)
    json_path = write_with(out / JSON_NAME, lambda p: Path(p).write_text(text, encoding="utf-8"))
    return ValidationResult(table, summary, csv_path, json_path, cold_path, cold)
