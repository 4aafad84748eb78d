"""Summary figures of an instance: what ``wrbus instance check`` prints."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from wrbus_opt.instance import Instance

IMPUTED_METHODS = ("haversine", "deadhead_estimate")


def weather_summary(weather: pd.DataFrame) -> dict:
    """Hours with temperature, first and last hour (UTC, ISO)."""
    valid = weather.dropna(subset=["temp_c"])
    return {
        "weather_hours": int(len(valid)),
        "weather_first": None if valid.empty else valid["time_utc"].min().isoformat(),
        "weather_last": None if valid.empty else valid["time_utc"].max().isoformat(),
    }


def instance_summary(inst: Instance) -> dict[str, Any]:
    """The check summary of ``inst`` (JSON-ready).

    Keys (a contract with users' scripts): blocks, trips, legs, block_km_min, block_km_median,
    block_km_max, terminals, chargeable_layovers, imputed_distance_legs, weather_hours,
    weather_first, weather_last, cold_wave_windows, coldest_day, coldest_day_min_c,
    blocks_inferred (true when ``wrbus instance build --infer-blocks`` chained the blocks), plus
    details (revenue/deadhead legs, distance methods, rejected blocks, threshold).
    """
    from wrbus_opt.data.coldwaves import daily_minima, detect_cold_waves

    p = inst.params
    km = inst.blocks["distance_km"].to_numpy(float)
    methods = inst.legs["distance_method"].value_counts().sort_index()
    chargeable = inst.layovers["duration_s"].to_numpy(float) >= p.min_chargeable_layover_s
    daily = daily_minima(inst.weather)
    waves = detect_cold_waves(daily, percentile=p.coldwave_percentile)
    summary: dict[str, Any] = {
        "instance": inst.name,
        "service_date": inst.service_date.isoformat(),
        "blocks_inferred": bool(inst.meta.get("blocks_inferred", False)),
        "blocks": int(len(inst.blocks)),
        "trips": int(len(inst.trips)),
        "legs": int((inst.legs["kind"] == "revenue").sum()),
        "deadhead_legs": int((inst.legs["kind"] == "deadhead").sum()),
        "block_km_min": round(float(np.min(km)), 3) if km.size else None,
        "block_km_median": round(float(np.median(km)), 3) if km.size else None,
        "block_km_max": round(float(np.max(km)), 3) if km.size else None,
        "terminals": int(len(inst.terminals)),
        "layovers": int(len(inst.layovers)),
        "chargeable_layovers": int(chargeable.sum()),
        "imputed_distance_legs": int(inst.legs["distance_method"].isin(IMPUTED_METHODS).sum()),
        "distance_methods": {str(k): int(v) for k, v in methods.items()},
        "rejected_blocks": int(len(inst.rejected)),
        **weather_summary(inst.weather),
        "cold_wave_threshold_c": round(float(waves.threshold_c), 3),
        "cold_wave_windows": len(waves.windows),
        "cold_wave_days": int(sum(w.days for w in waves.windows)),
        "coldest_day": waves.coldest_day.isoformat(),
        "coldest_day_min_c": round(float(waves.coldest_day_min_c), 2),
    }
    return summary


def format_summary(summary: dict[str, Any]) -> str:
    """Human-readable multi-line rendering of :func:`instance_summary`."""
    width = max(len(k) for k in summary)
    lines = []
    for key, value in summary.items():
        if isinstance(value, dict):
            value = ", ".join(f"{k}={v}" for k, v in value.items())
        lines.append(f"{key:<{width}}  {value}")
    return "\n".join(lines)
