"""Build an instance folder from a real GTFS feed and real hourly weather files."""

from __future__ import annotations

import gzip
import hashlib
from collections.abc import Sequence
from datetime import UTC, date, datetime
from pathlib import Path

from wrbus_opt import __version__
from wrbus_opt.data.build_report import (
    BUILD_REPORT_FILE,
    BuildReport,
    make_build_report,
    require_usable_blocks,
    with_weather,
)
from wrbus_opt.errors import InputError
from wrbus_opt.instance import write_instance
from wrbus_opt.parameters import make_parameters

EPW_TEMPLATE_FILE = "template.epw.gz"


def _sha256(path: Path) -> str:
    if path.is_dir():
        digest = hashlib.sha256()
        for p in sorted(path.rglob("*")):
            if p.is_file():
                digest.update(p.name.encode())
                digest.update(p.read_bytes())
        return digest.hexdigest()
    return hashlib.sha256(path.read_bytes()).hexdigest()


def build_instance(
    gtfs: str | Path,
    weather_files: Sequence[str | Path],
    service_date: date,
    out: str | Path,
    n_blocks: int | None = None,
    seed: int | None = None,
    name: str | None = None,
    attribution: Sequence[str | Path] = (),
    tz: str = "America/Toronto",
    epw_template: str | Path | None = None,
    infer_blocks: bool = False,
) -> BuildReport:
    """Build ``out`` from ``gtfs`` (zip or folder) and ``weather_files`` (merged in order).

    Parameters
    ----------
    gtfs : path
        GTFS feed, zip or folder.
    weather_files : sequence of path
        Hourly weather files in any supported format; earlier files win where they overlap.
    service_date : date
        Service day whose blocks make the instance.
    out : path
        Instance folder to write (replaced atomically).
    n_blocks, seed : int, optional
        Sample this many usable blocks with this seed (default: all blocks). A block of one
        trip (a tripper) is usable like any other.
    attribution : sequence of path
        Markdown files (the data's SOURCE.md) whose text is copied into the instance SOURCE.md.
    epw_template : path, optional
        Typical-year EPW (``.epw`` or ``.epw.gz``) of the place, copied into the instance as
        ``template.epw.gz``: the EnergyPlus reference and the energy models take the fields the
        record lacks from it.
    infer_blocks : bool
        Ignore the feed's block_id (a feed may have none) and chain the day's trips into
        blocks with the fewest vehicles, then the least deadhead, under the catalogue's
        ``blocking`` rules (:mod:`wrbus_opt.data.gtfs_infer`); the instance is flagged
        ``blocks_inferred = true`` (``instance.toml``, SOURCE.md, build report).

    Returns
    -------
    BuildReport
        What was built (``report.path`` is ``out``): blocks built and rejected with the
        reasons, orphan stop_times rows, dangling references and the weather rows set aside
        (ECCC special observations between the hours, counted per file); also written into
        the instance as ``build_report.json``.

    Raises
    ------
    InputError
        Bad arguments or feed (one line naming file, row or field); no usable block on
        ``service_date`` or, without ``infer_blocks``, no block_id in the feed (nothing is
        written then; the message names ``--infer-blocks``).
    """
    from wrbus_opt.data.gtfs import build_block_tables, read_feed
    from wrbus_opt.data.gtfs_infer import BlockingRules
    from wrbus_opt.data.gtfs_integrity import check_feed
    from wrbus_opt.data.weather import merge_weather, read_weather

    if n_blocks is not None and seed is None:
        raise InputError("--seed", None, "required with --blocks (sampling must be reproducible)")
    gtfs = Path(gtfs)
    if not gtfs.exists():
        raise InputError(gtfs, None, "GTFS feed not found (expected a .zip file or a folder)")
    if not weather_files:
        raise InputError("--weather", None, "at least one weather file is required")
    template_gz = None if epw_template is None else checked_epw_template(epw_template)
    params = make_parameters()
    rules = BlockingRules.from_parameters(params) if infer_blocks else None
    feed = read_feed(gtfs, require_block_id=not infer_blocks)
    tables = build_block_tables(feed, service_date, n_blocks=n_blocks, seed=seed, infer=rules)
    out = Path(out)
    report = make_build_report(out, tables, check_feed(feed), None if n_blocks is None else seed)
    require_usable_blocks(report, gtfs)
    records = []
    for wf in weather_files:
        if not Path(wf).is_file():
            raise InputError(wf, None, "weather file not found")
        records.append(read_weather(wf, tz=tz))
    report = with_weather(report, records)
    series = merge_weather(records, tz=tz)
    weather = series.frame
    meta = {
        "name": name or out.name,
        "service_date": service_date.isoformat(),
        "timezone": tz,
        "built_with": f"wrbus_opt {__version__}",
        "built_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "gtfs": gtfs.name,
        "gtfs_sha256": _sha256(gtfs),
        "weather_files": [Path(w).name for w in weather_files],
        "sampled_blocks": -1 if n_blocks is None else int(n_blocks),
        "sample_seed": -1 if seed is None else int(seed),
        "weather_interpolated_hours": int(sum(series.interpolated_hours.values())),
        "weather_long_gaps": len(series.long_gaps),
        "weather_offhour_observations": report.weather_offhour_rows,
        "blocks_inferred": bool(infer_blocks),
    }
    if tables.inferred is not None:
        meta["block_inference"] = inference_record(tables)
    extra: dict[str, bytes] = {BUILD_REPORT_FILE: report.to_json().encode("utf-8")}
    if epw_template is not None and template_gz is not None:
        extra[EPW_TEMPLATE_FILE] = template_gz
        meta["epw_template"] = EPW_TEMPLATE_FILE
        meta["epw_template_source"] = Path(epw_template).name
    source_md = _source_markdown(meta, attribution, series)
    tabs = {
        "blocks": tables.blocks,
        "trips": tables.trips,
        "legs": tables.legs,
        "layovers": tables.layovers,
        "terminals": tables.terminals,
        "weather": weather,
    }
    write_instance(out, meta, params, tabs, tables.rejected, source_md, extra_files=extra)
    return report


