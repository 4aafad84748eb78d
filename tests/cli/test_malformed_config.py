"""Malformed configuration files through the command line (issue 22): ``instance.toml``,
``bus_types.csv``, a ``--solver`` profile, ``known_optima.csv`` and a ``plan.json`` given to
``wrbus simulate --plan`` each get one ``wrbus: error:`` line naming the file and the field,
exit 2, no traceback (:func:`cli_errors.assert_one_line_error`) -- and, for the files a
command reads before its work, before any work: the ``no_work`` fixture makes the energy
model and the scoring raise :class:`WorkStarted`, and a control per command shows that the
same command line with good input does reach them.

Every file is edited in a tmp copy of a shipped validation instance; shipped instances are only
read.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from cli_errors import assert_one_line_error

from wrbus_opt import cli

REPO = Path(__file__).resolve().parents[2]
VALIDATION = REPO / "instances" / "validation"
K3 = VALIDATION / "kingston-3"
OTHER = VALIDATION / "kingston-4"


class WorkStarted(Exception):
    """Raised by the ``no_work`` fixture where a command starts its work."""


@pytest.fixture
def no_work(monkeypatch):
    """Making (or loading) the energy model and preparing a solve raise :class:`WorkStarted`:
    the first expensive steps of ``solve``, ``frontier``, ``validate-solver`` and
    ``simulate``."""
    from wrbus_opt.energy import ensure
    from wrbus_opt.optimise import api
    from wrbus_opt.optimise import prepare as prepare_module

    def refuse(*args, **kwargs):
        raise WorkStarted

    monkeypatch.setattr(ensure, "ensure_model", refuse)
    monkeypatch.setattr(api, "prepare", refuse)
    monkeypatch.setattr(prepare_module, "prepare", refuse)


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _edit(path: Path, edit: Callable[[str], str]) -> None:
    text = path.read_text(encoding="utf-8")
    new = edit(text)
    assert new != text, "the edit must change the file"
    path.write_text(new, encoding="utf-8")


# --- instance.toml ---------------------------------------------------------------------------


def _drop_instance_table(text: str) -> str:
    start = text.index("[instance]")
    return text[:start] + text[text.index("[parameters.", start):]


INSTANCE_TOML = {  # id: (edit, what the line names)
    "unparseable": (lambda t: t + "\n[[[bad\n", ("invalid TOML",)),
    "unknown-parameter": (lambda t: t.replace("[parameters.vehicle]\n",
                                              "[parameters.vehicle]\nbattery_kwh = 300.0\n"),
                          ("parameters.vehicle.battery_kwh", "unknown parameter")),
    "out-of-range": (lambda t: re.sub(r"(?m)^soc_min = .*$", "soc_min = 1.5", t),
                     ("soc_min", "1.5", "outside the valid range")),
    "wrong-type-number": (lambda t: re.sub(r"(?m)^battery_usable_kwh = .*$",
                                           'battery_usable_kwh = "big"', t),
                          ("battery_usable_kwh", "expected a number", "'big'")),
    "wrong-type-integer": (lambda t: re.sub(r"(?m)^draws_per_day = .*$", "draws_per_day = 2.5",
                                            t), ("draws_per_day", "expected an integer")),
    "missing-instance-table": (_drop_instance_table, ("[instance]", "missing table")),
    "misspelt-table": (lambda t: t.replace("[parameters.vehicle]", "[paramters.vehicle]"),
                       ("paramters", "unknown top-level key")),
    "unknown-group": (lambda t: t.replace("[parameters.cabin]", "[parameters.cabbin]"),
                      ("[parameters.cabbin]", "unknown group")),
    "wrong-group": (lambda t: t.replace("[parameters.vehicle]\n",
                                        "[parameters.vehicle]\nseed = 3\n"),
                    ("parameters.vehicle.seed", "[parameters.scenario]")),
    "unknown-time-zone": (lambda t: re.sub(r'(?m)^timezone = .*$', 'timezone = "Mars/Base"', t),
                          ("instance.timezone", "Mars/Base")),
    "bad-service-date": (lambda t: re.sub(r'(?m)^service_date = .*$',
                                          'service_date = "2026-02-30"', t),
                         ("instance.service_date", "YYYY-MM-DD")),
}  # fmt: skip


@pytest.mark.parametrize("case", INSTANCE_TOML)
def test_malformed_instance_toml(case, tmp_path, capsys, no_work):
    edit, names = INSTANCE_TOML[case]
    inst = _copy(K3, tmp_path / "k3")
    toml = inst / "instance.toml"
    _edit(toml, edit)
    out = tmp_path / "out"
    for argv in (["instance", "check", inst],
                 ["solve", inst, "--alpha", "0.2", "--out", out],
                 ["simulate", inst, "--out", out]):  # fmt: skip
        assert_one_line_error(argv, capsys, str(toml), *names)
    assert not out.exists()


# --- bus_types.csv ---------------------------------------------------------------------------

BUS_TYPES_HEADER = ("bus_type,usable_kwh,curb_mass_kg,capital_premium_usd,lifetime_years,"
                    "max_charge_kw,source,description")  # fmt: skip
REF_ROW = "ref,350,13500,0,12,,test,the reference"
BUS_TYPES = {  # id: (file text or bytes, what the line names)
    "missing-column": (BUS_TYPES_HEADER.replace(",max_charge_kw", "") + "\n"
                       "ref,350,13500,0,12,test,d\n", ("header", "'max_charge_kw'")),
    "non-numeric": (f"{BUS_TYPES_HEADER}\n{REF_ROW}\nbig,lots,13800,1,12,,s,d\n",
                    ("row 3", "'usable_kwh'", "expected a number", "'lots'")),
    "duplicate-name": (f"{BUS_TYPES_HEADER}\n{REF_ROW}\nref,440,13800,1,12,,s,d\n",
                       ("row 3", "'bus_type'", "duplicate bus type 'ref'")),
    "out-of-range": (f"{BUS_TYPES_HEADER}\n{REF_ROW}\nbig,5000,13800,1,12,,s,d\n",
                     ("row 3", "'usable_kwh'", "<= 2000", "'5000'")),
    "negative-premium": (f"{BUS_TYPES_HEADER}\n{REF_ROW}\nbig,440,13800,-1,12,,s,d\n",
                         ("row 3", "'capital_premium_usd'")),
    "short-row": (f"{BUS_TYPES_HEADER}\n{REF_ROW}\nbig,440,13800\n", ("row 3", "fields")),
    "empty": ("", ("header",)),
    "not-utf8": (b"bus_type,\xff\xfe\n", ("not UTF-8",)),
}  # fmt: skip


@pytest.mark.parametrize("case", BUS_TYPES)
def test_malformed_bus_types_csv_before_any_work(case, tmp_path, capsys, no_work):
    content, names = BUS_TYPES[case]
    inst = _copy(K3, tmp_path / "k3")
    path = inst / "bus_types.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    out = tmp_path / "out"
    for flags in (["--bus-types"], ["--one-bus-type"]):
        assert_one_line_error(["solve", inst, "--alpha", "0.2", *flags, "--out", out], capsys,
                              str(path), *names)  # fmt: skip
    assert_one_line_error(["frontier", inst, "--bus-types", "--out", out], capsys, str(path),
                          *names)  # fmt: skip
    assert not out.exists()


def test_good_bus_types_csv_reaches_the_work(tmp_path, no_work):
    """Control: with a good catalogue the same command does start its work (so the refusals
    above came before it)."""
    inst = _copy(K3, tmp_path / "k3")
    (inst / "bus_types.csv").write_text(f"{BUS_TYPES_HEADER}\n{REF_ROW}\n"
                                        "big,440,14130,45000,12,,s,d\n")  # fmt: skip
    with pytest.raises(WorkStarted):
        cli.main(["solve", str(inst), "--alpha", "0.2", "--bus-types", "--out",
                  str(tmp_path / "out")])  # fmt: skip


# --- --solver PROFILE.toml -------------------------------------------------------------------

SOLVER_TOML = {  # id: (file text or bytes, what the line names besides the file)
    "unparseable": ("[solver\nthreads = 1\n", ("invalid TOML",)),
    "unknown-key": ("[solver]\nthreadz = 2\n", ("solver.threadz", "unknown key")),
    "float-for-integer": ("[solver]\nthreads = 1.5\n", ("solver.threads", "expected an integer")),
    "bool-for-integer": ("[solver]\nrandom_seed = true\n",
                         ("solver.random_seed", "expected an integer")),
    "string-for-number": ('[solver]\nmip_rel_gap = "1e-3"\n',
                          ("solver.mip_rel_gap", "expected a number")),
    "zero-time-limit": ("[solver]\ntime_limit_s = 0\n", ("solver.time_limit_s", "(0, inf]")),
    "gap-of-one": ("[solver]\nmip_rel_gap = 1.0\n", ("solver.mip_rel_gap", "[0, 1)")),
    "negative-seed": ("[solver]\nrandom_seed = -1\n", ("solver.random_seed", "-1")),
    "zero-threads": ("[solver]\nthreads = 0\n", ("solver.threads",)),
    "name-not-string": ("[solver]\nname = 5\n", ("solver.name", "expected a non-empty string")),
    "key-outside-table": ("threads = 2\n", ("threads", "[solver] table")),
    "no-solver-table": ("[highs]\nthreads = 2\n", ("highs", "unknown top-level key")),
    "solver-not-a-table": ("solver = 3\n", ("solver", "expected a [solver] table")),
    "not-utf8": (b"[solver]\nname = \"\xff\"\n", ("not UTF-8",)),
}  # fmt: skip


def _solver_commands(inst: Path, cases: Path, out: Path, solver: str) -> dict[str, list]:
    """Every command that takes ``--solver``, with ``solver``."""
    return {
        "solve": ["solve", inst, "--alpha", "0.2", "--solver", solver, "--out", out],
        "frontier": ["frontier", inst, "--alphas", "0.2", "--solver", solver, "--out", out],
        "validate-solver": ["validate-solver", "--cases", cases, "--no-brute", "--no-scip",
                            "--solver", solver, "--out", out],
    }  # fmt: skip


def _parsers(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """``(subcommand path, parser)`` of every parser under ``parser`` (itself too)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, (*path, name))
    yield path, parser


