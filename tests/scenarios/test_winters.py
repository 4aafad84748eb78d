"""Winters (issue 11): July-June seasons, ``--days``, leave-one-winter-out folds, plans robust
over winters.

Known optima come from brute force over every combination of per-block options (the menu's
kernel-scored failure rows, the measure written out by hand here, within-winter weights by
hand); fold days come from the hand-made weather record below, not from a run. The
multi-winter instance is written to ``tmp_path``; shipped instances are not touched.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from datetime import date
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from contracts import FRONTIER_COLUMNS, PLAN_JSON_KEYS, WINTER_CV_ENTRY_KEYS
from tiny_instance import tiny_tables

from wrbus_opt.cli import main
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.errors import InputError
from wrbus_opt.instance import load_instance, write_instance
from wrbus_opt.optimise.api import prepare
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.menu import ModelOptions
from wrbus_opt.optimise.plan import build_formulation
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.parameters import make_parameters
from wrbus_opt.scenarios.winters import (
    DaySelection,
    WinterDays,
    design_days,
    winter_folds,
    winter_label,
)
from wrbus_opt.simulate.oos import oos_bound
from wrbus_opt.simulate.options import OptionSpace
from wrbus_opt.simulate.risk import RiskSpec, group_weights
from wrbus_opt.validation.ladder import case_menu, random_case

OBJ_REL_TOL = 1e-6
"""The solver profile's ``mip_rel_gap``: a solved objective lies in
``[optimum, optimum * (1 + OBJ_REL_TOL)]`` (an objective below the brute-force optimum means
the risk rows are too loose)."""
RISK_TOL = 1e-9
"""The risk rows' rhs slack (``RISK_RHS_TOL``): a measure <= alpha + this meets alpha."""


def d(text: str) -> date:
    return date.fromisoformat(text)


# --- 1. winters, --days, folds -----------------------------------------------------------


@pytest.mark.parametrize(
    ("day", "label"),
    [(date(2018, 6, 30), "2017-18"), (date(2018, 7, 1), "2018-19"),
     (date(2019, 1, 15), "2018-19"), (date(2019, 6, 30), "2018-19"),
     (date(2018, 12, 31), "2018-19"), (date(1999, 12, 31), "1999-00"),
     (date(2000, 1, 1), "1999-00"), (date(2009, 7, 1), "2009-10")],
)  # fmt: skip
def test_winter_label_is_the_july_june_season(day, label):
    assert winter_label(day) == label


@pytest.mark.parametrize(
    ("text", "kind", "n", "shown"),
    [("coldest", "coldest", None, "coldest:8"), ("coldest:5", "coldest", 5, "coldest:5"),
     ("coldest:1", "coldest", 1, "coldest:1"), (" cold-waves ", "cold-waves", None, "cold-waves"),
     ("coldest:12", "coldest", 12, "coldest:12")],
)  # fmt: skip
def test_day_selection_parses_good_inputs(text, kind, n, shown):
    sel = DaySelection.parse(text)
    assert (sel.kind, sel.n) == (kind, n)
    assert sel.text(8) == shown
    assert sel.count(8) == (None if kind == "cold-waves" else (n or 8))


@pytest.mark.parametrize(
    "text", ["coldest:0", "coldest:", "coldest:x", "coldest:-2", "coldest:2.5", "warmest",
             "cold-waves:3", "", "Coldest:3", "coldest 3"],
)  # fmt: skip
def test_day_selection_refuses_bad_inputs_in_one_line_naming_days(text):
    with pytest.raises(InputError) as exc:
        DaySelection.parse(text)
    msg = str(exc.value)
    assert msg.startswith("--days: ") and "\n" not in msg
    assert "coldest:N" in msg and "cold-waves" in msg


