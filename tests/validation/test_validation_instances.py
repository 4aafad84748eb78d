"""Validation instances (instances/validation/NAME/): real slices whose known optima are derived
by brute force over the raw levers, scored by the simulator (formulations/validation.md).

Every check runs on a tmp copy (tests never write into shipped instances). The known optima are
re-derived here by the oracle, never copied from a run.
"""

from __future__ import annotations

import json
import math
import shutil
import tomllib
from datetime import date
from pathlib import Path

import pandas as pd
import pytest

from wrbus_opt import cli
from wrbus_opt.data.slice import SliceSpec, slice_instance, table_digests
from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.errors import InputError
from wrbus_opt.instance import instance_hash, load_instance
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.validation.known_optima import COLUMNS, read_known_optima

REPO = Path(__file__).resolve().parents[2]
VALIDATION = REPO / "instances" / "validation"
SHIPPED = sorted(p for p in VALIDATION.iterdir() if (p / "instance.toml").is_file())
SMALLEST = VALIDATION / "kingston-3"
REL_TOL = 1e-6  # wrbus_opt.validation.instances.REL_TOL
RERUN_REL_TOL = 1e-6
"""A cost re-derived here against the shipped one (derived on another CPU) [1]. Not exact up to
summation order: the heater fuel in the cost comes through the Sci-ML ensemble, evaluated in
float32 by torch, whose kernels differ between CPUs (kingston-3: 1.1e-9 relative on the 2-core
test machine, up to 3.5e-9 on another); the lever choices are compared exactly."""


def _copy(src: Path, tmp_path: Path) -> Path:
    dst = tmp_path / src.name
    shutil.copytree(src, dst)
    return dst


def _close(a: float, b: float) -> bool:
    if math.isinf(a) or math.isinf(b):
        return math.isinf(a) and math.isinf(b)
    return abs(a - b) <= REL_TOL * max(1.0, abs(b))


def test_three_to_five_real_instances_shipped() -> None:
    assert 3 <= len(SHIPPED) <= 5
    for folder in SHIPPED:
        meta = tomllib.loads((folder / "instance.toml").read_text())["instance"]
        assert meta["sliced_from"] in ("kingston", "durham")
        assert 3 <= len(meta["slice_blocks"]) <= 5
        assert (folder / "energy_model" / "sciml" / "sciml.json").is_file()
        size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
        assert size < 400_000, (folder.name, size)  # KB, not MB
        assert "Attribution of the source instance" in (folder / "SOURCE.md").read_text()


@pytest.mark.parametrize("folder", SHIPPED, ids=[p.name for p in SHIPPED])
def test_optimum_changes_with_alpha(folder: Path) -> None:
    """Non-degenerate: every measure has >= 2 distinct optima over the alpha grid, the
    fleet-mean >= 3; costs never rise with alpha; alpha 0 is feasible."""
    ko = read_known_optima(folder)
    assert list(ko.columns) == list(COLUMNS)
    for measure, rows in ko.groupby("measure"):
        rows = rows.sort_values("alpha")
        costs = rows["cost_usd_per_day"].to_numpy()
        assert math.isfinite(costs[0]), measure
        assert all(a >= b - 1e-9 for a, b in zip(costs, costs[1:], strict=False)), measure
        distinct = {round(c, 6) for c in costs}
        assert len(distinct) >= (3 if measure == "fleet-mean" else 2), (measure, costs)
        assert rows["option_choice"].nunique() >= len(distinct)


@pytest.fixture(scope="module")
def derived(tmp_path_factory) -> Path:
    """A copy of the smallest instance whose known optima were re-derived by the CLI."""
    inst = _copy(SMALLEST, tmp_path_factory.mktemp("validation"))
    (inst / "known_optima.csv").unlink()
    (inst / "known_optima.json").unlink()
    assert cli.main(["validate-solver", "--derive-optima", str(inst)]) == 0
    return inst


