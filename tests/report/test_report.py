"""``wrbus report OUT``: the analyst's report, rendered in a real headless Chromium.

Results come from real solves of a copy of Kingston (physics model, few days and draws): a
plain solve and a frontier (each with the leave-one-winter-out check) and a sited solve. The
report must be one self-contained file (no external resource), identical bytes on a rerun,
readable in a browser (the screenshot is not blank; the plan's numbers are in the rendered
text), and written from OUT alone, saying so, when the instance is missing or has changed.

Chromium comes from Debian's packages (``.ci/run`` installs it); without it these tests fail.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from wrbus_opt.cli import main
from wrbus_opt.report import html_report
from wrbus_opt.report.costs import cost_breakdown
from wrbus_opt.report.results import read_out

REPO = Path(__file__).resolve().parents[2]
KINGSTON = REPO / "instances" / "kingston"
SMALL = {"draws_per_day": 10, "oos_draws_per_day": 100, "n_cold_days": 4}
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--hide-scrollbars",
)  # fmt: skip
WINDOW = (1280, 2000)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


# --- fixtures: real solves on a small copy of Kingston ------------------------------------


def small_kingston(folder: Path) -> Path:
    """A copy of Kingston with fewer days and draws (the shipped instance is not touched)."""
    shutil.copytree(KINGSTON, folder)
    toml = folder / "instance.toml"
    text = toml.read_text(encoding="utf-8")
    for key, value in SMALL.items():
        text, n = re.subn(rf"(?m)^{key} = \d+", f"{key} = {value}", text)
        assert n == 1, key
    toml.write_text(text, encoding="utf-8")
    return folder


def run(argv: list, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("report")


@pytest.fixture(scope="module")
def instance(work) -> Path:
    return small_kingston(work / "kingston_small")


def _solve(argv: list) -> None:
    assert main([str(a) for a in argv]) == 0


@pytest.fixture(scope="module")
def solve_out(work, instance) -> Path:
    out = work / "solve"
    _solve(["solve", instance, "--model", "physics", "--alpha", "0.05", "--out", out])
    return out


@pytest.fixture(scope="module")
def frontier_out(work, instance) -> Path:
    out = work / "frontier"
    _solve(["frontier", instance, "--model", "physics", "--alphas", "0.2,0.1", "--out", out])
    return out


@pytest.fixture(scope="module")
def sited_out(work, instance) -> Path:
    out = work / "sited"
    _solve(["solve", instance, "--model", "physics", "--alpha", "0.05", "--site-chargers",
            "--no-winter-cv", "--out", out])  # fmt: skip
    return out


def plan_of(out: Path, name: str = "plan.json") -> dict:
    return json.loads((out / name).read_text(encoding="utf-8"))


def report(out: Path, capsys, *extra) -> tuple[str, str]:
    code, stdout, err = run(["report", out, *extra], capsys)
    assert code == 0, err
    assert stdout.strip() == f"wrote {out / 'report.html'}"
    return (out / "report.html").read_text(encoding="utf-8"), err


# --- the browser ----------------------------------------------------------------------------


def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.fail("chromium not found on PATH: the report is tested in a real headless browser; "
                    "install Debian's package (apt-get install -y chromium; .ci/run does)")  # fmt: skip
    return exe


def browse(page: Path, *args: str) -> subprocess.CompletedProcess:
    """Run headless Chromium on ``page`` with a fresh, empty profile."""
    with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile:
        return subprocess.run(
            [chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
             f"--window-size={WINDOW[0]},{WINDOW[1]}", *args, page.resolve().as_uri()],
            capture_output=True, text=True, timeout=180, check=False,
        )  # fmt: skip


def screenshot(page: Path, png: Path) -> np.ndarray:
    proc = browse(page, f"--screenshot={png}")
    assert proc.returncode == 0 and png.is_file(), proc.stderr[-2000:]
    import matplotlib.image

    return matplotlib.image.imread(str(png))


class _Text(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.parts: list[str] = []
        self.skip = 0

    def handle_starttag(self, tag, attrs):
        self.skip += tag in ("style", "script")

    def handle_endtag(self, tag):
        self.skip -= tag in ("style", "script")

    def handle_data(self, data):
        if not self.skip:
            self.parts.append(data)


def rendered_text(page: Path) -> str:
    """The text of the page as Chromium rendered it (``--dump-dom``), whitespace collapsed."""
    proc = browse(page, "--dump-dom")
    assert proc.returncode == 0 and "<html" in proc.stdout, proc.stderr[-2000:]
    parser = _Text()
    parser.feed(proc.stdout)
    return " ".join(" ".join(parser.parts).split())


def winter_row(c: dict) -> str:
    verdict = "meets" if c["meets_target"] else "MISSES"
    return " ".join([c["winter"], str(len(c["days"])), f"{c['failure']:.4f}",
                     f"{c['ci_high']:.4f}", verdict])  # fmt: skip


def assert_not_blank(img: np.ndarray) -> None:
    assert img.shape[:2] == (WINDOW[1], WINDOW[0])
    rgb = img[..., :3]
    assert float(rgb.std()) > 0.05, "screenshot is (nearly) one colour"
    colours = np.unique((rgb * 255).round().astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 200, f"screenshot has only {len(colours)} colours"
    # the dark header band and the white page are both there
    assert rgb[10:60, 10:400].mean() < 0.35 and rgb[-200:, :].mean() > 0.6


@pytest.mark.slow
def test_solve_report_in_headless_chromium(solve_out, work, capsys):
    report(solve_out, capsys)
    img = screenshot(solve_out / "report.html", work / "solve_report.png")
    assert_not_blank(img)
    text = rendered_text(solve_out / "report.html")
    plan = plan_of(solve_out)
    assert f"{plan['objective_usd_per_day']:,.2f}" in text
    assert f"{plan['out_of_sample_failure']:.4f}" in text
    assert f"{plan['out_of_sample_ci_high']:.4f}" in text
    assert plan["winter_cv"], "the small Kingston record must still have the winter check"
    for c in plan["winter_cv"]:
        assert winter_row(c) in text
    verdict = "meets" if plan["winter_cv_meets_target"] else "MISSES"
    assert f"every winter {verdict} alpha 0.05" in text
    assert "kingston_transit_gtfs_20251230.zip" in text and "2026-03-18" in text
    assert "No energy validation for this instance" in text
    assert "This OUT is a single solve" in text


@pytest.mark.slow
def test_frontier_report_in_headless_chromium(frontier_out, work, capsys):
    report(frontier_out, capsys)
    img = screenshot(frontier_out / "report.html", work / "frontier_report.png")
    assert_not_blank(img)
    text = rendered_text(frontier_out / "report.html")
    for a in ("0.1", "0.2"):
        plan = plan_of(frontier_out, f"plan_alpha_{a}.json")
        assert f"alpha = {a} (plan_alpha_{a}.json)" in text
        assert f"{plan['objective_usd_per_day']:,.2f}" in text
        assert f"{plan['out_of_sample_failure']:.4f}" in text
        for c in plan["winter_cv"]:
            assert winter_row(c) in text
    fixed = read_out(frontier_out).fixed_policies
    for r in fixed.itertuples():
        assert f"{r.policy} {r.cost_usd_per_day:,.2f} {r.in_sample_failure:.4f}" in text
    table = read_out(frontier_out).frontier
    for r in table.itertuples():
        verdict = "meets" if r.winter_cv_meets_target else "MISSES"
        assert f"{r.winter_cv_failure_max:.4f} {verdict}" in text


# --- the file -------------------------------------------------------------------------------


def embedded_pngs(html: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([^"]+)"', html)]


@pytest.mark.slow
def test_report_is_one_self_contained_file(solve_out, frontier_out, sited_out, capsys):
    for out, n_figures in ((solve_out, 2), (frontier_out, 5), (sited_out, 1)):
        html, _ = report(out, capsys)
        # no external resource of any kind: every src is an embedded PNG, no href, no link,
        # no script, no CSS import or url()
        assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:|//)""", html, re.I)
        assert re.findall(r"\bsrc\s*=", html) == ["src="] * len(embedded_pngs(html))
        assert "href=" not in html and "<link" not in html and "<script" not in html
        assert "@import" not in html and "url(" not in html and "@font-face" not in html
        pngs = embedded_pngs(html)
        assert len(pngs) == n_figures, out
        assert all(p.startswith(PNG_SIGNATURE) for p in pngs)
        assert all(b"matplotlib" not in p and b"Software" not in p for p in pngs)
        assert "<style>" in html and "font-family" in html  # the CSS is inline


