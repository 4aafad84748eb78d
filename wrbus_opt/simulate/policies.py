"""Intervention policies: fleet-level levers turned into per-block arrays, or a per-block plan.

A :class:`Policy` is the seed paper's intervention vector ``u = (u_ffh, u_opp, b_buf)``
(section "Block-feasibility simulation and interventions"). :func:`policy_arrays` turns it
into the per-block heater / buffer / opportunity-charging arrays the scenario generator and the
kernel consume; :func:`plan_policy` reads the same arrays from an optimiser ``plan.json``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wrbus_opt.errors import InputError


@dataclass(frozen=True)
class Policy:
    """Fleet-level levers.

    Attributes
    ----------
    name : str
    ffh_fraction : float [1]
        Share of blocks with a fuel-fired heater, in [0, 1].
    buffer : float [1]
        Multiplicative schedule buffer ``b_buf >= 1`` (layover after trip k lengthened by
        ``(b - 1) * trip_running_s[k]``).
    opportunity_charging : bool
        Blocks may charge during eligible layovers.
    """

    name: str
    ffh_fraction: float
    buffer: float
    opportunity_charging: bool

    def __post_init__(self) -> None:
        src = f"policy {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise InputError(src, "name", "expected a non-empty name")
        f = self.ffh_fraction
        if isinstance(f, bool) or not isinstance(f, int | float) or not (0.0 <= f <= 1.0):
            raise InputError(src, "ffh_fraction", f"expected a number in [0, 1], got {f!r}")
        b = self.buffer
        if isinstance(b, bool) or not isinstance(b, int | float) or not math.isfinite(b):
            raise InputError(src, "buffer", f"expected a finite number >= 1, got {b!r}")
        if b < 1.0:
            raise InputError(src, "buffer", f"expected >= 1 (1 = no buffer), got {b!r}")
        if not isinstance(self.opportunity_charging, bool | np.bool_):
            raise InputError(
                src,
                "opportunity_charging",
                f"expected True/False, got {self.opportunity_charging!r}",
            )


@dataclass(frozen=True, eq=False)
class BlockPlan:
    """Per-block lever arrays of one policy.

    Attributes
    ----------
    name : str
    heater : numpy.ndarray (B,) bool
    buffer : numpy.ndarray (B,) float [1]
    opportunity_charging : numpy.ndarray (B,) bool
    terminal_open : numpy.ndarray (T,) bool or None
        Terminals with a charger (None = all terminals).
    """

    name: str
    heater: np.ndarray
    buffer: np.ndarray
    opportunity_charging: np.ndarray
    terminal_open: np.ndarray | None = None


def policy_arrays(policy: Policy, block_demand_kwh: np.ndarray) -> BlockPlan:
    """Per-block arrays of a fleet policy.

    Parameters
    ----------
    policy : Policy
    block_demand_kwh : numpy.ndarray (B,) [kWh]
        Energy demand used to rank blocks for heaters (e.g. the no-heater mean block energy of
        the scenario set).

    Returns
    -------
    BlockPlan

    Notes
    -----
    FFH fraction ``F``: heaters go on the ``round(F * B)`` blocks with the highest energy
    demand (ties broken by block order, stable sort): the heater removes cabin load where the
    battery is shortest. ``round`` is Python's (half to even).
    """
    demand = np.asarray(block_demand_kwh, dtype=float)
    n = len(demand)
    k = int(round(policy.ffh_fraction * n))
    heater = np.zeros(n, dtype=bool)
    heater[np.argsort(-demand, kind="stable")[:k]] = True
    return BlockPlan(
        name=policy.name,
        heater=heater,
        buffer=np.full(n, float(policy.buffer)),
        opportunity_charging=np.full(n, bool(policy.opportunity_charging)),
    )


def _field(entry: Any, key: str, path: Path, where: str) -> Any:
    if not isinstance(entry, dict) or key not in entry:
        raise InputError(path, where, f"missing key {key!r}")
    return entry[key]


def plan_policy(
    plan_json: str | Path, block_ids: np.ndarray, terminal_ids: np.ndarray
) -> BlockPlan:
    """Read a per-block plan (``plan.json`` written by the optimiser).

    Parameters
    ----------
    plan_json : str or Path
        JSON with ``blocks[]`` (``block_id``, ``opportunity_charging``, ``heater``, ``buffer``)
        and optional ``terminals[]`` (``terminal_id``, ``open``); optional ``name``.
    block_ids, terminal_ids : numpy.ndarray of str
        The timetable's blocks and terminals, to index the plan by.

    Returns
    -------
    BlockPlan
        Blocks missing from the plan get no heater, buffer 1 and no charging; without
        ``terminals`` every terminal is open.

    Raises
    ------
    InputError
        Unreadable JSON, unknown or duplicate block/terminal ids, bad values (naming the file
        and the entry).
    """
    path = Path(plan_json)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(path, None, f"cannot read plan JSON: {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("blocks"), list):
        raise InputError(path, "blocks", "expected an object with a 'blocks' list")
    index = {str(b): i for i, b in enumerate(block_ids)}
    n = len(block_ids)
    heater, oc = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    buffer = np.ones(n)
    seen: set[str] = set()
    for j, entry in enumerate(doc["blocks"]):
        where = f"blocks[{j}]"
        bid = str(_field(entry, "block_id", path, where))
        if bid not in index:
            raise InputError(path, f"{where}.block_id", f"unknown block id {bid!r}")
        if bid in seen:
            raise InputError(path, f"{where}.block_id", f"duplicate block id {bid!r}")
        seen.add(bid)
        i = index[bid]
        for key, arr in (("heater", heater), ("opportunity_charging", oc)):
            value = _field(entry, key, path, where)
            if not isinstance(value, bool):
                raise InputError(path, f"{where}.{key}", f"expected true/false, got {value!r}")
            arr[i] = value
        b = _field(entry, "buffer", path, where)
        if (
            isinstance(b, bool)
            or not isinstance(b, int | float)
            or not (math.isfinite(b) and b >= 1)
        ):
            raise InputError(path, f"{where}.buffer", f"expected a number >= 1, got {b!r}")
        buffer[i] = float(b)
    terminal_open = None
    if doc.get("terminals") is not None:
        tindex = {str(t): i for i, t in enumerate(terminal_ids)}
        terminal_open = np.zeros(len(terminal_ids), dtype=bool)
        for j, entry in enumerate(doc["terminals"]):
            where = f"terminals[{j}]"
            tid = str(_field(entry, "terminal_id", path, where))
            if tid not in tindex:
                raise InputError(path, f"{where}.terminal_id", f"unknown terminal id {tid!r}")
            value = _field(entry, "open", path, where)
            if not isinstance(value, bool):
                raise InputError(path, f"{where}.open", f"expected true/false, got {value!r}")
            terminal_open[tindex[tid]] = value
    return BlockPlan(
        name=str(doc.get("name", path.stem)),
        heater=heater,
        buffer=buffer,
        opportunity_charging=oc,
        terminal_open=terminal_open,
    )
