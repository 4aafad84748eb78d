"""The instance behind a result, found from the plan's provenance and checked by its hash.

A plan records where its instance was (``provenance.instance``, as given to ``wrbus solve``:
a relative path is taken from the working directory) and what it held
(``instance_hash``). The report uses the instance only when that folder exists and hashes to
the same value; otherwise it says why (:attr:`InstanceFacts.note`) and the report is written
from OUT alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from wrbus_opt.errors import InputError

STATUS_OK = "ok"
STATUS_MISSING = "missing"
STATUS_MISMATCH = "hash_mismatch"
STATUS_UNREADABLE = "unreadable"


@dataclass(frozen=True, eq=False)
class ColdWave:
    """One cold-wave window of the instance's weather record."""

    start: str
    end: str
    days: int
    min_c: float
    coldest_date: str


@dataclass(frozen=True, eq=False)
class InstanceFacts:
    """What the report knows of the instance.

    Attributes
    ----------
    path : Path or None
        The folder looked at (None: the plan names none).
    status : str
        :data:`STATUS_OK`, :data:`STATUS_MISSING`, :data:`STATUS_MISMATCH` or
        :data:`STATUS_UNREADABLE`.
    note : str
        One line saying what was found ("" when ``status`` is ok).
    plan_hash : str
        ``instance_hash`` of the plan.
    summary : dict or None
        :func:`wrbus_opt.data.check.instance_summary` (status ok only).
    meta : dict or None
        The ``[instance]`` table of ``instance.toml``.
    params : Parameters or None
        The instance's catalogue parameters.
    terminals : pandas.DataFrame or None
        ``terminals.parquet`` (``terminal_id, name, lat, lon, ...``).
    cold_waves : tuple of ColdWave
    """

    path: Path | None
    status: str
    note: str
    plan_hash: str
    summary: dict[str, Any] | None = None
    meta: dict[str, Any] | None = None
    params: Any = None
    terminals: pd.DataFrame | None = None
    cold_waves: tuple[ColdWave, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status == STATUS_OK


def resolve_instance_path(provenance: dict[str, Any], override: Path | None) -> Path | None:
    """``override`` if given, else the plan's ``provenance.instance`` (relative: from the
    working directory); None when neither names a folder."""
    if override is not None:
        return Path(override)
    name = provenance.get("instance")
    return Path(str(name)) if name else None


def _cold_waves(inst: Any) -> tuple[ColdWave, ...]:
    from wrbus_opt.data.coldwaves import daily_minima, detect_cold_waves

    waves = detect_cold_waves(
        daily_minima(inst.weather), percentile=inst.params.coldwave_percentile
    )
    return tuple(ColdWave(w.start.isoformat(), w.end.isoformat(), int(w.days), float(w.min_c),
                          w.coldest_date.isoformat()) for w in waves.windows)  # fmt: skip


def instance_facts(path: Path | None, plan_hash: str) -> InstanceFacts:
    """Look for the instance at ``path`` and load it if its hash is ``plan_hash``.

    Never raises for a missing, changed or unreadable instance: the status and note say so.
    """
    from wrbus_opt.data.check import instance_summary
    from wrbus_opt.instance import instance_hash, load_instance

    if path is None:
        return InstanceFacts(None, STATUS_MISSING, "the plan names no instance folder "
                             "(provenance.instance); report written from OUT alone", plan_hash)  # fmt: skip
    if not (path / "instance.toml").is_file():
        return InstanceFacts(path, STATUS_MISSING, f"instance {path} not found (no "
                             "instance.toml); report written from OUT alone (--instance DIR "
                             "names the folder)", plan_hash)  # fmt: skip
    found = instance_hash(path)
    if found != plan_hash:
        return InstanceFacts(path, STATUS_MISMATCH, f"instance {path} has changed since the "
                             f"solve (hash {found[:12]}..., plan {plan_hash[:12]}...); report "
                             "written from OUT alone", plan_hash)  # fmt: skip
    try:
        inst = load_instance(path)
    except InputError as exc:
        return InstanceFacts(path, STATUS_UNREADABLE, f"instance {path} cannot be loaded "
                             f"({exc.one_line()}); report written from OUT alone", plan_hash)  # fmt: skip
    return InstanceFacts(
        path, STATUS_OK, "", plan_hash, summary=instance_summary(inst), meta=dict(inst.meta),
        params=inst.params, terminals=inst.terminals.copy(), cold_waves=_cold_waves(inst),
    )  # fmt: skip