@pytest.mark.slow
def test_report_twice_gives_identical_bytes(frontier_out, capsys):
    report(frontier_out, capsys)
    first = (frontier_out / "report.html").read_bytes()
    report(frontier_out, capsys)
    assert (frontier_out / "report.html").read_bytes() == first
    leftovers = [p.name for p in frontier_out.iterdir() if p.name.startswith(".report.html")]
    assert leftovers == []


def test_failed_write_leaves_the_old_report(solve_out, capsys, monkeypatch):
    report(solve_out, capsys)
    before = (solve_out / "report.html").read_bytes()

    def broken(view):
        raise RuntimeError("render failed")

    monkeypatch.setattr(html_report, "render_report", broken)
    with pytest.raises(RuntimeError):
        html_report.write_report(solve_out)
    assert (solve_out / "report.html").read_bytes() == before


# --- contents -------------------------------------------------------------------------------


def test_sited_plan_cost_breakdown_and_chargers(sited_out, instance, capsys):
    plan = plan_of(sited_out)
    assert plan["terminals"], "the sited plan opens at least one terminal"
    from wrbus_opt.instance import load_instance

    costs = cost_breakdown(plan, load_instance(instance).params)
    blocks = sum(b["cost_usd_per_day"] for b in plan["blocks"])
    # siting priced from the catalogue equals what the MILP put in its objective
    assert costs.siting_usd_per_day > 0
    assert costs.siting_usd_per_day == pytest.approx(plan["objective_usd_per_day"] - blocks,
                                                     rel=1e-9, abs=1e-6)  # fmt: skip
    terms = [v for _, v in costs.block_rows()]
    assert sum(terms) == pytest.approx(blocks, rel=1e-9)
    assert costs.heater_usd_per_day > 0 and costs.fuel_usd_per_day > 0
    html, err = report(sited_out, capsys)
    assert err == ""
    text = " ".join(re.sub(r"<[^>]+>", " ", html).split())
    assert f"total (objective) {plan['objective_usd_per_day']:,.2f}" in text
    assert (
        f"charger sites and chargers (capital, annuitised) {costs.siting_usd_per_day:,.2f}" in text
    )
    using = {}
    for b in plan["blocks"]:
        for t in filter(None, b["terminals"].split(";")):
            using[t] = using.get(t, 0) + 1
    for t in plan["terminals"]:
        assert re.search(rf"{t['terminal_id']} [^<>]*? {t['chargers']} {using.get(t['terminal_id'], 0)}",
                         text)  # fmt: skip
    assert "Map of the terminals" in html
    assert "Not checked: the plan carries no leave-one-winter-out check" in text


