"""The parameter catalogue: defaults from the paper, ranges enforced, TOML round trip."""

from __future__ import annotations

import dataclasses

import pytest

from wrbus_opt.errors import InputError
from wrbus_opt.parameters import (
    CATALOGUE,
    annuity_factor,
    daily_capital_usd,
    make_parameters,
    parameters_from_toml,
    parameters_to_toml,
    replace_parameters,
)


def test_paper_defaults():
    p = make_parameters()
    # Seed paper, Table "Data sources".
    assert p.battery_usable_kwh == 350.0
    assert (p.soc_min, p.soc_max) == (0.15, 0.95)
    assert p.depot_charger_kw == 150.0
    assert p.opp_charger_kw == 450.0


def test_every_default_is_inside_its_range_and_has_unit_and_source():
    for spec in CATALOGUE.values():
        assert spec.minimum <= spec.default <= spec.maximum, spec.name
        assert spec.unit and spec.source and spec.description, spec.name


def test_out_of_range_names_the_key_and_range():
    with pytest.raises(InputError, match=r"battery_usable_kwh.*outside the valid range"):
        make_parameters({"battery_usable_kwh": -5}, source="x.toml")


def test_unknown_and_wrongly_typed_parameters_rejected():
    with pytest.raises(InputError, match="unknown parameter"):
        make_parameters({"battery_kwh": 300})
    with pytest.raises(InputError, match="expected a number"):
        make_parameters({"alpha": "0.1"})
    with pytest.raises(InputError, match="expected an integer"):
        make_parameters({"draws_per_day": 2.5})


def test_soc_band_consistency():
    with pytest.raises(InputError, match="soc_min"):
        make_parameters({"soc_min": 0.5, "soc_max": 0.45})


def test_toml_tables_round_trip_and_group_is_enforced():
    p = replace_parameters(make_parameters(), alpha=0.2, opp_charger_kw=300.0)
    tables = parameters_to_toml(p)
    assert parameters_from_toml(tables) == p
    with pytest.raises(InputError, match=r"belongs in \[parameters.risk\]"):
        parameters_from_toml({"vehicle": {"alpha": 0.1}})


def test_parameters_are_frozen():
    p = make_parameters()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.alpha = 0.5  # type: ignore[misc]


def test_annuity_by_hand():
    # r = 5 %, n = 2: 0.05 / (1 - 1.05**-2) = 0.05 * 1.1025 / 0.1025
    assert annuity_factor(0.05, 2) == pytest.approx(0.05 * 1.1025 / 0.1025)
    assert annuity_factor(0.0, 4) == 0.25
    assert daily_capital_usd(365.0, 0.0, 1.0, 365.0) == pytest.approx(1.0)


def test_parameters_class_fields_are_the_catalogue_rows():
    """The statically typed dataclass and the CSV name the same parameters, in the same order,
    with the same types: a row added to one without the other fails here."""
    from wrbus_opt.parameters import Parameters

    fields = dataclasses.fields(Parameters)
    assert [f.name for f in fields] == list(CATALOGUE)
    for f in fields:
        assert f.type == CATALOGUE[f.name].type, f.name  # "float"/"int" (postponed annotations)
    assert isinstance(make_parameters(), Parameters)
    with pytest.raises(TypeError):  # every field is required: defaults live in the CSV only
        Parameters(battery_usable_kwh=350.0)  # type: ignore[call-arg]
