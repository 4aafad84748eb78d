"""Documented flags through ``wrbus_opt.cli.main``: each changes what the README says it changes.

Expectations are derived here, not copied from a run: by hand from the tables (heater counts,
added hours, the coldest days, pack premiums, the calibration's level factor), from a property
of the model that holds by construction (charging adds energy on the same draws: it never
raises a block's failure count), or from a second command or code path (the brute-force known
optima against ``wrbus solve``, the benchmark's ablation against ``wrbus simulate``). Shipped
instances are copied to ``tmp_path`` first; nothing is written into ``instances/``.
"""

from __future__ import annotations

import json
import shutil
import tomllib
from datetime import date
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wrbus_opt.cli import main
from wrbus_opt.instance import instance_hash, load_instance

REPO = Path(__file__).resolve().parents[2]
VALIDATION = REPO / "instances" / "validation"
DATA = Path(__file__).resolve().parents[1] / "fixtures"
REL_TOL = 1e-6  # an objective against a known optimum (validate-solver's tolerance)


def run(argv, capsys=None) -> int:
    code = main([str(a) for a in argv])
    if capsys is not None:
        capsys.readouterr()
    return code


def copy(src: Path, dst: Path, **kw) -> Path:
    shutil.copytree(src, dst, **kw)
    return dst


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def kingston(tmp_path_factory) -> Path:
    return copy(REPO / "instances" / "kingston", tmp_path_factory.mktemp("flags") / "kingston")


@pytest.fixture(scope="module")
def k3(tmp_path_factory) -> Path:
    return copy(VALIDATION / "kingston-3", tmp_path_factory.mktemp("flags") / "kingston-3")


def daily_minima(folder: Path) -> pd.Series:
    w = pd.read_parquet(folder / "weather.parquet")
    return w.assign(day=w["time_local"].dt.date).groupby("day")["temp_c"].min()


def complete_days(folder: Path) -> set[date]:
    """Days whose 36 hours from local noon - 12 h (the hours a service day reads: to noon of
    the next day) all have a temperature; humidity and wind gaps are filled from the
    typical year, so temperature decides."""
    w = pd.read_parquet(folder / "weather.parquet")
    utc = pd.to_datetime(w["time_utc"], utc=True)
    good = set(utc[w["temp_c"].notna()])
    noon = w[w["time_local"].dt.hour == 12]
    out = set()
    for t_local, t_utc in zip(noon["time_local"], utc[noon.index], strict=True):
        origin = t_utc - pd.Timedelta(hours=12)
        if all(origin + pd.Timedelta(hours=h) in good for h in range(36)):
            out.add(t_local.date())
    return out


def coldest_complete_days(folder: Path, n: int) -> list[date]:
    mins = daily_minima(folder).sort_values(kind="stable")
    ok = complete_days(folder)
    return [d for d in mins.index if d in ok][:n]


# --- wrbus simulate: policy mode ----------------------------------------------------------


DRAWS = 20


@pytest.fixture(scope="module")
def policy_runs(kingston, tmp_path_factory):
    """``wrbus simulate`` of the coldest day (given as --day) under several policies."""
    root = tmp_path_factory.mktemp("policies")
    day = coldest_complete_days(kingston, 1)[0]
    runs = {
        "none": [], "ffh0.5": ["--ffh", "0.5"], "ffh1": ["--ffh", "1.0"],
        "oc": ["--opportunity-charging"],
        "oc+buffer": ["--opportunity-charging", "--buffer", "1.1"],
        "oc+buffer+ffh1": ["--opportunity-charging", "--buffer", "1.1", "--ffh", "1.0"],
    }  # fmt: skip
    out = {}
    for name, extra in runs.items():
        assert run(["simulate", kingston, "--model", "physics", "--draws", DRAWS, "--day", day,
                    *extra, "--out", root / name]) == 0  # fmt: skip
        out[name] = (read_json(root / name / "fleet.json")["fleet"],
                     pd.read_csv(root / name / "blocks.csv", dtype={"block_id": str}),
                     pd.read_csv(root / name / "days.csv"))  # fmt: skip
    return day, out


