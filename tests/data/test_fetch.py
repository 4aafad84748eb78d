"""Tests for wrbus_opt.data.fetch with fake openers replaying fixture bytes (no network)."""

from __future__ import annotations

import hashlib
import io
import json
import urllib.error
import urllib.parse
import zipfile
from datetime import date
from email.message import Message
from pathlib import Path

import pytest

from wrbus_opt.data.fetch import (
    FetchError,
    build_nasa_power_url,
    fetch_gtfs,
    fetch_nasa_power,
    sidecar_path,
    year_chunks,
)
from wrbus_opt.data.weather import read_weather
from wrbus_opt.errors import InputError

DATA = Path(__file__).resolve().parents[1] / "fixtures" / "weather"


class FakeResponse:
    def __init__(self, body: bytes, status: int = 200) -> None:
        self._body, self.status = body, status

    def __enter__(self) -> FakeResponse:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def read(self) -> bytes:
        return self._body


class FakeOpener:
    """Replays bodies in order and records the URLs asked for."""

    def __init__(self, *bodies: bytes | Exception) -> None:
        self.bodies = list(bodies)
        self.urls: list[str] = []

    def __call__(self, url: str, timeout: float | None = None) -> FakeResponse:
        self.urls.append(url)
        body = self.bodies.pop(0)
        if isinstance(body, Exception):
            raise body
        return FakeResponse(body)


def query(url: str) -> dict[str, str]:
    return {k: v[0] for k, v in urllib.parse.parse_qs(urllib.parse.urlsplit(url).query).items()}


def test_build_url_documented_parameters() -> None:
    url = build_nasa_power_url(43.7001, -79.4163, date(2019, 1, 1), date(2019, 12, 31))
    assert url.startswith("https://power.larc.nasa.gov/api/temporal/hourly/point?")
    q = query(url)
    assert q == {
        "parameters": "T2M,RH2M,WS2M",
        "community": "RE",
        "longitude": "-79.4163",
        "latitude": "43.7001",
        "start": "20190101",
        "end": "20191231",
        "format": "CSV",
        "time-standard": "UTC",
    }
    assert "parameters=T2M,RH2M,WS2M" in url  # commas kept literal
    assert (
        query(build_nasa_power_url(0, 0, date(2019, 1, 1), date(2019, 1, 1), "json"))["format"]
        == "JSON"
    )


def test_build_url_rejects_bad_arguments() -> None:
    with pytest.raises(InputError, match="lat"):
        build_nasa_power_url(91, 0, date(2019, 1, 1), date(2019, 1, 2))
    with pytest.raises(InputError, match="before start"):
        build_nasa_power_url(0, 0, date(2019, 1, 2), date(2019, 1, 1))
    with pytest.raises(InputError, match="fmt"):
        build_nasa_power_url(0, 0, date(2019, 1, 1), date(2019, 1, 1), "netcdf")


def test_year_chunks() -> None:
    assert year_chunks(date(2019, 6, 1), date(2021, 2, 3)) == [
        (date(2019, 6, 1), date(2019, 12, 31)),
        (date(2020, 1, 1), date(2020, 12, 31)),
        (date(2021, 1, 1), date(2021, 2, 3)),
    ]


def test_fetch_nasa_csv_chunks_join_and_sidecar(tmp_path: Path) -> None:
    body = (DATA / "nasa_power_hourly_utc.csv").read_bytes()
    second = body.replace(b"2019,1,1,", b"2020,1,1,")
    opener = FakeOpener(body, second)
    out = fetch_nasa_power(
        43.7001, -79.4163, date(2019, 12, 31), date(2020, 1, 1), tmp_path / "w.csv", opener=opener
    )
    assert [query(u)["start"] for u in opener.urls] == ["20191231", "20200101"]
    assert [query(u)["end"] for u in opener.urls] == ["20191231", "20200101"]
    rec = read_weather(out)
    assert len(rec.frame) == 12  # 6 rows per chunk
    assert rec.frame["temp_c"].iloc[6] == pytest.approx(-2.35)  # 2020-01-01 00 UTC
    side = json.loads(sidecar_path(out).read_text())
    assert side["sha256"] == hashlib.sha256(out.read_bytes()).hexdigest()
    assert side["urls"] == opener.urls
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.csv", "w.source.json"]