def test_rederived_optima_match_shipped(derived: Path) -> None:
    """The oracle re-run on a copy reproduces the shipped known_optima.csv: the same lever
    choice in every row, exactly, and its cost to :data:`RERUN_REL_TOL`."""
    fresh, shipped = read_known_optima(derived), read_known_optima(SMALLEST)
    assert len(fresh) == len(shipped) == 3 * 6
    for a, b in zip(fresh.itertuples(), shipped.itertuples(), strict=True):
        assert (a.measure, a.alpha) == (b.measure, b.alpha)
        assert a.option_choice == b.option_choice
        if math.isinf(b.cost_usd_per_day):
            assert math.isinf(a.cost_usd_per_day)
        else:
            assert a.cost_usd_per_day == pytest.approx(b.cost_usd_per_day, rel=RERUN_REL_TOL,
                                                       abs=0)  # fmt: skip
    prov = json.loads((derived / "known_optima.json").read_text())
    assert prov["combinations"] == 16**3 and prov["seed"] == 20260101
    assert prov["instance_hash"] == json.loads((SMALLEST / "known_optima.json").read_text())[
        "instance_hash"] == instance_hash(SMALLEST)  # fmt: skip


def test_optimum_rows_are_single_simulator_runs(derived: Path) -> None:
    """Each known optimum re-run alone -- the public generator's draws (draw_trip_scenarios),
    one kernel run, the simulator's daily cost -- has the CSV's cost and meets its alpha, and
    at alpha 0 every block is protected in every scenario."""
    import numpy as np

    from wrbus_opt.scenarios.trip_draws import draw_trip_scenarios
    from wrbus_opt.simulate.kernel import simulate
    from wrbus_opt.simulate.policies import BlockPlan, block_plan_charge
    from wrbus_opt.simulate.results import daily_cost_usd
    from wrbus_opt.simulate.trip_view import trip_timetable
    from wrbus_opt.validation.known_optima import in_sample_setup, parse_choice
    from wrbus_opt.validation.oracle import TripDrawArrays

    inst, tt, weather, model, spec = in_sample_setup(derived)
    ko = read_known_optima(derived)
    for choice, rows in ko.groupby("option_choice"):
        levers = parse_choice(choice)
        h, b, u = (np.array([levers[str(x)][i] for x in tt.block_ids]) for i in range(3))
        d = draw_trip_scenarios(
            EnergyContext(tt, weather, inst.params, model), spec, h, b.astype(float)
        )
        plan = BlockPlan("known", h.astype(bool), b.astype(float), u.astype(bool))
        res = simulate(trip_timetable(tt), TripDrawArrays(d.trip_kwh, d.lay_kwh, d.leg_fuel_l,
                                                         d.lay_fuel_l),
                       block_plan_charge(tt, inst.params, plan), inst.params)  # fmt: skip
        cost = daily_cost_usd(tt, plan, float(res.fuel_l.mean(axis=1).sum()), inst.params)
        risk = {"fleet-mean": res.failed.mean(), "per-block": res.failed.mean(axis=1).max(),
                "joint": (res.failed.sum(axis=0) > int(inst.params.joint_k)).mean()}  # fmt: skip
        for r in rows.itertuples():
            assert cost["cost_usd_per_day"] == pytest.approx(r.cost_usd_per_day, rel=1e-12)
            assert risk[r.measure] <= r.alpha + 1e-9, (r.measure, r.alpha, risk)
            if r.alpha == 0.0:
                assert not res.failed.any()


def test_policy_draws_are_the_generators(derived: Path) -> None:
    """The oracle's batched draws equal draw_trip_scenarios of each mixed policy, bit for bit."""
    import numpy as np

    from wrbus_opt.scenarios.trip_draws import draw_trip_scenarios, spec_day_tables
    from wrbus_opt.validation.known_optima import in_sample_setup
    from wrbus_opt.validation.oracle import policy_draws

    inst, tt, weather, model, spec = in_sample_setup(derived)
    ctx = EnergyContext(tt, weather, inst.params, model)
    tabled = ctx.with_tables(spec_day_tables(spec, weather, inst.params, model))
    rng = np.random.default_rng(5)
    for _ in range(2):
        h = rng.random(len(tt.block_ids)) < 0.5
        bvs = [rng.choice([1.0, 1.05, 1.1, 1.2], len(tt.block_ids)) for _ in range(3)]
        for bv, got in zip(bvs, policy_draws(tabled, spec, h, bvs), strict=True):
            ref = draw_trip_scenarios(ctx, spec, h, bv)
            assert np.array_equal(got.leg_kwh, ref.trip_kwh)
            assert np.array_equal(got.lay_kwh, ref.lay_kwh)
            assert np.array_equal(got.leg_fuel_l, ref.leg_fuel_l)
            assert np.array_equal(got.lay_fuel_l, ref.lay_fuel_l)