def test_cli_refuses_a_bad_days_selection(tmp_path, capsys):
    code = main(["solve", str(tmp_path), "--alpha", "0.1", "--days", "coldest:0", "--out",
                 str(tmp_path / "o")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "--days" in err and len(err.strip().splitlines()) == 1


# Hand-made design days: minimum [degC] and winter written out (June 30 closes 2015-16,
# July 1 opens 2016-17).
HAND = {
    date(2016, 1, 5): (-20.0, "2015-16"), date(2015, 12, 20): (-12.0, "2015-16"),
    date(2016, 6, 30): (-8.0, "2015-16"),
    date(2016, 7, 1): (-25.0, "2016-17"), date(2017, 1, 10): (-15.0, "2016-17"),
    date(2018, 2, 1): (-18.0, "2017-18"), date(2018, 1, 1): (-10.0, "2017-18"),
    date(2017, 12, 1): (-9.0, "2017-18"),
}  # fmt: skip


def hand_winter_days() -> WinterDays:
    days = tuple(sorted(HAND, key=lambda v: (HAND[v][0], v)))
    return WinterDays(days, {v: HAND[v][0] for v in HAND}, {v: HAND[v][1] for v in HAND})


def test_winter_days_select_and_of():
    wd = hand_winter_days()
    assert wd.winters == ("2015-16", "2016-17", "2017-18")
    assert all(winter_label(v) == w for v, (_, w) in HAND.items())
    assert wd.of(("2017-18",)) == (date(2018, 2, 1), date(2018, 1, 1), date(2017, 12, 1))
    assert wd.of({"2016-17", "2015-16"}) == (
        date(2016, 7, 1), date(2016, 1, 5), date(2017, 1, 10), date(2015, 12, 20),
        date(2016, 6, 30))  # fmt: skip
    coldest2 = DaySelection("coldest", 2)
    assert wd.select(coldest2, 8) == (date(2016, 7, 1), date(2016, 1, 5))
    assert wd.select(DaySelection("coldest"), 3) == (date(2016, 7, 1), date(2016, 1, 5),
                                                     date(2018, 2, 1))  # fmt: skip
    assert wd.select(DaySelection("cold-waves"), 3) == wd.days and len(wd.days) == 8
    assert wd.select(coldest2, 8, ("2017-18",)) == (date(2018, 2, 1), date(2018, 1, 1))
    assert wd.select(DaySelection("coldest", 5), 8, ("2016-17",)) == (date(2016, 7, 1),
                                                                     date(2017, 1, 10))  # fmt: skip


def test_winter_folds_coldest_n_of_the_other_winters_pooled():
    folds = winter_folds(hand_winter_days(), DaySelection("coldest", 2), 8)
    got = {f.winter: (f.train_days, f.test_days) for f in folds}
    assert [f.winter for f in folds] == ["2015-16", "2016-17", "2017-18"]
    assert got["2015-16"] == ((date(2016, 7, 1), date(2018, 2, 1)),
                              (date(2016, 1, 5), date(2015, 12, 20)))  # fmt: skip
    assert got["2016-17"] == ((date(2016, 1, 5), date(2018, 2, 1)),
                              (date(2016, 7, 1), date(2017, 1, 10)))  # fmt: skip
    assert got["2017-18"] == ((date(2016, 7, 1), date(2016, 1, 5)),
                              (date(2018, 2, 1), date(2018, 1, 1)))  # fmt: skip
    # N from the catalogue default when the selection has none
    dflt = winter_folds(hand_winter_days(), DaySelection("coldest"), 1)
    assert [(f.train_days, f.test_days) for f in dflt] == [
        ((date(2016, 7, 1),), (date(2016, 1, 5),)), ((date(2016, 1, 5),), (date(2016, 7, 1),)),
        ((date(2016, 7, 1),), (date(2018, 2, 1),))]  # fmt: skip


def test_winter_folds_cold_waves_take_every_day():
    wd = hand_winter_days()
    for f in winter_folds(wd, DaySelection("cold-waves"), 8):
        own = {v for v, (_, w) in HAND.items() if w == f.winter}
        assert set(f.test_days) == own and set(f.train_days) == set(HAND) - own
        assert len(f.train_days) + len(f.test_days) == len(HAND)
        for days in (f.train_days, f.test_days):  # coldest first
            assert [HAND[v][0] for v in days] == sorted(HAND[v][0] for v in days)


def test_group_weights_by_hand():
    w = np.array([0.1, 0.2, 0.3, 0.4])
    got = group_weights(w, np.array([1, 0, 1, 0]))
    want = np.array([[0.0, 0.2 / 0.6, 0.0, 0.4 / 0.6], [0.1 / 0.4, 0.0, 0.3 / 0.4, 0.0]])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(group_weights(w, np.zeros(4, int)), [w], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="group 1"):
        group_weights(w, np.array([0, 2, 2, 0]))  # group 1 has no scenario
    with pytest.raises(ValueError, match="group 1"):
        group_weights(np.array([0.5, 0.5, 0.0]), np.array([0, 0, 1]))


# --- 2. robust formulation on synthetic menus, by brute force -------------------------------


def measure(fail: np.ndarray, w: np.ndarray, spec: RiskSpec) -> float:
    """The risk measure of a ``(B, S)`` failure matrix under scenario weights ``w``."""
    f = np.asarray(fail, dtype=float)
    if spec.measure == "fleet-mean":
        return float((f.mean(axis=0) * w).sum())
    if spec.measure == "per-block":
        return float((f @ w).max())
    return float(((f.sum(axis=0) > spec.k) * w).sum())


def within(w: np.ndarray, group: np.ndarray) -> list[np.ndarray]:
    """Per group, the scenario weights renormalised within it (zero elsewhere)."""
    return [np.where(group == g, w, 0.0) / w[group == g].sum() for g in range(group.max() + 1)]


@dataclasses.dataclass(frozen=True)
class Brute:
    cost: float  # inf: no combination meets alpha in every group
    choice: tuple[int, ...] | None
    min_max_risk: float  # min over combinations of the worst group's measure


def brute(menu, spec: RiskSpec, groups: list[np.ndarray]) -> Brute:
    """Least-cost option combination whose measure is <= alpha in every weight vector."""
    fail, cost = np.asarray(menu.fail, bool), np.asarray(menu.cost_usd_per_day, float)
    best, arg, mm = np.inf, None, np.inf
    for combo in itertools.product(*[menu.block_options(b) for b in range(menu.n_blocks)]):
        o = list(combo)
        worst = max(measure(fail[o], w, spec) for w in groups)
        mm = min(mm, worst)
        c = float(cost[o].sum())
        if worst <= spec.alpha + RISK_TOL and c < best:
            best, arg = c, tuple(int(v) for v in o)
    return Brute(best, arg, mm)


def assert_optimum(plan, want: float) -> None:
    assert plan.status == "optimal", plan.status
    assert plan.objective_usd_per_day >= want - 1e-9, "beats the true optimum: rows too loose"
    assert plan.objective_usd_per_day <= want + OBJ_REL_TOL * max(1.0, want)


SPECS = (RiskSpec("fleet-mean", 0.15), RiskSpec("per-block", 0.4), RiskSpec("joint", 0.25, 1))


def grouped_case(seed: int, energy_scale: float = 1.0):
    """A 3-block random case, 12 scenarios with unequal weights in 3 interleaved winters of
    5, 4 and 3 scenarios."""
    case = random_case(seed, n_blocks=3, n_scenarios=12, energy_scale=energy_scale)
    menu, en = case_menu(case, OptionSpace(buffer_levels=(1.0, 1.2)))
    rng = np.random.default_rng(100 + seed)
    w = rng.uniform(0.5, 1.5, 12)
    w /= w.sum()
    group = rng.permutation(np.repeat([0, 1, 2], [5, 4, 3]))
    menu = dataclasses.replace(menu, weights=w, scenario_group=group,
                               group_labels=("2016-17", "2017-18", "2018-19"))  # fmt: skip
    return menu, en, w, group


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.measure)
@pytest.mark.parametrize("formulation", ["menu", "extensive"])
def test_robust_plan_is_the_brute_force_optimum_in_every_winter(seed, spec, formulation):
    menu, en, w, group = grouped_case(seed)
    rob_bf, plain_bf = brute(menu, spec, within(w, group)), brute(menu, spec, [w])
    plain = solve_menu(menu, en, spec, SolveSettings(formulation=formulation))
    rob = solve_menu(menu, en, spec, SolveSettings(formulation=formulation, robust=True))
    assert rob.robust == "winters" and plain.robust is None
    assert_optimum(plain, plain_bf.cost)
    assert rob_bf.cost >= plain_bf.cost  # every winter holding implies the pooled one holds
    if np.isinf(rob_bf.cost):
        assert rob.status == "infeasible" and rob.choice is None
        return
    assert_optimum(rob, rob_bf.cost)
    assert rob.objective_usd_per_day >= plain.objective_usd_per_day - OBJ_REL_TOL * max(
        1.0, plain.objective_usd_per_day)  # fmt: skip
    fail = np.asarray(menu.fail, bool)[list(rob.choice)]
    want = {lab: measure(fail, wg, spec) for lab, wg in zip(menu.group_labels, within(w, group),
                                                            strict=True)}  # fmt: skip
    assert set(rob.per_winter_in_sample) == set(want)
    for lab, v in want.items():
        assert rob.per_winter_in_sample[lab] == pytest.approx(v, rel=1e-12, abs=1e-15)
        assert v <= spec.alpha + RISK_TOL
    assert rob.in_sample_failure == pytest.approx(measure(fail, w, spec), rel=1e-12, abs=1e-15)


def test_the_synthetic_cases_need_robustness():
    """The parametrised cases are not vacuous: for every measure some case's robust optimum
    costs strictly more than the plain one (brute force)."""
    for spec in SPECS:
        premiums = []
        for seed in range(6):
            menu, _, w, group = grouped_case(seed)
            premiums.append(brute(menu, spec, within(w, group)).cost - brute(menu, spec, [w]).cost)
        assert max(premiums) > 1e-6, spec


@pytest.mark.parametrize("formulation", ["menu", "extensive"])
@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.measure)
def test_a_single_winter_group_changes_nothing(formulation, spec):
    menu, en, w, _ = grouped_case(4)
    one = dataclasses.replace(menu, scenario_group=np.zeros(12, dtype=np.int64),
                              group_labels=("2018-19",))  # fmt: skip
    want = brute(one, spec, [w]).cost
    rob = solve_menu(one, en, spec, SolveSettings(formulation=formulation, robust=True))
    plain = solve_menu(one, en, spec, SolveSettings(formulation=formulation))
    assert_optimum(rob, want)
    assert_optimum(plain, want)
    assert rob.per_winter_in_sample == {"2018-19": pytest.approx(rob.in_sample_failure,
                                                                 rel=1e-12, abs=1e-15)}  # fmt: skip


