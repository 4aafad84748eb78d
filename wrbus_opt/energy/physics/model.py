"""The cabin-energy model interface and the physics-only models.

Every cabin model (physics only, calibrated gain, CasADi-fitted physics, the Sci-ML ensemble)
is an :class:`EnergyModel`: per weather hour and ensemble member it returns a multiplicative
factor on the physics cabin thermal demand (paper eq. ``hvac_demand``) and the variance of that
factor. Traction is never learned.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from wrbus_opt.energy.physics.cabin import cabin_demand_kw
from wrbus_opt.errors import InputError

if TYPE_CHECKING:
    from wrbus_opt.parameters import Parameters


@runtime_checkable
class EnergyModel(Protocol):
    """A cabin correction: factor on the physics thermal demand, per member and hour."""

    @property
    def name(self) -> str:
        """Short label used in reports."""
        ...

    @property
    def n_members(self) -> int:
        """Number of ensemble members ``M`` (1 for physics models)."""
        ...

    def cabin_factor(
        self,
        temp_c: np.ndarray,
        rh_pct: np.ndarray,
        wind_ms: np.ndarray,
        hour_local: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Factor on the physics cabin demand for each member and hour.

        Parameters
        ----------
        temp_c, rh_pct, wind_ms : numpy.ndarray (H,) [degC], [%], [m/s]
        hour_local : numpy.ndarray (H,) datetime64
            Local wall-clock start of each hour.

        Returns
        -------
        (mean, var) : tuple of numpy.ndarray (M, H) [-], [-]
            Member means ``mu^(m)/f_theta`` and variance proxies ``s^2(m)/f_theta^2``.
        """
        ...


@dataclass(frozen=True)
class PhysicsModel:
    """Physics-only cabin model, optionally with a calibrated gain (paper eq. ``calibration``).

    Attributes
    ----------
    gain : float [-]
        Constant factor ``gamma`` (1 = pure physics).
    name : str
    """

    gain: float = 1.0
    name: str = "physics"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.gain) and self.gain >= 0.0):
            raise InputError(
                "PhysicsModel", "gain", f"expected a finite gain >= 0, got {self.gain!r}"
            )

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
        """``(full((1, H), gain), zeros((1, H)))``."""
        h = np.asarray(temp_c).shape[-1]
        return np.full((1, h), float(self.gain)), np.zeros((1, h))


def physics_cabin_hourly_kwh(
    temp_c: np.ndarray,
    params: Parameters,
    stops_per_hour: np.ndarray | float | None = None,
    occupants: np.ndarray | float | None = None,
) -> np.ndarray:
    """Hourly thermal heating demand of the stationary reference cabin: the backbone
    ``f_theta`` validated against EnergyPlus.

    Parameters
    ----------
    temp_c : numpy.ndarray (H,) [degC]
        Hourly outdoor temperature.
    params : Parameters
        Cabin catalogue parameters.
    stops_per_hour : numpy.ndarray (H,) or float or None [1/h]
        Door cycles per hour (0 outside service); ``None`` = the catalogue's
        ``reference_stops_per_hour`` every hour.
    occupants : numpy.ndarray (H,) or float or None [-]
        People aboard; ``None`` = ``params.occupants`` every hour.

    Returns
    -------
    numpy.ndarray (H,) [kWh thermal per hour]
        ``Q_dem`` of paper eq. ``hvac_demand`` times 1 h.
    """
    temp = np.asarray(temp_c, dtype=float)
    if not np.all(np.isfinite(temp)):
        bad = int(np.flatnonzero(~np.isfinite(temp))[0])
        raise InputError("temp_c", f"hour {bad}", "expected finite hourly temperatures")
    occ = params.occupants if occupants is None else occupants
    stops = params.reference_stops_per_hour if stops_per_hour is None else stops_per_hour
    return cabin_demand_kw(temp, params, stops, occ) * 1.0


def calibration_gain(f: np.ndarray, y: np.ndarray) -> float:
    """Least-squares multiplicative gain (paper eq. ``calibration``).

    Parameters
    ----------
    f : numpy.ndarray [kWh]
        Physics estimates ``f_theta(x_i)`` over the training period.
    y : numpy.ndarray [kWh]
        Reference values ``y_i``.

    Returns
    -------
    float [-]
        ``gamma* = sum f y / sum f^2``.
    """
    f = np.asarray(f, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if f.shape != y.shape:
        raise InputError("calibration", "f, y", f"shapes differ: {f.shape} vs {y.shape}")
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(y))):
        raise InputError("calibration", "f, y", "expected finite values (drop missing hours first)")
    denom = float(np.dot(f, f))
    if denom <= 0.0:
        raise InputError("calibration", "f", "physics estimate is zero on every training hour")
    return float(np.dot(f, y)) / denom
