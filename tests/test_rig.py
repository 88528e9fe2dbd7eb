"""Tests of the rig file (SPEC §2): defaults, partial files, every kind of error, round trips."""

from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rptcal.errors import ConfigError, InputError
from rptcal.rig import (
    TABLE1_MINOR_LOSSES,
    Conduit,
    ConduitSegment,
    Limits,
    Machine,
    Rig,
    load_rig,
)

DATASET_RIG = Path(__file__).resolve().parents[1] / "datasets" / "rig.toml"


def write(tmp_path: Path, text: str, name: str = "rig.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def error_of(text: str, source: str = "rig.toml") -> str:
    with pytest.raises(ConfigError) as info:
        Rig.from_toml(text, source=source)
    message = str(info.value)
    assert "\n" not in message  # one line
    assert message.startswith(f"{source}: ")
    return message


# --------------------------------------------------------------------------------------------------
# defaults
# --------------------------------------------------------------------------------------------------


def test_defaults_are_table1_and_spec():
    rig = load_rig(None)
    assert rig == Rig()
    m, c, lim = rig.machine, rig.conduit, rig.limits
    assert (m.runner_radius, m.rho, m.g, m.nu) == (0.138, 998.0, 9.81, 1.0e-6)
    # SPEC prints A = 0.0598 m², the rounded π·R² = π·0.138² = 0.0598285 m².
    assert m.runner_area == math.pi * 0.138**2
    assert round(m.runner_area, 4) == 0.0598
    assert c.segments == (ConduitSegment(16.05, 0.5),)
    assert c.roughness == 0.05e-3
    assert c.friction_factor == "rough"
    assert c.water_inertia is True
    assert dict(c.minor_losses) == {
        "entrance": 0.45,
        "exit": 1.0,
        "cfd_domain": 5.21,
        "bend_90": 0.2,
        "open_close_valve": 0.4,
        "flow_control_valve": 0.39,
    }
    assert (lim.torque_max, lim.torque_rate_max, lim.omega_max) == (235.0, 20000.0, 165.0)


def test_derived_properties_by_hand():
    rig = Rig()
    # Σ k of Table 1: 0.45 + 1 + 5.21 + 0.2 + 0.4 + 0.39 = 7.65 (fsum: exact to 1 ulp).
    assert rig.conduit.k_minor_total == pytest.approx(7.65, rel=1e-15)
    assert rig.conduit.total_length == 16.05
    # L/(g·A) = 16.05 / (9.81 · π·0.5²/4) = 16.05 / 1.926186... = 8.332516 s²/m² (hand value
    # to 7 digits, hence rel 1e-6).
    assert rig.conduit_inertance == pytest.approx(8.332516, rel=1e-6)
    assert rig.conduit.inertance(9.81) == rig.conduit_inertance
    assert rig.conduit.areas[0] == pytest.approx(0.19634954, rel=1e-8)


def test_multi_segment_properties_by_hand():
    c = Conduit(segments=[ConduitSegment(10.0, 0.5), ConduitSegment(6.0, 0.25)])
    assert isinstance(c.segments, tuple)
    assert c.total_length == 16.0
    np.testing.assert_array_equal(c.lengths, [10.0, 6.0])
    np.testing.assert_array_equal(c.diameters, [0.5, 0.25])
    # 10/(9.81·0.1963495) + 6/(9.81·0.04908739) = 5.191599 + 12.459837 = 17.651436 s²/m²
    # (hand values to 7-8 digits, hence rel 1e-6)
    assert c.inertance(9.81) == pytest.approx(17.651436, rel=1e-6)


def test_runner_area_follows_radius_unless_given():
    assert Machine(runner_radius=0.2).runner_area == pytest.approx(math.pi * 0.04, rel=1e-15)
    assert Machine(runner_radius=0.2, runner_area=0.1).runner_area == 0.1
    assert Rig.from_toml("[machine]\nrunner_radius = 0.2\n").machine.runner_area == (
        math.pi * 0.2**2
    )


def test_rig_is_immutable_hashable_copyable():
    rig = Rig()
    with pytest.raises(AttributeError):
        rig.machine.rho = 1000.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        rig.conduit.minor_losses["exit"] = 2.0  # type: ignore[index]
    assert TABLE1_MINOR_LOSSES["exit"] == 1.0
    assert hash(rig) == hash(Rig())
    assert copy.deepcopy(rig) == rig
    json.dumps(rig.to_dict())  # plain JSON types


def test_constructors_validate():
    with pytest.raises(ConfigError, match=r"'machine.rho' = 1 is out of range"):
        Machine(rho=1)
    with pytest.raises(ConfigError, match=r"'conduit.segment.diameter'"):
        ConduitSegment(1.0, 0.0)
    with pytest.raises(ConfigError, match=r"must be a ConduitSegment"):
        Conduit(segments=[(1.0, 0.5)])  # type: ignore[list-item]
    with pytest.raises(ConfigError, match=r"at least one segment"):
        Conduit(segments=())
    with pytest.raises(ConfigError, match=r"'limits.omega_max'"):
        Limits(omega_max=-1.0)
    with pytest.raises(ConfigError, match=r"'machine' must be a Machine"):
        Rig(machine=None)  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------------


def test_dataset_rig_file_equals_defaults():
    assert load_rig(DATASET_RIG) == Rig()
    assert load_rig(str(DATASET_RIG)) == Rig()


def test_partial_file_takes_defaults(tmp_path):
    path = write(tmp_path, "[machine]\nrho = 1000\n\n[limits]\ntorque_max = 200.0\n")
    rig = load_rig(path)
    assert rig.machine.rho == 1000.0 and isinstance(rig.machine.rho, float)
    assert rig.limits.torque_max == 200.0
    assert rig.conduit == Conduit()
    assert rig.limits.omega_max == 165.0
    assert rig.machine.runner_radius == 0.138
    assert load_rig(write(tmp_path, "", "empty.toml")) == Rig()


def test_partial_length_keeps_default_diameter():
    rig = Rig.from_toml("[conduit]\nlength = 20.0\n")
    assert rig.conduit.segments == (ConduitSegment(20.0, 0.5),)


def test_minor_losses_replace_defaults_as_a_whole():
    rig = Rig.from_toml('[conduit]\nminor_losses = { exit = 1.0, "gate valve" = 0.15 }\n')
    assert dict(rig.conduit.minor_losses) == {"exit": 1.0, "gate valve": 0.15}
    assert Rig.from_toml("[conduit.minor_losses]\n").conduit.minor_losses == {}
    assert Rig.from_toml("[conduit.minor_losses]\n").conduit.k_minor_total == 0.0


def test_segments_tables():
    text = (
        "[conduit]\nroughness = 1e-4\n"
        "[[conduit.segment]]\nlength = 10.0\ndiameter = 0.5\n"
        "[[conduit.segment]]\nlength = 6.05\ndiameter = 0.4\n"
    )
    c = Rig.from_toml(text).conduit
    assert c.segments == (ConduitSegment(10.0, 0.5), ConduitSegment(6.05, 0.4))
    assert c.roughness == 1e-4


def test_missing_file():
    with pytest.raises(ConfigError) as info:
        load_rig("no/such/rig.toml")
    assert str(info.value) == "no/such/rig.toml: file not found"
    assert isinstance(info.value, InputError)


def test_unreadable_and_non_utf8(tmp_path):
    with pytest.raises(ConfigError, match="cannot read file"):
        load_rig(tmp_path)  # a directory
    path = tmp_path / "bad.toml"
    path.write_bytes(b"[machine]\nrho = 998.0 # \xff\n")
    with pytest.raises(ConfigError, match=r"bad.toml: line 2: not valid UTF-8"):
        load_rig(path)


# --------------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------------


def test_syntax_error_names_file_and_line(tmp_path):
    path = write(tmp_path, "[machine]\nrho = 998.0\ng = = 9.81\n")
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    assert str(info.value) == f"{path}: line 3, column 5: TOML syntax error: Invalid value"
    assert "end of file" in error_of('[machine]\nrho = """998\n')
    assert "line 3" in error_of("[machine]\nrho = 1000.0\nrho = 999.0\n")  # duplicate key


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            "[conduit]\nlenght = 16.05\n",
            "rig.toml: unknown key 'conduit.lenght' (did you mean 'conduit.length'?)",
        ),
        ("[machin]\n", "rig.toml: unknown key 'machin' (did you mean 'machine'?)"),
        ("[conduit]\nrho = 998.0\n", "(did you mean 'machine.rho'?)"),
        ("rho = 998.0\n", "unknown key 'rho' (did you mean 'machine.rho'?)"),
        ("[conduit]\nsegments = 1\n", "(did you mean 'conduit.segment'?)"),
        ("[machine]\nradius = 0.1\n", "(did you mean 'machine.runner_radius'?)"),
        (
            "[[conduit.segment]]\nlength = 1.0\ndiametre = 0.5\n",
            "unknown key 'conduit.segment[1].diametre' "
            "(did you mean 'conduit.segment[1].diameter'?)",
        ),
        ("[limits]\nxyz = 1\n", "unknown key 'limits.xyz' (known keys: limits.torque_max, "),
    ],
)
def test_unknown_keys(text, expected):
    assert expected in error_of(text)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('[machine]\nrho = "abc"\n', "rig.toml: 'machine.rho' must be a number, got 'abc'"),
        ("[machine]\nrho = true\n", "'machine.rho' must be a number, got true"),
        ("[limits]\ntorque_max = false\n", "'limits.torque_max' must be a number, got false"),
        ("[conduit]\nwater_inertia = 1\n", "'conduit.water_inertia' must be true or false, got 1"),
        ("[conduit]\nfriction_factor = 1\n", "'conduit.friction_factor' must be a string, got 1"),
        ("machine = 3\n", "'machine' must be a table, got 3"),
        ("[conduit]\nminor_losses = [1]\n", "'conduit.minor_losses' must be a table, got [1]"),
        ("[conduit]\nminor_losses = { exit = true }\n", "'conduit.minor_losses.exit' must be a"),
        ("[conduit.segment]\nlength = 1.0\n", "must be an array of tables written [[conduit."),
        ("[conduit]\nsegment = []\n", "'conduit.segment' must hold at least one segment"),
        ("[conduit]\nsegment = [1]\n", "'conduit.segment[1]' must be a table, got 1"),
        ("[[conduit.segment]]\nlength = 1.0\n", "'conduit.segment[1]' is missing 'diameter'"),
    ],
)
def test_type_errors(text, expected):
    assert expected in error_of(text)


