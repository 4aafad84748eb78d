"""``wrbus energy calibrate``: read, fit, write ``OUT/calibration.json`` and ``.png``, install.

Installing (``--install``) writes ``DIR/calibration.toml`` -- the calibrated parameters in
``[parameters.<group>]`` tables and a ``[calibration]`` provenance table -- which
:func:`~wrbus_opt.instance.load_instance` applies over ``instance.toml``. It is an ordinary data
file of the instance, so :func:`~wrbus_opt.instance.instance_hash` changes with it: plans made
before it are refused on replay. Without ``--install`` nothing in the instance is written.
"""

from __future__ import annotations

import hashlib
import json
import platform
from dataclasses import dataclass
from datetime import date
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np

from wrbus_opt.energy.calibration.fit import calibrate_fleet_figure, calibrate_telemetry
from wrbus_opt.energy.calibration.rows import complete_days, row_parts
from wrbus_opt.energy.calibration.telemetry import Telemetry, read_telemetry, write_rejected_rows
from wrbus_opt.errors import InputError
from wrbus_opt.io import write_text_atomic
from wrbus_opt.parameters import HEATER_MODES

CALIBRATION_JSON = "calibration.json"
CALIBRATION_PNG = "calibration.png"
#: Rows set aside by ``--drop-invalid`` (:func:`~wrbus_opt.energy.calibration.telemetry.write_rejected_rows`).
REJECTED_ROWS_CSV = "rejected_rows.csv"
#: Share of a period's days that must have complete weather for the one-number mode.
MIN_PERIOD_COVERAGE = 0.9


@dataclass(frozen=True)
class CalibrateRequest:
    """Arguments of one ``wrbus energy calibrate`` run."""

    folder: Path
    out: Path
    telemetry: Path | None = None
    fleet_kwh_per_km: float | None = None
    period: int | None = None
    includes_non_operating: bool = False
    model: str = "physics"
    heater_mode: str | None = None
    holdout_share: float = 0.25
    n_bootstrap: int = 200
    seed: int | None = None
    install: bool = False
    cache: Path | None = None
    drop_invalid: bool = False


def _file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _with_heater_mode(inst: Any, heater_mode: str | None) -> Any:
    import dataclasses

    from wrbus_opt.parameters import replace_parameters

    if heater_mode is None:
        return inst
    if heater_mode not in HEATER_MODES:
        raise InputError("--heater-mode", None, f"expected one of {tuple(HEATER_MODES)}")
    params = replace_parameters(inst.params, cabin_heater_mode=HEATER_MODES[heater_mode])
    return dataclasses.replace(inst, params=params)


def period_days(inst: Any, year: int) -> list[date]:
    """Complete-weather days of calendar year ``year`` (>= :data:`MIN_PERIOD_COVERAGE`)."""
    every = complete_days(inst)

    def n_days(y: int) -> int:
        return (date(y + 1, 1, 1) - date(y, 1, 1)).days

    days = [d for d in every if d.year == year]
    if len(days) < MIN_PERIOD_COVERAGE * n_days(year):
        count: dict[int, int] = {}
        for d in every:
            count[d.year] = count.get(d.year, 0) + 1
        full = [y for y, c in sorted(count.items()) if c >= MIN_PERIOD_COVERAGE * n_days(y)]
        raise InputError("--period", str(year),
                         f"the weather record has {len(days)} complete days of {year} "
                         f"(needs >= {MIN_PERIOD_COVERAGE:.0%} of {n_days(year)}); years it "
                         f"covers: {full}")  # fmt: skip
    return days


