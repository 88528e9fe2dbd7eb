"""The loggers' own file formats (SPEC §7.2): MDF4, a units row, a datetime ``t``, unit quantities."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from asammdf import MDF, Signal
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal
from typer.testing import CliRunner

import rptcal
from rptcal.cli import app
from rptcal.errors import InputError
from rptcal.io.channels import check_channel_unit
from rptcal.io.logs import read_log
from rptcal.io.tables import read_numeric_columns, read_table
from rptcal.io.units import UNITS

RPM = 2 * math.pi / 60


def write_mdf(path, groups, version="4.10"):
    """An MDF file with one data group per ``(t, {name: (values, unit)})``."""
    mdf = MDF(version=version)
    for t, channels in groups:
        mdf.append([Signal(np.asarray(v), np.asarray(t, dtype=np.float64), name=name, unit=unit,
                           encoding="utf-8" if np.asarray(v).dtype.kind == "S" else None)
                    for name, (v, unit) in channels.items()])
    mdf.save(path, overwrite=True)
    mdf.close()
    return path


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def one_error_line(res) -> str:
    """The single ``error: …`` line of a failed run: exit 1, no traceback, nothing on stdout."""
    assert res.exit_code == 1, (res.exit_code, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr
    assert res.stdout == ""
    return lines[0]


# --------------------------------------------------------------------------------------------
# MDF4
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def friction_parquet_and_mdf(datasets_dir, tmp_path_factory):
    """The shipped hydraulic friction log and the same arrays as an MDF4 log with units."""
    parquet = datasets_dir / "friction_hydraulic.parquet"
    frame = pd.read_parquet(parquet)
    units = {"omega1": "rad/s", "omega2": "rad/s", "tau1": "Nm", "tau2": "N·m"}
    channels = {c: (frame[c].to_numpy(), units[c]) for c in frame.columns if c != "t"}
    mdf = write_mdf(tmp_path_factory.mktemp("mdf") / "friction_hydraulic.mf4",
                    [(frame["t"].to_numpy(), channels)])
    return parquet, mdf


def test_mdf_gives_the_parquet_channels(friction_parquet_and_mdf):
    parquet, mdf = friction_parquet_and_mdf
    a, b = read_log(parquet, keep_float32=True), read_log(mdf, keep_float32=True)
    assert b.names == a.names == ["t", "omega1", "omega2", "tau1", "tau2"]
    assert_array_equal(b.t, a.t)
    for name in a.channels:
        assert b[name].dtype == a[name].dtype  # float32 kept as stored
        assert_array_equal(b[name], a[name])
    assert b.notes == a.notes  # the same gap notes
    frame = read_table(mdf)
    assert frame.attrs["units"]["tau1"] == "Nm" and frame.attrs["units"]["t"] is None
    assert_array_equal(frame["tau2"].to_numpy(), read_table(parquet)["tau2"].to_numpy())


def test_fit_friction_mdf_equals_parquet(friction_parquet_and_mdf, tmp_path):
    parquet, mdf = friction_parquet_and_mdf
    ref = rptcal.fit_friction([parquet], setup="hydraulic", output=tmp_path / "p.h5")
    got = rptcal.fit_friction([mdf], setup="hydraulic", output=tmp_path / "m.h5")
    assert set(got) == set(ref) == {"runner1", "runner2"}
    for runner in ref:
        for key in ("alpha", "beta"):
            assert abs(got[runner][key] - ref[runner][key]) <= 1e-9, (runner, key)
        assert got[runner]["n_plateaus"] == ref[runner]["n_plateaus"]


def test_mdf_two_rates_onto_the_fastest(tmp_path):
    fast = np.arange(2000) * 1e-3  # 1 kHz
    slow = np.arange(200) * 1e-2 + 0.004  # 100 Hz, offset
    path = write_mdf(tmp_path / "two.mf4", [
        (slow, {"Enc1": (3000.0 + 600.0 * slow, "rpm")}),
        (fast, {"tau1": (np.sin(fast).astype(np.float32), "N·m"),
                "count": (np.arange(fast.size, dtype=np.int32), "")}),
    ])
    log = read_log(path, channels={"omega1": "Enc1"})
    assert_array_equal(log.t, fast)  # the fast group's time stamps, untouched
    assert_array_equal(log["tau1"], np.sin(fast).astype(np.float32))
    assert_array_equal(log["count"], np.arange(fast.size))
    inside = (fast >= slow[0]) & (fast <= slow[-1])
    # a straight line is interpolated exactly (to rounding), in rad/s
    assert_allclose(log["omega1"][inside], (3000.0 + 600.0 * fast[inside]) * RPM, rtol=1e-12)
    assert np.isnan(log["omega1"][~inside]).all()  # never extrapolated
    assert any("channel 'omega1'" in note and "missing" in note for note in log.notes)


def test_mdf_rate_gives_that_raster(tmp_path):
    fast = np.arange(2000) * 1e-3
    slow = np.arange(200) * 1e-2
    path = write_mdf(tmp_path / "two.mf4", [
        (fast, {"omega1": (10.0 + fast, "rad/s")}),
        (slow, {"tau1": (2.0 * slow, "kN·m")}),
    ])
    log = read_log(path, rate=250.0)
    assert_allclose(np.diff(log.t), 1 / 250.0, rtol=1e-9)
    assert log.t[0] == 0.0 and log.t[-1] == pytest.approx(1.996)
    assert_allclose(log["omega1"], 10.0 + log.t, rtol=1e-12)
    inside = log.t <= slow[-1]
    assert_allclose(log["tau1"][inside], 2000.0 * log.t[inside], rtol=1e-12)
    lean = read_numeric_columns(path, rate=250.0, required=("t",))
    assert lean is not None and len(lean) == len(log)
    with pytest.raises(InputError, match=r"two\.mf4: .*rate .*positive"):
        read_log(path, rate=-1.0)


def test_mdf_channel_map_units_and_skipped(tmp_path):
    t = np.arange(100) * 1e-3
    path = write_mdf(tmp_path / "dspace.mf4", [
        (t, {"Model Root/Enc1_Speed": (np.full(t.size, 1500.0), "1/min"),
             "T40B_1": (np.full(t.size, 0.25), "kNm"),
             "Battery": (np.full(t.size, 3.0), "dB"),
             "Label": (np.array([b"x"] * t.size), "")}),
    ])
    log = read_log(path, channels={"omega1": "Model Root/Enc1_Speed [rpm]", "tau1": "T40B_1"})
    assert_allclose(log["omega1"], 1500.0 * RPM, rtol=1e-15)  # 1/min and rpm agree
    assert_allclose(log["tau1"], 250.0, rtol=1e-15)
    assert "Battery" not in log.channels  # unknown unit, not needed: left out, and said so
    assert any("Battery (unknown unit 'dB')" in note for note in log.notes)
    assert any("Label (text)" in note for note in log.notes)
    # the same unknown unit on a mapped channel is an error
    with pytest.raises(InputError, match=r"dspace\.mf4: channel 'Battery \[dB\]'.*unknown unit"):
        read_log(path, channels={"tau1": "T40B_1", "tau2": "Battery"})


def test_mdf_duplicate_names_need_a_map(tmp_path):
    t = np.arange(50) * 1e-3
    path = write_mdf(tmp_path / "dup.mf4", [(t, {"omega1": (np.ones(t.size), "rad/s")}),
                                             (t, {"omega1": (np.full(t.size, 2.0), "rad/s")})])
    log = read_log(path)
    assert "omega1" not in log.channels
    assert {"omega1 (group 0)", "omega1 (group 1)"} <= set(log.channels)
    log = read_log(path, channels={"omega1": "omega1 (group 1)"})
    assert_array_equal(log["omega1"], 2.0)


def test_mdf3_file(tmp_path):
    t = np.arange(20) * 1e-3
    path = write_mdf(tmp_path / "old.mdf", [(t, {"omega1": (np.full(t.size, 60.0), "rpm")})],
                     version="3.30")
    log = read_log(path)
    assert_allclose(log["omega1"], 2 * math.pi, rtol=1e-15)


def test_mdf_no_time_master(tmp_path):
    t = np.arange(20) * 1e-3
    mdf = MDF(version="4.10")
    mdf.append([Signal(np.ones(t.size), t, name="omega1", unit="rad/s")])
    mdf.groups[0].channels[0].sync_type = 2  # an angle master: no time in the file
    mdf.save(tmp_path / "angle.mf4", overwrite=True)
    with pytest.raises(InputError, match=r"angle\.mf4: no time channel: no data group has a "
                                         r"time master \(groups without one: 0\)"):
        read_log(tmp_path / "angle.mf4")


def test_mdf_without_speed_channel(tmp_path):
    t = np.arange(200) * 1e-3
    path = write_mdf(tmp_path / "torque_only.mf4", [(t, {"tau1": (np.ones(t.size), "N·m")})])
    with pytest.raises(InputError, match=r"torque_only\.mf4: no channel 'omega1' \(channels: "
                                         r"t, tau1\)"):
        rptcal.fit_friction([path], setup="hydraulic", output=tmp_path / "f.h5")
    with pytest.raises(InputError, match=r"torque_only\.mf4: no channel 'Enc1' \(mapped to "
                                         r"'omega1'\)"):
        read_log(path, channels={"omega1": "Enc1"})


def test_mdf_unit_of_the_wrong_quantity(tmp_path):
    t = np.arange(20) * 1e-3
    path = write_mdf(tmp_path / "wrong.mf4", [(t, {"omega1": (np.ones(t.size), "N·m")})])
    with pytest.raises(InputError, match=r"wrong\.mf4: channel 'omega1 \[N·m\]': unit 'N·m' "
                                         r"is a torque, expected an angular speed"):
        read_log(path)
    raw = write_mdf(tmp_path / "raw.mf4", [(t, {"Enc1": (np.ones(t.size), "Nm")})])
    with pytest.raises(InputError, match=r"channel 'Enc1 \[Nm\]' \(mapped to 'omega1'\): unit "
                                         r"'Nm' is a torque"):
        read_log(raw, channels={"omega1": "Enc1"})


def test_not_mdf_and_rate_on_other_formats(tmp_path):
    bad = tmp_path / "bad.mf4"
    bad.write_text("t,omega1\n0,1\n")
    with pytest.raises(InputError, match=r"bad\.mf4: cannot read as ASAM MDF"):
        read_log(bad)
    csv = tmp_path / "log.csv"
    csv.write_text("t,omega1\n0,1\n0.001,2\n")
    with pytest.raises(InputError, match=r"log\.csv: a sample rate .* applies to MDF logs"):
        read_log(csv, rate=100.0)


# --------------------------------------------------------------------------------------------
# units row
# --------------------------------------------------------------------------------------------

def test_units_row_catman(tmp_path):
    path = tmp_path / "catman.csv"
    path.write_text("Time,Enc1,T40B,Comment\ns,rpm,kN·m,\n0,60,0.5,a\n0.001,120,1.5,b\n",
                    encoding="utf-8")
    frame = read_table(path, channels={"t": "Time", "omega1": "Enc1", "tau1": "T40B"})
    assert list(frame.columns) == ["t", "omega1", "tau1", "Comment"]
    assert_allclose(frame["omega1"], [2 * math.pi, 4 * math.pi], rtol=1e-15)
    assert_allclose(frame["tau1"], [500.0, 1500.0], rtol=1e-15)
    assert frame["Comment"].tolist() == ["a", "b"]
    assert frame.attrs["units"]["omega1"] == "rpm"


def test_units_row_bracketed_semicolon_decimal_comma(tmp_path):
    path = tmp_path / "controldesk.csv"
    path.write_text("t;omega1;tau1;eta1\n[ms];[1/min];[Nm];[%]\n0;1,5;2,5;90\n1;3;5;80\n",
                    encoding="utf-8")
    log = read_log(path)
    assert_allclose(log.t, [0.0, 1e-3], rtol=1e-15)
    assert_allclose(log["omega1"], [1.5 * RPM, 3 * RPM], rtol=1e-15)
    assert_allclose(log["eta1"], [0.9, 0.8], rtol=1e-15)


def test_a_first_data_row_is_not_a_units_row(tmp_path):
    path = tmp_path / "plain.csv"
    path.write_text("mode,run_id,omega1\npump,m,1\nturbine,s,2\n", encoding="utf-8")
    frame = read_table(path)  # "m", "s" are text in a text column, not units
    assert frame["run_id"].tolist() == ["m", "s"]
    path.write_text("omega1,tau1\n1,1\n2,2\n", encoding="utf-8")  # "1" is a number here
    assert read_table(path)["omega1"].tolist() == [1.0, 2.0]


def test_units_row_unknown_unit(tmp_path):
    path = tmp_path / "catman.csv"
    path.write_text("t,omega1,tau1\ns,furlong/s,N·m\n0,1,2\n0.001,1,2\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"catman\.csv: units row, column 'omega1': unknown "
                                         r"unit '\[furlong/s\]'"):
        read_table(path)


def test_units_row_disagrees_with_header(tmp_path):
    path = tmp_path / "both.csv"
    path.write_text("t,omega1 [rpm]\ns,rad/s\n0,1\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"both\.csv: column 'omega1 \[rpm\]': unit \[rpm\] in "
                                         r"the header disagrees with 'rad/s' in the units row"):
        read_table(path)


def _units_of(si):
    return sorted(u.symbol for u in UNITS.values() if u.si == si)


_values = st.lists(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), min_size=1,
                   max_size=12)


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), free=st.sampled_from(sorted(UNITS)),
       speed=st.sampled_from(_units_of("rad/s")), torque=st.sampled_from(_units_of("N·m")),
       flow=st.sampled_from(_units_of("m³/s")), sep=st.sampled_from([",", ";", "\t"]))
def test_units_row_round_trip(tmp_path_factory, data, free, speed, torque, flow, sep):
    n = data.draw(st.integers(1, 12))
    values = {name: data.draw(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=n,
                                       max_size=n))
              for name in ("omega1", "tau_set1", "Q", "x")}
    units = {"omega1": speed, "tau_set1": torque, "Q": flow, "x": free}
    path = tmp_path_factory.mktemp("ur") / "u.csv"
    lines = [sep.join(units), sep.join(units.values())]
    lines += [sep.join(repr(values[c][i]) for c in units) for i in range(n)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    frame = read_table(path)
    assert list(frame.columns) == list(units)
    for name, unit in units.items():
        u = UNITS[unit]
        assert_allclose(frame[name].to_numpy(), np.asarray(values[name]) * u.factor + u.offset,
                        rtol=1e-15, atol=1e-9 if u.offset else 0)
        assert frame.attrs["units"][name] == unit


# --------------------------------------------------------------------------------------------
# datetime t
# --------------------------------------------------------------------------------------------

def test_datetime_t_csv(tmp_path):
    path = tmp_path / "dated.csv"
    path.write_text("t,omega1\n2024-05-01T10:00:00.000+02:00,1\n2024-05-01T10:00:00.001+02:00,2\n"
                    "2024-05-01 10:00:02.5+02:00,3\n", encoding="utf-8")
    log = read_log(path)
    assert_array_equal(log.t, [0.0, 0.001, 2.5])
    assert log.notes[0].startswith("column 't': dates and times converted to seconds from the "
                                   "first sample (2024-05-01T10:00:00+02:00)")


@pytest.mark.parametrize("suffix", [".parquet", ".h5"])
def test_datetime_t_column_types(tmp_path, suffix):
    import h5py

    stamps = pd.date_range("2024-01-01 08:00", periods=2000, freq="1ms")
    path = tmp_path / f"dated{suffix}"
    if suffix == ".parquet":
        pd.DataFrame({"t": stamps, "omega1": np.ones(2000)}).to_parquet(path)
    else:
        with h5py.File(path, "w") as f:
            raw = stamps.to_numpy()
            f.create_dataset("t", data=raw.astype(h5py.opaque_dtype(raw.dtype)))
            f["omega1"] = np.ones(2000)
    log = read_log(path)
    assert_allclose(log.t, np.arange(2000) * 1e-3, rtol=0, atol=1e-15)  # not nanoseconds
    assert log.t[-1] == pytest.approx(1.999, abs=1e-12)


def test_datetime_t_backwards(tmp_path):
    path = tmp_path / "back.csv"
    path.write_text("t,omega1\n2024-05-01T10:00:00.000,1\n2024-05-01T10:00:00.002,2\n"
                    "2024-05-01T10:00:00.001,3\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"back\.csv: column 't', row 3: time not increasing "
                                         r"\(2024-05-01T10:00:00.001000 after "
                                         r"2024-05-01T10:00:00.002000\)"):
        read_log(path)
    stamps = pd.to_datetime(["2024-01-01 00:00:01", "2024-01-01 00:00:02", "2024-01-01 00:00:00"])
    parquet = tmp_path / "back.parquet"
    pd.DataFrame({"t": stamps, "omega1": [1.0, 2.0, 3.0]}).to_parquet(parquet)
    with pytest.raises(InputError, match=r"back\.parquet: column 't', row 3: time not "
                                         r"increasing"):
        read_log(parquet)


def test_datetime_t_bad_cell(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("t,omega1\n2024-05-01T10:00:00,1\nyesterday,2\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"bad\.csv: column 't', row 2: not an ISO 8601 date"):
        read_log(path)


# --------------------------------------------------------------------------------------------
# unit quantity per channel
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize(("name", "unit", "expected"), [
    ("omega1", "N·m", "unit 'N·m' is a torque, expected an angular speed (rad/s, rpm, …)"),
    ("t", "rpm", "unit 'rpm' is an angular speed, expected a time (s, ms, …)"),
    ("tau_set2", "bar", "unit 'bar' is a pressure, expected a torque (N·m, kN·m, …)"),
    ("Q", "m", "unit 'm' is a length, expected a volume flow rate (m³/s, l/s, …)"),
    ("h1", "l/s", "unit 'l/s' is a volume flow rate, expected a length (m, cm, …)"),
    ("eta1", "rpm", "unit 'rpm' is an angular speed, expected a dimensionless value (1, %)"),
])
def test_wrong_quantity(name, unit, expected):
    with pytest.raises(InputError) as info:
        check_channel_unit(name, unit, where=f"f.csv: column '{name} [{unit}]'")
    assert str(info.value) == f"f.csv: column '{name} [{unit}]': {expected}"


@pytest.mark.parametrize(("name", "unit"), [("omega2", "Hz"), ("tau1", "kNm"), ("eta1", "%"),
                                            ("t", "ms"), ("Q", "l/min"), ("zeta", "1"),
                                            ("temperature", "°C"), ("h2", "mm")])
def test_right_quantity(name, unit):
    check_channel_unit(name, unit)


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".h5"])
def test_wrong_quantity_in_a_header(tmp_path, suffix):
    from rptcal.io.tables import write_table

    path = tmp_path / f"log{suffix}"
    write_table(pd.DataFrame({"t": [0.0, 1e-3], "omega1 [N·m]": [1.0, 2.0]}), path)
    with pytest.raises(InputError, match=r"log\.\w+: column 'omega1 \[N·m\]': unit 'N·m' is a "
                                         r"torque, expected an angular speed \(rad/s, rpm, …\)"):
        read_log(path)


# --------------------------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------------------------

def _bad_inputs(tmp_path):
    t = np.arange(200) * 1e-3
    write_mdf(tmp_path / "torque_only.mf4", [(t, {"tau1": (np.ones(t.size), "N·m")})])
    write_mdf(tmp_path / "wrong.mf4", [(t, {"omega1": (np.ones(t.size), "N·m"),
                                            "tau1": (np.ones(t.size), "N·m")})])
    (tmp_path / "units.csv").write_text("t,omega1,tau1\ns,furlong/s,N·m\n0,1,2\n0.001,1,2\n")
    (tmp_path / "back.csv").write_text("t,omega1,tau1\n2024-05-01T10:00:00.000,1,1\n"
                                       "2024-05-01T10:00:00.002,2,1\n"
                                       "2024-05-01T10:00:00.001,3,1\n")
    (tmp_path / "header.csv").write_text("t,omega1 [N·m],tau1\n0,1,1\n0.001,1,1\n")


@pytest.mark.parametrize(("log", "message"), [
    ("torque_only.mf4", r"torque_only\.mf4: no channel 'omega1' \(channels: t, tau1\)"),
    ("wrong.mf4", r"wrong\.mf4: channel 'omega1 \[N·m\]': unit 'N·m' is a torque"),
    ("units.csv", r"units\.csv: units row, column 'omega1': unknown unit"),
    ("back.csv", r"back\.csv: column 't', row 3: time not increasing"),
    ("header.csv", r"header\.csv: column 'omega1 \[N·m\]': unit 'N·m' is a torque, expected an "
                   r"angular speed"),
])
def test_cli_fit_friction_bad_input(tmp_path, log, message):
    import re

    _bad_inputs(tmp_path)
    out = tmp_path / "friction.h5"
    res = run("fit-friction", tmp_path / log, "--setup", "hydraulic", "-o", out)
    assert re.search(message, one_error_line(res))
    assert not out.exists()


def test_cli_identify_inertia_and_calibrate_dtc_bad_input(tmp_path, friction_parquet_and_mdf):
    _bad_inputs(tmp_path)
    parquet, _ = friction_parquet_and_mdf
    friction = tmp_path / "friction.h5"
    rptcal.fit_friction([parquet], setup="hydraulic", output=friction)
    out = tmp_path / "inertia.h5"
    res = run("identify-inertia", tmp_path / "wrong.mf4", "--friction", friction,
              "--setup", "hydraulic", "-o", out)
    assert "wrong.mf4: channel 'omega1 [N·m]': unit 'N·m' is a torque" in one_error_line(res)
    assert not out.exists()
    out = tmp_path / "dtc.h5"
    res = run("calibrate-dtc", tmp_path / "units.csv", "-o", out)
    assert "units row, column 'omega1': unknown unit" in one_error_line(res)
    assert not out.exists()


def test_cli_rate_resamples_mdf_and_is_refused_elsewhere(tmp_path, friction_parquet_and_mdf):
    import json

    parquet, mdf = friction_parquet_and_mdf
    ref = rptcal.fit_friction([parquet], setup="hydraulic", output=tmp_path / "p.h5")
    res = run("fit-friction", mdf, "--setup", "hydraulic", "-o", tmp_path / "m.h5", "--rate",
              "1000", "--json")
    assert res.exit_code == 0, res.stderr
    got = json.loads(res.stdout)
    for runner, fit in ref.items():  # a 1 kHz raster of jittered 1 kHz samples: within 2 σ
        assert abs(got[runner]["alpha"] - fit["alpha"]) < 2 * fit["alpha_std"]
        assert abs(got[runner]["beta"] - fit["beta"]) < 2 * fit["beta_std"]
        assert got[runner]["alpha"] != fit["alpha"]  # it did resample
    out = tmp_path / "q.h5"
    res = run("fit-friction", parquet, "--setup", "hydraulic", "-o", out, "--rate", "1000")
    assert "a sample rate (--rate 1000) applies to MDF logs" in one_error_line(res)
    assert not out.exists()
    res = run("fit-friction", mdf, "--setup", "hydraulic", "-o", out, "--rate", "-1")
    assert "the sample rate must be a positive number of Hz" in one_error_line(res)
    assert not out.exists()