def test_report_from_out_alone_when_the_instance_is_missing(solve_out, work, capsys):
    out = work / "moved_solve"
    shutil.copytree(solve_out, out)
    html, err = report(out, capsys, "--instance", work / "nowhere")
    assert err.count("\n") == 1 and "not found" in err and "from OUT alone" in err
    text = " ".join(re.sub(r"<[^>]+>", " ", html).split())
    assert "Instance not used." in text and "not found" in text
    plan = plan_of(out)
    assert f"{plan['objective_usd_per_day']:,.2f}" in text  # results still reported
    assert "No map: the terminals' coordinates" in text
    assert plan["instance_hash"] in text
    assert "Map of the terminals" not in html


def test_report_from_out_alone_when_the_instance_has_changed(solve_out, instance, work, capsys):
    changed = work / "kingston_changed"
    shutil.copytree(instance, changed)
    with open(changed / "SOURCE.md", "a", encoding="utf-8") as fh:
        fh.write("\nedited after the solve\n")
    html, err = report(solve_out, capsys, "--instance", changed)
    assert "has changed since the solve" in err and err.count("\n") == 1
    assert "has changed since the solve" in html and "kingston_transit_gtfs" not in html
    html, err = report(solve_out, capsys)  # the plan's own instance: used again
    assert err == "" and "kingston_transit_gtfs" in html


def test_energy_validation_is_summarised_when_found(solve_out, work, capsys):
    folder = work / "ev"
    folder.mkdir()
    (folder / "energy_validation.csv").write_text(
        "model,split,rmse_kwh,mae_kwh,n,rmse_ci_low,rmse_ci_high\n"
        "physics_calibrated,cold_tail,2.124,1.5,120,2.0,2.24\n"
        "sciml,cold_tail,0.8634,0.6,120,0.73,1.0\n", encoding="utf-8")  # fmt: skip
    html, _ = report(solve_out, capsys, "--energy-validation", folder)
    text = " ".join(re.sub(r"<[^>]+>", " ", html).split())
    assert "No energy validation" not in text
    assert "sciml cold_tail 0.863 0.730 1.000 0.600 120" in text
    assert str(folder / "energy_validation.csv") in text


@pytest.mark.parametrize("make, says", [
    (lambda d: None, "no plan.json or frontier.csv"),
    (lambda d: (d / "plan.json").write_text("{not json", encoding="utf-8"), "plan.json"),
    (lambda d: (d / "plan.json").write_text('{"schema_version": 1}', encoding="utf-8"),
     "schema_version"),
    (lambda d: (d / "frontier.csv").write_text("alpha\n0.1\n", encoding="utf-8"),
     "frontier.csv: missing columns"),
])  # fmt: skip
def test_bad_out_is_one_line_exit_2(tmp_path, capsys, make, says):
    make(tmp_path)
    code, out, err = run(["report", tmp_path], capsys)
    assert code == 2 and out == ""
    assert err.startswith("wrbus: error: ") and err.count("\n") == 1 and says in err
    assert not (tmp_path / "report.html").exists()


def test_missing_out_folder_is_one_line_exit_2(tmp_path, capsys):
    code, _, err = run(["report", tmp_path / "none"], capsys)
    assert code == 2 and "not a folder" in err and err.count("\n") == 1


def test_templates_are_package_data():
    from importlib.resources import files

    templates = files("wrbus_opt") / html_report.TEMPLATE_DIR
    assert (templates / html_report.TEMPLATE).is_file()
    assert (templates / "report.css").is_file()
    env = html_report.template_environment()
    assert env.get_template(html_report.TEMPLATE).filename.endswith("report.html.j2")