def _fail_counts(blocks: pd.DataFrame) -> np.ndarray:
    return np.rint(blocks["failure_probability"].to_numpy() * DRAWS).astype(int)


def test_simulate_records_the_policy_and_the_day(kingston, policy_runs):
    day, runs = policy_runs
    n_b = len(pd.read_parquet(kingston / "blocks.parquet"))
    for name, (fleet, blocks, days) in runs.items():
        assert days["day"].tolist() == [day.isoformat()], name
        assert fleet["draws_per_day"] == DRAWS and fleet["n_blocks"] == n_b == len(blocks)
        ffh = 1.0 if "ffh1" in name else 0.5 if "ffh0.5" in name else 0.0
        n_heat = round(ffh * n_b)  # Python's round, as the README's policy table says
        assert int(blocks["heater"].sum()) == n_heat
        assert fleet["ffh_fraction"] == pytest.approx(n_heat / n_b, rel=1e-12)
        buf = 1.1 if "buffer" in name else 1.0
        assert (blocks["buffer"] == buf).all()
        assert fleet["mean_buffer"] == pytest.approx(buf, rel=1e-12)
        oc = "oc" in name
        assert blocks["opportunity_charging"].tolist() == [oc] * n_b
        assert fleet["oc_fraction"] == (1.0 if oc else 0.0)
        assert (blocks["charged_kwh_mean"] > 0).any() == oc
    # heaters go to the same ranked blocks: 0.5 is a subset of 1.0
    half = runs["ffh0.5"][1]["heater"].to_numpy()
    assert (runs["ffh1"][1]["heater"].to_numpy() >= half).all()


def test_added_hours_of_a_buffer_by_hand(kingston, policy_runs):
    """added_hours = 0.1 x the scheduled running time (start to end) of every trip a layover
    follows."""
    trips = pd.read_parquet(kingston / "trips.parquet").set_index(["block_id", "trip_seq"])
    lay = pd.read_parquet(kingston / "layovers.parquet")
    followed = trips.loc[list(zip(lay["block_id"], lay["after_trip_seq"], strict=True))]
    want_h = 0.1 * float((followed["end_s"] - followed["start_s"]).sum()) / 3600.0
    assert len(trips) > len(lay) > 0
    fleet = policy_runs[1]["oc+buffer"][0]
    assert fleet["added_hours"] == pytest.approx(want_h, rel=1e-9)
    assert policy_runs[1]["oc"][0]["added_hours"] == 0.0


def test_more_levers_never_raise_the_failure(policy_runs):
    """Charging adds energy on the same draws (common random numbers), so no block fails in
    more draws with it; on the coldest day heaters, and a buffer with charging (a charger
    puts in more than the longer layover draws), lower the fleet failure too, and every lever
    together lowers it most."""
    runs = policy_runs[1]
    fail = {k: v[0]["failure_probability"] for k, v in runs.items()}
    assert (_fail_counts(runs["oc"][1]) <= _fail_counts(runs["none"][1])).all()
    assert fail["none"] >= fail["ffh0.5"] >= fail["ffh1"]
    assert fail["none"] > fail["ffh1"]  # the heater lever does something here
    assert fail["none"] > fail["oc"] >= fail["oc+buffer"] >= fail["oc+buffer+ffh1"]
    assert fail["oc+buffer+ffh1"] < fail["oc"]


def test_default_day_is_the_coldest_complete_day(kingston, policy_runs, tmp_path):
    day, runs = policy_runs
    assert run(["simulate", kingston, "--model", "physics", "--draws", DRAWS,
                "--out", tmp_path / "d"]) == 0  # fmt: skip
    assert pd.read_csv(tmp_path / "d" / "days.csv")["day"].tolist() == [day.isoformat()]
    same = pd.read_csv(tmp_path / "d" / "blocks.csv", dtype={"block_id": str})
    pd.testing.assert_frame_equal(same, runs["none"][1])
    # another --day: that day's weather (a mild one fails less)
    mild = daily_minima(kingston).idxmax()
    assert run(["simulate", kingston, "--model", "physics", "--draws", DRAWS, "--day", mild,
                "--out", tmp_path / "m"]) == 0  # fmt: skip
    fleet = read_json(tmp_path / "m" / "fleet.json")["fleet"]
    assert pd.read_csv(tmp_path / "m" / "days.csv")["day"].tolist() == [mild.isoformat()]
    assert fleet["failure_probability"] < runs["none"][0]["failure_probability"]


