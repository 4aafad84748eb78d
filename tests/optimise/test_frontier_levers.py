"""``frontier.csv`` says what each point's levers buy (issue 13 leftover): with ``--bus-types``
the blocks per type and the pack premium, with ``--spare-buses`` the spares, their cost and
where they stand; without those flags the columns are exactly :data:`FRONTIER_COLUMNS`
(formulations/plan.md, "frontier.csv"). The expected cells are counted from each point's own
``plan_alpha_<a>.json`` and the premiums computed by hand from the catalogue's figures.
Instances are written to ``tmp_path``.
"""

from __future__ import annotations

import csv
import dataclasses
import json

import pytest
from tiny_instance import write_tiny_instance

from wrbus_opt.cli import main
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.frontier import FRONTIER_COLUMNS, frontier_table
from wrbus_opt.optimise.settings import SolveSettings

HEADER = ("bus_type,usable_kwh,curb_mass_kg,capital_premium_usd,lifetime_years,max_charge_kw,"
          "source,description\n")  # fmt: skip
TYPES = {"ref": (20.0, 13500.0, 0.0, 12.0), "big": (40.0, 13800.0, 20000.0, 12.0),
         "huge": (80.0, 14500.0, 60000.0, 10.0)}  # fmt: skip
ALPHAS = "0.5,0.2,0.0"


def hand_premium_usd_per_day(premium_usd: float, years: float, rate: float, days: float) -> float:
    return premium_usd * rate / (1.0 - (1.0 + rate) ** -years) / days


def read_rows(path):
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], [dict(zip(rows[0], r, strict=True)) for r in rows[1:]]


def sweep(folder, out, capsys, *extra):
    code = main(["frontier", str(folder), "--alphas", ALPHAS, "--model", "physics",
                 "--no-winter-cv", "--out", str(out), *extra])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    return read_rows(out / "frontier.csv")


@pytest.fixture(scope="module")
def typed_folder(tmp_path_factory):
    f = write_tiny_instance(tmp_path_factory.mktemp("fl") / "tiny", battery_usable_kwh=20.0,
                            draws_per_day=12, oos_draws_per_day=120)  # fmt: skip
    (f / "bus_types.csv").write_text(HEADER + "".join(
        f"{k},{u:g},{m:g},{p:g},{y:g},,test,{k}\n" for k, (u, m, p, y) in TYPES.items()))  # fmt: skip
    return f


def test_without_levers_the_columns_are_the_contract(typed_folder, tmp_path, capsys):
    header, rows = sweep(typed_folder, tmp_path / "plain", capsys)
    assert tuple(header) == FRONTIER_COLUMNS and len(rows) == 3


def test_bus_type_columns_count_each_points_blocks_and_premium(typed_folder, tmp_path, capsys):
    from wrbus_opt.instance import load_instance

    params = load_instance(typed_folder).params
    out = tmp_path / "typed"
    header, rows = sweep(typed_folder, out, capsys, "--bus-types")
    types = list(TYPES)
    assert header == [*FRONTIER_COLUMNS, *(f"blocks_{t}" for t in types),
                      "bus_type_capital_usd_per_day"]  # fmt: skip
    bought = set()
    for r in rows:
        plan = json.loads((out / f"plan_alpha_{float(r['alpha']):g}.json").read_text())
        kinds = [b["bus_type"] for b in plan["blocks"]]
        assert [int(r[f"blocks_{t}"]) for t in types] == [kinds.count(t) for t in types]
        hand = sum(hand_premium_usd_per_day(TYPES[k][2], TYPES[k][3],
                                            float(params.discount_rate),
                                            float(params.service_days_per_year))
                   for k in kinds)  # fmt: skip
        assert float(r["bus_type_capital_usd_per_day"]) == pytest.approx(hand, rel=1e-12)
        bought |= {k for k in kinds if k != "ref"}
    assert bought, "the fixture must buy a bigger pack at some alpha"
    # the report's frontier table shows them
    assert main(["report", str(out)]) == 0
    capsys.readouterr()
    html = (out / "report.html").read_text()
    section = html.split('<section id="frontier">')[1].split("</section>")[0]
    assert all(f"<th>blocks on {t}</th>" in section for t in types)
    assert "<th>pack premium [USD/day]</th>" in section


def test_a_selection_of_types_has_columns_for_those_types_only(typed_folder, tmp_path, capsys):
    header, _ = sweep(typed_folder, tmp_path / "sel", capsys, "--bus-types", "huge")
    assert header[len(FRONTIER_COLUMNS):] == ["blocks_ref", "blocks_huge",
                                              "bus_type_capital_usd_per_day"]  # fmt: skip


def test_a_point_without_a_plan_has_empty_lever_cells(typed_folder):
    from wrbus_opt.energy.physics.model import PhysicsModel
    from wrbus_opt.optimise.api import prepare
    from wrbus_opt.optimise.solve_plan import solve_menu
    from wrbus_opt.simulate.risk import RiskSpec

    menu = prepare(typed_folder, SolveConfig(bus_types="all", winter_cv=False), PhysicsModel(), keep_energies=True).menu
    plan = solve_menu(menu, None, RiskSpec("fleet-mean", 0.5, 0), SolveSettings(profile="highs"))
    failed = dataclasses.replace(plan, choice=None, bus_type_summary=None, status="infeasible")
    table = frontier_table([plan, failed], bus_type_ids=menu.bus_type_ids, spares=True)
    lever = list(table.columns[len(FRONTIER_COLUMNS):])
    assert lever == [*(f"blocks_{t}" for t in TYPES), "bus_type_capital_usd_per_day",
                     "spare_buses", "spares_usd_per_day", "spare_locations"]  # fmt: skip
    assert table.iloc[1][lever].isna().all()
    assert table.iloc[0][lever[:3]].sum() == menu.n_blocks
    assert table.iloc[0]["spare_buses"] == 0 and table.iloc[0]["spare_locations"] == ""


def test_spare_columns_total_cost_and_locations(tmp_path, capsys):
    f = write_tiny_instance(tmp_path / "tiny", battery_usable_kwh=22.0, draws_per_day=20,
                            oos_draws_per_day=200, spare_bus_capital_usd=1000.0,
                            spare_driver_hours_per_day=0.0)  # fmt: skip
    out = tmp_path / "f"
    code = main(["frontier", str(f), "--model", "physics", "--alphas", "0.05,0.5",
                 "--no-winter-cv", "--spare-buses", "--out", str(out)])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    header, rows = read_rows(out / "frontier.csv")
    assert header == [*FRONTIER_COLUMNS, "spare_buses", "spares_usd_per_day", "spare_locations"]
    some = False
    for r in rows:
        plan = json.loads((out / f"plan_alpha_{float(r['alpha']):g}.json").read_text())
        spares = [s for s in plan["spare_buses"] if s["count"] > 0]
        assert int(r["spare_buses"]) == sum(s["count"] for s in spares)
        assert r["spare_locations"] == ";".join(f"{s['location']}={s['count']}" for s in spares)
        assert float(r["spares_usd_per_day"]) == pytest.approx(plan["cost_breakdown"]["spares"])
        some |= bool(spares)
    assert some, "the fixture's cheap spares are bought at alpha 0.05"
    assert main(["report", str(out)]) == 0
    capsys.readouterr()
    section = (out / "report.html").read_text().split('<section id="frontier">')[1]
    assert "<th>spares</th>" in section.split("</section>")[0]
