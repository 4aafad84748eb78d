"""Instance folders: atomic write, load, validation errors, hash."""

from __future__ import annotations

import pandas as pd
import pytest
from tiny_instance import tiny_tables, write_tiny_instance

from wrbus_opt.errors import InputError
from wrbus_opt.instance import instance_hash, load_instance


def test_round_trip(tmp_path):
    folder = write_tiny_instance(tmp_path / "tiny", alpha=0.2)
    inst = load_instance(folder)
    assert inst.name == "tiny"
    assert inst.params.alpha == 0.2
    assert list(inst.blocks["block_id"]) == ["A", "B"]
    assert len(inst.legs) == 7
    assert list(inst.rejected["reason"]) == ["single trip"]
    pd.testing.assert_frame_equal(inst.weather, tiny_tables()["weather"])


def test_rewrite_replaces_folder_and_leaves_no_staging(tmp_path):
    write_tiny_instance(tmp_path / "tiny", alpha=0.2)
    write_tiny_instance(tmp_path / "tiny", alpha=0.3)
    assert load_instance(tmp_path / "tiny").params.alpha == 0.3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny"]


def test_hash_changes_with_content(tmp_path):
    a = instance_hash(write_tiny_instance(tmp_path / "a", alpha=0.2))
    b = instance_hash(write_tiny_instance(tmp_path / "b", alpha=0.2))
    c = instance_hash(write_tiny_instance(tmp_path / "c", alpha=0.25))
    assert a == b != c


def test_bad_parameter_in_toml_names_file_and_key(tmp_path):
    folder = write_tiny_instance(tmp_path / "tiny")
    toml = folder / "instance.toml"
    toml.write_text(toml.read_text().replace("soc_min = 0.15", "soc_min = 1.5"))
    with pytest.raises(InputError, match=r"instance.toml: soc_min: 1.5 is outside"):
        load_instance(folder)


def test_missing_column_and_bad_leg_order(tmp_path):
    folder = write_tiny_instance(tmp_path / "tiny")
    legs = pd.read_parquet(folder / "legs.parquet")
    legs.drop(columns=["dwell_s"]).to_parquet(folder / "legs.parquet")
    with pytest.raises(InputError, match=r"legs.parquet: column 'dwell_s': missing"):
        load_instance(folder)
    legs.loc[1, "leg_seq"] = 5
    legs.to_parquet(folder / "legs.parquet")
    with pytest.raises(InputError, match=r"legs.parquet: row 1, leg_seq"):
        load_instance(folder)


def test_not_an_instance(tmp_path):
    with pytest.raises(InputError, match="no instance.toml"):
        load_instance(tmp_path)
