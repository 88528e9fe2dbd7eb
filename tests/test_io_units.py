"""Units in column names: parsing and conversion to SI (SPEC §3.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from rptcal.errors import InputError
from rptcal.io.units import (
    UNITS,
    lookup_unit,
    normalize_unit,
    split_unit,
    to_si,
    unit_factor,
)


def test_rpm_hand_value():
    # 1500 rpm = 1500 · 2π / 60 = 50π rad/s = 157.0796327 rad/s
    assert_allclose(to_si([1500.0], "rpm"), [157.0796327], rtol=1e-9)  # 10 digits given above


@pytest.mark.parametrize(
    ("unit", "value", "si"),
    [
        ("rad/s", 2.0, 2.0),
        ("rev/s", 1.0, 2 * math.pi),
        ("Hz", 25.0, 50 * math.pi),  # Hz is read as a shaft speed (rev/s)
        ("deg/s", 180.0, math.pi),
        ("1/min", 60.0, 2 * math.pi),
        ("m³/s", 0.5, 0.5),
        ("l/s", 250.0, 0.25),
        ("L/s", 250.0, 0.25),
        ("m3/h", 3600.0, 1.0),
        ("l/min", 60.0, 1e-3),
        ("N·m", 3.0, 3.0),
        ("kN·m", 0.235, 235.0),
        ("mN·m", 500.0, 0.5),
        ("mm", 138.0, 0.138),
        ("cm", 50.0, 0.5),
        ("ms", 1.0, 1e-3),
        ("µs", 1.0, 1e-6),
        ("us", 1.0, 1e-6),
        ("min", 2.0, 120.0),
        ("h", 1.0, 3600.0),
        ("kPa", 1.0, 1e3),
        ("MPa", 1.0, 1e6),
        ("bar", 1.0, 1e5),
        ("mbar", 1.0, 100.0),
        ("kW", 37.0, 37e3),
        ("MW", 10.0, 1e7),
        ("kg·m²", 1.2, 1.2),
        ("kg/m³", 998.0, 998.0),
        ("N·m·s", 0.01, 0.01),
        ("%", 92.0, 0.92),
        ("-", 0.9, 0.9),
        ("1", 0.9, 0.9),
        ("°C", 20.0, 293.15),
    ],
)
def test_known_units(unit, value, si):
    # exact decimal scalings: only float rounding, so a 1e-12 relative tolerance
    assert_allclose(to_si([value], unit), [si], rtol=1e-12)


@pytest.mark.parametrize(
    ("spelling", "canonical"),
    [
        ("N.m", "N·m"), ("Nm", "N·m"), ("N*m", "N·m"), ("N m", "N·m"), (" N · m ", "N·m"),
        ("kNm", "kN·m"), ("kN.m", "kN·m"), ("kN*m", "kN·m"),
        ("m3/s", "m³/s"), ("m^3/s", "m³/s"), ("m^3 / s", "m³/s"),
        ("m^3/h", "m³/h"), ("kgm2", "kg·m²"), ("kg*m^2", "kg·m²"), ("kg.m2", "kg·m²"),
        ("kg/m3", "kg/m³"), ("kg/m^3", "kg/m³"), ("μs", "us"), ("RPM", "rpm"),
        ("N.m.s", "N·m·s"), ("Nms", "N·m·s"),
    ],
)
def test_aliases(spelling, canonical):
    assert lookup_unit(spelling).symbol == canonical


def test_case_matters_where_si_says_so():
    assert unit_factor("MW") == 1e6
    assert unit_factor("mbar") == 100.0
    with pytest.raises(InputError):
        lookup_unit("mW")  # milliwatt is not in the table, and must not become MW


def test_unknown_unit_message():
    with pytest.raises(InputError, match=r"^a\.csv: column 'Q': unknown unit '\[furlong/s\]' "
                                         r"\(known: rad/s, rpm"):
        to_si([1.0], "furlong/s", where="a.csv: column 'Q'")


def test_none_unit_is_identity():
    values = np.array([1.0, 2.0])
    out = to_si(values, None)
    assert_allclose(out, values, rtol=0)
    assert out is not values


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("omega1 [rpm]", ("omega1", "rpm")),
        ("omega1[rpm]", ("omega1", "rpm")),
        ("  Q [ l/s ] ", ("Q", "l/s")),
        ("tau1 [kN·m]", ("tau1", "kN·m")),
        ("omega1 (rpm)", ("omega1", "rpm")),     # parentheses: only with a known unit
        ("Q (filtered)", ("Q (filtered)", None)),
        ("zeta []", ("zeta", None)),
        ("mode", ("mode", None)),
        ("Enc1 Speed [rpm]", ("Enc1 Speed", "rpm")),
    ],
)
def test_split_unit(name, expected):
    assert split_unit(name) == expected


def test_every_table_unit_round_trips_through_its_spelling():
    for symbol, unit in UNITS.items():
        assert lookup_unit(symbol) == unit
        assert normalize_unit(symbol) == normalize_unit(" " + symbol + " ")


_names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,12}", fullmatch=True)
_units = st.sampled_from(sorted(UNITS))
_spacing = st.sampled_from(["", " ", "  "])


@given(name=_names, unit=_units, before=_spacing, inner=_spacing)
def test_split_unit_property(name, unit, before, inner):
    text = f"{name}{before}[{inner}{unit}{inner}]"
    parsed_name, parsed_unit = split_unit(text)
    assert parsed_name == name
    assert parsed_unit == (unit.strip() or None)


@given(value=st.floats(min_value=-1e9, max_value=1e9, allow_nan=False), unit=_units)
def test_conversion_is_value_times_factor(value, unit):
    info = lookup_unit(unit)
    got = to_si([value], unit)[0]
    # one multiplication and one addition: rounding of a few ulp of the larger term
    assert got == pytest.approx(value * info.factor + info.offset, rel=1e-12, abs=1e-12)
    if info.offset == 0.0 and info.factor != 0.0:
        assert got / info.factor == pytest.approx(value, rel=1e-12, abs=1e-300)


@given(st.sampled_from(["N·m", "N.m", "N*m", "N m", "N ⋅ m"]),
       st.sampled_from(["", " ", "\t"]))
def test_product_signs_equivalent(spelling, pad):
    assert lookup_unit(pad + spelling + pad).symbol == "N·m"
