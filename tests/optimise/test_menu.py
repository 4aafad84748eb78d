"""Menu data checks, option enumeration and Plan output."""

from __future__ import annotations

import json

import numpy as np
import pytest
from contracts import PLAN_JSON_KEYS

from wrbus_opt.cost import cost_rates, option_cost_usd_per_day
from wrbus_opt.errors import InputError
from wrbus_opt.optimise.settings import SolveSettings
from wrbus_opt.optimise.solve_plan import solve_menu
from wrbus_opt.parameters import daily_capital_usd, make_parameters
from wrbus_opt.simulate.options import OptionSpace, terminal_subsets
from wrbus_opt.simulate.risk import RiskSpec
from wrbus_opt.validation.ladder import case_menu, random_case


def test_terminal_subsets_cap() -> None:
    assert terminal_subsets((2, 0), 8) == [(0, 2), (0,), (2,)]
    subs = terminal_subsets((0, 1, 2, 3, 4), 8)
    assert len(subs) == 8 and subs[0] == (0, 1, 2, 3, 4) and (0,) in subs
    assert terminal_subsets((), 8) == []


def test_layout_rows_and_sort_order() -> None:
    from wrbus_opt.simulate.options import menu_layout

    case = random_case(3, n_blocks=3)
    lay = menu_layout(case.tt, case.params, OptionSpace(buffer_levels=(1.0, 1.1)))
    keys = [(int(b), bool(c), bool(h), float(u), t) for b, c, h, u, t in zip(
        lay.option_block, lay.opportunity_charging, lay.heater, lay.buffer,
        lay.option_terminals, strict=True)]  # fmt: skip
    assert keys == sorted(keys) and len(set(keys)) == len(keys)
    assert len(lay.policies) == 4  # 2 heater x 2 buffer, each on every block
    for o in range(lay.n_options):
        assert lay.policies[lay.option_policy[o]] == (bool(lay.heater[o]), float(lay.buffer[o]))
        assert (lay.option_variant[o] == 0) == (not lay.opportunity_charging[o])
        charge = lay.charge_kwh[lay.option_policy[o]][lay.option_variant[o]]
        own = np.asarray(case.tt.trip_block) == lay.option_block[o]
        if not lay.opportunity_charging[o]:
            assert not charge.any()
        else:  # charges only at the option's terminals
            assert np.isin(np.asarray(case.tt.lay_terminal)[own & (charge > 0)],
                           lay.option_terminals[o]).all()  # fmt: skip


def test_option_cost_by_hand() -> None:
    p = make_parameters()
    r = cost_rates(p)
    heater_day = 12000 * 0.05 / (1 - 1.05**-10) / 365
    assert r.heater_usd_per_day == pytest.approx(heater_day)
    assert r.charger_usd_per_day == pytest.approx(daily_capital_usd(650000, 0.05, 15, 365))
    c = option_cost_usd_per_day(r, np.array([True]), np.array([True]), np.array([1.1]),
                                np.array([10.0]), np.array([8.0]))  # fmt: skip
    assert c[0] == pytest.approx(heater_day + 1.2 * 10 + 60 + 0.1 * 8 * 45)


def test_menu_shape_errors() -> None:
    case = random_case(0)
    menu, _ = case_menu(case, OptionSpace(buffer_levels=(1.0,)))
    with pytest.raises(InputError):
        type(menu)(**{**menu.__dict__, "fail": menu.fail[:-1]})


def test_menu_enumeration_and_plan_files(tmp_path) -> None:
    case = random_case(3, n_blocks=2)
    menu, _ = case_menu(case, OptionSpace())
    frame = menu.options_frame()
    # per block: 4 buffers x 2 heater x (no OC + OC at all eligible terminals)
    assert (frame.groupby("block_id").size() == 16).all()
    free = frame[~frame.heater & ~frame.opportunity_charging & (frame.buffer == 1.0)]
    assert (free.cost_usd_per_day == 0).all()
    plan = solve_menu(menu, None, RiskSpec("fleet-mean", 0.2), SolveSettings())
    d = json.loads(plan.to_json(tmp_path / "plan.json").read_text())
    for key in PLAN_JSON_KEYS:
        assert key in d
    assert len(d["blocks"]) == 2
    csv = plan.to_csv(tmp_path / "plan.csv").read_text().splitlines()
    assert csv[0].startswith("block_id,option,opportunity_charging,heater,buffer")
    assert len(csv) == 3
    total = sum(b["cost_usd_per_day"] for b in d["blocks"])
    assert total == pytest.approx(d["objective_usd_per_day"])


def test_masked_plan_equals_per_block_loop():
    """Charging kept exactly at each block's own layovers at a terminal of its subset."""
    from types import SimpleNamespace

    from wrbus_opt.simulate.kernel import ChargePlan, masked_plan

    rng = np.random.default_rng(3)
    n_b, n_k, n_t = 12, 200, 5
    tt = SimpleNamespace(trip_block=np.sort(rng.integers(0, n_b, n_k)),
                         lay_terminal=rng.integers(-1, n_t, n_k))  # fmt: skip
    plan = ChargePlan(rng.uniform(0, 50, n_k))
    subsets = [None if b % 4 == 0 else tuple(sorted(set(rng.integers(0, n_t, 2).tolist())))
               for b in range(n_b)]  # fmt: skip
    got = masked_plan(tt, plan, subsets).charge_kwh
    want = np.array([plan.charge_kwh[k] if subsets[tt.trip_block[k]]
                     and tt.lay_terminal[k] in subsets[tt.trip_block[k]] else 0.0
                     for k in range(n_k)])  # fmt: skip
    np.testing.assert_array_equal(got, want)
    assert 0 < np.count_nonzero(got) < n_k