@pytest.mark.parametrize(
    ("table", "key", "value", "allowed"),
    [
        ("machine", "runner_radius", "0.0", "0 < runner_radius ≤ 10 m"),
        ("machine", "runner_radius", "10.5", "0 < runner_radius ≤ 10 m"),
        ("machine", "runner_area", "0.06", "0 < runner_area ≤ π·runner_radius² = 0.0598285 m²"),
        ("machine", "runner_area", "-1.0", "0 < runner_area"),
        ("machine", "rho", "3000", "500 ≤ rho ≤ 2000 kg/m³"),
        ("machine", "rho", "499.9", "500 ≤ rho ≤ 2000 kg/m³"),
        ("machine", "g", "9.6", "9.7 ≤ g ≤ 9.9 m/s²"),
        ("machine", "g", "10.0", "9.7 ≤ g ≤ 9.9 m/s²"),
        ("machine", "nu", "0.0", "0 < nu < 0.001 m²/s"),
        ("machine", "nu", "1e-3", "0 < nu < 0.001 m²/s"),
        ("machine", "nu", "nan", "0 < nu < 0.001 m²/s"),
        ("conduit", "length", "0.0", "0 < length ≤ 100000 m"),
        ("conduit", "diameter", "-0.5", "0 < diameter ≤ 20 m"),
        ("conduit", "roughness", "-1e-6", "0 ≤ roughness < 0.25 m"),
        ("conduit", "roughness", "0.25", "0 ≤ roughness < 0.25 m"),
        ("limits", "torque_max", "0.0", "torque_max > 0 N·m, finite"),
        ("limits", "torque_max", "inf", "torque_max > 0 N·m, finite"),
        ("limits", "torque_rate_max", "-5.0", "torque_rate_max > 0 N·m/s, finite"),
        ("limits", "omega_max", "0", "omega_max > 0 rad/s, finite"),
    ],
)
def test_out_of_range(table, key, value, allowed):
    message = error_of(f"[{table}]\n{key} = {value}\n")
    assert f"'{table}.{key}' = " in message
    assert "is out of range" in message
    assert f"(allowed: {allowed}" in message