def checked_epw_template(path: str | Path) -> bytes:
    """The bytes of the EPW template ``path`` (gzipped, as stored in the instance), after
    checking that it reads as an EPW weather file (the format's one reader,
    :func:`wrbus_opt.data.weather.epw_format.parse_epw`: its 8 header lines, 35 fields a row,
    LOCATION, hours; then dates and the dry bulb, humidity and wind values).

    Raises
    ------
    InputError
        The file is missing or unreadable, or the first bad line, row or field (one line).
    """
    from wrbus_opt.data.weather import read_weather

    path = Path(path)
    if not path.is_file():
        raise InputError(path, None, "EPW template not found (--epw-template)")
    read_weather(path, fmt="epw")
    raw = path.read_bytes()
    return raw if raw[:2] == b"\x1f\x8b" else gzip.compress(raw, 9, mtime=0)


def inference_record(tables) -> dict:
    """``[instance.block_inference]`` of an instance whose blocks were inferred.

    Parameters
    ----------
    tables : BlockTables
        Built with ``infer`` (``tables.inferred`` is set).
    """
    from wrbus_opt.data.gtfs_infer import METHOD

    inf = tables.inferred
    return {
        "method": METHOD,
        "inferred_blocks": int(inf.n_blocks),
        "inferred_deadhead_km": round(float(inf.deadhead_km), 3),
        "connections_considered": int(inf.n_connections),
        "published_block_id_trips_ignored": int(tables.published_block_ids),
    }


def _inference_markdown(meta: dict) -> list[str]:
    if not meta.get("blocks_inferred"):
        return []
    rec = meta["block_inference"]
    ignored = rec["published_block_id_trips_ignored"]
    return [
        f"- **Vehicle blocks inferred** (`--infer-blocks`, `blocks_inferred = true`), not "
        f"published: {rec['method']}; {rec['inferred_blocks']} blocks, "
        f"{rec['inferred_deadhead_km']:.1f} deadhead km between trips, under the catalogue's "
        "`blocking` rules (`[parameters.blocking]`). "
        + (
            f"The feed's block_id (on {ignored} active trips) was ignored."
            if ignored
            else "The feed publishes no block_id."
        )
    ]


def _source_markdown(meta: dict, attribution: Sequence[str | Path], series) -> str:
    lines = [
        f"# Instance `{meta['name']}`: sources and attribution",
        "",
        f"Built by `wrbus instance build` ({meta['built_with']}) from real public data:",
        "",
        f"- GTFS feed `{meta['gtfs']}` (sha256 `{meta['gtfs_sha256']}`), service date "
        f"{meta['service_date']}"
        + (
            ""
            if meta["sampled_blocks"] < 0
            else f", {meta['sampled_blocks']} blocks sampled with seed {meta['sample_seed']}"
        )
        + ".",
        *_inference_markdown(meta),
        f"- Hourly weather, merged in this priority: {', '.join(meta['weather_files'])}; "
        f"{meta['weather_interpolated_hours']} short-gap hours interpolated, "
        f"{meta['weather_long_gaps']} long gaps left missing"
        + (
            f"; {meta['weather_offhour_observations']} off-hour observations (between the "
            "hours) set aside, listed in build_report.json."
            if meta["weather_offhour_observations"]
            else "."
        ),
        "",
        "Parameter defaults and their sources: `wrbus_opt/parameters.csv`.",
    ]
    for path in attribution:
        text = Path(path).read_text(encoding="utf-8").strip()
        lines += ["", "---", "", f"## Attribution copied from `{Path(path).parent.name}/SOURCE.md`"]
        lines += ["", text]
    return "\n".join(lines) + "\n"
