"""What every bench script shares: the machine record and the atomic JSON write.

Scripts run as files (``python bench/bench_x.py``, also how ``python -m bench`` starts them),
so this module is imported as ``_common`` from the scripts' own folder.
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path
from typing import Any

import numpy as np

from wrbus_opt.io import write_text_atomic


def machine() -> dict[str, Any]:
    """The machine a figure was measured on (one shape for every entry of results.json)."""
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }


def write_results(path: str | Path, rows: list[dict[str, Any]]) -> Path:
    """Write a script's records as indented JSON, atomically."""
    return write_text_atomic(path, json.dumps(rows, indent=2, default=str) + "\n")
