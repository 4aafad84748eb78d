"""CLI paths run end to end through ``wrbus_opt.cli.main``: ``weather coldwaves`` (text and
JSON), ``instance replicate`` and ``validate-solver`` (every case, exit status on disagreement).

Shipped instances are copied to ``tmp_path`` first; nothing is written into ``instances/``.
"""

from __future__ import annotations

import json
import shutil
from datetime import date, timedelta
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wrbus_opt.cli import main
from wrbus_opt.data.coldwaves import daily_minima, detect_cold_waves
from wrbus_opt.instance import instance_hash, load_instance
from wrbus_opt.validation import ladder as validation

REPO = Path(__file__).resolve().parents[2]


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def kingston(tmp_path_factory: pytest.TempPathFactory) -> Path:
    dst = tmp_path_factory.mktemp("inst") / "kingston"
    shutil.copytree(REPO / "instances" / "kingston", dst)
    return dst


# --- weather coldwaves -----------------------------------------------------------------------


@pytest.mark.parametrize("percentile", [10.0, 5.0])
def test_weather_coldwaves_json_matches_library_and_definition(kingston, percentile, capsys):
    code, out, err = run(["weather", "coldwaves", kingston, "--json", "--percentile", percentile],
                         capsys)  # fmt: skip
    assert code == 0, err
    doc = json.loads(out)
    assert set(doc) == {"threshold_c", "windows", "coldest_day", "coldest_day_min_c"}
    # the library on the same instance
    mins = daily_minima(load_instance(kingston).weather)
    lib = detect_cold_waves(mins, percentile=percentile)
    assert doc["threshold_c"] == round(lib.threshold_c, 3)
    assert doc["coldest_day"] == lib.coldest_day.isoformat()
    assert doc["coldest_day_min_c"] == round(lib.coldest_day_min_c, 2)
    assert [(w["start"], w["end"], w["days"], w["coldest_date"]) for w in doc["windows"]] == [
        (w.start.isoformat(), w.end.isoformat(), w.days, w.coldest_date.isoformat())
        for w in lib.windows
    ]
    # and the definition, checked on the daily minima directly: the threshold is the
    # percentile of all daily minima; each window is a maximal run of consecutive days strictly
    # below it; every cold day is in exactly one window
    by_day = {pd.Timestamp(d).date(): float(v) for d, v in mins.items()}
    threshold = float(np.percentile(np.array(list(by_day.values())), percentile))
    assert doc["threshold_c"] == pytest.approx(threshold, abs=5e-4)
    cold = {d for d, v in by_day.items() if v < threshold}
    covered: list[date] = []
    for w in doc["windows"]:
        start, end = date.fromisoformat(w["start"]), date.fromisoformat(w["end"])
        days = [start + timedelta(i) for i in range((end - start).days + 1)]
        assert w["days"] == len(days) >= 1
        assert all(d in cold for d in days), w
        assert start - timedelta(1) not in cold and end + timedelta(1) not in cold, w
        assert w["min_c"] == round(min(by_day[d] for d in days), 2)
        assert by_day[date.fromisoformat(w["coldest_date"])] == min(by_day[d] for d in days)
        covered += days
    assert sorted(covered) == sorted(cold) and len(covered) == len(set(covered))
    assert len(doc["windows"]) >= 3  # a multi-year record has several cold waves
    assert doc["coldest_day_min_c"] == round(min(by_day.values()), 2)