@pytest.mark.parametrize("formulation", ["menu", "extensive"])
@pytest.mark.parametrize("measure_name", ["fleet-mean", "per-block", "joint"])
def test_unmeetable_robust_target_reports_the_min_max_risk(formulation, measure_name):
    menu, en, w, group = grouped_case(3, energy_scale=2.0)  # no plan is risk-free
    probe = brute(menu, RiskSpec(measure_name, 1.0, 1), within(w, group))
    assert probe.min_max_risk > 0.0, "needs a case where no plan is risk-free in every winter"
    spec = RiskSpec(measure_name, probe.min_max_risk * 0.99, 1)
    assert np.isinf(brute(menu, spec, within(w, group)).cost)
    rob = solve_menu(menu, en, spec, SolveSettings(formulation=formulation, robust=True))
    assert rob.status == "infeasible" and rob.choice is None
    assert rob.min_achievable_risk == pytest.approx(probe.min_max_risk, rel=1e-9, abs=1e-9)


def test_robust_needs_winter_labels():
    menu, en, _, _ = grouped_case(0)
    bare = dataclasses.replace(menu, scenario_group=None, group_labels=())
    with pytest.raises(InputError, match="--robust"):
        solve_menu(bare, en, RiskSpec("fleet-mean", 0.2), SolveSettings(robust=True))


