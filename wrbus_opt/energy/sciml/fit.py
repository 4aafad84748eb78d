"""Fit a Sci-ML ensemble (:func:`fit_sciml`: ``n_members`` members with fixed seeds, see
:mod:`wrbus_opt.energy.sciml.train`) and select its hyperparameters on validation rows
(:func:`select_hyperparameters`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wrbus_opt.energy.sciml.ensemble import SciMLEnsemble
from wrbus_opt.energy.sciml.features import FeatureSet
from wrbus_opt.energy.sciml.net import SciMLConfig, make_net
from wrbus_opt.energy.sciml.train import (
    deterministic_torch,
    train_member,
    training_data,
    training_environment,
)
from wrbus_opt.errors import InputError


def fit_sciml(
    features: FeatureSet,
    f_kwh: np.ndarray,
    f_pert_kwh: np.ndarray,
    y_kwh: np.ndarray,
    fit_mask: np.ndarray,
    val_mask: np.ndarray,
    config: SciMLConfig,
) -> SciMLEnsemble:
    """Train ``config.n_members`` members on ``fit_mask`` rows, early-stopped on ``val_mask``.

    Parameters
    ----------
    features : FeatureSet
        Covariates of all N rows (scaling fitted on the training rows).
    f_kwh, f_pert_kwh : numpy.ndarray [kWh]
        (N,) backbone at ``T`` and at ``min(T, T_set) - config.mono_eps_k``.
    y_kwh : numpy.ndarray [kWh]
        (N,) reference heating energy.
    fit_mask, val_mask : numpy.ndarray of bool
        Disjoint training and early-stopping rows.
    """
    fit_mask = np.asarray(fit_mask, bool)
    val_mask = np.asarray(val_mask, bool)
    if (fit_mask & val_mask).any() or not fit_mask.any() or not val_mask.any():
        raise InputError("fit_sciml", "masks", "need disjoint, non-empty fit and val rows")
    tr = training_data(features.z[fit_mask], f_kwh[fit_mask], f_pert_kwh[fit_mask], y_kwh[fit_mask])
    va = training_data(features.z[val_mask], f_kwh[val_mask], f_pert_kwh[val_mask], y_kwh[val_mask])
    shift = config.mono_eps_k * features.delta_scale
    seeds = tuple(config.seed + m for m in range(config.n_members))
    nets, record = [], []
    with deterministic_torch():
        environment = training_environment(config.seed)
        for s in seeds:
            fit = train_member(tr, va, config, s, features.delta_index, shift)
            net = make_net(features.z.shape[1], config, features.delta_index)
            net.load_state_dict(fit.state)
            net.eval()
            nets.append(net)
            record.append(
                {
                    "seed": s,
                    "best_epoch": fit.best_epoch,
                    "epochs_run": fit.epochs_run,
                    "best_val_nll": fit.best_val_nll,
                }
            )
    prov = {
        "n_fit": int(fit_mask.sum()),
        "n_val": int(val_mask.sum()),
        "members": record,
        "training": environment,
    }
    return SciMLEnsemble(config, features.scaling, tuple(nets), seeds, prov)


def select_hyperparameters(
    features: FeatureSet,
    f_kwh: np.ndarray,
    f_pert_kwh: np.ndarray,
    y_kwh: np.ndarray,
    fit_mask: np.ndarray,
    val_mask: np.ndarray,
    base: SciMLConfig,
    grid: Sequence[Mapping[str, Any]],
) -> tuple[SciMLConfig, list[dict[str, Any]]]:
    """Pick the grid point with the lowest validation RMSE of a single member (seed
    ``base.seed``).

    The validation rows must lie inside the training support (the caller's responsibility:
    ``T >= -2 degC`` in the validation protocol); the cold tail is never used.

    Returns
    -------
    best : SciMLConfig
        ``base`` with the winning grid values (``n_members`` of ``base``).
    table : list of dict
        Per grid point: its values, ``val_rmse_kwh``, ``val_nll``, ``best_epoch``.
    """
    if not grid:
        return base, []
    table = []
    for point in grid:
        cfg = dataclasses.replace(base, n_members=1, **dict(point))
        ens = fit_sciml(features, f_kwh, f_pert_kwh, y_kwh, fit_mask, val_mask, cfg)
        pred = ens.predict(features.z[val_mask], f_kwh[val_mask])
        rmse = float(np.sqrt(np.mean((pred.mean - y_kwh[val_mask]) ** 2)))
        member = ens.provenance["members"][0]
        table.append(
            {
                **dict(point),
                "val_rmse_kwh": rmse,
                "val_nll": member["best_val_nll"],
                "best_epoch": member["best_epoch"],
            }
        )
    best = min(range(len(grid)), key=lambda i: (table[i]["val_rmse_kwh"], i))
    return dataclasses.replace(base, **dict(grid[best])), table