def test_every_solver_flag_is_a_checked_profile():
    """The commands tested below are all that take ``--solver`` (a new one must be added
    there), and each parses it with the checking type."""
    from wrbus_opt.cli.common import solver_arg

    takers = {" ".join(path): [a for a in p._actions if "--solver" in a.option_strings]
              for path, p in _parsers(cli.build_parser())}  # fmt: skip
    takers = {name: actions for name, actions in takers.items() if actions}
    assert sorted(takers) == sorted(_solver_commands(Path(), Path(), Path(), "x"))
    for [action] in takers.values():
        assert action.type is solver_arg


@pytest.mark.parametrize("command", ["solve", "frontier", "validate-solver"])
@pytest.mark.parametrize("case", SOLVER_TOML)
def test_malformed_solver_profile_before_any_work(case, command, tmp_path, capsys, no_work):
    content, names = SOLVER_TOML[case]
    cases = tmp_path / "cases"
    inst = _copy(K3, cases / "k3")
    path = tmp_path / "mine.toml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    out = tmp_path / "out"
    argv = _solver_commands(inst, cases, out, str(path))[command]
    assert_one_line_error(argv, capsys, str(path), "--solver", *names)
    assert not out.exists()


@pytest.mark.parametrize("command", ["solve", "frontier", "validate-solver"])
@pytest.mark.parametrize("solver, names", [
    pytest.param("hihgs", ("hihgs", "unknown solver profile", "highs-fast"), id="name"),
    pytest.param("no/such/profile.toml", ("no/such/profile.toml", "not found"), id="path"),
])  # fmt: skip
def test_unknown_solver_profile_before_any_work(solver, names, command, tmp_path, capsys,
                                                no_work):  # fmt: skip
    cases = tmp_path / "cases"
    inst = _copy(K3, cases / "k3")
    argv = _solver_commands(inst, cases, tmp_path / "out", solver)[command]
    assert_one_line_error(argv, capsys, "--solver", *names)