def test_fetch_nasa_json(tmp_path: Path) -> None:
    body = (DATA / "nasa_power_hourly_utc.json").read_bytes()
    out = fetch_nasa_power(
        43.7, -79.4, date(2019, 1, 1), date(2019, 1, 1), tmp_path / "w.json", "json",
        opener=FakeOpener(body),
    )  # fmt: skip
    assert read_weather(out).frame["temp_c"].iloc[0] == pytest.approx(-2.35)


def test_fetch_nasa_http_error_quotes_messages(tmp_path: Path) -> None:
    err_body = json.dumps({"messages": ["start date is before 2001-01-01"]}).encode()
    err = urllib.error.HTTPError(
        "https://x", 422, "Unprocessable Entity", Message(), io.BytesIO(err_body)
    )
    with pytest.raises(FetchError) as info:
        fetch_nasa_power(
            43.7, -79.4, date(1999, 1, 1), date(1999, 1, 2), tmp_path / "w.csv",
            opener=FakeOpener(err),
        )  # fmt: skip
    assert info.value.where == "HTTP 422"
    assert "before 2001" in info.value.message
    assert not list(tmp_path.iterdir())  # nothing written


def test_fetch_nasa_json_error_payload_and_non_csv(tmp_path: Path) -> None:
    bad = json.dumps({"messages": ["No data"], "properties": {"parameter": {}}}).encode()
    with pytest.raises(FetchError, match="No data"):
        fetch_nasa_power(
            0, 0, date(2019, 1, 1), date(2019, 1, 1), tmp_path / "a.json", "json",
            opener=FakeOpener(bad),
        )  # fmt: skip
    with pytest.raises(FetchError, match="END HEADER"):
        fetch_nasa_power(
            0, 0, date(2019, 1, 1), date(2019, 1, 1), tmp_path / "a.csv",
            opener=FakeOpener(b"<html>maintenance</html>"),
        )  # fmt: skip
    # second chunk fails: the first chunk must not be written either
    good = (DATA / "nasa_power_hourly_utc.csv").read_bytes()
    url_err = urllib.error.URLError("no route to host")
    with pytest.raises(FetchError, match="network error"):
        fetch_nasa_power(
            0, 0, date(2019, 12, 31), date(2020, 1, 1), tmp_path / "b.csv",
            opener=FakeOpener(good, url_err),
        )  # fmt: skip
    assert not list(tmp_path.iterdir())


def gtfs_zip(files: tuple[str, ...]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name in files:
            zf.writestr(name, "id\n1\n")
    return buf.getvalue()


def test_fetch_gtfs_ok(tmp_path: Path) -> None:
    data = gtfs_zip(("agency.txt", "stops.txt", "routes.txt", "trips.txt", "stop_times.txt"))
    out = fetch_gtfs("https://example.org/gtfs.zip", tmp_path / "feed.zip", FakeOpener(data))
    assert out.read_bytes() == data
    side = json.loads((tmp_path / "feed.source.json").read_text())
    assert side["url"] == "https://example.org/gtfs.zip"
    assert side["sha256"] == hashlib.sha256(data).hexdigest()
    assert "stop_times.txt" in side["files"]


def test_fetch_gtfs_rejects_bad_payloads(tmp_path: Path) -> None:
    with pytest.raises(FetchError, match="not a zip"):
        fetch_gtfs("https://e/x.zip", tmp_path / "a.zip", FakeOpener(b"<html></html>"))
    partial = gtfs_zip(("agency.txt", "stops.txt", "trips.txt"))
    with pytest.raises(FetchError, match="stop_times.txt"):
        fetch_gtfs("https://e/x.zip", tmp_path / "a.zip", FakeOpener(partial))
    err = urllib.error.HTTPError("https://e/x.zip", 404, "Not Found", Message(), io.BytesIO(b""))
    with pytest.raises(FetchError, match="HTTP 404"):
        fetch_gtfs("https://e/x.zip", tmp_path / "a.zip", FakeOpener(err))
    assert not list(tmp_path.iterdir())


def test_fetch_gtfs_non_2xx_status(tmp_path: Path) -> None:
    class Opener:
        def __call__(self, url: str, timeout: float | None = None) -> FakeResponse:
            return FakeResponse(b"busy", status=503)

    with pytest.raises(FetchError, match="HTTP 503"):
        fetch_gtfs("https://e/x.zip", tmp_path / "a.zip", Opener())