def test_robust_extensive_model_keeps_its_charge_set():
    """The winter-group set must not replace the extensive model's ``G`` (the index set of the
    charge variables ``g[b,p,s]`` and the ``charge_cap`` rows)."""
    menu, en, _, _ = grouped_case(1)
    for measure_name in ("fleet-mean", "per-block", "joint"):
        opts = ModelOptions(RiskSpec(measure_name, 0.3, 1), robust=True)
        m, _ = build_formulation(menu, en, opts, "extensive")
        assert len(m.charge_cap) > 0, "needs a case with charging"
        assert m.G.dimen == 3 and m.charge_cap.index_set() is m.G and m.charged_kwh.index_set() is m.G
        rows = {"fleet-mean": "risk_fleet_mean_group", "per-block": "risk_per_block_group",
                "joint": "joint_target_group"}[measure_name]  # fmt: skip
        n_rows = 3 * (menu.n_blocks if measure_name == "per-block" else 1)
        assert len(getattr(m, rows)) == n_rows


# --- 3. folds are re-weightings of already scored scenarios ----------------------------------

# A 3.5-year hourly record (2016-07-01 .. 2019-12-31), +5 degC except these whole local days:
# the 10th percentile of the daily minima is then +5 and exactly these 9 days are cold-wave
# days. Winter 2019-20 has none (no fold).
COLD = {
    "2017-01-20": -22.0, "2017-02-10": -18.0, "2016-12-15": -9.0,  # 2016-17
    "2018-01-05": -11.0, "2018-01-25": -10.0, "2017-12-28": -8.0,  # 2017-18
    "2019-01-21": -20.0, "2019-02-01": -12.0, "2018-12-20": -6.0,  # 2018-19
}  # fmt: skip
WINTERS = ("2016-17", "2017-18", "2018-19")
BY_COLD = tuple(sorted((d(k) for k in COLD), key=lambda v: COLD[v.isoformat()]))
N_COLD = 3
# coldest:3 folds by hand: the 3 coldest of the other two winters / of the held-out one
FOLDS = {
    "2016-17": (("2019-01-21", "2019-02-01", "2018-01-05"),
                ("2017-01-20", "2017-02-10", "2016-12-15")),
    "2017-18": (("2017-01-20", "2019-01-21", "2017-02-10"),
                ("2018-01-05", "2018-01-25", "2017-12-28")),
    "2018-19": (("2017-01-20", "2017-02-10", "2018-01-05"),
                ("2019-01-21", "2019-02-01", "2018-12-20")),
}  # fmt: skip
ALPHA = 0.35


