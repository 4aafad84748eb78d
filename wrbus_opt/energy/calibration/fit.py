"""Calibrate the energy level to a fleet's own consumption (``wrbus energy calibrate``).

Telemetry mode (:func:`calibrate_telemetry`): the dates of the telemetry are split (seeded)
into fit and held-out dates; on the fit rows the parameters the data identify
(:func:`identifiable`) are fitted by weighted least squares with CasADi + IPOPT (bounds: the
catalogue ranges); their interval is the union of the profile-likelihood interval
(:func:`profile_intervals`: row errors independent) and a seeded bootstrap over fit dates
(errors shared within a date: the weather, the day's loads); the held-out rows
report observed vs model kWh/km before and after, by temperature band. One-number mode
(:func:`calibrate_fleet_figure`): the level (``traction_scale`` and ``aux_power_kw`` by one
factor) is scaled so the model's kWh/km over a weather year equals the agency's figure; the
temperature response (cabin heating) is kept. The mathematics is in
``formulations/calibration.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from datetime import date
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from wrbus_opt.energy.calibration.rows import CALIBRATED, RowParts
from wrbus_opt.energy.physics.fit import IPOPT_OPTIONS
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import CATALOGUE, HEATER_FUEL_FIRED

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

#: A date counts as cold when its rows' mean ambient is below this [degC] (the heat pump's
#: reference temperature in the catalogue: below it the COP falls and heating dominates).
COLD_DAY_C = 5.0
#: Fit dates needed below :data:`COLD_DAY_C` to fit ``cabin_heat_scale``.
MIN_COLD_DATES = 3
#: ``aux_power_kw`` is fitted only when the rows' auxiliary hours per traction kWh vary by at
#: least this coefficient of variation (else it is collinear with ``traction_scale``).
MIN_AUX_CV = 0.05
#: Temperature bands of the report [degC]: edges between the bands.
BAND_EDGES_C = (-10.0, 0.0, 10.0)
#: Central share of the bootstrap distribution reported as the interval.
INTERVAL_LEVEL = 0.95


@dataclass(frozen=True)
class Identification:
    """Which of :data:`CALIBRATED` are fitted; ``reasons`` says why each fixed one is."""

    free: tuple[str, ...]
    reasons: Mapping[str, str]


def identifiable(parts: RowParts, days: np.ndarray, params: Parameters) -> Identification:
    """Decide which parameters the fit rows identify.

    ``cabin_heat_scale``: only with >= :data:`MIN_COLD_DATES` fit dates whose mean ambient is
    below :data:`COLD_DAY_C` and a non-zero modelled cabin energy, and never under fuel-fired
    heat (the battery then sees only the heater's parasitic load and the excess over its
    capacity). ``aux_power_kw``: only when ``H_r / T_r`` varies between rows by a coefficient of
    variation >= :data:`MIN_AUX_CV` (rows of one timetable at one speed cannot tell auxiliary
    power from traction). ``traction_scale`` is always fitted.
    """
    reasons: dict[str, str] = {}
    cold_dates = {d for d in set(days.tolist()) if parts.temp_c[days == d].mean() < COLD_DAY_C}
    if int(params.cabin_heater_mode) == HEATER_FUEL_FIRED:
        reasons["cabin_heat_scale"] = ("fuel-fired heat (cabin_heater_mode 2): the battery sees "
                                       "only the heater's parasitic load")  # fmt: skip
    elif len(cold_dates) < MIN_COLD_DATES or parts.cabin_kwh.sum() <= 0.0:
        reasons["cabin_heat_scale"] = (f"{len(cold_dates)} fit dates below {COLD_DAY_C:g} degC "
                                       f"(needs >= {MIN_COLD_DATES})")  # fmt: skip
    ratio = parts.aux_h / np.maximum(parts.traction_kwh, 1e-12)
    cv = float(ratio.std() / ratio.mean()) if ratio.mean() > 0 else 0.0
    if cv < MIN_AUX_CV:
        reasons["aux_power_kw"] = (f"auxiliary hours per traction kWh vary by CV {cv:.3f} < "
                                   f"{MIN_AUX_CV:g} between rows: not separable from "
                                   "traction_scale (held; traction_scale carries the level)")  # fmt: skip
    free = tuple(p for p in CALIBRATED if p not in reasons)
    return Identification(free, reasons)


class LeastSquares:
    """The weighted least-squares fit of the free parameters, built once (CasADi + IPOPT).

    Minimises ``sum_r w_r ((y_r - E_r(theta)) / km_r)^2 / sum_r w_r`` -- the squared error of
    each row's kWh/km, so errors are taken as relative (a day's load, traffic and driver scale
    its energy) -- over the free parameters ``theta`` within the catalogue ranges; ``w_r`` (a
    parameter of the NLP) is 1 for the point fit and the bootstrap multiplicity of the row's
    date for a resample.
    """

    def __init__(self, parts: RowParts, y_kwh: np.ndarray, fixed: Mapping[str, float],
                 free: tuple[str, ...]) -> None:  # fmt: skip
        self.free = free
        n = len(y_kwh)
        x = ca.SX.sym("theta", len(free))
        w = ca.SX.sym("w", n)
        val = {name: (x[free.index(name)] if name in free else float(fixed[name]))
               for name in CALIBRATED}  # fmt: skip
        pred = (val["traction_scale"] * ca.DM(parts.traction_kwh) - ca.DM(parts.regen_kwh)
                + val["cabin_heat_scale"] * ca.DM(parts.cabin_kwh)
                + val["aux_power_kw"] * ca.DM(parts.aux_h))  # fmt: skip
        resid = ca.DM(y_kwh) - pred
        per_km = resid / ca.DM(parts.km)
        objective = ca.dot(w, per_km * per_km) / ca.sum1(w)
        self.solver = ca.nlpsol("calibrate", "ipopt", {"x": x, "p": w, "f": objective},
                                IPOPT_OPTIONS)  # fmt: skip
        self.lbx = np.array([CATALOGUE[p].minimum for p in free])
        self.ubx = np.array([CATALOGUE[p].maximum for p in free])
        self.x0 = np.clip([float(fixed[p]) for p in free], self.lbx, self.ubx)

    def solve(self, weights: np.ndarray) -> tuple[dict[str, float], bool]:
        """Fitted free parameters and IPOPT's success flag."""
        sol = self.solver(x0=self.x0, p=weights, lbx=self.lbx, ubx=self.ubx)
        xs = np.clip(np.asarray(sol["x"], dtype=float).ravel(), self.lbx, self.ubx)
        ok = bool(self.solver.stats().get("success", False))
        return dict(zip(self.free, (float(v) for v in xs), strict=True)), ok