# --- wrbus benchmark -----------------------------------------------------------------------


def test_benchmark_writes_its_tables_and_agrees_with_simulate(tmp_path):
    """The seed's four policies with their levers; the ablation's rows are single ``wrbus
    simulate`` runs of those levers on that day (same seed and draws); charging never raises
    an ablation row's failure; --draws is recorded."""
    from wrbus_opt.simulate.policies import SEED_POLICIES

    folder = copy(VALIDATION / "kingston-4", tmp_path / "kingston-4")
    out = tmp_path / "bench"
    assert run(["benchmark", folder, "--model", "physics", "--draws", 5, "--out", out]) == 0
    for name in ("policies.csv", "ablation.csv", "envelope.csv", "summary.md", "benchmark.json"):
        assert (out / name).is_file(), name
    doc = read_json(out / "benchmark.json")
    assert doc["draws_per_day"] == 5 and doc["model"] == "physics"
    policies = pd.read_csv(out / "policies.csv")
    assert [tuple(r) for r in policies[["policy", "ffh_fraction", "buffer",
                                        "opportunity_charging"]].itertuples(index=False)] == [
        (p.name, p.ffh_fraction, p.buffer, p.opportunity_charging) for p in SEED_POLICIES]
    abl = pd.read_csv(out / "ablation.csv")
    coldest = coldest_complete_days(folder, 1)[0].isoformat()
    assert doc["days"][0] == coldest and set(abl["day"]) == {coldest}  # the coldest day's
    key = ["day", "ffh_fraction", "buffer"]
    on, off = (abl[abl["opportunity_charging"] == v].set_index(key)["failure_probability"]
               for v in (True, False))  # fmt: skip
    assert (on <= off.loc[on.index]).all() and (on < off.loc[on.index]).any()
    row = abl[(abl["opportunity_charging"]) & (abl["ffh_fraction"] == 0.0)
              & (abl["buffer"] == 1.0)].iloc[0]  # fmt: skip
    assert run(["simulate", folder, "--model", "physics", "--draws", 5, "--day", row["day"],
                "--opportunity-charging", "--out", tmp_path / "s"]) == 0  # fmt: skip
    fleet = read_json(tmp_path / "s" / "fleet.json")["fleet"]
    assert fleet["failure_probability"] == pytest.approx(row["failure_probability"], rel=1e-12)
    assert fleet["cost_usd_per_day"] == pytest.approx(row["cost_usd_per_day"], rel=1e-9)


# --- wrbus solve: --solver, --joint-formulation, --days ------------------------------------


@pytest.fixture
def highs_calls(monkeypatch):
    """Every HiGHS call of the run: its time limit, gap, raw options and constraint names."""
    import pyomo.environ as pyo
    from pyomo.contrib.appsi.solvers import Highs

    calls: list[dict] = []
    real = Highs.solve

    def spy(self, model, *args, **kwargs):
        calls.append({"time_limit": self.config.time_limit, "mip_gap": self.config.mip_gap,
                      "options": dict(self.highs_options),
                      "constraints": {c.local_name for c in
                                      model.component_objects(pyo.Constraint)}})  # fmt: skip
        return real(self, model, *args, **kwargs)

    monkeypatch.setattr(Highs, "solve", spy)
    return calls


