"""The out-of-sample weather tables made in a background thread while HiGHS solves
(OosScorer.prefetch_tables): made once, off the caller's thread, the same results, errors
re-raised on the caller's thread."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import wrbus_opt.scenarios.trip_draws as trip_draws
from wrbus_opt.energy.context import EnergyContext
from wrbus_opt.simulate.oos import OosScorer


def _fresh(s: OosScorer, weather=None) -> OosScorer:
    return OosScorer(
        s.layout,
        EnergyContext(s.tt, s.weather_by_day if weather is None else weather, s.params, s.model),
        s.spec,
    )


def test_prefetched_tables_are_made_once_off_thread_and_change_nothing(tiny_prepared, monkeypatch):
    prep = tiny_prepared
    real = trip_draws.spec_day_tables
    calls: list[tuple[str, tuple]] = []

    def spy(spec, *args, **kwargs):
        calls.append((threading.current_thread().name, tuple(spec.days)))
        return real(spec, *args, **kwargs)

    monkeypatch.setattr(trip_draws, "spec_day_tables", spy)
    pre = _fresh(prep.oos)
    pre.prefetch_tables(prep.days)
    pre.prefetch_tables(prep.days)  # waits for the first, then has nothing left to make
    choice = [int(prep.menu.block_options(b)[0]) for b in range(prep.menu.n_blocks)]
    got = pre.failed(choice)
    assert len(calls) == 1 and calls[0][0].startswith("oos-tables")
    assert calls[0][1] == tuple(prep.days)
    on_demand = _fresh(prep.oos)
    want = on_demand.failed(choice)
    assert len(calls) == 2 and calls[1][0] == threading.main_thread().name
    assert np.array_equal(got, want) and 0 < want.sum() < want.size
    assert set(pre.day_tables(prep.days)) == set(prep.days) and len(calls) == 2


def test_prefetch_error_is_raised_on_the_callers_thread(tiny_prepared) -> None:
    prep = tiny_prepared
    with pytest.raises(Exception) as direct:
        _fresh(prep.oos, weather={}).day_tables(prep.days)  # no weather: cannot make tables
    broken = _fresh(prep.oos, weather={})
    broken.prefetch_tables(prep.days)  # returns at once; the thread fails
    with pytest.raises(type(direct.value)):
        broken.day_tables(prep.days)
