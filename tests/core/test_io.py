"""One JSON convention for every output: numpy, dates and paths as plain JSON, NaN as null."""

from __future__ import annotations

import json
from datetime import date
from pathlib import Path

import numpy as np
import pytest

from wrbus_opt.io import json_default, json_ready


def test_json_default_writes_numpy_dates_and_paths_as_plain_json():
    doc = {"x": np.float32(0.5), "n": np.int64(3), "a": np.arange(3), "d": date(2019, 1, 31),
           "p": Path("a/b")}  # fmt: skip
    assert json.loads(json.dumps(doc, default=json_default)) == {
        "x": 0.5, "n": 3, "a": [0, 1, 2], "d": "2019-01-31", "p": "a/b"}  # fmt: skip


def test_json_default_refuses_unknown_objects():
    with pytest.raises(TypeError, match="object"):
        json.dumps({"o": object()}, default=json_default)


def test_json_ready_makes_non_finite_floats_null_recursively():
    doc = {1: [float("nan"), np.float64(np.inf), 2.0], "t": (np.int32(4),), "ok": True}
    assert json_ready(doc) == {"1": [None, None, 2.0], "t": [4], "ok": True}
    json.dumps(json_ready(doc), allow_nan=False)  # strict JSON