def test_solver_profile_reaches_highs_and_the_plan(k3, tmp_path, highs_calls):
    mine = tmp_path / "mine.toml"
    mine.write_text('[solver]\nname = "mine"\nthreads = 1\ntime_limit_s = 45.5\n'
                    'mip_rel_gap = 0.02\nrandom_seed = 7\n')  # fmt: skip
    fast = tomllib.loads((REPO / "solvers" / "highs-fast.toml").read_text())["solver"]
    default = tomllib.loads((REPO / "solvers" / "highs.toml").read_text())["solver"]
    want = {"mine": {"name": "mine", "threads": 1, "time_limit_s": 45.5, "mip_rel_gap": 0.02,
                     "random_seed": 7}, "highs-fast": fast, None: default}  # fmt: skip
    for arg, prof in want.items():
        highs_calls.clear()
        out = tmp_path / str(arg)
        flag = [] if arg is None else ["--solver", mine if arg == "mine" else arg]
        assert run(["solve", k3, "--alpha", "0.2", "--model", "physics", *flag,
                    "--out", out]) == 0  # fmt: skip
        assert read_json(out / "plan.json")["provenance"]["solver_profile"] == prof
        assert highs_calls, "no HiGHS call seen"
        for c in highs_calls:
            assert c["mip_gap"] == prof["mip_rel_gap"]
            assert 0 < c["time_limit"] <= prof["time_limit_s"]
            assert c["options"]["random_seed"] == prof["random_seed"]
            assert c["options"]["threads"] == prof["threads"]


def test_joint_formulation_builds_other_rows_same_optimum(k3, tmp_path, highs_calls):
    """--joint-formulation bigm: the aggregated big-M rows (joint_excess, no joint_cap);
    strengthened (default): joint_cap and, for k = 0, the per-block joint_excess_block rows.
    Both reach the shipped known optimum of the joint measure."""
    from wrbus_opt.validation.known_optima import read_known_optima

    k = int(load_instance(k3).params.joint_k)
    assert k == 0
    known = read_known_optima(k3).set_index(["measure", "alpha"])["cost_usd_per_day"]
    rows, cost = {}, {}
    for form in ("strengthened", "bigm"):
        highs_calls.clear()
        out = tmp_path / form
        assert run(["solve", k3, "--alpha", "0.3", "--risk", "joint", "--joint-formulation",
                    form, "--no-winter-cv", "--out", out]) == 0  # fmt: skip
        rows[form] = highs_calls[0]["constraints"]
        cost[form] = read_json(out / "plan.json")["objective_usd_per_day"]
    assert {"joint_cap", "joint_excess_block"} <= rows["strengthened"]
    assert "joint_excess" not in rows["strengthened"]
    assert "joint_excess" in rows["bigm"] and not rows["bigm"] & {"joint_cap",
                                                                  "joint_excess_block"}
    for form in cost:
        assert cost[form] == pytest.approx(known[("joint", 0.3)], rel=REL_TOL)


def test_days_coldest_n_fits_the_n_coldest_days(kingston, tmp_path):
    out = tmp_path / "c3"
    assert run(["solve", kingston, "--alpha", "0.1", "--model", "physics", "--days",
                "coldest:3", "--no-winter-cv", "--out", out]) == 0  # fmt: skip
    plan = read_json(out / "plan.json")
    want = [d.isoformat() for d in coldest_complete_days(kingston, 3)]
    draws = load_instance(kingston).params
    for kind, per_day in (("in_sample", draws.draws_per_day),
                          ("out_of_sample", draws.oos_draws_per_day)):  # fmt: skip
        rec = plan["scenarios"][kind]
        assert sorted(rec["days"]) == sorted(want), kind
        assert rec["n_scenarios"] == 3 * per_day
    assert plan["provenance"]["days_selection"] == "coldest:3"


# --- --one-bus-type --------------------------------------------------------------------------