def write_winters_instance(folder: Path, cold: dict[str, float] = COLD,
                           end: str = "2020-01-01 05:00", **overrides) -> Path:  # fmt: skip
    """The tiny two-block instance (block B's legs shortened so that a heater lets it run)
    with an hourly record from 2016-07-01 to ``end`` that is +5 degC except on ``cold``."""
    tables = tiny_tables()
    for name in ("legs", "trips", "blocks"):
        t = tables[name]
        t.loc[t["block_id"] == "B", "distance_km"] *= 0.55
    hours = pd.date_range("2016-07-01 05:00", end, freq="h", tz="UTC", inclusive="left")
    local = hours.tz_convert("America/Toronto").tz_localize(None)
    temp = np.full(len(hours), 5.0)
    for day, c in cold.items():
        temp[local.normalize() == pd.Timestamp(day)] = c
    tables["weather"] = pd.DataFrame({
        "time_utc": hours, "time_local": local, "temp_c": temp,
        "rh_pct": np.full(len(hours), 70.0), "wind_ms": np.full(len(hours), 3.0),
    })  # fmt: skip
    params = {"battery_usable_kwh": 22.0, "draws_per_day": 10, "oos_draws_per_day": 100,
              "n_cold_days": N_COLD, **overrides}  # fmt: skip
    meta = {"name": "tiny-winters", "service_date": "2026-03-18", "timezone": "America/Toronto"}
    rejected = pd.DataFrame({"block_id": ["C"], "reason": ["single trip"]})
    return write_instance(folder, meta, make_parameters(params), tables, rejected, "# tiny\n")


@pytest.fixture(scope="module")
def winters_dir(tmp_path_factory) -> Path:
    return write_winters_instance(tmp_path_factory.mktemp("winters") / "tiny-winters")


@pytest.fixture(scope="module")
def prep_cv(winters_dir):
    return prepare(winters_dir, SolveConfig(winter_cv=True), PhysicsModel(), keep_energies=True)


def test_design_days_of_the_record(winters_dir):
    wd = design_days(load_instance(winters_dir))
    assert wd.days == BY_COLD
    assert wd.daily_min_c == {d(k): v for k, v in COLD.items()}
    assert wd.winters == WINTERS


def test_prepare_with_winter_cv_has_the_hand_folds(prep_cv):
    assert prep_cv.days == BY_COLD[:N_COLD]
    assert [f.winter for f in prep_cv.folds] == list(WINTERS)
    for f in prep_cv.folds:
        train, test = FOLDS[f.winter]
        assert f.train_days == tuple(map(d, train)) and f.test_days == tuple(map(d, test))
    assert set(prep_cv.scored_days) == set(BY_COLD)
    assert prep_cv.menu.group_labels == ("2016-17", "2018-19")  # -22, -20, -18


def _choices(menu) -> list[tuple[int, ...]]:
    """A few plans: the first / last option of every block, and a mixed one."""
    per = [menu.block_options(b) for b in range(menu.n_blocks)]
    return [tuple(int(o[0]) for o in per), tuple(int(o[-1]) for o in per),
            tuple(int(o[(3 * b + 5) % len(o)]) for b, o in enumerate(per))]  # fmt: skip


@pytest.mark.parametrize("winter", WINTERS)
def test_fold_menu_equals_a_prepare_on_its_days_bitwise(prep_cv, winters_dir, winter):
    fold = next(f for f in prep_cv.folds if f.winter == winter)
    menu, energies = prep_cv.menu_for(fold.train_days)
    alone = prepare(winters_dir, SolveConfig(winter_cv=False), PhysicsModel(), days=fold.train_days, keep_energies=True)
    assert alone.folds == ()
    ref = alone.menu
    assert menu.fail.dtype == ref.fail.dtype and np.array_equal(menu.fail, ref.fail)
    for name in ("fuel_l", "cost_usd_per_day", "weights", "day_index", "option_block"):
        a, b = np.asarray(getattr(menu, name)), np.asarray(getattr(ref, name))
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert np.array_equal(energies.trip_kwh, alone.energies.trip_kwh)
    labels = tuple(sorted({winter_label(v) for v in fold.train_days}))
    assert menu.group_labels == ref.group_labels == labels
    assert np.array_equal(menu.scenario_group, ref.scenario_group)
    assert menu.n_scenarios == 10 * len(fold.train_days)
    # the held-out check: fresh draws of the test days, as a prepare on those days scores them
    test = prepare(winters_dir, SolveConfig(winter_cv=False), PhysicsModel(), days=fold.test_days, keep_energies=True)
    for choice in _choices(menu):
        want = test.oos.failed(choice)
        assert want.shape == (2, 100 * len(fold.test_days))
        assert np.array_equal(prep_cv.oos.failed(choice, fold.test_days), want)
        assert np.array_equal(prep_cv.oos.simulate_plan(choice, fold.test_days), want)