@pytest.mark.parametrize("command", ["solve", "frontier", "validate-solver"])
def test_good_solver_profile_reaches_the_work(command, tmp_path, no_work):
    """Control: a good profile (and the default) lets each command start its work, so the
    refusals above did come before it."""
    cases = tmp_path / "cases"
    inst = _copy(K3, cases / "k3")
    good = tmp_path / "good.toml"
    good.write_text('[solver]\nname = "mine"\nthreads = 1\ntime_limit_s = 5\n', encoding="utf-8")
    for solver in (str(good), "highs-fast"):
        with pytest.raises(WorkStarted):
            cli.main([str(a) for a in _solver_commands(inst, cases, tmp_path / "o", solver)[command]])


def test_profile_given_is_the_profile_used(tmp_path, monkeypatch):
    """The profile checked while parsing is the one the work receives."""
    from wrbus_opt.validation import instances as validation_instances

    seen = {}

    def record(cases, synthetic, site_chargers, profile, **kwargs):
        seen["profile"] = profile
        raise WorkStarted

    monkeypatch.setattr(validation_instances, "run_validate_solver", record)
    good = tmp_path / "mine.toml"
    good.write_text("[solver]\nthreads = 3\nmip_rel_gap = 0.01\nrandom_seed = 7\n")
    with pytest.raises(WorkStarted):
        cli.main(["validate-solver", "--cases", str(tmp_path), "--solver", str(good)])
    p = seen["profile"]
    assert (p.name, p.threads, p.mip_rel_gap, p.random_seed) == ("mine", 3, 0.01, 7)
    with pytest.raises(WorkStarted):
        cli.main(["validate-solver", "--cases", str(tmp_path)])
    assert seen["profile"].name == "highs"  # the default is the shipped highs profile


