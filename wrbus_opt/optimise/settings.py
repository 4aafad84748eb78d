"""What every MILP solve of one configuration shares (:class:`SolveSettings`): the formulation,
whether terminal chargers are sited, the solver profile and the winter-robust risk rows. A
:class:`~wrbus_opt.optimise.config.SolveConfig` gives them (``SolveConfig.settings``); a fold,
a frontier point and the stochastic peer of a padded plan repeat them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from wrbus_opt.optimise.solve import SolverProfile


@dataclass(frozen=True)
class SolveSettings:
    """The solve of a menu besides its risk target.

    Attributes
    ----------
    formulation : str
        ``menu`` or ``extensive`` (same optimum; formulations/menu.md, extensive.md).
    site_chargers : bool
        Terminal chargers are first-stage decisions (formulations/chargers.md).
    profile : str or Path or SolverProfile or None
        The HiGHS profile (a shipped name, a file, the profile; None: the defaults).
    robust : bool
        The risk rows hold in every winter group of the scenarios (formulations/risk.md).
    """

    formulation: str = "menu"
    site_chargers: bool = False
    profile: str | Path | SolverProfile | None = None
    robust: bool = False
