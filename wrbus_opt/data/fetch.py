"""Downloaders for the open data (NASA POWER hourly weather, GTFS feeds).

Both write atomically (temporary file in the target folder, then :func:`os.replace`) and
leave a sidecar ``<out stem>.source.json`` with the URL(s), sha256 and retrieval time.
``opener`` is injectable (tests replay fixture bytes; default :func:`urllib.request.urlopen`).

NASA POWER hourly point API: ``https://power.larc.nasa.gov/api/temporal/hourly/point``
with ``parameters``, ``community``, ``longitude``, ``latitude``, ``start``/``end``
(``YYYYMMDD``), ``format`` (``CSV``/``JSON``) and ``time-standard`` (``UTC``/``LST``;
the API defaults to LST, so UTC is always requested here).
See https://power.larc.nasa.gov/docs/services/api/temporal/hourly/ .
"""

from __future__ import annotations

import hashlib
import io
import json
import urllib.error
import urllib.parse
import urllib.request
import zipfile
from collections.abc import Callable
from datetime import UTC, date, datetime
from pathlib import Path
from typing import Any

from wrbus_opt.errors import InputError
from wrbus_opt.io import write_bytes_atomic

NASA_POWER_HOURLY_URL = "https://power.larc.nasa.gov/api/temporal/hourly/point"
NASA_POWER_PARAMETERS: tuple[str, ...] = ("T2M", "RH2M", "WS2M")
GTFS_REQUIRED_FILES: tuple[str, ...] = ("agency.txt", "stops.txt", "trips.txt", "stop_times.txt")
DEFAULT_TIMEOUT_S = 120.0

Opener = Callable[..., Any]


class FetchError(InputError):
    """A download failed or returned something unusable (names the URL and the reason)."""


# --------------------------------------------------------------------------- helpers


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sidecar_path(out: Path) -> Path:
    """``out.with_suffix(".source.json")``: where the provenance record goes."""
    return Path(out).with_suffix(".source.json")


def _write_sidecar(out: Path, record: dict[str, Any]) -> Path:
    side = sidecar_path(out)
    write_bytes_atomic(side, (json.dumps(record, indent=2, sort_keys=True) + "\n").encode())
    return side


def _error_messages(body: bytes) -> str:
    """Human-readable messages from an API error body (JSON ``messages``/``detail``/...)."""
    text = body.decode("utf-8", errors="replace").strip()
    try:
        doc = json.loads(text)
    except json.JSONDecodeError:
        return text[:300]
    if isinstance(doc, dict):
        parts = []
        for key in ("messages", "message", "errors", "detail", "header"):
            val = doc.get(key)
            if val and key != "header":
                parts.append(val if isinstance(val, str) else json.dumps(val)[:300])
        return "; ".join(parts) if parts else text[:300]
    return text[:300]


def _download(url: str, opener: Opener | None, timeout_s: float) -> bytes:
    """GET ``url`` (``opener`` None: :func:`urllib.request.urlopen`, looked up at call time);
    HTTP and network failures become :class:`FetchError`."""
    opener = urllib.request.urlopen if opener is None else opener
    try:
        with opener(url, timeout=timeout_s) as resp:
            status = getattr(resp, "status", None)
            if status is None and hasattr(resp, "getcode"):
                status = resp.getcode()
            body = resp.read()
    except urllib.error.HTTPError as exc:
        try:
            detail = _error_messages(exc.read() or b"")
        except Exception:  # noqa: BLE001 - the body is only used for the message
            detail = ""
        raise FetchError(url, f"HTTP {exc.code}", f"{exc.reason}. {detail}".strip()) from exc
    except urllib.error.URLError as exc:
        raise FetchError(url, None, f"network error: {exc.reason}") from exc
    except TimeoutError as exc:
        raise FetchError(url, None, f"timed out after {timeout_s:g} s") from exc
    except OSError as exc:  # connection reset, TLS failure, ... outside URLError
        raise FetchError(url, None, f"network error: {exc}") from exc
    if status is not None and not 200 <= int(status) < 300:
        raise FetchError(url, f"HTTP {status}", _error_messages(body))
    return body


# --------------------------------------------------------------------------- NASA POWER