def test_fold_check_by_lookup_equals_re_simulation(prep_cv):
    prep_cv.oos.ensure()  # every option scored on every scored day: the lookup path
    fold = prep_cv.folds[0]
    for choice in _choices(prep_cv.menu):
        assert np.array_equal(prep_cv.oos.failed(choice, fold.test_days),
                              prep_cv.oos.simulate_plan(choice, fold.test_days))  # fmt: skip


def test_winter_cv_needs_three_winters(tmp_path):
    two = {k: v for k, v in COLD.items() if k < "2018-07-01"}  # 2016-17 and 2017-18 only
    folder = write_winters_instance(tmp_path / "two", cold=two)
    with pytest.raises(InputError) as exc:
        prepare(folder, SolveConfig(winter_cv=True), PhysicsModel(), keep_energies=True)
    msg = str(exc.value)
    assert "--no-winter-cv" in msg and "\n" not in msg and "2016-17, 2017-18" in msg
    auto = prepare(folder, SolveConfig(winter_cv=None), PhysicsModel(), keep_energies=True)  # the CLI default: off, silently
    assert auto.folds == ()
    with pytest.raises(InputError, match="--days"):
        prepare(folder, SolveConfig(winter_cv=True), PhysicsModel(), days=[d("2017-01-20")], keep_energies=True)


# --- 4. the CLI on the multi-winter instance ----------------------------------------------


def run(argv, capsys) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


def solve(folder: Path, out: Path, capsys, *extra) -> dict:
    code, err = run(["solve", folder, "--model", "physics", "--out", out, *extra], capsys)
    assert code == 0, err
    return json.loads((out / "plan.json").read_text())


@pytest.fixture(scope="module")
def cli_out(tmp_path_factory):
    return tmp_path_factory.mktemp("winters_cli")


@pytest.fixture(scope="module")
def plain_plan(winters_dir, cli_out):
    assert main(["solve", str(winters_dir), "--alpha", str(ALPHA), "--model", "physics",
                 "--out", str(cli_out / "plain")]) == 0  # fmt: skip
    return json.loads((cli_out / "plain" / "plan.json").read_text())


def fleet_brute(menu, alpha: float, groups) -> Brute:
    return brute(menu, RiskSpec("fleet-mean", alpha), groups)


def test_solve_writes_the_winter_cv_contract(plain_plan, cli_out):
    plan = plain_plan
    for key in PLAN_JSON_KEYS:
        assert key in plan, key
    cv = plan["winter_cv"]
    assert [c["winter"] for c in cv] == list(WINTERS)
    for c in cv:
        for key in WINTER_CV_ENTRY_KEYS:
            assert key in c, key
        train, test = FOLDS[c["winter"]]
        assert c["days"] == list(test) and c["train_days"] == list(train)
        assert c["meets_target"] == (c["ci_high"] <= ALPHA)
        assert 0.0 <= c["failure"] <= c["ci_high"] <= 1.0
        assert (cli_out / "plain" / "winter_cv" / f"plan_{c['winter']}.json").is_file()
    assert plan["winter_cv_meets_target"] == all(c["meets_target"] for c in cv)
    assert plan["winter_cv_failure_max"] == max(c["failure"] for c in cv)
    assert plan["meets_target"] == (plan["out_of_sample_ci_high"] <= ALPHA)
    assert plan["provenance"]["days"] == [v.isoformat() for v in BY_COLD[:N_COLD]]
    assert plan["provenance"]["days_selection"] == f"coldest:{N_COLD}"


