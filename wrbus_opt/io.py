"""Atomic output files: every result wrbus_opt writes goes through :func:`atomic_path`.

A file is written to a temporary sibling (same folder, so the rename cannot cross file systems)
and moved onto its name with :func:`os.replace` only once complete; on any failure the
temporary file is removed and an existing output is left untouched.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    os.chmod(tmp, 0o644)  # mkstemp creates 0600; outputs are ordinary files
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_with(path: str | Path, write: Callable[[str], Any]) -> Path:
    """Call ``write(tmp_path)`` (any writer taking a path) and move the result onto ``path``."""
    with atomic_path(path) as tmp:
        write(str(tmp))
    return Path(path)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_with(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (flushed to disk before the rename)."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())

    return write_with(path, write)


def write_csv_atomic(frame: Any, path: str | Path) -> Path:
    """Write a DataFrame as CSV (no index) atomically."""
    return write_with(path, lambda tmp: frame.to_csv(tmp, index=False))


def save_figure_atomic(fig: Any, path: str | Path, **savefig_kwargs: Any) -> Path:
    """Save a matplotlib figure as PNG atomically (format fixed: the temp name has no .png)."""
    kwargs = {"format": "png", **savefig_kwargs}
    return write_with(path, lambda tmp: fig.savefig(tmp, **kwargs))


#: Zip entry time stamp of :func:`npz_bytes` (the earliest a zip can hold): fixed, so equal
#: arrays give equal bytes.
NPZ_DATE_TIME = (1980, 1, 1, 0, 0, 0)


def npz_bytes(arrays: Mapping[str, Any]) -> bytes:
    """A numpy ``.npz`` archive of ``arrays`` (uncompressed) with deterministic bytes.

    Entries are ``<name>.npy`` in the mapping's order, with a fixed time stamp, permissions
    and host system; :func:`numpy.savez` stamps each entry with the current time.
    Readable by :func:`numpy.load`.
    """
    import io
    import zipfile

    import numpy as np

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for name, value in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(value), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=NPZ_DATE_TIME)
            info.create_system = 3  # unix, whatever the host
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def write_npz_atomic(path: str | Path, arrays: Mapping[str, Any]) -> Path:
    """Write :func:`npz_bytes` of ``arrays`` to ``path`` atomically."""
    return write_bytes_atomic(path, npz_bytes(arrays))


def json_default(value: Any) -> Any:
    """The ``default`` of every ``json.dumps`` of the tool's outputs: numpy scalars and arrays
    as Python numbers and lists, dates as ISO text, paths as text; anything else is an error
    (an output must not hold an object written as its ``repr``)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, date):
        return value.isoformat()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def json_ready(value: Any) -> Any:
    """``value`` with mappings, sequences and numpy values made plain JSON types and non-finite
    floats made ``None`` (JSON has no NaN), recursively."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray | np.generic):
        return json_ready(json_default(value))
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, str | int | bool) or value is None:
        return value
    return json_default(value)
