"""Tests for grouping layover stops into terminals."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from wrbus_opt.data.terminals import group_terminal_stops, terminal_table

R_M = 6371008.8
DEG_PER_M = 180 / (math.pi * R_M)  # degrees of latitude per metre


def stops_frame(rows: list[tuple[str, float, str]]) -> pd.DataFrame:
    """Stops on the meridian 79 W: (stop_id, metres north of 43 N, parent_station)."""
    return pd.DataFrame(
        {
            "stop_id": [r[0] for r in rows],
            "lat": [43.0 + r[1] * DEG_PER_M for r in rows],
            "lon": [-79.0] * len(rows),
            "parent_station": [r[2] for r in rows],
            "stop_name": [f"Stop {r[0]}" for r in rows],
        }
    )


def test_merge_by_distance_and_chain() -> None:
    s = stops_frame([("Z", 0, ""), ("Y", 20, ""), ("X", 110, ""), ("W", 400, ""), ("V", 520, "")])
    got = group_terminal_stops(s, terminal_radius_m=100.0).set_index("stop_id")["terminal_id"]
    # Z-Y 20 m and Y-X 90 m chain into one terminal; W-V 120 m stay apart
    assert got["Z"] == got["Y"] == got["X"]
    assert got["W"] != got["V"]
    # numbered by smallest stop_id: {V}, {W}, {X, Y, Z}
    assert got["V"] == "T001" and got["W"] == "T002" and got["X"] == "T003"
    wide = group_terminal_stops(s, terminal_radius_m=150.0)
    assert wide["terminal_id"].nunique() == 2


def test_merge_by_parent_station() -> None:
    s = stops_frame([("A", 0, "P"), ("B", 5000, "P"), ("C", 10000, "")])
    got = group_terminal_stops(s).set_index("stop_id")["terminal_id"]
    assert got["A"] == got["B"] != got["C"]


def test_id_padding_grows() -> None:
    s = stops_frame([(f"S{k:04d}", 1000.0 * k, "") for k in range(1200)])
    got = group_terminal_stops(s)
    assert got["terminal_id"].iloc[0] == "T0001"
    assert got["terminal_id"].iloc[-1] == "T1200"


def test_terminal_table_counts_and_name() -> None:
    s = stops_frame([("A", 0, ""), ("B", 30, ""), ("C", 5000, "")])
    st = group_terminal_stops(s)
    lay = pd.DataFrame(
        {
            "stop_id": ["B", "B", "A"],
            "terminal_id": st.set_index("stop_id").loc[["B", "B", "A"]]["terminal_id"].tolist(),
        }
    )
    t = terminal_table(s, st, lay)
    assert t["terminal_id"].tolist() == ["T001"]  # C has no layover
    row = t.iloc[0]
    assert row["stop_ids"] == "A;B"
    assert row["name"] == "Stop B"  # most layovers
    assert row["n_layovers"] == 3
    assert row["lat"] == pytest.approx(43.0 + 15 * DEG_PER_M, abs=1e-12)
