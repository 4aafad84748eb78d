"""Referential checks of a GTFS feed: rows whose key matches no row of the file it refers to.

Nothing a check finds is dropped silently: the counts go into the build report
(:class:`wrbus_opt.data.build_report.BuildReport`, ``build_report.json`` of the instance and the
terminal summary of ``wrbus instance build``). What each finding does to the instance:

- ``stop_times.txt`` rows whose ``trip_id`` is in no row of ``trips.txt`` (*orphan* rows)
  belong to no trip, so no block uses them;
- ``stop_times.txt`` ``stop_id`` not in ``stops.txt``: the block of an active trip with such a
  stop is rejected (``rejected_blocks.csv``);
- ``trips.txt`` ``service_id`` in neither ``calendar.txt`` nor ``calendar_dates.txt``: the trip
  is never active, so it is in no block;
- ``trips.txt`` ``route_id`` not in ``routes.txt``: the trip is used, its ``route_id`` is only a
  label;
- ``trips.txt`` ``shape_id`` (non-empty) not in ``shapes.txt``: the trip is used, its leg
  distances come from ``shape_dist_traveled`` or straight lines (``legs.distance_method``).

A reference whose target file is not in the feed (``routes.txt``, ``shapes.txt``) cannot be
checked and is listed in :attr:`FeedIntegrity.unchecked`.
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from wrbus_opt.data.gtfs_feed import GtfsFeed

#: Distinct offending values kept as examples per reference.
N_EXAMPLES = 3


@dataclass(frozen=True)
class DanglingReference:
    """Rows of ``file`` whose ``column`` value matches no key of ``target``.

    Attributes
    ----------
    file : str
        The referring file, e.g. ``"stop_times.txt"``.
    column : str
        The referring column, e.g. ``"stop_id"``.
    target : str
        The file(s) the column refers to, e.g. ``"stops.txt"``.
    rows : int
        Number of rows of ``file`` whose value matches nothing.
    examples : tuple of str
        Up to :data:`N_EXAMPLES` distinct offending values, in file order.
    """

    file: str
    column: str
    target: str
    rows: int
    examples: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        """``file.column`` without ``.txt``, e.g. ``"stop_times.stop_id"``."""
        return f"{self.file.removesuffix('.txt')}.{self.column}"

    @property
    def label(self) -> str:
        """The reference as a phrase, e.g. ``"stop_times.stop_id not in stops.txt"``."""
        return f"{self.key} not in {self.target}"

    def describe(self) -> str:
        """One phrase for the terminal, e.g. ``"stop_times.stop_id not in stops.txt: 2 rows
        (e.g. 'Z1')"``."""
        text = f"{self.label}: {self.rows} row{'s' if self.rows != 1 else ''}"
        if self.examples:
            text += f" (e.g. {', '.join(repr(v) for v in self.examples)})"
        return text

    def to_dict(self) -> dict:
        """JSON-ready dict of the fields."""
        return {
            "file": self.file,
            "column": self.column,
            "target": self.target,
            "rows": self.rows,
            "examples": list(self.examples),
        }


@dataclass(frozen=True)
class FeedIntegrity:
    """What the referential checks of one feed found.

    Attributes
    ----------
    stop_times_rows : int
        Data rows of ``stop_times.txt``.
    orphan_stop_times : DanglingReference
        ``stop_times.trip_id`` not in ``trips.txt``.
    dangling : tuple of DanglingReference
        Every other reference checked, including those with 0 rows.
    unchecked : tuple of str
        References that could not be checked, with why (e.g. ``"trips.route_id (no
        routes.txt)"``).
    """

    stop_times_rows: int
    orphan_stop_times: DanglingReference
    dangling: tuple[DanglingReference, ...]
    unchecked: tuple[str, ...] = ()

    @property
    def found(self) -> tuple[DanglingReference, ...]:
        """The dangling references with at least one row."""
        return tuple(d for d in self.dangling if d.rows)


def _dangling(
    frame: pd.DataFrame, file: str, column: str, keys: pd.Series, target: str
) -> DanglingReference:
    values = frame[column].astype(str).str.strip()
    bad = values[~values.isin(set(keys.astype(str).str.strip()))]
    return DanglingReference(
        file, column, target, int(len(bad)), tuple(bad.drop_duplicates().head(N_EXAMPLES))
    )


def _service_keys(feed: GtfsFeed) -> pd.Series:
    parts = [t["service_id"] for t in (feed.calendar, feed.calendar_dates) if t is not None]
    return pd.concat(parts, ignore_index=True)


def _optional_target(
    feed: GtfsFeed, column: str, table: pd.DataFrame | None, target: str
) -> DanglingReference | str | None:
    """The check of ``trips.column -> target``, the reason it is unchecked, or None (no column)."""
    trips = feed.trips
    if column not in trips.columns:
        return None
    used = trips[trips[column].str.strip() != ""] if column == "shape_id" else trips
    if table is None:
        return f"trips.{column} (no {target})" if len(used) else None
    return _dangling(used, "trips.txt", column, table[column], target)


def check_feed(feed: GtfsFeed) -> FeedIntegrity:
    """Count the rows of ``feed`` whose references match nothing.

    Parameters
    ----------
    feed : GtfsFeed

    Returns
    -------
    FeedIntegrity
        Counts over the whole feed (every service day), see the module docstring.
    """
    st = feed.stop_times
    orphans = _dangling(st, "stop_times.txt", "trip_id", feed.trips["trip_id"], "trips.txt")
    checks: list[DanglingReference] = [
        _dangling(st, "stop_times.txt", "stop_id", feed.stops["stop_id"], "stops.txt"),
        _dangling(
            feed.trips, "trips.txt", "service_id", _service_keys(feed),
            "calendar.txt/calendar_dates.txt",
        ),
    ]  # fmt: skip
    unchecked: list[str] = []
    for column, table, target in (
        ("route_id", feed.routes, "routes.txt"),
        ("shape_id", feed.shapes, "shapes.txt"),
    ):
        result = _optional_target(feed, column, table, target)
        if isinstance(result, DanglingReference):
            checks.append(result)
        elif result is not None:
            unchecked.append(result)
    return FeedIntegrity(int(len(st)), orphans, tuple(checks), tuple(unchecked))