def test_one_bus_type_puts_the_fleet_on_one_pack(tmp_path):
    """Tiny instance with three packs: per block, the short block A stays on the reference
    pack and B takes a bigger one; --one-bus-type (with or without --bus-types) puts both on
    one type, priced as two pack premiums (annuity by hand), at no lower cost."""
    from test_bus_types import ROWS, catalogue_text, premium_usd_per_day
    from tiny_instance import write_tiny_instance

    folder = write_tiny_instance(tmp_path / "tiny", battery_usable_kwh=20.0, draws_per_day=12,
                                 oos_draws_per_day=120)  # fmt: skip
    (folder / "bus_types.csv").write_text(catalogue_text())
    params = load_instance(folder).params
    plans = {}
    for name, flags in {"each": ["--bus-types"], "one": ["--bus-types", "--one-bus-type"],
                        "one-alone": ["--one-bus-type"]}.items():  # fmt: skip
        out = tmp_path / name
        assert run(["solve", folder, "--alpha", "0.1", "--model", "physics", "--no-winter-cv",
                    *flags, "--out", out]) == 0  # fmt: skip
        plans[name] = read_json(out / "plan.json")
    types = {n: [b["bus_type"] for b in p["blocks"]] for n, p in plans.items()}
    assert len(set(types["each"])) == 2 and "ref" in types["each"]
    assert len(set(types["one"])) == 1 and types["one"] == types["one-alone"]
    chosen = types["one"][0]
    _, _, premium, years, _ = ROWS[chosen]
    capital = plans["one"]["bus_type_summary"]["bus_type_capital_usd_per_day"]
    assert capital == pytest.approx(2 * premium_usd_per_day(params, premium, years), rel=1e-9)
    assert plans["one"]["objective_usd_per_day"] >= plans["each"]["objective_usd_per_day"]
    assert plans["one"]["objective_usd_per_day"] == plans["one-alone"]["objective_usd_per_day"]


# --- --cache DIR -------------------------------------------------------------------------------


@pytest.mark.energyplus
def test_cache_dir_receives_the_energy_caches_not_the_instance(kingston, tmp_path):
    """A Kingston copy without energy caches: the EnergyPlus reference that
    --model physics_calibrated needs is made in DIR/NAME-HASH16/energyplus and the instance's
    files stay as they were; a validation instance whose caches live only under --cache DIR
    solves from them (the plan names the cache), training nothing."""
    bare = copy(kingston, tmp_path / "kingston",
                ignore=shutil.ignore_patterns("energyplus", "energy_model"))  # fmt: skip
    def files(folder: Path) -> dict[str, bytes | None]:
        return {p.name: p.read_bytes() if p.is_file() else None for p in folder.iterdir()}

    before = files(bare)
    cache = tmp_path / "cache"
    assert run(["simulate", bare, "--model", "physics_calibrated", "--cache", cache, "--draws",
                3, "--out", tmp_path / "s"]) == 0  # fmt: skip
    key = cache / f"kingston-{instance_hash(bare)[:16]}"
    assert (key / "energyplus" / "heating_hourly.csv.gz").is_file()
    assert files(bare) == before
    # sciml from a cache folder only
    v = copy(VALIDATION / "kingston-3", tmp_path / "kingston-3",
             ignore=shutil.ignore_patterns("energyplus", "energy_model"))  # fmt: skip
    vkey = cache / f"kingston-3-{instance_hash(v)[:16]}"
    for sub in ("energyplus", "energy_model"):
        shutil.copytree(VALIDATION / "kingston-3" / sub, vkey / sub)
    assert run(["solve", v, "--alpha", "0.2", "--cache", cache, "--out", tmp_path / "p"]) == 0
    prov = read_json(tmp_path / "p" / "plan.json")["provenance"]
    assert prov["energy_model"] == "sciml" and Path(prov["energy_cache"]) == vkey
    assert not (v / "energy_model").exists() and not (v / "energyplus").exists()


# --- --scheduler -------------------------------------------------------------------------------


def test_scheduler_runs_the_scoring_on_an_existing_cluster(tmp_path):
    """A solve joined to a running one-worker Dask cluster: the worker ran the scoring (it
    imported the scoring module, which it had not before) and the plan is the in-process one."""
    from tiny_instance import write_tiny_instance

    from wrbus_opt.engine import make_engine

    folder = write_tiny_instance(tmp_path / "tiny", battery_usable_kwh=25.0, draws_per_day=8,
                                 oos_draws_per_day=80)  # fmt: skip

    def loaded() -> bool:
        import sys

        return "wrbus_opt.simulate.scoring" in sys.modules

    docs = []
    with make_engine(workers=1) as engine:
        address = engine.cluster.scheduler_address
        assert address.startswith("tcp://")
        assert list(engine.client.run(loaded).values()) == [False]
        for extra in ([], ["--scheduler", address]):
            out = tmp_path / f"out{len(docs)}"
            assert run(["solve", folder, "--alpha", "0.2", "--model", "physics",
                        "--no-winter-cv", "--out", out, *extra]) == 0  # fmt: skip
            doc = read_json(out / "plan.json")
            docs.append({k: v for k, v in doc.items() if k not in ("solve_seconds",
                                                                   "provenance")})  # fmt: skip
        assert list(engine.client.run(loaded).values()) == [True]
    assert docs[0] == docs[1]