def test_range_errors_name_the_value():
    assert "'machine.rho' = 3000 is out of range (allowed: 500 ≤ rho ≤ 2000 kg/m³)" in error_of(
        "[machine]\nrho = 3000\n"
    )
    assert "'conduit.minor_losses.\"gate valve\"' = -0.1 is out of range (allowed: k ≥ 0" in (
        error_of('[conduit]\nminor_losses = { "gate valve" = -0.1 }\n')
    )
    assert "'conduit.segment[2].length' = -1.0" in error_of(
        "[[conduit.segment]]\nlength = 1.0\ndiameter = 0.5\n"
        "[[conduit.segment]]\nlength = -1.0\ndiameter = 0.5\n"
    )


def test_bounds_themselves_are_allowed():
    rig = Rig.from_toml(
        "[machine]\nrho = 500\ng = 9.9\nrunner_radius = 10.0\n"
        "[conduit]\nroughness = 0.0\nminor_losses = { a = 0.0 }\n"
    )
    assert (rig.machine.rho, rig.machine.g, rig.conduit.roughness) == (500.0, 9.9, 0.0)
    # runner_area = 0.0598 (the SPEC's rounded value) is below π·R² and accepted as given.
    assert Rig.from_toml("[machine]\nrunner_area = 0.0598\n").machine.runner_area == 0.0598


