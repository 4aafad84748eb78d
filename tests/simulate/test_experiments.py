"""End-to-end test of the benchmark on a tiny hand-built instance."""

from __future__ import annotations

from datetime import date, datetime, timedelta

import numpy as np
import pandas as pd
from test_kernel import make_timetable

from wrbus_opt.energy.physics.model import PhysicsModel
from wrbus_opt.parameters import make_parameters
from wrbus_opt.simulate.experiments import POLICY_COLUMNS, run_benchmark


class TinyInstance:
    """Duck-typed instance: weather table + params (the timetable is patched in)."""

    name = "tiny"
    path = None

    def __init__(self):
        t0 = datetime(2019, 1, 1)
        hours = [t0 + timedelta(hours=h) for h in range(24 * 40)]
        day = np.arange(len(hours)) // 24
        temp = 5.0 - 0.8 * day + 3 * np.sin(np.arange(len(hours)) / 4)  # colder each day
        self.weather = pd.DataFrame({
            "time_utc": pd.to_datetime(hours).tz_localize("UTC"), "time_local": hours,
            "temp_c": temp, "rh_pct": 70.0, "wind_ms": 3.0,
        })  # fmt: skip
        self.model_weather = self.weather
        self.params = make_parameters({"battery_usable_kwh": 60.0})


def test_benchmark_writes_tables_and_claims(tmp_path, monkeypatch):
    import wrbus_opt.simulate.experiments as ex

    tt = make_timetable([[[2.0] * 10] * 6, [[2.0] * 10] * 3], lay_duration_s=900.0)
    monkeypatch.setattr(ex, "timetable_from_instance", lambda inst: tt)
    inst = TinyInstance()
    res = run_benchmark(inst, PhysicsModel(), tmp_path, draws=4, seed=1, n_days=3,
                        n_envelope_days=5)  # fmt: skip
    pol = pd.read_csv(tmp_path / "policies.csv")
    assert tuple(pol.columns) == POLICY_COLUMNS and len(pol) == 4
    assert len(res["ablation"]) == 8
    # the coldest days are the last ones of the synthetic record
    assert (tmp_path / "summary.md").read_text().count("| ") >= 5
    from wrbus_opt.report.sim_figures import write_figures

    write_figures(res["policies"], res["ablation"], res["envelope"], tmp_path)
    for name in ("envelope.png", "decision.png", "ablation.png", "cost_robustness.png"):
        assert (tmp_path / name).stat().st_size > 1000
    fp = dict(zip(pol.policy, pol.failure_probability_mean, strict=True))
    assert fp["full robust"] <= fp["weather-blind seasonal no-deploy"]
    assert pol.loc[pol.policy == "weather-blind seasonal no-deploy", "cost_usd_per_day"].item() == 0
    env = res["envelope"]
    assert set(env["heater"]) == {True, False}
    assert date.fromisoformat(res["ablation"]["day"].iloc[0]) in {
        date(2019, 1, 1) + timedelta(days=k) for k in range(40)
    }