@pytest.mark.slow
def test_validate_solver_cli_on_a_validation_instance(tmp_path: Path, capsys) -> None:
    """Menu, extensive and SCIP reach the shipped known optima; the table is printed and
    written with provenance (brute force already re-derived above: --no-brute)."""
    from wrbus_opt.validation.instances import TABLE_COLUMNS

    cases, out = tmp_path / "cases", tmp_path / "out"
    _copy(SMALLEST, cases)
    code = cli.main(["validate-solver", "--cases", str(cases), "--no-brute", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0, text
    n = len(read_known_optima(SMALLEST))
    assert f"known optimum, menu, extensive, SCIP agree on {n}/{n} rows" in text
    table = pd.read_csv(out / "validate_solver.csv")
    assert list(table.columns) == list(TABLE_COLUMNS) and len(table) == n
    assert table["agree"].all() and table["scip_usd_per_day"].notna().all()
    doc = json.loads((out / "validate_solver.json").read_text())
    assert set(doc["provenance"]["instances"]) == {"kingston-3"}
    assert doc["provenance"]["rel_tol"] == REL_TOL and "pyscipopt" in doc["provenance"]


def test_wrong_known_optimum_disagrees(tmp_path: Path) -> None:
    """A known optimum off by 1 USD/day is flagged (the comparison can fail)."""
    from wrbus_opt.validation.instances import validate_instance

    inst = _copy(SMALLEST, tmp_path)
    ko = read_known_optima(inst)
    ko = ko[(ko["measure"] == "fleet-mean") & (ko["alpha"].isin([0.0, 0.2]))].copy()
    ko.loc[ko["alpha"] == 0.2, "cost_usd_per_day"] += 1.0
    ko.to_csv(inst / "known_optima.csv", index=False)
    table = validate_instance(inst, brute=False, scip=False)
    assert table.set_index("alpha")["agree"].to_dict() == {0.0: True, 0.2: False}


def test_solve_cli_matches_known_optimum(tmp_path: Path, capsys) -> None:
    inst = _copy(SMALLEST, tmp_path)
    ko = read_known_optima(inst).set_index(["measure", "alpha"])["cost_usd_per_day"]
    out = tmp_path / "out"
    code = cli.main(["solve", str(inst), "--alpha", "0.2", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    plan = json.loads((out / "plan.json").read_text())
    assert plan["status"] == "optimal"
    assert _close(plan["objective_usd_per_day"], ko[("fleet-mean", 0.2)])
    code = cli.main(["solve", str(inst), "--alpha", "0.2", "--model", "physics",
                     "--out", str(tmp_path / "phys")])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert json.loads((tmp_path / "phys" / "plan.json").read_text())["status"] == "optimal"


@pytest.mark.parametrize("folder", SHIPPED, ids=[p.name for p in SHIPPED])
def test_slice_reproduces_shipped_tables(folder: Path, tmp_path: Path) -> None:
    doc = tomllib.loads((folder / "instance.toml").read_text())
    meta, scen = doc["instance"], doc["parameters"]["scenario"]
    spec = SliceSpec(tuple(meta["slice_blocks"]), date.fromisoformat(meta["weather_from"]),
                     date.fromisoformat(meta["weather_to"]), scen["draws_per_day"],
                     scen["oos_draws_per_day"], scen["n_cold_days"])  # fmt: skip
    out = slice_instance(REPO / "instances" / meta["sliced_from"], spec, tmp_path / folder.name)
    assert table_digests(out) == table_digests(folder)
    # same instance: metadata and every parameter's value (the text also lists catalogue rows
    # added after the folder was written, at their defaults)
    new, old = load_instance(out), load_instance(folder)
    assert new.meta == old.meta
    assert new.params == old.params


def test_slice_unknown_block_is_one_line(tmp_path: Path, capsys) -> None:
    code = cli.main(["instance", "slice", str(REPO / "instances" / "kingston"),
                     "--blocks", "568442,NO_SUCH_BLOCK", "--out", str(tmp_path / "x")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "NO_SUCH_BLOCK" in err and "blocks.parquet" in err
    assert not (tmp_path / "x").exists()


def test_slice_keeps_blocks_terminals_and_weather_window(tmp_path: Path) -> None:
    src = REPO / "instances" / "kingston"
    spec = SliceSpec(("568442", "568571"), date(2017, 12, 20), date(2017, 12, 29))
    out = slice_instance(src, spec, tmp_path / "s")
    blocks = pd.read_parquet(out / "blocks.parquet")
    assert sorted(blocks["block_id"]) == ["568442", "568571"]
    lay = pd.read_parquet(out / "layovers.parquet")
    src_lay = pd.read_parquet(src / "layovers.parquet")
    assert len(lay) == src_lay["block_id"].isin(["568442", "568571"]).sum()
    terms = pd.read_parquet(out / "terminals.parquet")
    assert set(terms["terminal_id"]) == set(lay["terminal_id"])
    assert terms["n_layovers"].sum() == len(lay)
    w = pd.read_parquet(out / "weather.parquet")
    assert w["time_local"].dt.date.min() == date(2017, 12, 20)
    assert w["time_local"].dt.date.max() == date(2017, 12, 29)
    assert len(w) == 10 * 24


def test_slice_of_a_source_without_energy_caches_is_refused(tmp_path: Path) -> None:
    """A source never solved has no trained ensemble; its slice (a short weather window) could not
    train one, so the library refuses in one line and writes nothing."""
    src = REPO / "instances" / "kingston"
    bare = tmp_path / "bare"
    bare.mkdir()
    for p in src.iterdir():
        if p.is_file():
            shutil.copy2(p, bare / p.name)
    spec = SliceSpec(("568442",), date(2017, 12, 20), date(2017, 12, 29))
    with pytest.raises(InputError) as err:
        slice_instance(bare, spec, tmp_path / "s")
    assert "energy_model/sciml" in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "s").exists()


OTHERS = [p for p in SHIPPED if p != SMALLEST]  # kingston-3: the CLI test above (with SCIP)


@pytest.mark.slow
@pytest.mark.parametrize("folder", OTHERS, ids=[p.name for p in OTHERS])
def test_every_validation_instance_reaches_its_known_optima(folder: Path, tmp_path: Path) -> None:
    """Each other shipped validation instance solved as ``wrbus validate-solver`` solves it:
    the menu MILP at every row of its known_optima.csv, the extensive MILP at every row whose
    optimum is new for its measure (alpha 0 and each alpha where the known cost drops; the
    other rows repeat an optimum it already reached), each objective within REL_TOL of the
    shipped known optimum (an infeasible row only with ``inf``)."""
    from wrbus_opt.optimise.prepare import prepare
    from wrbus_opt.optimise.solve_plan import solve_menu
    from wrbus_opt.simulate.risk import RiskSpec

    inst = _copy(folder, tmp_path)
    known = read_known_optima(folder)
    assert len(known) == 3 * 6
    prep = prepare(inst, SolveConfig(winter_cv=False), None, keep_energies=True)
    k = int(prep.inst.params.joint_k)
    n_extensive, previous = 0, {}
    for r in known.itertuples():
        spec = RiskSpec(r.measure, float(r.alpha), k)
        forms = ["menu"]
        if not _close(previous.get(r.measure, math.nan), r.cost_usd_per_day):
            forms.append("extensive")
        previous[r.measure] = r.cost_usd_per_day
        for form in forms:
            plan = solve_menu(prep.menu, prep.energies, spec, SolveSettings(formulation=form, site_chargers=False, profile=None))
            got = math.inf if plan.status == "infeasible" else plan.objective_usd_per_day
            assert plan.status in ("optimal", "infeasible"), (form, r.measure, r.alpha)
            assert _close(float(got), r.cost_usd_per_day), (form, r.measure, r.alpha, got)
        n_extensive += len(forms) - 1
    # distinct optima over alpha: the check can fail at more than one cost per measure
    assert n_extensive >= 3 + 2 + 2