def test_roughness_against_smallest_segment():
    text = (
        "[conduit]\nroughness = 0.06\n"
        "[[conduit.segment]]\nlength = 1.0\ndiameter = 0.5\n"
        "[[conduit.segment]]\nlength = 1.0\ndiameter = 0.1\n"
    )
    assert "(allowed: 0 ≤ roughness < 0.05 m, half the smallest conduit diameter)" in error_of(text)


def test_friction_factor_choice_suggests():
    message = error_of('[conduit]\nfriction_factor = "colbrook"\n')
    assert message == (
        "rig.toml: 'conduit.friction_factor' must be one of 'rough', 'colebrook', "
        "got 'colbrook' (did you mean 'colebrook'?)"
    )
    assert Rig.from_toml('[conduit]\nfriction_factor = "colebrook"\n').conduit.friction_factor == (
        "colebrook"
    )


def test_length_and_segments_not_both():
    for scalar in ("length = 16.05", "diameter = 0.5"):
        message = error_of(
            f"[conduit]\n{scalar}\n[[conduit.segment]]\nlength = 16.05\ndiameter = 0.5\n"
        )
        assert "give either 'conduit.length' and 'conduit.diameter' (one segment) or" in message
        assert "not both" in message


def test_length_diameter_arrays():
    rig = Rig.from_toml("[conduit]\nlength = [10.0, 6.05]\ndiameter = [0.5, 0.4]\n")
    assert rig.conduit.segments == (ConduitSegment(10.0, 0.5), ConduitSegment(6.05, 0.4))
    assert "both non-empty arrays of the same length" in error_of(
        "[conduit]\nlength = [10.0, 6.05]\ndiameter = [0.5]\n"
    )
    assert "must both be numbers (one segment)" in error_of("[conduit]\nlength = [10.0]\n")
    assert "'conduit.diameter[2]' = 0.0 is out of range" in error_of(
        "[conduit]\nlength = [1.0, 1.0]\ndiameter = [0.5, 0.0]\n"
    )


def test_from_dict_errors_use_source():
    with pytest.raises(ConfigError, match=r"^bundle.h5:/rig: 'machine.g' must be a number"):
        Rig.from_dict({"machine": {"g": "9.81"}}, source="bundle.h5:/rig")
    with pytest.raises(ConfigError, match=r"^<dict>: a rig must be a table"):
        Rig.from_dict([1, 2])  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"must be a number, got true"):
        Rig.from_dict({"limits": {"omega_max": np.bool_(True)}})
    for bad_name in ("", "tab\tname"):
        with pytest.raises(ConfigError, match=r"minor loss names must be non-empty printable"):
            Rig.from_dict({"conduit": {"minor_losses": {bad_name: 1.0}}})


# --------------------------------------------------------------------------------------------------
# round trips
# --------------------------------------------------------------------------------------------------


def test_to_dict_layout():
    d = Rig().to_dict()
    assert set(d) == {"machine", "conduit", "limits"}
    assert d["conduit"]["segment"] == [{"length": 16.05, "diameter": 0.5}]
    assert "length" not in d["conduit"]
    assert d["conduit"]["minor_losses"] == dict(TABLE1_MINOR_LOSSES)
    assert d["machine"]["runner_area"] == math.pi * 0.138**2
    flat = Rig().to_dict(segment_arrays=True)
    assert (flat["conduit"]["length"], flat["conduit"]["diameter"]) == ([16.05], [0.5])
    assert "segment" not in flat["conduit"]