# --- validate-solver --synthetic | --site-chargers | --no-scip ---------------------------------


@pytest.fixture(scope="module")
def mixed_cases(tmp_path_factory) -> Path:
    """The tiny-* cases beside a real validation instance (durham-4)."""
    root = tmp_path_factory.mktemp("cases") / "validation"
    for name in ("tiny-1", "tiny-2", "durham-4"):
        shutil.copytree(VALIDATION / name, root / name)
    return root


def _table(text: str) -> pd.DataFrame:
    lines = text.strip().splitlines()
    head = lines[0].split()
    return pd.DataFrame([ln.split() for ln in lines[1:-1]], columns=head)


@pytest.mark.slow
def test_validate_solver_synthetic_and_site_chargers(mixed_cases, capsys):
    """--synthetic runs the tiny-* cases only, though a real instance is there; --site-chargers
    runs them with terminal siting (a charger's capital changes some optima); every row agrees
    (brute force = menu = extensive)."""
    tables = {}
    for flag in ("--synthetic", "--site-chargers"):
        code = main(["validate-solver", "--cases", str(mixed_cases), flag])
        text = capsys.readouterr().out
        assert code == 0, text
        tables[flag] = t = _table(text)
        assert sorted(set(t["case"])) == ["tiny-1", "tiny-2"]
        assert set(t["site_chargers"]) == {"True" if flag == "--site-chargers" else "False"}
        assert (t["agree"] == "True").all()
        assert text.strip().splitlines()[-1] == (
            f"brute force, menu and extensive agree on {len(t)}/{len(t)} cases")
    a, b = (tables[f].set_index(["case", "measure", "alpha"])["brute_usd_per_day"].astype(float)
            for f in ("--synthetic", "--site-chargers"))  # fmt: skip
    assert (a != b.loc[a.index]).any()


def test_validate_solver_no_scip_leaves_scip_out(mixed_cases, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["validate-solver", "--cases", str(mixed_cases), "--no-brute", "--no-scip",
                 "--out", str(out)])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0, text
    assert text.strip().splitlines()[-1].startswith(
        "known optimum, menu, extensive agree on 18/18 rows")
    table = pd.read_csv(out / "validate_solver.csv")
    assert set(table["instance"]) == {"durham-4"}
    assert table["scip_usd_per_day"].isna().all() and table["brute_usd_per_day"].isna().all()
    assert table["agree"].all()
    prov = read_json(out / "validate_solver.json")["provenance"]
    assert prov["scip"] is False and prov["brute"] is False and "pyscipopt" not in prov


# --- instance known-optima ---------------------------------------------------------------------


def test_instance_known_optima_alphas_and_model_match_the_milp(tmp_path, capsys):
    """known-optima --alphas --model physics: the rows of those alphas and that model, and the
    brute-force optimum of each measure is what ``wrbus solve --model physics`` reaches."""
    folder = copy(VALIDATION / "kingston-3", tmp_path / "kingston-3")
    assert run(["instance", "known-optima", folder, "--alphas", "0.1,0.3", "--model",
                "physics"], capsys) == 0  # fmt: skip
    ko = pd.read_csv(folder / "known_optima.csv")
    assert sorted(set(ko["alpha"])) == [0.1, 0.3] and len(ko) == 3 * 2
    prov = read_json(folder / "known_optima.json")
    assert prov["energy_model"] == "physics" and prov["instance_hash"] == instance_hash(folder)
    shipped = pd.read_csv(VALIDATION / "kingston-3" / "known_optima.csv")
    merged = ko.merge(shipped, on=["measure", "alpha"], suffixes=("", "_sciml"))
    assert (merged["cost_usd_per_day"] != merged["cost_usd_per_day_sciml"]).any()  # the model
    known = ko.set_index(["measure", "alpha"])["cost_usd_per_day"]
    for measure in ("fleet-mean", "per-block"):
        out = tmp_path / measure
        assert run(["solve", folder, "--alpha", "0.3", "--risk", measure, "--model", "physics",
                    "--out", out], capsys) == 0  # fmt: skip
        got = read_json(out / "plan.json")["objective_usd_per_day"]
        assert got == pytest.approx(known[(measure, 0.3)], rel=REL_TOL)


