"""What ``wrbus instance build`` did: blocks built and rejected, rows the feed could not place.

:func:`wrbus_opt.data.build.build_instance` returns a :class:`BuildReport`, writes it into the
instance as ``build_report.json`` (:data:`BUILD_REPORT_FILE`) and the CLI prints
:meth:`BuildReport.summary_lines`. Nothing the feed holds is left out without a count: blocks
rejected (with ``rejected_blocks.csv`` listing each), active trips without a block_id, orphan
``stop_times`` rows and dangling references (:mod:`wrbus_opt.data.gtfs_integrity`), and the
weather rows set aside (ECCC special observations between the hours, :class:`WeatherSetAside`).
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import date
from pathlib import Path

import pandas as pd

from wrbus_opt.data.gtfs_integrity import DanglingReference, FeedIntegrity
from wrbus_opt.data.weather.records import OffHourRow, WeatherRecord
from wrbus_opt.errors import InputError
from wrbus_opt.instance import REJECTED_FILE

BUILD_REPORT_FILE = "build_report.json"

#: Rejection reasons named on the terminal and in the no-usable-block error.
N_TOP_REASONS = 3

#: Off-hour weather rows listed by time per file (terminal and ``build_report.json``).
N_OFFHOUR_EXAMPLES = 3


@dataclass(frozen=True)
class WeatherSetAside:
    """The rows of one weather file set aside, not used: observations between whole hours.

    Attributes
    ----------
    file : str
        The weather file's name.
    rows : int
        Rows set aside.
    first : tuple of OffHourRow
        The first :data:`N_OFFHOUR_EXAMPLES` of them (line, local time as in the file).
    """

    file: str
    rows: int
    first: tuple[OffHourRow, ...] = ()

    def to_dict(self) -> dict:
        """JSON-ready dict (``file, rows, first``: list of ``{line, time_local}``)."""
        return {
            "file": self.file,
            "rows": self.rows,
            "first": [{"line": r.line, "time_local": r.time_local} for r in self.first],
        }


def weather_set_aside(records: Sequence[WeatherRecord]) -> tuple[WeatherSetAside, ...]:
    """One :class:`WeatherSetAside` per record (0 rows included), in the order given."""
    return tuple(
        WeatherSetAside(
            Path(r.source).name, len(r.offhour_rows), r.offhour_rows[:N_OFFHOUR_EXAMPLES]
        )
        for r in records
    )


@dataclass(frozen=True)
class BuildReport:
    """Counts of one instance build.

    Attributes
    ----------
    path : Path
        The instance folder.
    service_date : datetime.date
    blocks_built : int
        Blocks in the instance (after sampling).
    blocks_usable : int
        Blocks that passed every check (before sampling).
    blocks_rejected : int
        Blocks of the day rejected (each in ``rejected_blocks.csv`` with its reason).
    rejection_reasons : tuple of (str, int)
        Rejected blocks per reason kind, commonest first (a block with several kinds counts
        under each).
    sample_seed : int or None
        Seed of the block sample (None: every usable block was built).
    active_trips, trips_built, trips_without_block_id : int
        Trips of the day's active services; in the built blocks; with an empty block_id.
    stop_times_rows : int
        Data rows of ``stop_times.txt`` (every service day).
    orphan_stop_times : DanglingReference
        ``stop_times`` rows whose trip_id is in no row of ``trips.txt``.
    dangling : tuple of DanglingReference
        The other references checked (0 rows included).
    unchecked : tuple of str
        References that could not be checked (target file absent).
    blocks_inferred : bool
        Blocks were inferred from the timetable (``--infer-blocks``), not read from block_id.
    inferred_blocks : int
        Blocks of the inferred schedule (the fewest vehicles under the rules), before
        bad-trip blocks are rejected; 0 unless ``blocks_inferred``.
    inferred_deadhead_km : float [km]
        Deadhead of the inferred schedule's connections (the least for that many blocks).
    published_block_id_trips : int
        Active trips with a published block_id (ignored when ``blocks_inferred``).
    weather_offhour : tuple of WeatherSetAside
        Per weather file, the off-hour rows set aside (ECCC special observations between
        the hours); empty until the weather is read (:func:`with_weather`).
    """

    path: Path
    service_date: date
    blocks_built: int
    blocks_usable: int
    blocks_rejected: int
    rejection_reasons: tuple[tuple[str, int], ...]
    sample_seed: int | None
    active_trips: int
    trips_built: int
    trips_without_block_id: int
    stop_times_rows: int
    orphan_stop_times: DanglingReference
    dangling: tuple[DanglingReference, ...]
    unchecked: tuple[str, ...] = ()
    blocks_inferred: bool = False
    inferred_blocks: int = 0
    inferred_deadhead_km: float = 0.0
    published_block_id_trips: int = 0
    weather_offhour: tuple[WeatherSetAside, ...] = ()

    @property
    def weather_offhour_rows(self) -> int:
        """Weather rows set aside over all files."""
        return sum(w.rows for w in self.weather_offhour)

    @property
    def orphan_stop_times_rows(self) -> int:
        """Number of orphan ``stop_times`` rows."""
        return self.orphan_stop_times.rows

    def top_reasons(self, n: int = N_TOP_REASONS) -> tuple[tuple[str, int], ...]:
        """The ``n`` commonest rejection reasons with their block counts."""
        return self.rejection_reasons[:n]

    def summary_lines(self) -> tuple[str, ...]:
        """The terminal summary, one fact per line."""
        return (
            f"wrote instance {self.path}",
            *([_inferred_line(self)] if self.blocks_inferred else []),
            _blocks_line(self),
            f"trips: {self.active_trips} active on {self.service_date.isoformat()}, "
            f"{self.trips_built} in the built blocks, {self.trips_without_block_id} without "
            "block_id",
            _orphans_line(self),
            "dangling references: "
            + ("; ".join(d.describe() for d in self.dangling if d.rows) or "none")
            + f" (checked: {', '.join(d.key for d in self.dangling)})",
            *([f"not checked: {'; '.join(self.unchecked)}"] if self.unchecked else []),
            _weather_line(self),
            f"build report: {self.path / BUILD_REPORT_FILE}",
        )

    def to_dict(self) -> dict:
        """JSON-ready dict (what ``build_report.json`` holds; the path is the file's folder)."""
        return {
            "service_date": self.service_date.isoformat(),
            "blocks_built": self.blocks_built,
            "blocks_usable": self.blocks_usable,
            "blocks_rejected": self.blocks_rejected,
            "rejection_reasons": dict(self.rejection_reasons),
            "sample_seed": self.sample_seed,
            "active_trips": self.active_trips,
            "trips_built": self.trips_built,
            "trips_without_block_id": self.trips_without_block_id,
            "stop_times_rows": self.stop_times_rows,
            "orphan_stop_times": self.orphan_stop_times.to_dict(),
            "dangling_references": [d.to_dict() for d in self.dangling],
            "unchecked_references": list(self.unchecked),
            "blocks_inferred": self.blocks_inferred,
            "inferred_blocks": self.inferred_blocks,
            "inferred_deadhead_km": round(self.inferred_deadhead_km, 3),
            "published_block_id_trips": self.published_block_id_trips,
            "weather_offhour_observations": {
                "rows": self.weather_offhour_rows,
                "files": [w.to_dict() for w in self.weather_offhour],
            },
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON text (newline-terminated)."""
        return json.dumps(self.to_dict(), indent=2) + "\n"


def _reasons_text(reasons: tuple[tuple[str, int], ...]) -> str:
    return ", ".join(f"{kind}: {n}" for kind, n in reasons)


def _blocks_line(r: BuildReport) -> str:
    line = f"blocks: {r.blocks_built} built"
    if r.sample_seed is not None:
        line += f" (sampled from {r.blocks_usable} usable, seed {r.sample_seed})"
    line += f"; {r.blocks_rejected} rejected"
    if r.blocks_rejected:
        line += f", commonest reasons: {_reasons_text(r.top_reasons())} (all in {REJECTED_FILE})"
    return line


def _inferred_line(r: BuildReport) -> str:
    ignored = (
        f"the feed's block_id on {r.published_block_id_trips} trips ignored"
        if r.published_block_id_trips
        else "the feed publishes no block_id"
    )
    return (
        f"blocks inferred (--infer-blocks; {ignored}): {r.inferred_blocks} vehicles, the "
        f"fewest, then the least deadhead ({r.inferred_deadhead_km:.1f} km)"
    )


def _orphans_line(r: BuildReport) -> str:
    o = r.orphan_stop_times
    line = f"stop_times: {r.stop_times_rows} rows, {o.rows} orphan (trip_id not in trips.txt"
    if o.examples:
        line += f", e.g. {', '.join(repr(v) for v in o.examples)}"
    return line + ")"


def _weather_line(r: BuildReport) -> str:
    n = r.weather_offhour_rows
    line = (
        f"weather: {len(r.weather_offhour)} file(s), {n} off-hour observation(s) set aside, "
        "not used"
    )
    if not n:
        return line
    per_file = [
        f"{w.file}: {w.rows}, e.g. "
        + ", ".join(f"{o.time_local} at line {o.line}" for o in w.first)
        for w in r.weather_offhour
        if w.rows
    ]
    return line + f" (observations between the hours; {'; '.join(per_file)})"


def with_weather(report: BuildReport, records: Sequence[WeatherRecord]) -> BuildReport:
    """``report`` with the weather rows each of ``records`` set aside."""
    return replace(report, weather_offhour=weather_set_aside(records))


def rejection_counts(rejected: pd.DataFrame) -> tuple[tuple[str, int], ...]:
    """Rejected blocks per kind, commonest first (ties by name); the no-block_id row excluded.

    Parameters
    ----------
    rejected : pandas.DataFrame
        ``block_id, reason, kind`` (:data:`wrbus_opt.data.gtfs_blocks.REJECTED_COLUMNS`).
    """
    kinds = rejected.loc[rejected["block_id"] != "", "kind"]
    counts = Counter(k for joined in kinds for k in str(joined).split("; "))
    return tuple(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def make_build_report(
    path: Path, tables, integrity: FeedIntegrity, seed: int | None
) -> BuildReport:
    """The report of building ``tables`` (:class:`~wrbus_opt.data.gtfs_blocks.BlockTables`)
    from a feed with ``integrity`` into ``path``."""
    rejected = tables.rejected
    return BuildReport(
        path=Path(path),
        service_date=tables.service_date,
        blocks_built=int(len(tables.blocks)),
        blocks_usable=int(tables.n_usable_blocks),
        blocks_rejected=int((rejected["block_id"] != "").sum()),
        rejection_reasons=rejection_counts(rejected),
        sample_seed=seed,
        active_trips=int(tables.n_active_trips),
        trips_built=int(len(tables.trips)),
        trips_without_block_id=int(tables.n_trips_without_block),
        stop_times_rows=integrity.stop_times_rows,
        orphan_stop_times=integrity.orphan_stop_times,
        dangling=integrity.dangling,
        unchecked=integrity.unchecked,
        blocks_inferred=tables.inferred is not None,
        inferred_blocks=0 if tables.inferred is None else int(tables.inferred.n_blocks),
        inferred_deadhead_km=0.0 if tables.inferred is None else float(tables.inferred.deadhead_km),
        published_block_id_trips=int(tables.published_block_ids),
    )


def require_usable_blocks(report: BuildReport, source: str | Path) -> None:
    """Raise a one-line :class:`InputError` when the build has no block to write.

    Raises
    ------
    InputError
        ``report.blocks_built == 0``: names the service date, the blocks rejected and the
        commonest reasons; nothing is written.
    """
    if report.blocks_built:
        return
    reasons = _reasons_text(report.top_reasons())
    raise InputError(
        source,
        None,
        f"no usable vehicle block on {report.service_date.isoformat()}: "
        f"{report.blocks_rejected} blocks rejected (commonest reasons: {reasons or 'none'}); "
        "no instance written",
    )