def build_nasa_power_url(
    lat: float,
    lon: float,
    start: date,
    end: date,
    fmt: str = "csv",
    parameters: tuple[str, ...] = NASA_POWER_PARAMETERS,
    community: str = "RE",
    time_standard: str = "UTC",
    base_url: str = NASA_POWER_HOURLY_URL,
) -> str:
    """URL of one NASA POWER hourly point request.

    Parameters
    ----------
    lat, lon : float
        Point [deg]; north and east positive.
    start, end : datetime.date
        First and last day (inclusive).
    fmt : {"csv", "json"}
        Response format.
    parameters : tuple of str
        POWER parameter names (T2M [degC], RH2M [%], WS2M [m/s]).
    community : str
        POWER user community (``RE`` renewable energy).
    time_standard : {"UTC", "LST"}
        Time standard of the response.

    Returns
    -------
    str
    """
    if not -90.0 <= lat <= 90.0:
        raise InputError("lat", None, f"expected -90..90 degrees, got {lat}")
    if not -180.0 <= lon <= 180.0:
        raise InputError("lon", None, f"expected -180..180 degrees, got {lon}")
    if end < start:
        raise InputError("end", None, f"end {end} is before start {start}")
    if fmt.lower() not in ("csv", "json"):
        raise InputError("fmt", None, f"expected 'csv' or 'json', got {fmt!r}")
    if time_standard.upper() not in ("UTC", "LST"):
        raise InputError("time_standard", None, f"expected UTC or LST, got {time_standard!r}")
    if not parameters:
        raise InputError("parameters", None, "expected at least one parameter")
    query = {
        "parameters": ",".join(parameters),
        "community": community.upper(),
        "longitude": f"{lon:.4f}",
        "latitude": f"{lat:.4f}",
        "start": start.strftime("%Y%m%d"),
        "end": end.strftime("%Y%m%d"),
        "format": fmt.upper(),
        "time-standard": time_standard.upper(),
    }
    return base_url + "?" + urllib.parse.urlencode(query, safe=",")


def year_chunks(start: date, end: date) -> list[tuple[date, date]]:
    """Split ``start..end`` (inclusive) at calendar-year boundaries."""
    if end < start:
        raise InputError("end", None, f"end {end} is before start {start}")
    chunks = []
    a = start
    while a <= end:
        b = min(end, date(a.year, 12, 31))
        chunks.append((a, b))
        a = date(a.year + 1, 1, 1)
    return chunks


def _check_nasa_csv(body: bytes, url: str) -> tuple[list[str], str, list[str]]:
    """(header block lines, column line, data lines) of a NASA POWER CSV body."""
    text = body.decode("utf-8-sig", errors="replace")
    if text.lstrip().startswith("{"):
        raise FetchError(url, "response", f"API returned an error: {_error_messages(body)}")
    lines = text.splitlines()
    try:
        end = next(i for i, ln in enumerate(lines) if ln.strip() == "-END HEADER-")
    except StopIteration:
        raise FetchError(url, "response", "not a NASA POWER CSV (no '-END HEADER-')") from None
    if end + 1 >= len(lines) or not lines[end + 1].startswith("YEAR,MO,DY,HR"):
        raise FetchError(url, "response", "NASA POWER CSV without 'YEAR,MO,DY,HR' column line")
    data = [ln for ln in lines[end + 2 :] if ln.strip()]
    if not data:
        raise FetchError(url, "response", "NASA POWER CSV has no data rows")
    return lines[: end + 1], lines[end + 1], data