# --- known_optima.csv ------------------------------------------------------------------------


def _rows(path: Path) -> list[list[str]]:
    return list(csv.reader(io.StringIO(path.read_text(encoding="utf-8"), newline="")))


def _write_rows(path: Path, rows: list[list[str]]) -> None:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    path.write_text(buf.getvalue(), encoding="utf-8")


def _set(row: int, column: str, value: str) -> Callable[[list[list[str]]], tuple[list, str]]:
    """Set ``column`` of data row ``row`` (0-based); the error names its line (row + 2)."""
    def edit(rows):
        rows[row + 1][rows[0].index(column)] = value
        return rows, f"row {row + 2}, column {column!r}"
    return edit


def _lever(row: int, old: str, new: str):
    def edit(rows):
        col = rows[0].index("option_choice")
        assert old in rows[row + 1][col]
        rows[row + 1][col] = rows[row + 1][col].replace(old, new, 1)
        return rows, f"row {row + 2}, column 'option_choice'"
    return edit


def _drop_column(column: str):
    def edit(rows):
        i = rows[0].index(column)
        return [r[:i] + r[i + 1:] for r in rows], f"column {column!r}"
    return edit


def _duplicate(row: int):
    def edit(rows):
        return rows + [rows[row + 1]], f"row {len(rows) + 1}"
    return edit


def _short_row(rows):
    return rows + [rows[1][:2]], f"row {len(rows) + 1}"


def _header_only(rows):
    return rows[:1], "no rows"


KNOWN_OPTIMA = {  # id: (edit of the rows -> (rows, where), what else the line names)
    "non-numeric-cost": (_set(1, "cost_usd_per_day", "abc"), ("expected a number >= 0", "'abc'")),
    "negative-cost": (_set(2, "cost_usd_per_day", "-3"), ("expected a number >= 0",)),
    "non-numeric-alpha": (_set(0, "alpha", "five"), ("expected a number in [0, 1]", "'five'")),
    "alpha-out-of-range": (_set(3, "alpha", "1.5"), ("expected a number in [0, 1]",)),
    "unknown-measure": (_set(4, "measure", "fleetmean"), ("fleet-mean, per-block, joint",)),
    "missing-column": (_drop_column("cost_usd_per_day"), ("missing",)),
    "duplicate-row": (_duplicate(5), ("a second row", "row 7")),
    "heater-not-0-or-1": (_lever(0, "heater=", "heater=2"), ("heater must be 0 or 1",)),
    "buffer-below-1": (_lever(1, "buffer=1", "buffer=0.5"), ("buffer must be a number >= 1",)),
    "choice-not-levers": (_set(2, "option_choice", "568442:warm"), ("heater=H,buffer=B,opp=U",)),
    "empty-choice": (_set(2, "option_choice", ""), ("empty only when the cost is inf",)),
    "short-row": (_short_row, ("expected 5 fields, got 2",)),
    "header-only": (_header_only, ()),
}  # fmt: skip