def profile_intervals(
    parts: RowParts, y_kwh: np.ndarray, values: Mapping[str, float], free: tuple[str, ...]
) -> dict[str, tuple[float, float]]:
    """Profile-likelihood intervals of the free parameters (independent Gaussian errors of each
    row's kWh/km, one variance).

    ``E_r`` is linear in the parameters, so the profile of the weighted sum of squares is a
    quadratic and its ``INTERVAL_LEVEL`` interval is ``theta_j +- t sqrt(s^2 [(X' W X)^-1]_jj)``
    with ``X`` the columns ``T, H, C`` of the free parameters, ``W = diag(1 / km^2)``,
    ``s^2 = sum_r ((y_r - E_r) / km_r)^2 / (N - P)`` and ``t`` the Student quantile with
    ``N - P`` degrees of freedom.
    """
    from scipy.special import stdtrit

    column = {"traction_scale": parts.traction_kwh, "aux_power_kw": parts.aux_h,
              "cabin_heat_scale": parts.cabin_kwh}  # fmt: skip
    x = np.column_stack([column[p] for p in free])
    w = 1.0 / parts.km**2
    resid = y_kwh - parts.energy_kwh(dict(values))
    dof = len(y_kwh) - len(free)
    if dof <= 0:
        return {p: (-np.inf, np.inf) for p in free}
    s2 = float(np.sum(w * resid * resid) / dof)
    cov = s2 * np.linalg.pinv(x.T @ (w[:, None] * x))
    q = float(stdtrit(dof, 0.5 + INTERVAL_LEVEL / 2.0))
    half = q * np.sqrt(np.maximum(np.diag(cov), 0.0))
    return {p: (values[p] - h, values[p] + h) for p, h in zip(free, half, strict=True)}


def split_dates(dates: list[date], holdout_share: float, seed: int) -> tuple[set, set]:
    """Seeded split of ``dates`` into (fit, held-out); ``round(share * n)`` held out, at least
    one of each when ``0 < share`` and there are >= 2 dates."""
    if not (0.0 <= holdout_share < 1.0):
        raise InputError("--holdout-share", None, f"expected 0 <= share < 1, got {holdout_share}")
    n = len(dates)
    n_hold = int(round(holdout_share * n))
    if holdout_share > 0.0:
        if n < 2:
            raise InputError("--holdout-share", None,
                             f"needs >= 2 telemetry dates to hold some out, got {n} "
                             "(use --holdout-share 0)")  # fmt: skip
        n_hold = min(max(n_hold, 1), n - 1)
    order = np.random.default_rng(seed).permutation(n)
    hold = {dates[i] for i in order[:n_hold]}
    return set(dates) - hold, hold