def test_each_fold_is_the_brute_force_optimum_of_its_days(plain_plan, prep_cv, cli_out):
    for c in plain_plan["winter_cv"]:
        fold = next(f for f in prep_cv.folds if f.winter == c["winter"])
        menu, _ = prep_cv.menu_for(fold.train_days)
        want = fleet_brute(menu, ALPHA, [np.asarray(menu.weights)]).cost
        assert want <= c["cost_usd_per_day"] <= want + OBJ_REL_TOL * max(1.0, want) + 1e-9
        # its check: fresh draws of the held-out days, the plan's own bound
        choice = json.loads((cli_out / "plain" / "winter_cv" / f"plan_{c['winter']}.json")
                            .read_text())["choice"]  # fmt: skip
        r = oos_bound(prep_cv.oos.failed(choice, fold.test_days), RiskSpec("fleet-mean", ALPHA))
        assert (r.failure, r.ci_high, r.meets_target) == (c["failure"], c["ci_high"],
                                                          c["meets_target"])  # fmt: skip
    want = fleet_brute(prep_cv.menu, ALPHA, [np.asarray(prep_cv.menu.weights)]).cost
    assert want <= plain_plan["objective_usd_per_day"] <= want + OBJ_REL_TOL * max(1.0, want)


@pytest.mark.parametrize("winter", WINTERS)
def test_fold_plan_replays_its_held_out_verdict_exactly(plain_plan, cli_out, winters_dir,
                                                       winter, tmp_path, capsys):  # fmt: skip
    entry = next(c for c in plain_plan["winter_cv"] if c["winter"] == winter)
    path = cli_out / "plain" / "winter_cv" / f"plan_{winter}.json"
    fold_plan = json.loads(path.read_text())
    assert fold_plan["scenarios"]["out_of_sample"]["days"] == entry["days"]
    assert fold_plan["scenarios"]["in_sample"]["days"] == entry["train_days"]
    assert fold_plan["alpha"] == ALPHA and fold_plan["provenance"]["winter_cv_fold"] == winter
    code, err = run(["simulate", winters_dir, "--plan", path, "--replay-oos", "--out",
                     tmp_path / "r"], capsys)  # fmt: skip
    assert code == 0, err
    fleet = json.loads((tmp_path / "r" / "fleet.json").read_text())
    assert fleet["risk_ci_high"] == entry["ci_high"]
    assert fleet["risk_value"] == entry["failure"]
    assert fleet["meets_target"] == entry["meets_target"]
    assert fleet["fleet"]["reproduces_plan"] is True


def test_no_winter_cv_leaves_the_plan_and_drops_the_check(plain_plan, winters_dir, tmp_path,
                                                          capsys):  # fmt: skip
    plan = solve(winters_dir, tmp_path / "o", capsys, "--alpha", str(ALPHA), "--no-winter-cv")
    assert plan["winter_cv"] is None
    assert plan["winter_cv_failure_max"] is None and plan["winter_cv_meets_target"] is None
    assert not (tmp_path / "o" / "winter_cv").exists()
    for key in ("choice", "objective_usd_per_day", "out_of_sample_failure",
                "out_of_sample_ci_high", "meets_target", "per_winter_in_sample"):  # fmt: skip
        assert plan[key] == plain_plan[key], key


def test_robust_winters_plan_from_the_cli(winters_dir, tmp_path, capsys):
    alpha = 0.3
    plan = solve(winters_dir, tmp_path / "rob", capsys, "--alpha", str(alpha), "--days",
                 "cold-waves", "--robust", "winters", "--no-winter-cv")  # fmt: skip
    assert plan["robust"] == "winters" and plan["status"] == "optimal"
    assert plan["provenance"]["days_selection"] == "cold-waves"
    assert plan["provenance"]["days"] == [v.isoformat() for v in BY_COLD]
    prep = prepare(winters_dir, SolveConfig(days=DaySelection.parse("cold-waves"), winter_cv=False), PhysicsModel(), keep_energies=True)
    menu = prep.menu
    w, group = np.asarray(menu.weights), np.asarray(menu.scenario_group)
    assert menu.group_labels == WINTERS
    fail = np.asarray(menu.fail, bool)[plan["choice"]]
    spec = RiskSpec("fleet-mean", alpha)
    per = plan["per_winter_in_sample"]
    assert set(per) == set(WINTERS)
    for lab, wg in zip(WINTERS, within(w, group), strict=True):
        assert per[lab] == pytest.approx(measure(fail, wg, spec), rel=1e-12, abs=1e-15)
        assert per[lab] <= alpha + RISK_TOL
    rob_bf, plain_bf = fleet_brute(menu, alpha, within(w, group)), fleet_brute(menu, alpha, [w])
    assert rob_bf.cost > plain_bf.cost, "needs a winter the pooled plan fails"
    want = rob_bf.cost - plain_bf.cost
    assert plan["robust_premium_usd_per_day"] >= 0.0
    assert plan["robust_premium_usd_per_day"] == pytest.approx(
        want, abs=OBJ_REL_TOL * max(1.0, rob_bf.cost) * 2)  # fmt: skip
    assert plan["objective_usd_per_day"] == pytest.approx(rob_bf.cost, rel=OBJ_REL_TOL, abs=1e-9)