@pytest.mark.parametrize("case", KNOWN_OPTIMA)
def test_malformed_known_optima_before_any_work(case, tmp_path, capsys, no_work):
    edit, names = KNOWN_OPTIMA[case]
    cases = tmp_path / "cases"
    inst = _copy(K3, cases / "k3")
    path = inst / "known_optima.csv"
    rows, where = edit(_rows(path))
    _write_rows(path, rows)
    assert_one_line_error(["validate-solver", "--cases", cases, "--no-brute", "--no-scip"],
                          capsys, str(path), where, *names)  # fmt: skip


@pytest.mark.parametrize("content, names", [
    pytest.param(None, ("missing", "wrbus instance known-optima"), id="missing"),
    pytest.param(b"", ("row 1", "empty"), id="empty"),
    pytest.param(b"measure,alpha\xff\n", ("not UTF-8",), id="not-utf8"),
])  # fmt: skip
def test_missing_empty_or_binary_known_optima(content, names, tmp_path, capsys, no_work):
    cases = tmp_path / "cases"
    path = _copy(K3, cases / "k3") / "known_optima.csv"
    if content is None:
        path.unlink()
    else:
        path.write_bytes(content)
    assert_one_line_error(["validate-solver", "--cases", cases, "--no-brute", "--no-scip"],
                          capsys, str(path), *names)  # fmt: skip


def test_every_cases_known_optima_are_read_before_any_solve(tmp_path, capsys, no_work):
    """With several instances, a malformed ``known_optima.csv`` of the last is refused before
    the first is solved; with all good, the work starts (control)."""
    cases = tmp_path / "cases"
    _copy(K3, cases / "a-first")
    last = _copy(K3, cases / "z-last") / "known_optima.csv"
    good = last.read_text(encoding="utf-8")
    with pytest.raises(WorkStarted):
        cli.main(["validate-solver", "--cases", str(cases), "--no-brute", "--no-scip"])
    rows = _rows(last)
    rows[1][rows[0].index("alpha")] = "x"
    _write_rows(last, rows)
    assert good != last.read_text(encoding="utf-8")
    assert_one_line_error(["validate-solver", "--cases", cases, "--no-brute", "--no-scip"],
                          capsys, str(last), "row 2, column 'alpha'")  # fmt: skip


def test_known_optima_read_back_as_written():
    """The checked reader keeps the shipped table's values: numbers as floats, ``inf`` kept,
    each lever choice parsed to every block of the instance."""
    import math

    import pandas as pd

    from wrbus_opt.validation.known_optima import COLUMNS, parse_choice, read_known_optima

    for folder in sorted(p for p in VALIDATION.iterdir() if (p / "known_optima.csv").is_file()):
        got = read_known_optima(folder)
        raw = pd.read_csv(folder / "known_optima.csv", dtype=str, keep_default_na=False)
        assert list(got.columns) == list(COLUMNS) and len(got) == len(raw)
        assert list(got["measure"]) == list(raw["measure"])
        assert list(got["alpha"]) == [float(a) for a in raw["alpha"]]
        assert list(got["cost_usd_per_day"]) == [float(c) for c in raw["cost_usd_per_day"]]
        blocks = set(pd.read_parquet(folder / "blocks.parquet")["block_id"].astype(str))
        for choice, cost in zip(got["option_choice"], got["cost_usd_per_day"], strict=True):
            assert (choice == "") == math.isinf(cost)
            if choice:
                assert set(parse_choice(choice)) == blocks


# --- plan.json (wrbus simulate --plan) -------------------------------------------------------


@pytest.fixture(scope="module")
def k3_plan(tmp_path_factory) -> tuple[Path, Path]:
    """A copy of kingston-3 and a plan solved on it (quick profile, no winter check)."""
    root = tmp_path_factory.mktemp("plan")
    inst = _copy(K3, root / "k3")
    out = root / "solved"
    assert cli.main(["solve", str(inst), "--alpha", "0.2", "--no-winter-cv", "--solver",
                     "highs-fast", "--out", str(out)]) == 0  # fmt: skip
    return inst, out / "plan.json"


def _del(*keys):
    def edit(doc):
        obj = doc
        for k in keys[:-1]:
            obj = obj[k]
        del obj[keys[-1]]
    return edit