def run_calibration(req: CalibrateRequest) -> dict[str, Any]:
    """Do one calibration; return the written ``calibration.json`` document."""
    from wrbus_opt.energy.ensure import ensure_model
    from wrbus_opt.energy.physics.legs import timetable_from_instance
    from wrbus_opt.instance import instance_hash, load_instance

    if (req.telemetry is None) == (req.fleet_kwh_per_km is None):
        raise InputError("--telemetry", None, "give either --telemetry FILE.csv or "
                         "--fleet-kwh-per-km X --period YYYY")  # fmt: skip
    if req.drop_invalid and req.telemetry is None:
        raise InputError("--drop-invalid", None, "sets telemetry rows aside: it needs --telemetry")
    inst = _with_heater_mode(load_instance(req.folder), req.heater_mode)
    seed = int(inst.params.seed if req.seed is None else req.seed)
    model = ensure_model(inst, req.model, req.cache)
    tt = timetable_from_instance(inst)
    out = Path(req.out)
    if req.telemetry is not None:
        tel = read_telemetry(req.telemetry, tt.block_ids, complete_days(inst),
                             inst.params.battery_usable_kwh, req.drop_invalid)  # fmt: skip
        rejected = _set_aside(tel, out) if req.drop_invalid else None
        parts = row_parts(inst, tt, model, tel.day, tel.block_id, tel.km, tel.ambient_c)
        doc = calibrate_telemetry(parts, tel.kwh, tel.day, inst.params, req.holdout_share,
                                  seed, req.n_bootstrap)  # fmt: skip
        doc["mode"] = "telemetry"
        doc["rows_block_level"] = int(tel.is_block_level.sum())
        doc["rows_fleet_level"] = int((~tel.is_block_level).sum())
        doc["rows_kwh_from_soc"] = int((tel.kwh_source == "soc").sum())
        doc["n_rows_read"] = tel.n_rows_read
        doc["n_rows_rejected"] = len(tel.rejected)
        doc["rows_rejected_by_reason"] = tel.rejected_by_reason
        doc["rejected_rows"] = None if rejected is None else str(rejected)
        source: dict[str, Any] = {"telemetry": str(req.telemetry),
                                  "telemetry_sha256": _file_sha256(req.telemetry)}  # fmt: skip
    else:
        if req.period is None or req.fleet_kwh_per_km is None:
            raise InputError("--period", None, "--fleet-kwh-per-km needs --period YYYY")
        days = np.array(period_days(inst, req.period), dtype=object)
        n = len(days)
        parts = row_parts(inst, tt, model, days, np.full(n, "", dtype=object),
                          np.full(n, 1.0), np.full(n, np.nan))  # fmt: skip
        doc = calibrate_fleet_figure(parts, inst.params, float(req.fleet_kwh_per_km),
                                     req.includes_non_operating)  # fmt: skip
        doc["mode"] = "fleet_figure"
        doc["period"] = int(req.period)
        source = {"fleet_kwh_per_km": float(req.fleet_kwh_per_km), "period": int(req.period),
                  "includes_non_operating": bool(req.includes_non_operating)}  # fmt: skip
    mode = int(inst.params.cabin_heater_mode)
    doc["cabin_heater_mode"] = {v: k for k, v in HEATER_MODES.items()}[mode]
    doc["provenance"] = {
        "instance": str(req.folder), "instance_hash": instance_hash(req.folder),
        "energy_model": req.model, **source, "seed": seed,
        **({"holdout_share": req.holdout_share, "n_bootstrap": req.n_bootstrap,
            "drop_invalid": req.drop_invalid} if req.telemetry is not None else {}),
        "wrbus_opt": version("wrbus_opt"), "casadi": version("casadi"),
        "numpy": np.__version__, "python": platform.python_version(),
    }  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    if not req.drop_invalid:  # a list from an earlier --drop-invalid run would mislead
        (out / REJECTED_ROWS_CSV).unlink(missing_ok=True)
    write_text_atomic(out / CALIBRATION_JSON, json.dumps(doc, indent=2) + "\n")
    if req.install:
        doc["installed"] = str(install_calibration(req.folder, doc))
        write_text_atomic(out / CALIBRATION_JSON, json.dumps(doc, indent=2) + "\n")
    return doc


def _set_aside(tel: Telemetry, out: Path) -> Path:
    """Write ``OUT/rejected_rows.csv``; a one-line error when no row is left to fit."""
    out.mkdir(parents=True, exist_ok=True)
    path = write_rejected_rows(tel, out / REJECTED_ROWS_CSV)
    if tel.n_rows == 0:
        raise InputError(tel.path, None,
                         f"every one of the {tel.n_rows_read:,} rows failed a check "
                         f"({tel.rejected_summary()}); nothing left to fit, see {path}")  # fmt: skip
    return path


def install_calibration(folder: Path, doc: dict[str, Any]) -> Path:
    """Write ``folder/calibration.toml`` from a ``calibration.json`` document (atomically)."""
    from wrbus_opt.instance import CALIBRATION_FILE
    from wrbus_opt.parameters import CATALOGUE

    prov = doc["provenance"]
    values = {p: e["value"] for p, e in doc["parameters"].items()}
    values["cabin_heater_mode"] = HEATER_MODES[doc["cabin_heater_mode"]]
    lines = ["# written by `wrbus energy calibrate --install`; applied over instance.toml",
             "", "[calibration]"]  # fmt: skip
    keep = ("energy_model", "telemetry_sha256", "fleet_kwh_per_km", "period",
            "includes_non_operating", "seed", "holdout_share", "n_bootstrap", "drop_invalid",
            "wrbus_opt")  # fmt: skip
    lines.append(f'mode = "{doc["mode"]}"')
    lines.append(f'instance_hash_before = "{prov["instance_hash"]}"')
    for key in keep:
        if key in prov:
            v = prov[key]
            lines.append(f"{key} = " + (json.dumps(v) if not isinstance(v, bool)
                                         else str(v).lower()))  # fmt: skip
    for key in ("heldout_wape_pct", "heldout_mape_pct", "n_rows_rejected"):
        if doc.get(key) is not None:
            lines.append(f"{key} = {doc[key]!r}")
    groups: dict[str, list[str]] = {}
    for name, value in values.items():
        spec = CATALOGUE[name]
        text = repr(int(value)) if spec.type == "int" else repr(float(value))
        groups.setdefault(spec.group, []).append(f"{name} = {text}  # [{spec.unit}]")
    for group, rows in groups.items():
        lines += ["", f"[parameters.{group}]", *rows]
    target = Path(folder) / CALIBRATION_FILE
    write_text_atomic(target, "\n".join(lines) + "\n")
    return target
