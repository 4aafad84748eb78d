"""Fit the physical cabin parameters to a reference heating series (CasADi + IPOPT).

The lumped demand of paper eq. ``hvac_demand`` is fitted by nonlinear least squares to an
hourly thermal reference (e.g. the EnergyPlus cabin): envelope conductance ``UA``, base
infiltration ``ACH`` and, optionally, the occupant sensible gain ``q_occ`` (an occupant-gain
scale, expressed as the catalogue parameter ``occupant_sensible_w``). Bounds are the catalogue
ranges. The positive part ``[x]_+`` is smoothed as ``(x + sqrt(x^2 + eps^2)) / 2`` so IPOPT sees
a twice-differentiable problem.

The COP curve (paper eq. ``cop``) is **not identifiable** from a thermal reference: thermal
demand does not depend on how the heat is produced. :func:`fit_cop` fits it separately to an
electric-energy reference ``e_h = Q_h / COP(T_h)`` when one is available (``COP_ref``,
``kappa`` and ``COP_min``; ``T_ref`` is held fixed because ``COP_ref - kappa (T_ref - T)`` only
identifies an intercept and a slope).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from wrbus_opt.energy.physics.cabin import cabin_demand_kw, cabin_heat_balance_kw, cabin_volume_m3
from wrbus_opt.energy.physics.traction import air_density_kg_m3
from wrbus_opt.errors import InputError
from wrbus_opt.parameters import CATALOGUE, replace_parameters

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

#: Smoothing width of the positive part [kW]; far below any demand worth fitting.
SMOOTH_EPS_KW = 1e-3

IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-10,
    "ipopt.max_iter": 500,
}

THERMAL_NAMES = ("cabin_ua_kw_per_k", "infiltration_base_ach")
OCCUPANT_NAME = "occupant_sensible_w"
COP_NAMES = ("cop_ref", "cop_slope_per_k", "cop_min")


@dataclass(frozen=True)
class FittedCabin:
    """Result of :func:`fit_cabin` (or :func:`fit_cop`).

    Attributes
    ----------
    values : Mapping[str, float]
        Fitted catalogue parameters by name (units of the catalogue).
    objective : float [kWh^2]
        Mean squared residual at the solution.
    status : str
        IPOPT return status (``"Solve_Succeeded"`` on success).
    iterations : int
    success : bool
    """

    values: Mapping[str, float]
    objective: float
    status: str
    iterations: int
    success: bool

    def apply(self, params: Parameters) -> Any:
        """``params`` with the fitted values substituted (validated)."""
        return replace_parameters(params, **dict(self.values))


FittedCop = FittedCabin


def _smooth_pos(x: Any) -> Any:
    return 0.5 * (x + ca.sqrt(x * x + SMOOTH_EPS_KW**2))


def _smooth_max(a: Any, b: Any) -> Any:
    return b + _smooth_pos(a - b)


def _check_series(**arrays: np.ndarray) -> int:
    n = None
    for name, arr in arrays.items():
        if arr.ndim != 1 or not np.all(np.isfinite(arr)):
            raise InputError("fit", name, "expected a 1-D finite array (drop missing hours first)")
        if n is not None and len(arr) != n:
            raise InputError("fit", name, f"length {len(arr)} differs from {n}")
        n = len(arr)
    if not n:
        raise InputError("fit", "temp_c", "empty reference series")
    return n


def _solve(
    x: Any, objective: Any, x0: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, names: tuple
) -> FittedCabin:
    solver = ca.nlpsol("fit", "ipopt", {"x": x, "f": objective}, IPOPT_OPTIONS)
    sol = solver(x0=x0, lbx=lbx, ubx=ubx)
    stats = solver.stats()
    xs = np.asarray(sol["x"], dtype=float).ravel()
    xs = np.clip(xs, lbx, ubx)
    return FittedCabin(
        values=MappingProxyType({n: float(v) for n, v in zip(names, xs, strict=True)}),
        objective=float(sol["f"]),
        status=str(stats.get("return_status", "")),
        iterations=int(stats.get("iter_count", -1)),
        success=bool(stats.get("success", False)),
    )


def fit_cabin(
    temp_c: np.ndarray,
    y_kwh: np.ndarray,
    params: Parameters,
    stops_per_hour: np.ndarray | float | None = None,
    occupants: np.ndarray | float | None = None,
    fit_occupant_gain: bool = False,
) -> FittedCabin:
    """Least-squares fit of ``UA``, base ``ACH`` (and ``q_occ``) to an hourly thermal reference.

    Parameters
    ----------
    temp_c : numpy.ndarray (H,) [degC]
        Hourly outdoor temperature.
    y_kwh : numpy.ndarray (H,) [kWh thermal per hour]
        Reference heating energy.
    params : Parameters
        Nominal parameters (start point; every other cabin constant is held).
    stops_per_hour, occupants : numpy.ndarray (H,) or float or None
        Schedule of the reference cabin (as in
        :func:`~wrbus_opt.energy.physics.model.physics_cabin_hourly_kwh`; ``None`` = the catalogue's
        ``reference_stops_per_hour``, ``occupants``).
    fit_occupant_gain : bool
        Also fit ``occupant_sensible_w``.

    Returns
    -------
    FittedCabin
        ``values`` keyed by catalogue name.

    Notes
    -----
    Minimises ``(1/H) sum_h ([UA dT_h + m_dot_h c_p dT_h - N_h q_occ]_+ - y_h)^2`` with
    ``m_dot_h = rho_h (ACH V + V_door n_h) / 3600``.
    """
    temp = np.asarray(temp_c, dtype=float)
    y = np.asarray(y_kwh, dtype=float)
    n = _check_series(temp_c=temp, y_kwh=y)
    if stops_per_hour is None:
        stops_per_hour = params.reference_stops_per_hour
    stops = np.broadcast_to(np.asarray(stops_per_hour, dtype=float), (n,))
    occ = np.broadcast_to(
        np.asarray(params.occupants if occupants is None else occupants, dtype=float), (n,)
    )
    names = THERMAL_NAMES + ((OCCUPANT_NAME,) if fit_occupant_gain else ())
    x = ca.SX.sym("x", len(names))
    ua, ach = x[0], x[1]
    q_occ = x[2] if fit_occupant_gain else params.occupant_sensible_w
    rho = ca.DM(air_density_kg_m3(temp, params.air_pressure_pa))
    door_m3_h = ca.DM(params.door_exchange_m3_per_stop * stops)
    m_dot = rho * (ach * cabin_volume_m3(params) + door_m3_h) / 3600.0
    balance = cabin_heat_balance_kw(
        ca.DM(temp),
        params.cabin_setpoint_c,
        ua,
        m_dot,
        params.air_cp_kj_per_kg_k,
        ca.DM(occ),
        q_occ,
    )
    resid = _smooth_pos(balance) - y
    objective = ca.sumsqr(resid) / n
    x0 = np.array([getattr(params, nm) for nm in names], dtype=float)
    lbx = np.array([CATALOGUE[nm].minimum for nm in names])
    ubx = np.array([CATALOGUE[nm].maximum for nm in names])
    return _solve(x, objective, np.clip(x0, lbx, ubx), lbx, ubx, names)


def fit_cop(
    temp_c: np.ndarray, q_kwh: np.ndarray, e_kwh: np.ndarray, params: Parameters
) -> FittedCabin:
    """Fit ``COP_ref``, ``kappa`` and ``COP_min`` to an electric heat-pump reference.

    Parameters
    ----------
    temp_c : numpy.ndarray (H,) [degC]
    q_kwh : numpy.ndarray (H,) [kWh thermal]
        Heat delivered by the heat pump in each hour.
    e_kwh : numpy.ndarray (H,) [kWh electric]
        Electric energy drawn for it.
    params : Parameters
        Start point and the fixed ``cop_ref_temp_c``.

    Returns
    -------
    FittedCabin
        ``values`` with ``cop_ref``, ``cop_slope_per_k``, ``cop_min``.

    Notes
    -----
    Minimises ``(1/H) sum_h (q_h / COP(T_h) - e_h)^2`` with the ``max`` of eq. ``cop``
    smoothed. ``COP_min`` is only identified when some hours are cold enough for the clip to
    bind; ``kappa`` only when some hours lie between the clip and ``T_ref``.
    """
    temp = np.asarray(temp_c, dtype=float)
    q = np.asarray(q_kwh, dtype=float)
    e = np.asarray(e_kwh, dtype=float)
    n = _check_series(temp_c=temp, q_kwh=q, e_kwh=e)
    x = ca.SX.sym("x", 3)
    below_k = ca.DM(np.maximum(params.cop_ref_temp_c - temp, 0.0))
    cop_h = _smooth_max(x[0] - x[1] * below_k, x[2])
    objective = ca.sumsqr(ca.DM(q) / cop_h - ca.DM(e)) / n
    x0 = np.array([getattr(params, nm) for nm in COP_NAMES], dtype=float)
    lbx = np.array([CATALOGUE[nm].minimum for nm in COP_NAMES])
    ubx = np.array([CATALOGUE[nm].maximum for nm in COP_NAMES])
    return _solve(x, objective, np.clip(x0, lbx, ubx), lbx, ubx, COP_NAMES)


@dataclass(frozen=True)
class FittedPhysicsModel:
    """:class:`~wrbus_opt.energy.physics.model.EnergyModel` of the fitted lumped cabin.

    The factor of hour ``h`` is the fitted reference-cabin demand over the nominal one,
    ``Q_fit(T_h) / Q_nom(T_h)`` (1 where the nominal demand is zero), evaluated for the
    stationary reference cabin with ``stops_per_hour`` and ``occupants``. The variance is 0.

    Attributes
    ----------
    params : Parameters
        Nominal parameters (what ``leg_energy`` is called with).
    fitted : FittedCabin
    stops_per_hour, occupants : float or None
        Reference-cabin schedule used for the ratio (``None`` = the catalogue's
        ``reference_stops_per_hour`` and ``occupants`` of ``params``).
    name : str
    """

    params: Parameters
    fitted: FittedCabin
    stops_per_hour: float | None = None
    occupants: float | None = None
    name: str = "fitted-physics"

    @property
    def n_members(self) -> int:
        """One member."""
        return 1

    def cabin_factor(
        self,
        temp_c: np.ndarray,
        rh_pct: np.ndarray,
        wind_ms: np.ndarray,
        hour_local: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(Q_fit / Q_nom)[None, :]`` and zeros, shape (1, H)."""
        temp = np.asarray(temp_c, dtype=float)
        occ = self.params.occupants if self.occupants is None else self.occupants
        stops = (
            self.params.reference_stops_per_hour
            if self.stops_per_hour is None
            else (self.stops_per_hour)
        )
        nominal = cabin_demand_kw(temp, self.params, stops, occ)
        fitted = cabin_demand_kw(temp, self.fitted.apply(self.params), stops, occ)
        ratio = np.divide(fitted, nominal, out=np.ones_like(nominal), where=nominal > 0.0)
        return ratio[None, :], np.zeros((1, temp.shape[-1]))