def _put(value, *keys):
    def edit(doc):
        obj = doc
        for k in keys[:-1]:
            obj = obj[k]
        obj[keys[-1]] = value
    return edit


PLAN_EDITS = {  # id: (edit of the document, what the line names)
    "missing-key": (_del("risk"), ("risk", "missing key")),
    "missing-block-key": (_del("blocks", 0, "heater"), ("blocks[0].heater", "missing key")),
    "unknown-block": (_put("no-such-block", "blocks", 0, "block_id"),
                      ("blocks[0].block_id", "unknown block 'no-such-block'")),
    "duplicate-block": (lambda d: d["blocks"].__setitem__(1, dict(d["blocks"][0])),
                        ("blocks[1].block_id", "duplicate block")),
    "heater-not-bool": (_put("yes", "blocks", 0, "heater"),
                        ("blocks[0].heater", "expected true/false", "'yes'")),
    "block-id-not-string": (_put(568442, "blocks", 0, "block_id"),
                            ("blocks[0].block_id", "expected a string")),
    "alpha-as-text": (_put("0.2", "risk", "alpha"), ("risk.alpha", "expected a number")),
    "buffer-below-1": (_put(0.9, "blocks", 0, "buffer"), ("blocks[0].buffer", "[1, inf]")),
    "blocks-not-a-list": (_put({"a": 1}, "blocks"), ("blocks", "non-empty list")),
    "old-schema": (_del("schema_version"), ("schema_version", "expected 2")),
}  # fmt: skip
MODES = {"policy": [], "replay-oos": ["--replay-oos"], "forecast-error": ["--forecast-error"]}


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("case", PLAN_EDITS)
def test_malformed_plan_before_any_work(case, mode, k3_plan, tmp_path, capsys, no_work):
    edit, names = PLAN_EDITS[case]
    inst, plan = k3_plan
    doc = json.loads(plan.read_text(encoding="utf-8"))
    edit(doc)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    out = tmp_path / "out"
    assert_one_line_error(["simulate", inst, "--plan", path, *MODES[mode], "--out", out],
                          capsys, str(path), *names)  # fmt: skip
    assert not out.exists()


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("content, names", [
    pytest.param(b"{not json", ("cannot read plan JSON",), id="not-json"),
    pytest.param(b"[]", ("expected a JSON object",), id="a-list"),
    pytest.param(b"\xff\xfe", ("cannot read plan JSON", "utf-8"), id="not-utf8"),
])  # fmt: skip
def test_plan_that_is_not_a_json_object(content, names, mode, k3_plan, tmp_path, capsys,
                                        no_work):  # fmt: skip
    inst, _ = k3_plan
    path = tmp_path / "plan.json"
    path.write_bytes(content)
    assert_one_line_error(["simulate", inst, "--plan", path, *MODES[mode], "--out",
                           tmp_path / "out"], capsys, str(path), *names)  # fmt: skip


@pytest.mark.parametrize("mode", MODES)
def test_plan_of_another_instance_before_any_work(mode, k3_plan, tmp_path, capsys, no_work):
    """kingston-3's plan given with kingston-4 (another slice of the same feed), and with
    kingston-3 whose ``instance.toml`` was edited afterwards: refused by the hash."""
    _, plan = k3_plan
    other = _copy(OTHER, tmp_path / "k4")
    edited = _copy(K3, tmp_path / "k3-edited")
    with open(edited / "instance.toml", "a", encoding="utf-8") as fh:
        fh.write("\n# edited after the solve\n")
    for inst in (other, edited):
        assert_one_line_error(["simulate", inst, "--plan", plan, *MODES[mode], "--out",
                               tmp_path / "out"], capsys, str(plan), "instance_hash",
                              "another instance")  # fmt: skip


@pytest.mark.parametrize("mode", MODES)
def test_good_plan_reaches_the_work(mode, k3_plan, tmp_path, no_work):
    """Control: the unedited plan passes every check and the command starts its work."""
    inst, plan = k3_plan
    with pytest.raises(WorkStarted):
        cli.main(["simulate", str(inst), "--plan", str(plan), *MODES[mode], "--out",
                  str(tmp_path / "out")])  # fmt: skip