def _check_nasa_json(body: bytes, url: str) -> dict[str, Any]:
    try:
        doc = json.loads(body.decode("utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FetchError(url, "response", f"not JSON: {exc}") from exc
    params = (doc.get("properties") or {}).get("parameter") if isinstance(doc, dict) else None
    if not params:
        raise FetchError(url, "response", f"API returned no data: {_error_messages(body)}")
    return doc


def fetch_nasa_power(
    lat: float,
    lon: float,
    start: date,
    end: date,
    out: Path,
    fmt: str = "csv",
    opener: Opener | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
) -> Path:
    """Download NASA POWER hourly T2M, RH2M, WS2M (community RE, UTC) to ``out``.

    The range is requested one calendar year at a time and the chunks are joined into one
    file (CSV: first chunk's header block, one column line, all data rows; JSON: the
    ``properties.parameter`` dicts merged). Nothing is written unless every chunk is valid.

    Parameters
    ----------
    lat, lon : float
        Point [deg].
    start, end : datetime.date
        First and last day (inclusive).
    out : Path
        Target file; a sidecar ``out.with_suffix(".source.json")`` records URLs and sha256.
    fmt : {"csv", "json"}
    opener : callable
        ``opener(url, timeout=...)`` returning a context manager with ``read()``.
    timeout_s : float
        Per-request timeout [s].

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    FetchError
        HTTP error, network error, or a response without data (the API's messages are
        quoted).
    """
    out = Path(out)
    fmt = fmt.lower()
    urls = [build_nasa_power_url(lat, lon, a, b, fmt) for a, b in year_chunks(start, end)]
    bodies = [_download(u, opener, timeout_s) for u in urls]
    if fmt == "csv":
        data = _join_nasa_csv(bodies, urls, start, end)
    else:
        data = _join_nasa_json(bodies, urls, start, end)
    write_bytes_atomic(out, data)
    _write_sidecar(
        out,
        {
            "kind": "nasa_power_hourly",
            "urls": urls,
            "sha256": _sha256(data),
            "bytes": len(data),
            "retrieved_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "latitude": lat,
            "longitude": lon,
            "start": start.isoformat(),
            "end": end.isoformat(),
            "parameters": list(NASA_POWER_PARAMETERS),
            "time_standard": "UTC",
        },
    )
    return out


def _join_nasa_csv(bodies: list[bytes], urls: list[str], start: date, end: date) -> bytes:
    head: list[str] = []
    column_line = ""
    rows: list[str] = []
    for body, url in zip(bodies, urls, strict=True):
        h, cols, data = _check_nasa_csv(body, url)
        if not head:
            head, column_line = h, cols
        elif cols != column_line:
            raise FetchError(url, "response", f"columns {cols!r} differ from {column_line!r}")
        rows.extend(data)
    if len(bodies) > 1:
        span = f"{start:%m/%d/%Y} through {end:%m/%d/%Y}"
        head = [
            (ln.split(":")[0] + f": {span} in UTC") if ln.startswith("Dates (") else ln
            for ln in head
        ]
    return ("\n".join([*head, column_line, *rows]) + "\n").encode("utf-8")


def _join_nasa_json(bodies: list[bytes], urls: list[str], start: date, end: date) -> bytes:
    merged: dict[str, Any] | None = None
    for body, url in zip(bodies, urls, strict=True):
        doc = _check_nasa_json(body, url)
        if merged is None:
            merged = doc
            continue
        for name, values in doc["properties"]["parameter"].items():
            merged["properties"]["parameter"].setdefault(name, {}).update(values)
    assert merged is not None
    header = merged.setdefault("header", {})
    header["start"], header["end"] = start.strftime("%Y%m%d"), end.strftime("%Y%m%d")
    return (json.dumps(merged) + "\n").encode("utf-8")


# --------------------------------------------------------------------------- GTFS


def check_gtfs_zip(data: bytes, source: str) -> list[str]:
    """Member names of a GTFS zip; error unless the required files are at its root."""
    if not zipfile.is_zipfile(io.BytesIO(data)):
        raise FetchError(source, None, "not a zip file; expected a GTFS feed (.zip)")
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            names = zf.namelist()
            bad = zf.testzip()
    except zipfile.BadZipFile as exc:
        raise FetchError(source, None, f"corrupt zip: {exc}") from exc
    if bad is not None:
        raise FetchError(source, bad, "corrupt member in zip")
    missing = [f for f in GTFS_REQUIRED_FILES if f not in names]
    if missing:
        raise FetchError(source, None, f"GTFS zip lacks required file(s) {missing}")
    return names


def fetch_gtfs(
    url: str,
    out: Path,
    opener: Opener | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
) -> Path:
    """Download a GTFS feed, check it, write it atomically and record its provenance.

    Parameters
    ----------
    url : str
        Feed URL.
    out : Path
        Target ``.zip``; sidecar ``out.with_suffix(".source.json")`` gets ``url``,
        ``sha256``, ``bytes``, ``retrieved_utc`` and ``files``.
    opener : callable
        ``opener(url, timeout=...)``.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    FetchError
        HTTP/network error, not a zip, or agency/stops/trips/stop_times missing.
    """
    out = Path(out)
    data = _download(url, opener, timeout_s)
    names = check_gtfs_zip(data, url)
    write_bytes_atomic(out, data)
    _write_sidecar(
        out,
        {
            "kind": "gtfs",
            "url": url,
            "sha256": _sha256(data),
            "bytes": len(data),
            "retrieved_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "files": sorted(names),
        },
    )
    return out


__all__ = [
    "GTFS_REQUIRED_FILES",
    "NASA_POWER_HOURLY_URL",
    "NASA_POWER_PARAMETERS",
    "FetchError",
    "build_nasa_power_url",
    "check_gtfs_zip",
    "fetch_gtfs",
    "fetch_nasa_power",
    "sidecar_path",
    "year_chunks",
]