def test_robust_with_winter_cv_checks_every_winter(winters_dir, tmp_path, capsys):
    plan = solve(winters_dir, tmp_path / "rob", capsys, "--alpha", str(ALPHA), "--robust",
                 "winters")  # fmt: skip
    assert plan["robust"] == "winters"
    assert all(v <= ALPHA + RISK_TOL for v in plan["per_winter_in_sample"].values())
    assert plan["robust_premium_usd_per_day"] >= 0.0
    assert [c["winter"] for c in plan["winter_cv"]] == list(WINTERS)
    for c in plan["winter_cv"]:
        fold = json.loads((tmp_path / "rob" / "winter_cv" / f"plan_{c['winter']}.json").read_text())
        assert fold["robust"] == "winters"
        assert all(v <= ALPHA + RISK_TOL for v in fold["per_winter_in_sample"].values())
        assert c["meets_target"] == (c["ci_high"] <= ALPHA)


def test_calibrate_meets_both_checks_or_says_it_cannot(plain_plan, winters_dir, tmp_path,
                                                       capsys):  # fmt: skip
    assert plain_plan["winter_cv_meets_target"] is False, "needs a held-out winter the plan misses"
    plan = solve(winters_dir, tmp_path / "cal", capsys, "--alpha", str(ALPHA), "--calibrate")
    prov = plan["provenance"]
    assert plan["alpha"] == ALPHA and prov["calibrate"] is True
    assert prov["internal_alpha"] < ALPHA  # the plain plan missed: it had to tighten
    met = plan["meets_target"] is True and plan["winter_cv_meets_target"] is True
    assert prov["calibrate_met"] is met
    for c in plan["winter_cv"]:
        assert c["meets_target"] == (c["ci_high"] <= ALPHA)  # the user's alpha, not internal
    assert plan["objective_usd_per_day"] >= plain_plan["objective_usd_per_day"] - 1e-9
    for c in plan["winter_cv"]:
        fold = json.loads((tmp_path / "cal" / "winter_cv" / f"plan_{c['winter']}.json").read_text())
        assert fold["provenance"]["internal_alpha"] == prov["internal_alpha"]


def test_frontier_carries_the_winter_columns(plain_plan, winters_dir, tmp_path, capsys):
    out = tmp_path / "f"
    code, err = run(["frontier", winters_dir, "--model", "physics", "--alphas",
                     f"0.2,{ALPHA}", "--out", out], capsys)  # fmt: skip
    assert code == 0, err
    table = pd.read_csv(out / "frontier.csv")
    assert set(FRONTIER_COLUMNS) <= set(table.columns)
    assert sorted(table["alpha"]) == [0.2, ALPHA]
    for _, r in table.iterrows():
        a = float(r["alpha"])
        plan = json.loads((out / f"plan_alpha_{a:g}.json").read_text())
        cv = plan["winter_cv"]
        assert [c["winter"] for c in cv] == list(WINTERS)
        assert r["winter_cv_failure_max"] == plan["winter_cv_failure_max"] == max(
            c["failure"] for c in cv)  # fmt: skip
        assert bool(r["winter_cv_meets_target"]) is plan["winter_cv_meets_target"] is all(
            c["ci_high"] <= a for c in cv)  # fmt: skip
        for c in cv:
            assert (out / "winter_cv" / f"plan_alpha_{a:g}_{c['winter']}.json").is_file()
    # the frontier's point at ALPHA solves the same problems as `wrbus solve --alpha ALPHA`
    point = json.loads((out / f"plan_alpha_{ALPHA:g}.json").read_text())
    tol = OBJ_REL_TOL * max(1.0, plain_plan["objective_usd_per_day"])
    assert point["objective_usd_per_day"] == pytest.approx(plain_plan["objective_usd_per_day"],
                                                           abs=tol)  # fmt: skip
    for got, want in zip(point["winter_cv"], plain_plan["winter_cv"], strict=True):
        assert got["days"] == want["days"] and got["train_days"] == want["train_days"]
        assert got["cost_usd_per_day"] == pytest.approx(want["cost_usd_per_day"], abs=tol)


def test_two_winter_record_solves_without_the_check(tmp_path, capsys):
    two = {k: v for k, v in COLD.items() if k < "2018-07-01"}
    folder = write_winters_instance(tmp_path / "two", cold=two)
    plan = solve(folder, tmp_path / "o", capsys, "--alpha", str(ALPHA))
    assert plan["status"] == "optimal" and plan["winter_cv"] is None
    assert plan["winter_cv_meets_target"] is None and plan["winter_cv_failure_max"] is None