def test_weather_coldwaves_text_lists_the_same_windows(kingston, capsys):
    code, text, err = run(["weather", "coldwaves", kingston], capsys)
    assert code == 0, err
    code, js, err = run(["weather", "coldwaves", kingston, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(js)
    lines = text.strip().splitlines()
    assert lines[0] == f"threshold (p10 of daily minima): {doc['threshold_c']:.2f} degC"
    assert lines[1].split() == ["start", "end", "days", "min_c", "coldest"]
    rows = [line.split() for line in lines[2:-1]]
    assert rows == [
        [w["start"], w["end"], str(w["days"]), f"{w['min_c']:.2f}", w["coldest_date"]]
        for w in doc["windows"]
    ]
    assert lines[-1] == (f"{len(doc['windows'])} windows; coldest day {doc['coldest_day']} at "
                         f"{doc['coldest_day_min_c']:.2f} degC")  # fmt: skip


def test_weather_coldwaves_bad_folder_is_one_line(tmp_path, capsys):
    code, _, err = run(["weather", "coldwaves", tmp_path / "none"], capsys)
    assert code == 2 and err.count("\n") == 1 and "no instance.toml" in err


# --- instance replicate ----------------------------------------------------------------------


def test_instance_replicate_writes_a_loadable_instance(kingston, tmp_path, capsys):
    before = instance_hash(kingston)
    out = tmp_path / "scale"
    code, text, err = run(["instance", "replicate", kingston, "--blocks", 7, "--seed", 3,
                           "--out", out], capsys)  # fmt: skip
    assert code == 0, err
    assert text.strip() == f"wrote scale-benchmark instance {out}"
    assert instance_hash(kingston) == before  # the source is read only
    rep, src = load_instance(out), load_instance(kingston)
    assert len(rep.blocks) == 7 and rep.blocks["block_id"].is_unique
    assert rep.meta["scale_benchmark"] is True and rep.meta["n_blocks"] == 7
    # each block is a copy of a source block: its trip count is the source block's
    src_trips = src.blocks.set_index("block_id")["n_trips"]
    copy_of = rep.blocks["block_id"].str.rsplit("#", n=1).str[0]
    assert set(copy_of) <= set(src_trips.index), rep.blocks["block_id"].tolist()
    assert rep.blocks["n_trips"].tolist() == src_trips.loc[copy_of].tolist()
    code, js, err = run(["instance", "check", out, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(js)
    assert doc["blocks"] == 7 and doc["trips"] == int(rep.blocks["n_trips"].sum())
    # same seed and name (the folder's), same instance
    code, _, err = run(["instance", "replicate", kingston, "--blocks", 7, "--seed", 3,
                        "--out", tmp_path / "again" / "scale"], capsys)  # fmt: skip
    assert code == 0, err
    assert instance_hash(tmp_path / "again" / "scale") == instance_hash(out)


@pytest.mark.parametrize(
    ("extra", "flag"), [(["--blocks", "0", "--seed", "1"], "--blocks"),
                        (["--blocks", "3", "--seed", "-1"], "--seed")],
)  # fmt: skip
def test_instance_replicate_bad_arguments_exit_2(kingston, tmp_path, extra, flag, capsys):
    code, _, err = run(["instance", "replicate", kingston, *extra, "--out", tmp_path / "x"],
                       capsys)  # fmt: skip
    assert code == 2 and err.count("\n") == 1 and flag in err, err
    assert not (tmp_path / "x").exists()


# --- validate-solver -------------------------------------------------------------------------


@pytest.fixture
def cases(tmp_path: Path) -> Path:
    """The synthetic tiny-* cases alone (a folder without validation instances runs them)."""
    dst = tmp_path / "validation"
    for src in sorted((REPO / "instances" / "validation").glob("tiny-*")):
        shutil.copytree(src, dst / src.name)
    return dst


def _table_rows(text: str) -> list[list[str]]:
    lines = text.strip().splitlines()
    assert lines[0].split()[:3] == ["case", "measure", "alpha"]
    return [line.split() for line in lines[1:-1]]


@pytest.mark.slow
def test_validate_solver_checks_every_case(cases, capsys):
    names = sorted(p.name for p in cases.glob("tiny-*"))
    assert len(names) >= 2
    code, text, err = run(["validate-solver", "--cases", cases], capsys)
    assert code == 0, err
    rows = _table_rows(text)
    # every case x measure x alpha of validate_solver's defaults, each agreeing
    n = len(names) * 3 * 4
    assert len(rows) == n
    assert sorted({r[0] for r in rows}) == names
    assert {(r[0], r[1], r[2]) for r in rows} == {
        (c, m, f"{a:.1f}") for c in names for m in ("fleet-mean", "per-block", "joint")
        for a in (0.0, 0.1, 0.3, 1.0)
    }  # fmt: skip
    assert all(r[-1] == "True" for r in rows)
    assert text.strip().splitlines()[-1] == (
        f"brute force, menu and extensive agree on {n}/{n} cases"
    )


@pytest.mark.slow
def test_validate_solver_exit_status_reflects_disagreement(cases, capsys, monkeypatch):
    """A brute force that is wrong on one case (its costs raised by 1 USD/day): that case's
    rows disagree, the others agree, and the exit status is 1."""
    real = validation.brute_force

    def off_on_tiny_2(case, menu, spec, site_chargers):
        res = real(case, menu, spec, site_chargers)
        if case.name != "tiny-2":
            return res
        return validation.BruteResult(res.cost_usd_per_day + 1.0, res.choice, res.min_risk)

    monkeypatch.setattr(validation, "brute_force", off_on_tiny_2)
    code, text, err = run(["validate-solver", "--cases", cases], capsys)
    assert code == 1, err
    rows = _table_rows(text)
    agree = {r[0]: set() for r in rows}
    for r in rows:
        agree[r[0]].add(r[-1])
    assert agree["tiny-1"] == {"True"} and agree["tiny-2"] == {"False"}
    n_ok = sum(r[-1] == "True" for r in rows)
    assert text.strip().splitlines()[-1] == (
        f"brute force, menu and extensive agree on {n_ok}/{len(rows)} cases"
    )
    assert 0 < n_ok < len(rows)


def test_validate_solver_no_cases_exit_2(tmp_path, capsys):
    code, _, err = run(["validate-solver", "--cases", tmp_path], capsys)
    assert code == 2 and err.count("\n") == 1 and "no tiny-* validation cases" in err


@pytest.mark.slow
def test_energyplus_run_regenerates_the_shipped_reference(tmp_path, capsys):
    """`wrbus energyplus run` on a copy of Kingston reproduces its cached reference: the same
    IDF and EPW bytes and the same hourly table; two runs give byte-identical caches."""
    import gzip
    import shutil
    from pathlib import Path

    from wrbus_opt.cli import main

    shipped = Path(__file__).resolve().parents[2] / "instances" / "kingston"
    runs = []
    for name in ("a", "b"):
        folder = tmp_path / name
        shutil.copytree(shipped, folder)
        shutil.rmtree(folder / "energyplus")
        assert main(["energyplus", "run", str(folder)]) == 0
        out = capsys.readouterr().out
        assert "EnergyPlus 25.2" in out and "8760 h" in out
        runs.append(folder / "energyplus")
    for f in ("bus_cabin.idf", "reference.epw.gz"):
        assert (runs[0] / f).read_bytes() == (shipped / "energyplus" / f).read_bytes()
    hourly = "heating_hourly.csv.gz"
    assert gzip.decompress((runs[0] / hourly).read_bytes()) == gzip.decompress(
        (shipped / "energyplus" / hourly).read_bytes()
    )
    assert (runs[0] / hourly).read_bytes() == (runs[1] / hourly).read_bytes()
