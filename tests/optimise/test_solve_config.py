"""One typed solve configuration (issue 23): built once from flags, a file or Python; one
``validate()`` holds the combination rules; the prepared data record it and a solve refuses a
mismatched one; ``wrbus solve`` writes ``OUT/config.toml`` and ``wrbus solve --config`` on it
solves the same plan."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest
from cli_errors import assert_one_line_error

from wrbus_opt import cli
from wrbus_opt.errors import InputError
from wrbus_opt.optimise.config import (
    CONFIG_TOML,
    EngineConfig,
    SolveConfig,
    config_from_tables,
    read_config,
)
from wrbus_opt.optimise.solve import load_profile
from wrbus_opt.scenarios.winters import DaySelection

REPO = Path(__file__).resolve().parents[2]
K3 = REPO / "instances" / "validation" / "kingston-3"


def test_every_field_survives_the_file(tmp_path):
    config = SolveConfig(
        alphas=(0.2, 0.05), measure="joint", k=3, joint_formulation="bigm", robust=True,
        days=DaySelection("coldest", 4), winter_cv=False, site_chargers=True,
        spare_buses=True, spare_locations=("T1", "T2"), bus_types="big,ref",
        one_bus_type=False, buffer_levels=(1.0, 1.3), solver="highs-fast", model="physics",
        engine=EngineConfig(workers=None, scheduler=None, threads=2),
    ).validate()  # fmt: skip
    back = read_config(config.write(tmp_path / "c.toml"))
    # the profile is written out in full, so the file does not depend on the shipped profiles
    assert back.solver == load_profile("highs-fast")
    assert dataclasses.replace(back, solver="highs-fast") == config
    auto = read_config(SolveConfig(design_return_years=20.0).write(tmp_path / "d.toml"))
    assert auto.winter_cv is None and auto.design_return_years == 20.0 and auto.days is None


def test_a_file_with_nothing_in_it_is_the_defaults(tmp_path):
    (tmp_path / "empty.toml").write_text("", encoding="utf-8")
    assert read_config(tmp_path / "empty.toml") == SolveConfig()


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("[risk\n", ("c.toml", "invalid TOML")),
        ("[levers]\nsite_charger = true\n", ("c.toml", "levers.site_charger", "unknown key")),
        ("[lever]\nsite_chargers = true\n", ("c.toml", "lever", "unknown table")),
        ("[risk]\nalphas = 0.1\n", ("c.toml", "risk.alphas", "list of numbers")),
        ("[risk]\nalphas = [1.5]\n", ("c.toml", "alpha", "0 <= alpha <= 1")),
        ("[risk]\nmeasure = \"mean\"\n", ("c.toml", "risk", "expected one of")),
        ("[levers]\nspare_locations = [\"T1\"]\n", ("c.toml", "spare-locations", "needs --spare-buses")),
        ("[days]\nwinter_cv = \"yes\"\n", ("c.toml", "days.winter_cv")),
        ("[days]\nselection = \"warmest\"\n", ("c.toml", "days.selection")),
        ("[days]\nwinter_cv = true\ndesign_return_years = 20\n",
         ("c.toml", "design-return-years", "does not apply")),
        ("[solver]\nprofile = \"hihgs\"\n", ("hihgs", "unknown solver profile")),
        ("[solver]\nthreads = 0\n", ("c.toml", "threads")),
        ("[solver]\nformulation = \"extensive\"\n[levers]\nspare_buses = true\n",
         ("c.toml", "spare-buses", "menu formulation")),
        ("[engine]\nthreads = 2\nworkers = 2\n", ("c.toml", "threads", "in process only")),
    ],
)  # fmt: skip
def test_a_bad_file_is_one_line_before_any_work(tmp_path, capsys, monkeypatch, text, names):
    from wrbus_opt.energy import ensure
    from wrbus_opt.optimise import api

    def refuse(*args, **kwargs):
        raise AssertionError("work started before the configuration was checked")

    monkeypatch.setattr(ensure, "ensure_model", refuse)
    monkeypatch.setattr(api, "prepare", refuse)
    (tmp_path / "c.toml").write_text(text, encoding="utf-8")
    with pytest.raises(InputError):
        read_config(tmp_path / "c.toml")
    for command in ("solve", "frontier"):
        assert_one_line_error([command, str(K3), "--config", tmp_path / "c.toml", "--out",
                               tmp_path / "out"], capsys, *names)  # fmt: skip


@pytest.mark.parametrize(
    ("flags", "names"),
    [
        (["--spare-locations", "T1"], ("--spare-locations", "needs --spare-buses")),
        (["--formulation", "extensive", "--spare-buses"], ("--spare-buses", "menu formulation")),
        (["--formulation", "extensive", "--bus-types"], ("--bus-types", "menu formulation")),
        (["--threads", "2", "--workers", "2"], ("--threads", "in process only")),
    ],
)  # fmt: skip
def test_flag_combinations_are_checked_in_one_place(tmp_path, capsys, flags, names):
    argv = ["solve", str(K3), "--alpha", "0.2", *flags, "--out", tmp_path / "o"]
    assert_one_line_error(argv, capsys, *names)


def test_solve_without_alpha_or_config_names_both(tmp_path, capsys):
    assert_one_line_error(["solve", str(K3), "--out", tmp_path / "o"], capsys, "--alpha",
                          "--config")  # fmt: skip


def test_prepared_data_refuse_another_preparation():
    from wrbus_opt.optimise.api import prepare, solve_prepared

    prep = prepare(K3, SolveConfig(winter_cv=False, solver="highs-fast"), "physics")
    assert prep.config.site_chargers is False
    with pytest.raises(InputError, match="site_chargers"):
        solve_prepared(prep, dataclasses.replace(prep.config, site_chargers=True))
    with pytest.raises(InputError, match="formulation"):  # no option energies kept
        solve_prepared(prep, dataclasses.replace(prep.config, formulation="extensive"))
    # another alpha, measure or solver profile needs no new preparation
    other = dataclasses.replace(prep.config, alphas=(0.3,), measure="per-block")
    assert solve_prepared(prep, other).alpha == 0.3


@pytest.mark.slow
def test_config_toml_solves_again_to_the_same_plan(tmp_path, capsys):
    inst = tmp_path / "k3"
    shutil.copytree(K3, inst)
    first = tmp_path / "first"
    assert cli.main(["solve", str(inst), "--alpha", "0.2", "--risk", "per-block",
                     "--no-winter-cv", "--solver", "highs-fast", "--model", "physics",
                     "--site-chargers",
                     "--out", str(first)]) == 0  # fmt: skip
    config = read_config(first / CONFIG_TOML)
    assert (config.alpha, config.measure, config.winter_cv, config.site_chargers,
            config.model) == (0.2, "per-block", False, True, "physics")  # fmt: skip
    plan = json.loads((first / "plan.json").read_text())
    assert plan["provenance"]["config"] == config.to_dict()
    again = tmp_path / "again"
    assert cli.main(["solve", str(inst), "--config", str(first / CONFIG_TOML),
                     "--out", str(again)]) == 0  # fmt: skip
    replay = json.loads((again / "plan.json").read_text())
    for key in ("objective_usd_per_day", "in_sample_failure", "out_of_sample_failure",
                "out_of_sample_ci_high", "meets_target", "blocks", "terminals", "status"):
        assert replay[key] == plan[key], key
    assert (again / "plan.csv").read_bytes() == (first / "plan.csv").read_bytes()
    # a flag given on the command line overrides the file
    third = tmp_path / "third"
    assert cli.main(["solve", str(inst), "--config", str(first / CONFIG_TOML), "--alpha",
                     "0.3", "--risk", "fleet-mean", "--out", str(third)]) == 0  # fmt: skip
    over = read_config(third / CONFIG_TOML)
    assert (over.alpha, over.measure, over.site_chargers) == (0.3, "fleet-mean", True)


def test_tables_name_the_source_in_errors():
    with pytest.raises(InputError, match="mine.toml: levers.spare_buses"):
        config_from_tables({"levers": {"spare_buses": "yes"}}, "mine.toml")
