"""The wrbus command line: shipped instances check out, bad input exits 2 with one line."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from tiny_instance import write_tiny_instance

from wrbus_opt.cli import main

REPO = Path(__file__).resolve().parents[1]


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_check_json_keys_on_tiny_instance(tmp_path, capsys):
    folder = write_tiny_instance(tmp_path / "tiny")
    code, out, err = run(["instance", "check", folder, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    contract = (
        "blocks trips legs block_km_min block_km_median block_km_max terminals "
        "chargeable_layovers imputed_distance_legs weather_hours weather_first weather_last "
        "cold_wave_windows coldest_day coldest_day_min_c"
    ).split()
    assert set(contract) <= set(doc)
    assert (doc["blocks"], doc["trips"], doc["legs"]) == (2, 5, 7)
    # block A 14 km, block B 30 km (tiny_instance.py)
    assert (doc["block_km_min"], doc["block_km_max"]) == (14.0, 30.0)
    # layovers of 1200, 1800, 1800 s, all >= the 300 s minimum
    assert doc["chargeable_layovers"] == 3
    assert doc["imputed_distance_legs"] == 1  # one haversine leg
    assert doc["coldest_day"] == "2017-01-10"
    assert doc["coldest_day_min_c"] == -15.0
    assert doc["weather_hours"] == 480


@pytest.mark.parametrize(
    ("name", "blocks", "trips"),
    # Counted independently from the raw feeds with plain pandas (trips of the services active
    # on Wednesday 2026-03-18 that carry a block_id): Durham Weekday + Overnight services,
    # Kingston calendar_dates services 1742, 1743, 1748.
    [("durham", 226, 2453), ("kingston", 99, 1506)],
)
def test_shipped_instances(name, blocks, trips, capsys):
    code, out, err = run(["instance", "check", REPO / "instances" / name, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert (doc["blocks"], doc["trips"]) == (blocks, trips)
    assert doc["cold_wave_windows"] > 0
    assert doc["coldest_day_min_c"] < -15


def test_bad_input_is_one_line_exit_2(tmp_path, capsys):
    code, out, err = run(["instance", "check", tmp_path], capsys)
    assert code == 2
    assert err.count("\n") == 1 and "no instance.toml" in err and "Traceback" not in err


def test_bad_date_and_unknown_flag(tmp_path, capsys):
    code, _, err = run(
        ["instance", "build", "--gtfs", "x.zip", "--weather", "w.csv", "--service-date",
         "2026-13-01", "--out", tmp_path / "o"],
        capsys,
    )  # fmt: skip
    assert code == 2 and "YYYY-MM-DD" in err
    code, _, err = run(["instance", "check", tmp_path, "--bogus"], capsys)
    assert code == 2 and "--bogus" in err


def test_build_missing_feed_names_it(tmp_path, capsys):
    code, _, err = run(
        ["instance", "build", "--gtfs", tmp_path / "none.zip", "--weather", "w.csv",
         "--service-date", "2026-03-18", "--out", tmp_path / "o"],
        capsys,
    )  # fmt: skip
    assert code == 2 and "none.zip" in err
    assert not (tmp_path / "o").exists()


def _digest(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def test_build_from_real_cut_feed_and_weather_leaves_inputs_untouched(tmp_path, capsys):
    data = Path(__file__).parent / "data"
    feed = data / "gtfs" / "kingston_cut"
    weather = [data / "weather" / "eccc_legacy_2017-01_cut.csv"]
    before = _digest(feed) | _digest(data / "weather")
    out = tmp_path / "kc"
    code, _, err = run(
        ["instance", "build", "--gtfs", feed, *[a for w in weather for a in ("--weather", w)],
         "--service-date", "2026-03-17", "--epw-template", data / "weather" /
         "epw_toronto_cwec_cut.epw", "--out", out],
        capsys,
    )  # fmt: skip
    assert code == 0, err
    assert _digest(feed) | _digest(data / "weather") == before
    code, out_text, err = run(["instance", "check", out, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(out_text)
    # kingston_cut is one real block (568927) of three trips; 49 stop_times rows -> 46 legs
    assert (doc["blocks"], doc["trips"]) == (1, 3)
    assert doc["legs"] == 49 - 3
    assert (out / "template.epw.gz").is_file()


def test_fetch_commands_report_network_failure_as_one_line(tmp_path, capsys, monkeypatch):
    """Machines here have no internet: the fetchers must fail cleanly (exit 2), write nothing."""
    import urllib.request

    def offline(*args, **kwargs):
        raise OSError("network unreachable")

    monkeypatch.setattr(urllib.request, "urlopen", offline)
    monkeypatch.chdir(tmp_path)
    code, _, err = run(["weather", "fetch", "nasa-power", "--lat", "43.7", "--lon", "-79.4",
                        "--start", "2019-01-01", "--end", "2019-01-02"], capsys)  # fmt: skip
    assert code == 2 and err.count("\n") == 1, err
    code, _, err = run(["gtfs", "fetch", "https://example.invalid/feed.zip"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_threads_flag_is_in_process_only(tmp_path, capsys):
    folder = write_tiny_instance(tmp_path / "tiny")
    for bad in (["--threads", "2", "--workers", "1"], ["--threads", "0"]):
        code, _, err = run(["solve", folder, "--alpha", "0.2", "--model", "physics", "--out",
                            tmp_path / "o", *bad], capsys)  # fmt: skip
        assert code == 2 and "--threads" in err and "Traceback" not in err, err


def test_default_instance_found_outside_the_checkout(tmp_path, monkeypatch):
    from wrbus_opt.cli import _default_instance

    monkeypatch.chdir(tmp_path)  # no instances/ here: the checkout's Durham instance
    assert _default_instance() == REPO / "instances" / "durham"
    (tmp_path / "instances" / "durham").mkdir(parents=True)
    (tmp_path / "instances" / "durham" / "instance.toml").write_text("")
    assert _default_instance() == Path("instances/durham")  # the working directory's wins


def tree_bytes(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative POSIX path -> bytes)."""
    folder = Path(folder)
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}  # fmt: skip


