"""What a non-editable install ships: solver profiles as package data (the same bytes as the
repository's user-visible ``solvers/``), every data file declared, defaults outside the checkout.

``.ci/run`` runs the real thing (a fresh venv, ``pip install .``, ``wrbus solve`` from another
folder); these tests keep the pieces it relies on from drifting.
"""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

import pytest

import wrbus_opt
from wrbus_opt import cli
from wrbus_opt.errors import InputError
from wrbus_opt.optimise.solve import PROFILES, load_profile, profile_names

REPO = Path(__file__).resolve().parents[2]
PACKAGE = Path(wrbus_opt.__file__).resolve().parent


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))


def test_shipped_solver_profiles_are_byte_identical_to_solvers_folder():
    user = {p.name: p.read_bytes() for p in (REPO / "solvers").glob("*.toml")}
    shipped = {p.name: p.read_bytes() for p in (PACKAGE / "solvers").glob("*.toml")}
    assert set(user) == {"highs.toml", "highs-fast.toml"}
    assert shipped.keys() == user.keys()
    for name in user:
        assert shipped[name] == user[name], f"wrbus_opt/solvers/{name} differs from solvers/{name}"


def test_profiles_are_read_from_the_package_not_the_working_directory(tmp_path, monkeypatch):
    assert Path(str(PROFILES)).resolve() == PACKAGE / "solvers"
    monkeypatch.chdir(tmp_path)  # no solvers/ here
    assert profile_names() == ["highs", "highs-fast"]
    fast, default = load_profile("highs-fast"), load_profile("highs")
    assert (fast.name, fast.time_limit_s, fast.mip_rel_gap) == ("highs-fast", 30.0, 1e-3)
    assert (default.name, default.time_limit_s, default.mip_rel_gap) == ("highs", 600.0, 1e-6)
    assert default.random_seed == fast.random_seed == 20260101
    # a path is a path: relative to the working directory, where there is none
    with pytest.raises(InputError, match="solver profile not found"):
        load_profile("solvers/highs.toml")
    with pytest.raises(InputError, match=r"one of \['highs', 'highs-fast'\]"):
        load_profile("hihgs")


def test_profile_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "mine.toml"
    bad.write_text("[solver]\nthreads = 2\ngap = 0.1\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"mine\.toml: solver\.gap: unknown key"):
        load_profile(bad)
    bad.write_text("[solver]\nthreads = 2\n", encoding="utf-8")
    assert load_profile(bad).threads == 2 and load_profile(bad).name == "mine"


def test_every_package_data_file_is_declared_in_pyproject():
    """A data file under wrbus_opt/ that no package-data glob matches is missing from the wheel
    (found only in editable installs)."""
    globs = _pyproject()["tool"]["setuptools"]["package-data"]["wrbus_opt"]
    data = [
        p.relative_to(PACKAGE).as_posix()
        for p in PACKAGE.rglob("*")
        if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts
    ]
    assert {"parameters.csv", "py.typed", "solvers/highs.toml", "solvers/highs-fast.toml"} <= set(
        data
    )
    undeclared = [f for f in data if not any(fnmatch.fnmatchcase(f, g) for g in globs)]
    assert not undeclared, f"add to [tool.setuptools.package-data]: {undeclared}"


def test_version_matches_pyproject(capsys):
    assert wrbus_opt.__version__ == _pyproject()["project"]["version"]
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"wrbus_opt {wrbus_opt.__version__}"


@pytest.mark.parametrize("command", ["solve", "frontier", "validate-solver"])
def test_solver_help_names_the_shipped_profiles(command, capsys):
    with pytest.raises(SystemExit):
        cli.main([command, "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "highs (default), highs-fast" in out
    assert "default solvers/highs.toml" not in out


def test_missing_default_instance_is_one_line(tmp_path, monkeypatch, capsys):
    """Installed without a checkout: the default instances/durham is not there."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(cli.common, "DEFAULT_INSTANCE", Path("instances/durham"))
    code = cli.main(["solve", "--alpha", "0.1", "--model", "physics", "--out", "o"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "instances/durham: default instance not found" in err and "pass DIR" in err
    assert not (tmp_path / "o").exists()


def test_missing_default_validation_cases_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(cli.common, "DEFAULT_CASES", Path("instances/validation"))
    code = cli.main(["validate-solver"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "instances/validation: validation cases not found" in err and "--cases DIR" in err


def test_checkout_defaults_found_from_another_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.common.checkout_default("instances/durham", "instance.toml") == (
        REPO / "instances" / "durham"
    )
    assert cli.common.checkout_default("instances/validation", "tiny-*/case.json") == (
        REPO / "instances" / "validation"
    )
    assert cli.common.checkout_default("instances/nowhere", "instance.toml") == Path("instances/nowhere")


def _readme_commands() -> list[str]:
    """The command lines of README's first code block (commands 1 and 2)."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = text.split("```bash\n", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line and not line.startswith("#")]


def test_ci_runs_readme_command_2_verbatim():
    install, tests = _readme_commands()
    assert "wrbus frontier" in install and "pytest" in tests
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8")
    assert tests in [line.strip() for line in ci.splitlines()], "README command 2 is not a line of .ci/run"
    assert (REPO / "tests" / "install_chromium.sh").is_file()


def _pins() -> dict[str, str]:
    pins = {}
    for line in (REPO / "constraints.txt").read_text(encoding="utf-8").splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not NAME==VERSION"
            pins[name.strip().lower().replace("_", "-")] = version.strip()
    return pins


def test_constraints_pin_every_declared_dependency_within_its_range():
    from packaging.requirements import Requirement

    pins = _pins()
    project = _pyproject()["project"]
    declared = [*project["dependencies"], *project["optional-dependencies"]["dev"]]
    for spec in declared:
        req = Requirement(spec)
        name = req.name.lower().replace("_", "-")
        assert name in pins, f"constraints.txt does not pin {req.name} (pyproject: {spec})"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"constraints.txt pins {name}=={pins[name]}, outside pyproject's {spec}"
        )
    # the README commands and .ci/run (tests and smoke) install with the same file
    install, tests = _readme_commands()
    assert "-c constraints.txt" in install and "-c constraints.txt" in tests
    assert '-c "$repo/constraints.txt"' in (REPO / ".ci" / "run").read_text(encoding="utf-8")
