"""``wrbus report OUT``: the analyst's report, one self-contained HTML file.

:func:`write_report` reads the results of OUT (never a solver object), the instance named by the
plans' provenance (used only if its hash matches) and any energy validation, renders
``templates/report.html.j2`` (Jinja2, package data) with the CSS inlined and every figure a
base64 PNG, and writes ``OUT/report.html`` atomically. Nothing outside the file is referenced
(no CDN, no web font, no link), and the bytes depend only on the inputs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wrbus_opt.io import write_text_atomic
from wrbus_opt.report.analyst_view import alphas_text, report_view
from wrbus_opt.report.energy_summary import candidate_folders, find_energy_validation
from wrbus_opt.report.instance_facts import instance_facts, resolve_instance_path
from wrbus_opt.report.results import read_out

REPORT_FILE = "report.html"
TEMPLATE = "report.html.j2"
TEMPLATE_DIR = "report/templates"
"""Templates, package data of ``wrbus_opt`` (``pyproject.toml`` ``package-data``)."""

MISSING = "—"


@dataclass(frozen=True)
class ReportOutcome:
    """What :func:`write_report` did.

    Attributes
    ----------
    path : Path
        The report written.
    notes : tuple of str
        Caveats also printed on the page (e.g. the instance was not found or changed).
    """

    path: Path
    notes: tuple[str, ...]


def usd(value: Any) -> str:
    """``1,543.82`` (USD/day amounts), a dash for None."""
    return MISSING if value is None else f"{float(value):,.2f}"


def prob(value: Any) -> str:
    """``0.0979`` (probabilities, four decimals), a dash for None."""
    return MISSING if value is None else f"{float(value):.4f}"


def num(value: Any, digits: int = 2) -> str:
    """A number with ``digits`` decimals, a dash for None."""
    return MISSING if value is None else f"{float(value):.{digits}f}"


def verdict(value: Any) -> str:
    """``meets`` / ``MISSES`` / ``not checked`` for a meets-target flag."""
    if value is None or (isinstance(value, float) and value != value):
        return "not checked"
    return "meets" if bool(value) else "MISSES"


def template_environment() -> Any:
    """The Jinja2 environment of the report templates (autoescaped, strict undefined)."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("wrbus_opt", TEMPLATE_DIR),
        autoescape=jinja2.select_autoescape(("html", "j2")),
        undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
        keep_trailing_newline=True,
    )  # fmt: skip
    env.filters.update(usd=usd, prob=prob, num=num, verdict=verdict, alphas=alphas_text)
    return env


def render_report(view: dict[str, Any]) -> str:
    """The report HTML of a :func:`~wrbus_opt.report.analyst_view.report_view`."""
    return template_environment().get_template(TEMPLATE).render(**view)


def write_report(out: str | Path, instance: str | Path | None = None,
                 energy_validation: str | Path | None = None) -> ReportOutcome:  # fmt: skip
    """Write ``OUT/report.html``.

    Parameters
    ----------
    out : path
        The ``--out`` folder of ``wrbus solve`` or ``wrbus frontier``.
    instance : path, optional
        The instance folder (default: the plans' ``provenance.instance``).
    energy_validation : path, optional
        A ``wrbus energy validate --out`` folder (default: looked for in the instance and OUT,
        :mod:`wrbus_opt.report.energy_summary`).

    Raises
    ------
    InputError
        OUT holds no results, or a result file is unreadable (one line naming the file).
    """
    results = read_out(out)
    path = resolve_instance_path(results.provenance,
                                 None if instance is None else Path(instance))  # fmt: skip
    first = results.plans[0].doc
    facts = instance_facts(path, str(first.get("instance_hash") or ""))
    places = candidate_folders(None if energy_validation is None else Path(energy_validation),
                               facts.path if facts.ok else None, results.out)  # fmt: skip
    energy = find_energy_validation(places)
    html = render_report(report_view(results, facts, energy))
    target = write_text_atomic(results.out / REPORT_FILE, html)
    return ReportOutcome(target, (facts.note,) if facts.note else ())
