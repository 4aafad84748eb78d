"""The energy validation summary of a report, read from ``wrbus energy validate`` output.

The tables of :mod:`wrbus_opt.energy.validation.validate` (``energy_validation.csv``, and
``energy_validation.json`` for the protocol) are looked for, first found wins, in: the folder
given with ``wrbus report --energy-validation DIR``; the instance's ``energy_validation/``;
the instance folder itself; OUT. None found: the report says so.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from wrbus_opt.energy.validation.validate import CSV_NAME, JSON_NAME
from wrbus_opt.errors import InputError

SUMMARY_COLUMNS = ("model", "split", "rmse_kwh", "rmse_ci_low", "rmse_ci_high", "mae_kwh",
                   "bias_kwh", "n", "pi90_coverage")  # fmt: skip
"""Columns shown (those present in the file)."""

INSTANCE_SUBDIR = "energy_validation"


@dataclass(frozen=True, eq=False)
class EnergyValidation:
    """An energy validation found for the report.

    Attributes
    ----------
    source : Path
        The ``energy_validation.csv`` read.
    rows : tuple of dict
        One per (model, split), :data:`SUMMARY_COLUMNS` present in the file.
    protocol : dict of str to str
        ``protocol`` of ``energy_validation.json`` (empty without it).
    n_cold_tail : int or None
        Hours of the cold tail.
    """

    source: Path
    rows: tuple[dict[str, Any], ...]
    protocol: dict[str, str]
    n_cold_tail: int | None


def candidate_folders(explicit: Path | None, instance: Path | None, out: Path) -> list[Path]:
    """Where :func:`find_energy_validation` looks, in order."""
    places: list[Path] = [] if explicit is None else [Path(explicit)]
    if instance is not None:
        places += [instance / INSTANCE_SUBDIR, instance]
    return [*places, out]


def read_energy_validation(folder: Path) -> EnergyValidation:
    """Read ``energy_validation.csv`` (and ``.json`` if present) of ``folder``.

    Raises
    ------
    InputError
        An unreadable file or a table without ``model``/``split``/``rmse_kwh``.
    """
    csv = folder / CSV_NAME
    try:
        table = pd.read_csv(csv)
    except (OSError, ValueError) as exc:
        raise InputError(csv, None, f"cannot read CSV: {exc}") from None
    need = {"model", "split", "rmse_kwh"} - set(table.columns)
    if need:
        raise InputError(csv, None, f"missing columns {sorted(need)}")
    cols = [c for c in SUMMARY_COLUMNS if c in table.columns]
    rows = tuple({c: r[c] for c in cols} for r in table[cols].to_dict(orient="records"))
    protocol: dict[str, str] = {}
    n_cold = None
    js = folder / JSON_NAME
    if js.is_file():
        try:
            doc = json.loads(js.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(js, None, f"cannot read JSON: {exc}") from None
        protocol = {str(k): str(v) for k, v in (doc.get("protocol") or {}).items()}
        n_cold = doc.get("n_cold_tail")
    return EnergyValidation(csv, rows, protocol, None if n_cold is None else int(n_cold))


def find_energy_validation(places: Sequence[Path]) -> EnergyValidation | None:
    """The first of ``places`` holding ``energy_validation.csv``, read; None if none does."""
    for folder in places:
        if (folder / CSV_NAME).is_file():
            return read_energy_validation(folder)
    return None