def test_to_toml_of_defaults_parses_to_to_dict_layout():
    text = Rig().to_toml()
    data = tomllib.loads(text)
    assert data["machine"] == Rig().to_dict()["machine"]
    assert data["conduit"]["length"] == 16.05 and "segment" not in data["conduit"]
    assert Rig.from_toml(text) == Rig()


def test_hdf5_attrs_round_trip(tmp_path):
    """The bundle's route: to_dict(segment_arrays=True) → HDF5 attrs → numpy values → from_dict."""
    rig = Rig(
        conduit=Conduit(
            segments=(ConduitSegment(3.0, 0.5), ConduitSegment(2.0, 0.3)),
            water_inertia=False,
            friction_factor="colebrook",
        )
    )
    d = rig.to_dict(segment_arrays=True)
    with h5py.File(tmp_path / "rig.h5", "w") as f:
        for table, values in d.items():
            group = f.create_group(table)
            for key, value in values.items():
                if isinstance(value, dict):
                    sub = group.create_group(key)
                    for name, k in value.items():
                        sub.attrs[name] = k
                else:
                    group.attrs[key] = value
    with h5py.File(tmp_path / "rig.h5", "r") as f:
        back = {}
        for table in f:
            back[table] = dict(f[table].attrs)
            for key in f[table]:
                back[table][key] = dict(f[table][key].attrs)
    assert isinstance(back["conduit"]["water_inertia"], np.bool_)
    assert isinstance(back["conduit"]["length"], np.ndarray)
    assert Rig.from_dict(back, source="rig.h5") == rig


positive_k = st.floats(min_value=0.0, max_value=1e6, allow_nan=False, allow_infinity=False)
loss_names = st.text(min_size=1, max_size=12).filter(str.isprintable)


@st.composite
def rigs(draw) -> Rig:
    radius = draw(st.floats(min_value=1e-3, max_value=10.0))
    area_fraction = draw(st.one_of(st.none(), st.floats(min_value=1e-3, max_value=1.0)))
    area = None if area_fraction is None else area_fraction * math.pi * radius**2
    machine = Machine(
        runner_radius=radius,
        runner_area=area,
        rho=draw(st.floats(min_value=500.0, max_value=2000.0)),
        g=draw(st.floats(min_value=9.7, max_value=9.9)),
        nu=draw(st.floats(min_value=1e-9, max_value=9.99e-4)),
    )
    n = draw(st.integers(min_value=1, max_value=4))
    segments = tuple(
        ConduitSegment(
            draw(st.floats(min_value=1e-3, max_value=1e5)),
            draw(st.floats(min_value=1e-3, max_value=20.0)),
        )
        for _ in range(n)
    )
    d_min = min(s.diameter for s in segments)
    conduit = Conduit(
        segments=segments,
        roughness=draw(st.floats(min_value=0.0, max_value=0.99)) * d_min / 2,
        friction_factor=draw(st.sampled_from(["rough", "colebrook"])),
        water_inertia=draw(st.booleans()),
        minor_losses=draw(st.dictionaries(loss_names, positive_k, max_size=6)),
    )
    limits = Limits(
        torque_max=draw(st.floats(min_value=1e-3, max_value=1e6)),
        torque_rate_max=draw(st.floats(min_value=1e-3, max_value=1e9)),
        omega_max=draw(st.floats(min_value=1e-3, max_value=1e4)),
    )
    return Rig(machine, conduit, limits)


@settings(max_examples=150, deadline=None)
@given(rigs())
def test_round_trip_dict(rig):
    assert Rig.from_dict(rig.to_dict()) == rig
    assert Rig.from_dict(rig.to_dict(segment_arrays=True)) == rig
    assert Rig.from_dict(json.loads(json.dumps(rig.to_dict()))) == rig


@settings(max_examples=150, deadline=None)
@given(rigs())
def test_round_trip_toml(rig):
    text = rig.to_toml()
    back = Rig.from_toml(text)
    assert back == rig
    # order of the minor losses is kept as well
    assert list(back.conduit.minor_losses) == list(rig.conduit.minor_losses)


def test_round_trip_toml_through_file(tmp_path):
    rig = Rig(
        conduit=Conduit(
            segments=(ConduitSegment(1.5, 0.2), ConduitSegment(2.5, 0.3)),
            minor_losses={'quote " and \\ back': 0.5, "a.b [x]": 0.1, "π-bend": 0.3},
        )
    )
    path = write(tmp_path, rig.to_toml())
    assert load_rig(path) == rig
