"""Weather file format detection from content (one of
:data:`~wrbus_opt.data.weather.records.FORMATS`), rejecting ECCC daily/monthly files.
"""

from __future__ import annotations

import csv
from pathlib import Path

from wrbus_opt.data.weather.parsing import normalise_name, read_text
from wrbus_opt.errors import InputError


def detect_format(path: str | Path) -> str:
    """Tell the weather file format from its content.

    Parameters
    ----------
    path : str or Path
        Weather file.

    Returns
    -------
    str
        One of :data:`FORMATS`.

    Raises
    ------
    InputError
        Empty file, ECCC daily (not hourly) file, or unknown layout.
    """
    path = Path(path)
    text = read_text(path)
    return detect_from_text(text, path)


def detect_from_text(text: str, path: Path) -> str:
    """Format name of a weather file from its text (``path`` names it in errors)."""
    stripped = text.lstrip()
    if stripped.startswith("{"):
        return "nasa_power_json"
    lines = stripped.splitlines()
    first = lines[0].strip()
    if first.startswith("-BEGIN HEADER-"):
        return "nasa_power_csv"
    if first.upper().startswith("LOCATION,"):
        return "epw"
    first_fields = [normalise_name(f) for f in next(csv.reader([first]))]
    if "date_time_local" in first_fields:
        return "weatherstats"
    if "longitude(x)" in first_fields and any(f.startswith("date/time") for f in first_fields):
        if "time" in first_fields or "time(lst)" in first_fields:
            return "eccc_current"
        raise InputError(path, "row 1", "ECCC daily or monthly file; expected an hourly file")
    if "longitude(x)" in first_fields and "climateid" in first_fields:
        raise InputError(
            path, "row 1", "ECCC file without the 'Date/Time' column (or 'Date/Time (LST)')"
        )
    for line in lines[:60]:
        fields = [normalise_name(f) for f in next(csv.reader([line]), [])]
        if fields and fields[0].startswith("date/time"):
            if "time" in fields or "time(lst)" in fields:
                return "eccc_legacy"
            raise InputError(
                path, None, "ECCC daily or monthly file (no 'Time' column); expected hourly"
            )
    raise InputError(
        path,
        "row 1",
        "unknown weather format; expected ECCC hourly CSV, weatherstats.ca CSV, EPW or "
        "NASA POWER hourly CSV/JSON",
    )
