"""Which cabin-energy model the simulator and the optimiser use for an instance.

``physics``            the lumped backbone with catalogue parameters (uncalibrated);
``physics_calibrated`` the backbone times the single gain of eq. ``calibration``, fitted on the
                       instance's EnergyPlus reference inside the training support;
``sciml``              the bounded residual ensemble trained on that reference (the default).
"""

from __future__ import annotations

from typing import Any

from wrbus_opt.energy.model import PhysicsModel
from wrbus_opt.errors import InputError

MODEL_NAMES: tuple[str, ...] = ("physics", "physics_calibrated", "sciml")
DEFAULT_MODEL = "physics"


def _reference(inst: Any):
    from wrbus_opt.energy.energyplus import load_energyplus_reference

    if inst.path is None:
        raise InputError(None, "instance", "needs an instance folder with an EnergyPlus reference")
    return load_energyplus_reference(inst.path / "energyplus")


def load_energy_model(inst: Any, name: str = DEFAULT_MODEL) -> Any:
    """The :class:`~wrbus_opt.energy.model.EnergyModel` called ``name`` for ``inst``."""
    if name not in MODEL_NAMES:
        raise InputError("--model", None, f"unknown energy model {name!r}; expected {MODEL_NAMES}")
    if name == "physics":
        return PhysicsModel()
    if name == "physics_calibrated":
        from wrbus_opt.energy.validate import calibrated_gain_from_reference

        return PhysicsModel(gain=calibrated_gain_from_reference(_reference(inst), inst.params))
    from wrbus_opt.energy.sciml import instance_ensemble

    return instance_ensemble(inst, _reference(inst))
