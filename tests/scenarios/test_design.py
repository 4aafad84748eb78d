"""Design cold waves: the GEV return level of the winter minimum and the shifted design days."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from test_winters import COLD, write_winters_instance

from wrbus_opt.cli import main
from wrbus_opt.errors import InputError
from wrbus_opt.scenarios.design import (
    GevFit,
    design_shifts,
    fit_gev,
    return_level,
    winter_minima,
)


def test_return_level_is_the_gev_quantile_by_hand():
    # c = 0 (Gumbel): x_N = loc - scale ln(-ln(1 - 1/N)); T_N = -x_N
    loc, scale, n = 18.0, 3.0, 20.0
    want = -(loc - scale * math.log(-math.log(1 - 1 / n)))
    assert GevFit(0.0, loc, scale).return_level_c(n) == pytest.approx(want, rel=1e-12)
    # c != 0 (scipy's sign): x_N = loc + scale (1 - (-ln p)^c) / c
    c, p = 0.2, 1 - 1 / n
    want = -(loc + scale * (1 - (-math.log(p)) ** c) / c)
    assert GevFit(c, loc, scale).return_level_c(n) == pytest.approx(want, rel=1e-12)
    # a longer return period is colder
    assert GevFit(c, loc, scale).return_level_c(50) < GevFit(c, loc, scale).return_level_c(10)


@pytest.mark.slow
def test_known_gev_return_level_is_recovered_within_its_interval():
    truth = GevFit(0.1, 18.0, 3.0)
    x = stats.genextreme.rvs(truth.shape, truth.loc, truth.scale, size=200, random_state=11)
    minima = pd.Series(-x, index=[f"w{i}" for i in range(len(x))])
    r = return_level(minima, 20, seed=5, n_boot=100)
    t20 = truth.return_level_c(20)
    assert r.ci_low_c <= t20 <= r.ci_high_c
    assert abs(r.return_level_c - t20) < 1.0  # [K]
    assert r.ci_low_c < r.return_level_c < r.ci_high_c
    assert r.warning is None  # 200 winters
    again = return_level(minima, 20, seed=5, n_boot=100)
    assert (again.ci_low_c, again.ci_high_c) == (r.ci_low_c, r.ci_high_c)  # seeded


def test_shape_is_kept_within_its_bound():
    fit = fit_gev(np.array([-13.9, -22.6, -20.6, -16.0]))  # four winters: the MLE runs off
    assert abs(fit.shape) <= 0.5 + 1e-12


def test_few_winters_warn_and_too_few_refuse():
    r = return_level(pd.Series([-13.9, -22.6, -20.6, -16.0]), 20, seed=1, n_boot=20)
    assert "only 4 winters" in r.warning and "nasa-power" in r.warning
    with pytest.raises(InputError, match="needs >= 3 winters"):
        return_level(pd.Series([-13.9, -22.6]), 20, seed=1)
    with pytest.raises(InputError, match="--design-return-years"):
        return_level(pd.Series([-13.9, -22.6, -20.6]), 1.0, seed=1)


def test_winter_minima_need_the_cold_season_covered():
    days = pd.date_range("2016-07-01", "2019-06-30", freq="D")
    dm = pd.Series(np.linspace(5, -5, len(days)), index=days.date)
    dm[pd.Timestamp("2017-01-15").date()] = -30.0
    gap = (days >= "2018-01-01") & (days <= "2018-01-31")  # 2017-18 loses its January
    dm = dm[~gap]
    wm = winter_minima(dm)
    assert list(wm.index) == ["2016-17", "2018-19"]
    assert wm["2016-17"] == -30.0


def test_design_shifts_reach_the_level_and_never_warm():
    a, b = pd.Timestamp("2019-01-31").date(), pd.Timestamp("2019-01-30").date()
    s = design_shifts((a, b), {a: -22.0, b: -25.0}, -23.5)
    assert s == {a: -1.5, b: 0.0}


@pytest.mark.slow
def test_design_plan_from_the_cli(tmp_path, capsys):
    folder = write_winters_instance(tmp_path / "tiny-winters")
    out = tmp_path / "o"
    code = main(["solve", str(folder), "--alpha", "0.35", "--model", "physics",
                 "--design-return-years", "10", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 0, err
    assert "only 3 winters" in err
    plan = json.loads((out / "plan.json").read_text())
    design = plan["provenance"]["design"]
    assert design["winter_minima_c"] == {"2016-17": -22.0, "2017-18": -11.0, "2018-19": -20.0}
    gev = GevFit(design["gev"]["shape"], design["gev"]["loc"], design["gev"]["scale"])
    level = design["return_level_c"]
    assert level == pytest.approx(gev.return_level_c(10), rel=1e-12)
    assert design["ci_low_c"] <= level <= design["ci_high_c"]
    days = plan["scenarios"]["in_sample"]["days"]
    shifts = plan["scenarios"]["in_sample"]["temp_shift_c"]
    assert shifts == plan["scenarios"]["out_of_sample"]["temp_shift_c"]
    for day in days:
        assert shifts[day] == pytest.approx(min(0.0, level - COLD[day]), abs=1e-9)
    # the design plan's verdict replays on the shifted days
    code = main(["simulate", str(folder), "--plan", str(out / "plan.json"), "--replay-oos",
                 "--out", str(tmp_path / "r")])  # fmt: skip
    assert code == 0
    fleet = json.loads((tmp_path / "r" / "fleet.json").read_text())
    assert fleet["risk_ci_high"] == plan["out_of_sample_ci_high"]
    # and the plan is scored on each observed winter (no refit), each entry an honest verdict
    assert [c["winter"] for c in plan["winter_cv"]] == ["2016-17", "2017-18", "2018-19"]
    for c in plan["winter_cv"]:
        assert c["meets_target"] == (c["ci_high"] <= 0.35)
        assert c["cost_usd_per_day"] == plan["objective_usd_per_day"]
    assert plan["provenance"]["winter_cv_mode"].startswith("design plan")
