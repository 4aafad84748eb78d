"""Per-day tables of the batched leg-energy paths: one row per weather realisation.

A leg's energy depends on a realisation (forecast offset ``o_r``, ensemble member ``m_r``)
only through its hour's temperature ``T_h + o_r`` and the member's cabin factor; per
(realisation, hour) the air density, drag constant, COP, factor and factor sd form small
``(R, H)`` float64 tables (:func:`day_tables`, :class:`DayTables`) that the float32 batch
(:mod:`wrbus_opt.energy.physics.batch`), its factored form (:mod:`wrbus_opt.energy.physics.affine`) and the
compiled trip-moment loops (:mod:`wrbus_opt.energy.physics.moments`) read. The arithmetic is the
reference's (:func:`~wrbus_opt.energy.physics.legs.leg_energy`), hour by hour.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from wrbus_opt.energy.physics.legs import DayWeather, member_factor
from wrbus_opt.energy.physics.model import EnergyModel
from wrbus_opt.errors import InputError

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters

#: |z| beyond which the heater's smoothed slope ``Phi(z)`` is taken as exactly 0 or 1
#: (``Phi(-10) < 1e-23``: far below float32 resolution of any leg energy).
NDTR_SATURATION = 10.0


def _batch_factors(
    model: EnergyModel,
    weather: DayWeather,
    temp_rh: np.ndarray,
    offs: np.ndarray,
    members: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Factor mean and sd ``(R, H)`` per realisation (one model call per distinct offset)."""
    fac = np.empty_like(temp_rh)
    sd = np.empty_like(temp_rh)
    done: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    for r in range(len(temp_rh)):
        key = float(offs[r])
        if key not in done:
            mean, var = model.cabin_factor(
                temp_rh[r], weather.rh_pct, weather.wind_ms, weather.hour_start_local
            )
            done[key] = (np.asarray(mean, dtype=float), np.asarray(var, dtype=float))
        mean, var = done[key]
        f, v = member_factor(model, weather, mean, var, int(members[r]))
        fac[r], sd[r] = f, np.sqrt(v)
    return fac, sd


def day_tables(
    weather: DayWeather,
    params: Parameters,
    model: EnergyModel,
    offs: np.ndarray,
    members: np.ndarray,
) -> tuple[np.ndarray, dict[str, np.ndarray], bool]:
    """Per (realisation, hour) float64 tables ``(R, H)`` of the batched paths.

    Returns the temperatures, the tables (``k`` drag constant, ``a = UA dT``,
    ``b = rho c_p dT / 3600``, factor ``f``, ``icop = 1/COP``, ``g = f/COP``, factor sd ``sd``,
    ``sdf = sd/COP``) and whether any factor sd is positive.
    """
    from wrbus_opt.energy.physics.cabin import cop_from_params
    from wrbus_opt.energy.physics.traction import air_density_kg_m3

    temp_rh = weather.temp_c[None, :] + offs[:, None]
    factor_rh, sd_rh = _batch_factors(model, weather, temp_rh, offs, members)
    scale = float(params.cabin_heat_scale)  # calibration multiplier on the model's factor
    factor_rh, sd_rh = factor_rh * scale, sd_rh * scale
    if not (np.all(np.isfinite(factor_rh)) and np.all(np.isfinite(sd_rh))):
        raise InputError(f"model {model.name!r}", "cabin_factor", "non-finite factor or var < 0")
    rho_rh = air_density_kg_m3(temp_rh, params.air_pressure_pa)
    dt_rh = params.cabin_setpoint_c - temp_rh
    icop_rh = 1.0 / cop_from_params(temp_rh, params)
    tabs = {
        "k": 0.5 * rho_rh * (params.frontal_area_m2 * params.drag_coefficient),
        "a": params.cabin_ua_kw_per_k * dt_rh,
        "b": rho_rh * params.air_cp_kj_per_kg_k * dt_rh / 3600.0,
        "f": factor_rh,
        "icop": icop_rh,
        "g": factor_rh * icop_rh,
        "sd": sd_rh,
        "sdf": sd_rh * icop_rh,
    }
    return temp_rh, tabs, bool(np.any(sd_rh > 0.0))


def check_realisations(temp_offset_c: Any, member: Any) -> tuple[np.ndarray, np.ndarray]:
    """Offsets ``(R,)`` float [K] and members ``(R,)`` int of ``R`` realisations, checked."""
    offs = np.asarray(temp_offset_c, dtype=float).reshape(-1)
    members = np.asarray(member, dtype=np.int64).reshape(-1)
    if offs.shape != members.shape:
        raise InputError("member", None, f"expected shape {offs.shape}, got {members.shape}")
    if not np.all(np.isfinite(offs)):
        raise InputError("temp_offset_c", None, "expected finite offsets")
    return offs, members


@dataclass(frozen=True, eq=False)
class DayTables:
    """Per (hour, realisation) tables of one day (:func:`day_tables`).

    Attributes
    ----------
    temp_offset_c : numpy.ndarray (R,) [K]
    member : numpy.ndarray (R,) int
    temp_rh : numpy.ndarray (R, H) [degC]
    tabs : dict of str to numpy.ndarray (R, H) float64
        ``k, a, b, f, icop, g, sd, sdf`` (see ``day_tables``).
    with_sd : bool
        Any factor sd is positive.
    """

    temp_offset_c: np.ndarray
    member: np.ndarray
    temp_rh: np.ndarray
    tabs: dict[str, np.ndarray]
    with_sd: bool

    @property
    def n_realisations(self) -> int:
        return len(self.temp_offset_c)

    def rows(self, r0: int, r1: int) -> DayTables:
        """The tables of realisations ``r0 .. r1 - 1``."""
        return DayTables(self.temp_offset_c[r0:r1], self.member[r0:r1], self.temp_rh[r0:r1],
                         {k: v[r0:r1] for k, v in self.tabs.items()}, self.with_sd)  # fmt: skip


def check_tables(tables: DayTables, weather: DayWeather, what: str) -> None:
    """The compiled loops index the tables by the weather's hours: their shapes must agree."""
    shape = np.shape(tables.tabs["k"])
    if len(shape) != 2 or shape[1] != weather.hours or shape[0] != tables.n_realisations:
        raise InputError(what, "tables", f"expected (R, {weather.hours}) tables of this day's "
                         f"weather, got {shape}")  # fmt: skip


def make_day_tables(
    weather: DayWeather,
    params: Parameters,
    model: EnergyModel,
    temp_offset_c: np.ndarray,
    member: np.ndarray,
) -> DayTables:
    """:class:`DayTables` of the realisations ``(temp_offset_c[r], member[r])``."""
    offs, members = check_realisations(temp_offset_c, member)
    temp_rh, tabs, with_sd = day_tables(weather, params, model, offs, members)
    return DayTables(offs, members, temp_rh, tabs, with_sd)