def band_names() -> list[str]:
    """Temperature band labels, coldest first (:data:`BAND_EDGES_C`)."""
    edges = BAND_EDGES_C
    inner = [f"{a:g} .. {b:g}" for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return [f"< {edges[0]:g}", *inner, f">= {edges[-1]:g}"]


def band_labels(temp_c: np.ndarray) -> np.ndarray:
    """Temperature band label of each value (:data:`BAND_EDGES_C`)."""
    idx = np.searchsorted(BAND_EDGES_C, temp_c, side="right")
    return np.array(band_names(), dtype=object)[idx]


def _ratio(a: np.ndarray, km: np.ndarray) -> float | None:
    return float(a.sum() / km.sum()) if km.sum() > 0 else None


def mape_pct(model: np.ndarray, obs: np.ndarray) -> float | None:
    """Unweighted mean absolute percentage error of rows with ``obs > 0`` [%]:
    ``100 mean_r |model_r - obs_r| / obs_r`` (None without such rows).

    Every row counts alike, so a row of a few km (a partial day: small ``obs``, a large ratio)
    can dominate it; :func:`wape_pct` is the headline error.
    """
    ok = obs > 0
    return float(np.mean(np.abs(model[ok] - obs[ok]) / obs[ok]) * 100.0) if ok.any() else None


def wape_pct(model: np.ndarray, obs: np.ndarray) -> float | None:
    """Weighted absolute percentage error [%]: ``100 sum_r |model_r - obs_r| / sum_r |obs_r|``
    over rows' kWh (None when ``sum_r |obs_r| = 0``, e.g. no rows).

    It equals the km-weighted mean of the rows' absolute kWh/km error divided by the observed
    kWh/km over the same rows, so a row weighs by its energy, and a row of a few km cannot
    dominate it. ``formulations/calibration.md``, "Report on the held-out dates".
    """
    model, obs = np.asarray(model, dtype=float), np.asarray(obs, dtype=float)
    total = float(np.abs(obs).sum())
    return float(np.abs(model - obs).sum() / total * 100.0) if total > 0 else None


def bands_table(temp_c: np.ndarray, km: np.ndarray, observed: np.ndarray | None,
                before: np.ndarray, after: np.ndarray,
                heldout: bool = False) -> list[dict[str, Any]]:  # fmt: skip
    """Rows per temperature band: kWh/km observed (None without), model before and after.

    With ``observed``: ``mape_before_pct`` / ``mape_after_pct`` (:func:`mape_pct`) and
    ``wape_before_pct`` / ``wape_after_pct`` (:func:`wape_pct`) of the band's rows. Every row
    has ``heldout_wape_pct`` (and ``heldout_wape_before_pct``): the WAPE when the rows are
    held-out rows (``heldout``), else None (no held-out rows: one number, or
    ``--holdout-share 0``).
    """
    labels = band_labels(temp_c)
    out = []
    for lab in band_names():
        m = labels == lab
        if not m.any():
            continue
        row = {"band_c": lab, "n_rows": int(m.sum()), "km": float(km[m].sum()),
               "mean_ambient_c": float(np.average(temp_c[m], weights=km[m])),
               "kwh_per_km_observed": None if observed is None else _ratio(observed[m], km[m]),
               "kwh_per_km_model_before": _ratio(before[m], km[m]),
               "kwh_per_km_model_after": _ratio(after[m], km[m])}  # fmt: skip
        if observed is not None:
            row["mape_before_pct"] = mape_pct(before[m], observed[m])
            row["mape_after_pct"] = mape_pct(after[m], observed[m])
            row["wape_before_pct"] = wape_pct(before[m], observed[m])
            row["wape_after_pct"] = wape_pct(after[m], observed[m])
        held = heldout and observed is not None
        row["heldout_wape_pct"] = row["wape_after_pct"] if held else None
        row["heldout_wape_before_pct"] = row["wape_before_pct"] if held else None
        out.append(row)
    return out


def current_values(params: Parameters) -> dict[str, float]:
    """The instance's current values of :data:`CALIBRATED`."""
    return {p: float(getattr(params, p)) for p in CALIBRATED}


def calibrate_telemetry(
    parts: RowParts, y_kwh: np.ndarray, days: np.ndarray, params: Parameters,
    holdout_share: float, seed: int, n_bootstrap: int,
) -> dict[str, Any]:  # fmt: skip
    """Fit, bootstrap and held-out report of telemetry rows (see the module docstring).

    Returns the ``calibration.json`` body without provenance: ``parameters`` (value, interval,
    fitted, reason), ``kwh_per_km_observed`` / ``_model_before`` / ``_model_after``,
    ``heldout_wape_pct`` (:func:`wape_pct`, the headline error) and ``heldout_mape_pct``
    (:func:`mape_pct`) on the held-out rows (None with ``holdout_share`` 0, and
    ``heldout_none_reason`` says so), ``bands`` (held-out rows by temperature band),
    ``fit`` (the same on the fit rows), ``n_rows``, the split.
    """
    dates = sorted(set(days.tolist()))
    fit_dates, hold_dates = split_dates(dates, holdout_share, seed)
    fit_rows = np.array([d in fit_dates for d in days])
    hold_rows = ~fit_rows
    if not set(days[fit_rows].tolist()).isdisjoint(days[hold_rows].tolist()):
        raise AssertionError("fit and held-out dates overlap")  # the split is by date
    fit_parts = parts.subset(np.flatnonzero(fit_rows))
    ident = identifiable(fit_parts, days[fit_rows], params)
    before_vals = current_values(params)
    ls = LeastSquares(fit_parts, y_kwh[fit_rows], before_vals, ident.free)
    point, ok = ls.solve(np.ones(int(fit_rows.sum())))
    if not ok:
        raise InputError("calibrate", None, "IPOPT did not converge on the fit rows")
    after_vals = before_vals | point
    fit_days = days[fit_rows]
    fit_date_list = sorted(fit_dates)
    rng = np.random.default_rng(seed + 1)
    draws: dict[str, list[float]] = {p: [] for p in ident.free}
    for _ in range(int(n_bootstrap)):
        pick = rng.integers(0, len(fit_date_list), len(fit_date_list))
        counts = np.bincount(pick, minlength=len(fit_date_list))
        mult = dict(zip(fit_date_list, counts, strict=True))
        w = np.array([mult[d] for d in fit_days], dtype=float)
        vals, _ = ls.solve(w)
        for p in ident.free:
            draws[p].append(vals[p])
    lo_q, hi_q = (1.0 - INTERVAL_LEVEL) / 2.0, 1.0 - (1.0 - INTERVAL_LEVEL) / 2.0
    profile = profile_intervals(fit_parts, y_kwh[fit_rows], after_vals, ident.free)
    parameters: dict[str, Any] = {}
    for p in CALIBRATED:
        entry: dict[str, Any] = {"value": after_vals[p], "before": before_vals[p],
                                 "unit": CATALOGUE[p].unit, "fitted": p in ident.free}  # fmt: skip
        if p in ident.free:
            spec = CATALOGUE[p]
            prof = [max(profile[p][0], spec.minimum), min(profile[p][1], spec.maximum)]
            entry["interval_profile"] = prof
            lo, hi = prof
            if n_bootstrap > 1:
                d = np.asarray(draws[p])
                boot = [float(np.quantile(d, lo_q)), float(np.quantile(d, hi_q))]
                entry["interval_bootstrap"] = boot
                entry["bootstrap_sd"] = float(d.std(ddof=1))
                lo, hi = min(lo, boot[0]), max(hi, boot[1])
            entry["interval"] = [float(lo), float(hi)]
        else:
            entry["interval"] = None
            entry["reason"] = ident.reasons[p]
        parameters[p] = entry
    before = parts.energy_kwh(before_vals)
    after = parts.energy_kwh(after_vals)
    held = bool(hold_rows.any())
    ev = hold_rows if held else fit_rows
    km = parts.km

    def on_heldout(error: Any, model: np.ndarray) -> float | None:
        return error(model[hold_rows], y_kwh[hold_rows]) if held else None

    return {
        "parameters": parameters,
        "kwh_per_km_observed": _ratio(y_kwh[ev], km[ev]),
        "kwh_per_km_model_before": _ratio(before[ev], km[ev]),
        "kwh_per_km_model_after": _ratio(after[ev], km[ev]),
        "heldout_wape_pct": on_heldout(wape_pct, after),
        "heldout_wape_before_pct": on_heldout(wape_pct, before),
        "heldout_mape_pct": on_heldout(mape_pct, after),
        "heldout_mape_before_pct": on_heldout(mape_pct, before),
        "heldout_none_reason": None if held else "--holdout-share 0: every date is a fit date",
        "evaluated_on": "held-out dates" if held else "fit dates (--holdout-share 0)",
        "bands": bands_table(parts.temp_c[ev], km[ev], y_kwh[ev], before[ev], after[ev], held),
        "fit": {
            "kwh_per_km_observed": _ratio(y_kwh[fit_rows], km[fit_rows]),
            "kwh_per_km_model_before": _ratio(before[fit_rows], km[fit_rows]),
            "kwh_per_km_model_after": _ratio(after[fit_rows], km[fit_rows]),
            "mape_after_pct": mape_pct(after[fit_rows], y_kwh[fit_rows]),
            "wape_after_pct": wape_pct(after[fit_rows], y_kwh[fit_rows]),
        },
        "n_rows": int(len(y_kwh)),
        "n_rows_fit": int(fit_rows.sum()),
        "n_rows_heldout": int(hold_rows.sum()),
        "fit_dates": [d.isoformat() for d in sorted(fit_dates)],
        "heldout_dates": [d.isoformat() for d in sorted(hold_dates)],
        "holdout_share": float(holdout_share),
        "n_bootstrap": int(n_bootstrap),
        "interval_level": INTERVAL_LEVEL,
        "seed": int(seed),
    }


def calibrate_fleet_figure(
    parts: RowParts, params: Parameters, kwh_per_km: float, includes_non_operating: bool
) -> dict[str, Any]:
    """Scale the level to one annual fleet figure (one row per day of the period in ``parts``).

    The figure is battery kWh out per km of operated blocks; with ``includes_non_operating`` it
    is energy at the charger (grid side), and the model's battery energy is divided by
    ``charging_efficiency`` before comparing (the only non-operating energy modelled). The
    factor ``k`` solves ``sum_d [k (s T_d + P H_d) - R_d + c C_d] = x_b sum_d km_d`` with
    ``x_b`` the battery-side figure; then ``traction_scale = k s``, ``aux_power_kw = k P``.
    """
    if not (np.isfinite(kwh_per_km) and 0.0 < kwh_per_km <= 10.0):
        raise InputError("--fleet-kwh-per-km", None, f"expected 0 < X <= 10, got {kwh_per_km}")
    eta_c = float(params.charging_efficiency) if includes_non_operating else 1.0
    target = kwh_per_km * eta_c
    before_vals = current_values(params)
    s, p_aux = before_vals["traction_scale"], before_vals["aux_power_kw"]
    level = s * parts.traction_kwh.sum() + p_aux * parts.aux_h.sum()
    rest = before_vals["cabin_heat_scale"] * parts.cabin_kwh.sum() - parts.regen_kwh.sum()
    k = (target * parts.km.sum() - rest) / level
    after_vals = before_vals | {"traction_scale": k * s, "aux_power_kw": k * p_aux}
    for name in ("traction_scale", "aux_power_kw"):
        spec = CATALOGUE[name]
        if not spec.minimum <= after_vals[name] <= spec.maximum:
            raise InputError("--fleet-kwh-per-km", None,
                             f"{kwh_per_km:g} kWh/km needs {name} = {after_vals[name]:.3g}, "
                             f"outside [{spec.minimum:g}, {spec.maximum:g}]")  # fmt: skip
    before = parts.energy_kwh(before_vals) / eta_c
    after = parts.energy_kwh(after_vals) / eta_c
    reason = "one number: the level factor k is exact (no sampling uncertainty)"
    parameters = {
        p: {"value": after_vals[p], "before": before_vals[p], "unit": CATALOGUE[p].unit,
            "fitted": p != "cabin_heat_scale", "interval": None,
            "reason": reason if p != "cabin_heat_scale" else
            "kept: one annual figure carries no temperature response"}
        for p in CALIBRATED
    }  # fmt: skip
    return {
        "parameters": parameters,
        "level_factor": float(k),
        "kwh_per_km_observed": float(kwh_per_km),
        "kwh_per_km_model_before": _ratio(before, parts.km),
        "kwh_per_km_model_after": _ratio(after, parts.km),
        "heldout_wape_pct": None,
        "heldout_wape_before_pct": None,
        "heldout_mape_pct": None,
        "heldout_none_reason": "one number: nothing to hold out",
        "evaluated_on": "every complete day of the period (one number: nothing to hold out)",
        "includes_non_operating": bool(includes_non_operating),
        "figure_basis": ("energy at the charger per km (model battery energy / "
                         f"charging_efficiency {eta_c:g})" if includes_non_operating
                         else "battery kWh out per km"),  # fmt: skip
        "bands": bands_table(parts.temp_c, parts.km, None, before, after),
        "n_rows": 1,
        "n_days": int(len(parts.km)),
    }