def test_energy_validate_trains_into_out_and_installs_only_when_asked(tmp_path, capsys):
    # A tmp copy of Kingston, the full protocol with the Sci-ML epoch cap lowered (10-15 s a run
    # instead of 25-30 s; every model, the grid search and the five members are still trained).
    from wrbus_opt.energy.registry import ENERGY_MODEL_DIR, load_energy_model
    from wrbus_opt.instance import load_instance

    inst = tmp_path / "kingston"
    shutil.copytree(REPO / "instances" / "kingston", inst)
    before = tree_bytes(inst)
    code, _, err = run(["energy", "validate", inst, "--out", tmp_path / "z", "--max-epochs", 0],
                       capsys)  # fmt: skip
    assert code == 2 and err.count("\n") == 1 and "--max-epochs" in err, err
    assert not (tmp_path / "z").exists()
    quick = ["--max-epochs", "20"]
    code, out, err = run(["energy", "validate", inst, "--out", tmp_path / "a", *quick], capsys)
    assert code == 0, err
    assert tree_bytes(inst) == before  # shipped data stays pure data
    assert "left unchanged (--install replaces it)" in out
    trained = tmp_path / "a" / "sciml_model"
    members = [f"member_{m}.npz" for m in range(5)]
    assert sorted(tree_bytes(trained)) == [*members, "sciml.json"]
    record = json.loads((trained / "sciml.json").read_text())
    assert record["config"]["max_epochs"] == 20
    assert record["provenance"]["training"]["deterministic_algorithms"] is True
    assert (tmp_path / "a" / "energy_validation.csv").is_file()

    code, out, err = run(
        ["energy", "validate", inst, "--out", tmp_path / "b", *quick, "--install"], capsys
    )
    assert code == 0, err
    assert f"installed as the instance's cached ensemble {inst / ENERGY_MODEL_DIR}" in out
    again = tree_bytes(tmp_path / "b" / "sciml_model")
    assert again == tree_bytes(trained)  # same seed, same machine: same bytes
    assert tree_bytes(inst / ENERGY_MODEL_DIR) == again  # the .pt members are gone
    after = tree_bytes(inst)
    cache = ENERGY_MODEL_DIR.as_posix() + "/"
    assert {k: v for k, v in after.items() if not k.startswith(cache)} == {
        k: v for k, v in before.items() if not k.startswith(cache)}  # fmt: skip
    assert [p.name for p in (inst / "energy_model").iterdir()] == ["sciml"]  # no staging left
    assert load_energy_model(load_instance(inst), "sciml").config.max_epochs == 20