# --- instance slice, energy calibrate ----------------------------------------------------------


SLICE_BLOCKS = ("568442", "568571")


@pytest.fixture(scope="module")
def sliced(kingston, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("slice") / "s"
    assert run(["instance", "slice", kingston, "--blocks", ",".join(SLICE_BLOCKS),
                "--weather-from", "2017-01-01", "--weather-to", "2017-12-31",
                "--draws-per-day", 4, "--oos-draws-per-day", 8, "--n-cold-days", 1,
                "--name", "two-blocks", "--out", out]) == 0  # fmt: skip
    return out


def test_instance_slice_flags_land_in_the_instance(kingston, sliced):
    inst = load_instance(sliced)
    assert inst.meta["name"] == "two-blocks"
    assert tuple(inst.meta["slice_blocks"]) == SLICE_BLOCKS
    p = inst.params
    assert (p.draws_per_day, p.oos_draws_per_day, p.n_cold_days) == (4, 8, 1)
    assert sorted(pd.read_parquet(sliced / "blocks.parquet")["block_id"]) == list(SLICE_BLOCKS)
    legs = pd.read_parquet(sliced / "legs.parquet")
    src = pd.read_parquet(kingston / "legs.parquet")
    src = src[src["block_id"].isin(SLICE_BLOCKS)]
    assert len(legs) == len(src) and legs["distance_km"].sum() == pytest.approx(
        src["distance_km"].sum(), rel=1e-12)  # fmt: skip
    w = pd.read_parquet(sliced / "weather.parquet")
    src_w = pd.read_parquet(kingston / "weather.parquet")
    year = src_w[src_w["time_local"].dt.year == 2017]
    assert len(w) == len(year) == 8760
    np.testing.assert_array_equal(w["temp_c"].to_numpy(), year["temp_c"].to_numpy())
    assert (sliced / "energy_model" / "sciml" / "sciml.json").is_file()  # the parent's caches


def _calibrate(folder: Path, out: Path, x: float, *extra) -> dict:
    assert run(["energy", "calibrate", folder, "--fleet-kwh-per-km", x, "--period", 2017,
                *extra, "--out", out]) == 0  # fmt: skip
    return read_json(out / "calibration.json")


def _value(doc: dict, name: str) -> float:
    return doc["parameters"][name]["value"]


@pytest.mark.slow
def test_energy_calibrate_one_number_heater_mode_and_install(sliced, tmp_path, capsys):
    """One factor k scales traction_scale and aux_power_kw together; resistive heat (COP 1)
    needs more battery energy than the heat pump (COP >= 1), so less scaling; the charger-side
    figure X equals the battery figure X * charging_efficiency; --install writes
    calibration.toml, changes the hash, and a second calibration of the installed instance to
    the same figure finds nothing left to scale (k = 1)."""
    folder = copy(sliced, tmp_path / "s")
    h0 = instance_hash(folder)
    x = 1.5
    pump = _calibrate(folder, tmp_path / "pump", x)
    resist = _calibrate(folder, tmp_path / "res", x, "--heater-mode", "resistive")
    assert instance_hash(folder) == h0 and not (folder / "calibration.toml").exists()
    for doc in (pump, resist):
        s, a = (doc["parameters"][n] for n in ("traction_scale", "aux_power_kw"))
        assert s["value"] / s["before"] == pytest.approx(a["value"] / a["before"], rel=1e-12)
        assert s["value"] / s["before"] == pytest.approx(doc["level_factor"], rel=1e-12)
        assert doc["kwh_per_km_model_after"] == pytest.approx(x, rel=1e-9)
        assert doc["period"] == 2017
        assert doc["n_days"] == len([d for d in complete_days(folder) if d.year == 2017])
    assert pump["cabin_heater_mode"] == "heat_pump" and resist["cabin_heater_mode"] == "resistive"
    assert resist["kwh_per_km_model_before"] > pump["kwh_per_km_model_before"]
    assert resist["level_factor"] < pump["level_factor"]
    eta = load_instance(folder).params.charging_efficiency
    grid = _calibrate(folder, tmp_path / "grid", x, "--includes-non-operating")
    battery = _calibrate(folder, tmp_path / "bat", x * eta)
    assert grid["level_factor"] == pytest.approx(battery["level_factor"], rel=1e-12)
    # install
    doc = _calibrate(folder, tmp_path / "inst", x, "--heater-mode", "resistive", "--install")
    assert (folder / "calibration.toml").is_file() and instance_hash(folder) != h0
    toml = tomllib.loads((folder / "calibration.toml").read_text())
    assert toml["calibration"]["instance_hash_before"] == h0
    assert toml["calibration"]["fleet_kwh_per_km"] == x and toml["calibration"]["period"] == 2017
    params = load_instance(folder).params
    assert params.cabin_heater_mode == 1
    assert params.traction_scale == pytest.approx(_value(doc, "traction_scale"), rel=1e-12)
    again = _calibrate(folder, tmp_path / "again", x)
    assert again["cabin_heater_mode"] == "resistive"
    assert again["kwh_per_km_model_before"] == pytest.approx(x, rel=1e-9)
    assert again["level_factor"] == pytest.approx(1.0, rel=1e-9)
    # a year the record does not cover completely: one line naming the years it does
    code = main(["energy", "calibrate", str(folder), "--fleet-kwh-per-km", "1.5", "--period",
                 "2018", "--out", str(tmp_path / "x")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--period" in err and "[2017]" in err


# --- instance build --name --attribution, several --weather -------------------------------------


def test_instance_build_name_attribution_and_several_weather_files(tmp_path, capsys):
    weather = [DATA / "weather" / "eccc_legacy_2017-01_cut.csv",
               DATA / "weather" / "eccc_legacy_2017-09_rh_missing_cut.csv"]  # fmt: skip
    notes = [DATA / "gtfs" / "SOURCE.md", DATA / "weather" / "SOURCE.md"]
    out = tmp_path / "folder-name"
    code = main(["instance", "build", "--gtfs", str(DATA / "gtfs" / "kingston_cut"),
                 *[a for w in weather for a in ("--weather", str(w))], "--service-date",
                 "2026-03-17", "--name", "my-name",
                 *[a for n in notes for a in ("--attribution", str(n))], "--out", str(out)])  # fmt: skip
    _, err = capsys.readouterr()
    assert code == 0, err
    inst = load_instance(out)
    assert inst.meta["name"] == "my-name"
    assert inst.meta["weather_files"] == [w.name for w in weather]
    source = (out / "SOURCE.md").read_text(encoding="utf-8")
    assert source.startswith("# Instance `my-name`")
    for n in notes:
        assert n.read_text(encoding="utf-8").strip() in source
    # every observed hour of both files is in the record (ECCC rows: after the 16-line header)
    observed = 0
    for w in weather:
        rows = pd.read_csv(w, skiprows=15, encoding="utf-8-sig")
        observed += int(rows["Temp (°C)"].notna().sum())
    rec = pd.read_parquet(out / "weather.parquet")
    assert observed == 31 + 8 and int(rec["temp_c"].notna().sum()) == observed
    assert rec["time_local"].min() == pd.Timestamp("2017-01-01 00:00")
    assert rec["time_local"].dt.month.isin([9]).any() and rec["time_local"].dt.month.isin([1]).any()


def test_weather_takes_several_files_after_one_flag_and_repeated_flags():
    """``--weather a b --weather c`` (a shell glob of monthly files after one flag) keeps every
    file, in order."""
    from wrbus_opt.cli import build_parser

    args = build_parser().parse_args(
        ["instance", "build", "--gtfs", "feed.zip", "--weather", "a.csv", "b.csv",
         "--weather", "c.csv", "--service-date", "2026-03-18", "--out", "x"]
    )  # fmt: skip
    assert args.weather == ["a.csv", "b.csv", "c.csv"]
