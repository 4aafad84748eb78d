"""Spare buses with bus types (issue 13; formulations/spares.md "Bus types"): a spare is the
reference type, so the rescue kernel finds a block's failure under its own type and completes
it under the reference type's pack; the typed menu's candidates of reference-type options are
the untyped menu's; the MILP matches brute force; the replay reproduces the verdict with one
dispatch over every type's blocks."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from test_bus_types import ROWS, catalogue_text
from test_spares_cv import brute_separable
from tiny_instance import write_tiny_instance

from wrbus_opt.cli import main
from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.energy.timetable import timetable_from_instance
from wrbus_opt.instance import load_instance
from wrbus_opt.optimise.config import SolveConfig
from wrbus_opt.optimise.prepare import prepare
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.simulate.depot import depot_start_soc
from wrbus_opt.simulate.rescue_kernel import first_failures, rescue_rows
from wrbus_opt.simulate.risk import RiskSpec

LEVELS = (1.0, 1.1)
CHEAP = {"spare_bus_capital_usd": 1000.0, "spare_driver_hours_per_day": 0.0}
TWIN = {**ROWS, "twin": (20.0, 13500.0, 5000.0, 12.0, None)}  # the reference pack, dearer
FIELDS = ("key", "scenario", "location", "start_s", "end_s")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    f = write_tiny_instance(tmp_path_factory.mktemp("sptypes") / "tiny", battery_usable_kwh=20.0,
                            draws_per_day=12, oos_draws_per_day=120, **CHEAP)  # fmt: skip
    (f / "bus_types.csv").write_text(catalogue_text(TWIN))
    return f


@pytest.fixture(scope="module")
def typed(folder):
    return prepare(folder, SolveConfig(buffer_levels=LEVELS, spare_buses=True, bus_types="all", winter_cv=False), PhysicsModel(), keep_energies=False)  # fmt: skip


def test_rescue_rows_fail_under_the_bus_and_finish_under_the_spare(folder):
    """From the definition with two parameter sets: the first failing trip under the bus's
    pack, the spare's completion under the spare's pack, soc_min and depot start."""
    inst = load_instance(folder)
    tt, p = timetable_from_instance(inst), inst.params
    big = dataclasses.replace(p, battery_usable_kwh=30.0)
    rng = np.random.default_rng(3)
    n_k, n_s = len(tt.trip_block), 300
    trip, lay = rng.uniform(2.0, 9.0, (n_k, n_s)), rng.uniform(0.0, 2.0, (n_k, n_s))
    sp_trip, sp_lay = trip * rng.uniform(0.6, 1.1, (n_k, n_s)), lay * 0.5
    chg, buf = np.zeros((1, n_k)), np.ones(len(tt.block_ids))
    first = first_failures(tt, trip, lay, chg, big)
    s0 = depot_start_soc(tt.block_span_s, p)
    dur = tt.buffered_layover_s(buf)
    want = []
    for b in range(len(tt.block_ids)):
        k0, n = int(tt.block_first_trip[b]), int(tt.block_n_trips[b])
        for s in range(n_s):
            f = int(first[0, b, s])
            if f <= 0:
                continue
            seen = set()
            for k in range(k0 + f - 1, k0 - 1, -1):
                t = int(tt.lay_terminal[k])
                if not tt.lay_after_trip[k] or dur[k] < p.spare_swap_s or t in seen:
                    continue
                seen.add(t)
                x, ok = s0[b] - sp_lay[k, s] / p.battery_usable_kwh, True
                for j in range(k + 1, k0 + n):
                    x -= sp_trip[j, s] / p.battery_usable_kwh
                    if x < p.soc_min:
                        ok = False
                        break
                    if tt.lay_after_trip[j]:
                        x -= sp_lay[j, s] / p.battery_usable_kwh
                if ok:
                    want.append((0, b, s, k))
    r = rescue_rows(tt, trip, lay, chg, sp_trip, sp_lay, buf, big, p)
    got = sorted(zip(r.variant.tolist(), r.block.tolist(), r.scenario.tolist(), r.trip.tolist(),
                     strict=True))  # fmt: skip
    assert got == sorted(want) and len(want) > 0
    # the spare's pack matters: with the bigger pack as the spare's the rows differ
    r2 = rescue_rows(tt, trip, lay, chg, sp_trip, sp_lay, buf, big)
    assert len(r2) > len(r)


def test_reference_and_twin_options_have_the_untyped_candidates(typed, folder):
    plain = prepare(folder, SolveConfig(buffer_levels=LEVELS, spare_buses=True, winter_cv=False), PhysicsModel(), keep_energies=False)  # fmt: skip
    ref = plain.spares.rescues
    assert len(ref) > 0
    t = typed.spares.rescues
    otype, olocal = np.asarray(typed.oos.option_type), np.asarray(typed.oos.option_local)
    for name in ("ref", "twin"):  # twin: the reference pack and mass under another id
        ti = list(typed.bus_types.catalogue.ids).index(name)
        sel = np.nonzero(otype[t.key] == ti)[0]
        sub = t.take(sel)
        order = np.lexsort((sub.location, sub.scenario, olocal[sub.key]))
        assert np.array_equal(olocal[sub.key][order], ref.key), name
        for f in FIELDS[1:]:
            assert np.array_equal(getattr(sub, f)[order], getattr(ref, f)), (name, f)
    # a bigger pack fails less: fewer failing (option, scenario) pairs to rescue
    big = list(typed.bus_types.catalogue.ids).index("big")
    assert np.sum(otype[t.key] == big) < len(ref)


@pytest.mark.parametrize("one", [False, True])
def test_typed_milp_with_spares_matches_brute_force(typed, one):
    menu = dataclasses.replace(typed.menu, one_bus_type=one)
    spec = RiskSpec("fleet-mean", 0.05)
    keep = None
    if one:  # brute force over one type for the fleet: the cheapest over types
        best = math.inf
        for ti in range(len(menu.bus_type_ids)):
            keep = np.nonzero(np.asarray(menu.bus_type) == ti)[0]
            best = min(best, _brute_on(menu, typed.spares, spec, keep))
        want = best
    else:
        want = _brute_on(menu, typed.spares, spec, None)
    plan = solve_menu(menu, None, spec, SolveSettings(), spares=typed.spares)
    got = plan.objective_usd_per_day if plan.choice is not None else math.inf
    assert got == pytest.approx(want, rel=1e-6, abs=1e-6)
    plain = solve_menu(menu, None, spec, SolveSettings())
    assert got <= plain.objective_usd_per_day + 1e-6
    if one:
        types = {b["bus_type"] for b in plan.blocks}
        assert len(types) == 1


def _brute_on(menu, spares, spec, keep):
    """:func:`brute_separable` on the options ``keep`` (None: all) of ``menu``."""
    from wrbus_opt.optimise.plan import prune_menu

    if keep is None:
        return brute_separable(menu, spares.rescues, spares.usd_per_day, spec)
    sub = prune_menu(menu, keep)
    new = np.full(len(menu.option_block), -1, dtype=np.int64)
    new[keep] = np.arange(len(keep))
    t = spares.rescues
    t = t.take(np.nonzero(new[t.key] >= 0)[0])
    from wrbus_opt.simulate.spare_dispatch import RescueTable

    t = RescueTable(new[t.key], t.scenario, t.location, t.start_s, t.end_s)
    return brute_separable(sub, t, spares.usd_per_day, spec)


def test_typed_plan_with_spares_replays_and_simulates(folder, tmp_path):
    run = lambda argv: main([str(a) for a in argv])  # noqa: E731
    for name, extra in {"plain": [], "spares": ["--spare-buses"]}.items():
        assert run(["solve", folder, "--model", "physics", "--alpha", "0.05", "--no-winter-cv",
                    "--bus-types", "--out", tmp_path / name, *extra]) == 0  # fmt: skip
    doc = json.loads((tmp_path / "spares" / "plan.json").read_text())
    plain = json.loads((tmp_path / "plain" / "plan.json").read_text())
    assert doc["spare_buses"] and doc["objective_usd_per_day"] < plain["objective_usd_per_day"]
    assert all(b["bus_type"] for b in doc["blocks"])
    assert run(["simulate", folder, "--plan", tmp_path / "spares" / "plan.json", "--replay-oos",
                "--out", tmp_path / "r"]) == 0  # fmt: skip
    fleet = json.loads((tmp_path / "r" / "fleet.json").read_text())["fleet"]
    assert fleet["reproduces_plan"] is True
    bare = {**doc, "spare_buses": []}
    (tmp_path / "bare.json").write_text(json.dumps(bare))
    assert run(["simulate", folder, "--plan", tmp_path / "bare.json", "--replay-oos", "--out",
                tmp_path / "b"]) == 0  # fmt: skip
    without = json.loads((tmp_path / "b" / "fleet.json").read_text())["fleet"]
    assert without["failure_probability"] > fleet["failure_probability"]
    assert run(["simulate", folder, "--plan", tmp_path / "spares" / "plan.json", "--model",
                "physics", "--forecast-error", "--draws", "30", "--out", tmp_path / "f"]) == 0  # fmt: skip
    fe = json.loads((tmp_path / "f" / "fleet.json").read_text())
    fe = fe.get("fleet", fe)
    assert fe["spare_buses"] == doc["spare_buses"]
    assert fe["failure_probability"] < fe["failure_probability_before_spares"]


@pytest.mark.slow
def test_typed_spares_with_the_winter_check_replay_every_fold(tmp_path):
    from test_winters import write_winters_instance

    f = write_winters_instance(tmp_path / "w", battery_usable_kwh=20.0, **CHEAP)
    (f / "bus_types.csv").write_text(catalogue_text())
    docs = {}
    for name, extra in {"plain": [], "spares": ["--spare-buses"]}.items():
        assert main([str(a) for a in ["solve", f, "--model", "physics", "--alpha", "0.1",
                                      "--bus-types", "--out", tmp_path / name, *extra]]) == 0  # fmt: skip
        docs[name] = json.loads((tmp_path / name / "plan.json").read_text())
    plain_cost = {c["winter"]: c["cost_usd_per_day"] for c in docs["plain"]["winter_cv"]}
    assert len(docs["spares"]["winter_cv"]) == 3
    for c in docs["spares"]["winter_cv"]:
        assert c["cost_usd_per_day"] <= plain_cost[c["winter"]] + 1e-6
        path = tmp_path / "spares" / "winter_cv" / f"plan_{c['winter']}.json"
        fold = json.loads(path.read_text())
        assert fold["spare_buses"] == c["spare_buses"] and all(b["bus_type"] for b in fold["blocks"])
        assert main([str(a) for a in ["simulate", f, "--plan", path, "--replay-oos", "--out",
                                      tmp_path / f"r_{c['winter']}"]]) == 0  # fmt: skip
        fleet = json.loads((tmp_path / f"r_{c['winter']}" / "fleet.json").read_text())["fleet"]
        assert fleet["reproduces_plan"] is True and fleet["failure_probability"] == c["failure"]
    assert any(c["spare_buses"] for c in docs["spares"]["winter_cv"])
