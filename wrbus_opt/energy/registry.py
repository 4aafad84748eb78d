"""Which cabin-energy model the simulator and the optimiser use for an instance.

``physics``            the lumped backbone with catalogue parameters (uncalibrated);
``physics_calibrated`` the backbone times the single gain of eq. ``calibration``, fitted on the
                       instance's EnergyPlus reference inside the training support;
``sciml``              the bounded residual ensemble trained on that reference by
                       ``wrbus energy validate`` and cached in ``<instance>/energy_model/sciml``
                       by its ``--install`` (the default).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wrbus_opt.energy.physics.model import PhysicsModel, calibration_gain
from wrbus_opt.errors import InputError

MODEL_NAMES: tuple[str, ...] = ("physics", "physics_calibrated", "sciml")
DEFAULT_MODEL = "sciml"
ENERGY_MODEL_DIR = Path("energy_model") / "sciml"
MODEL_DIR = ENERGY_MODEL_DIR
"""Where an instance (or its cache folder) keeps its Sci-ML ensemble."""
REFERENCE_DIR = "energyplus"
"""Where an instance (or its cache folder) keeps its EnergyPlus reference."""
"""Where ``wrbus energy validate --install`` caches the trained ensemble inside an instance."""


def _instance_dir(inst: Any) -> Path:
    if inst.path is None:
        raise InputError(None, "instance", "needs an instance folder with an EnergyPlus reference")
    return Path(inst.path)


def _reference_dir(inst: Any, cache: Any = None) -> Path:
    _instance_dir(inst)
    return energy_dirs(inst, cache).reference


def service_hours_of(reference_dir: str | Path) -> tuple[int, int] | None:
    """Service hours (start, end) [h, local standard time] of the EnergyPlus run cached in
    ``reference_dir``."""
    run = Path(reference_dir) / "energyplus_run.json"
    if not run.is_file():
        return None
    spec = json.loads(run.read_text(encoding="utf-8")).get("spec", {})
    if "service_start_hour" not in spec:
        return None
    return int(spec["service_start_hour"]), int(spec["service_end_hour"])


def reference_service_hours(inst: Any, cache: Any = None) -> tuple[int, int] | None:
    """Service hours (start, end) [h, local standard time] of the cached EnergyPlus run."""
    return service_hours_of(_reference_dir(inst, cache))


def load_reference(inst: Any, cache: Any = None):
    """The instance's cached EnergyPlus hourly reference (``wrbus energyplus run``; under
    ``cache`` when given, :func:`~wrbus_opt.energy.registry.energy_dirs`)."""
    from wrbus_opt.energy.energyplus.reference import load_energyplus_reference

    return load_energyplus_reference(_reference_dir(inst, cache))


def calibrated_gain(inst: Any, cache: Any = None) -> float:
    """gamma* of eq. ``calibration`` on the reference's training support (T >= -2 degC)."""
    from wrbus_opt.energy.validation.checks import protocol_splits
    from wrbus_opt.energy.validation.reference import ReferenceBackbone

    ref = load_reference(inst, cache)
    time_local = ref["time_local_standard"].to_numpy(dtype="datetime64[s]")
    temp = ref["outdoor_temp_c"].to_numpy(float)
    backbone = ReferenceBackbone(inst.params, reference_service_hours(inst, cache))
    f = np.asarray(backbone(temp, time_local), float)
    train = protocol_splits(temp, time_local).train
    return float(calibration_gain(f[train], ref["heating_kwh"].to_numpy(float)[train]))


def load_energy_model(inst: Any, name: str = DEFAULT_MODEL, cache: Any = None) -> Any:
    """The :class:`~wrbus_opt.energy.physics.model.EnergyModel` called ``name`` for ``inst`` (its
    reference and ensemble read from ``cache`` when given; :func:`~wrbus_opt.energy.ensure.
    ensure_model` makes them when missing)."""
    if name not in MODEL_NAMES:
        raise InputError("--model", None, f"unknown energy model {name!r}; expected {MODEL_NAMES}")
    if name == "physics":
        return PhysicsModel()
    if name == "physics_calibrated":
        return PhysicsModel(gain=calibrated_gain(inst, cache), name="physics_calibrated")
    from wrbus_opt.energy.sciml.ensemble import load_sciml

    _instance_dir(inst)
    folder = energy_dirs(inst, cache).sciml
    if not folder.is_dir():
        raise InputError(
            folder,
            None,
            "no trained Sci-ML ensemble; `wrbus solve`/`frontier`/`simulate`/`benchmark` train "
            "it on first use, or run `wrbus energy validate DIR --out OUT --install`",
        )
    return load_sciml(folder)


@dataclass(frozen=True)
class EnergyDirs:
    """Cache folders of one instance: ``root``, ``reference`` (EnergyPlus) and ``sciml``."""

    root: Path
    reference: Path
    sciml: Path


def energy_dirs(inst: Any, cache: str | Path | None = None) -> EnergyDirs:
    """Where ``inst``'s EnergyPlus reference and Sci-ML ensemble are (or will be) cached."""
    from wrbus_opt.instance import instance_hash

    if inst.path is None:
        raise InputError(None, "instance", "needs an instance folder")
    if cache is None:
        root = Path(inst.path)
    else:
        root = Path(cache) / f"{inst.name}-{instance_hash(inst.path)[:16]}"
    return EnergyDirs(root, root / REFERENCE_DIR, root / MODEL_DIR)
