"""Rig logs (SPEC §3.3): validation of time, channels, gaps and notes."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

import rptcal.io.logs as logs_module
from rptcal.errors import InputError
from rptcal.io.logs import GAP_FACTOR, RigLog, log_from_frame, read_log
from rptcal.io.tables import all_finite, read_numeric_columns, write_table


def _log_frame(n=1000, dt=1e-3):
    t = np.arange(n) * dt
    return pd.DataFrame({"t": t, "omega1": 100.0 + 0.0 * t, "tau1": 2.0 + t,
                         "tau_set1": 2.0 + t, "temp": 20.0 + t})


def test_read_log_csv_with_units_and_map(tmp_path):
    path = tmp_path / "fric.csv"
    lines = ["Time [ms],Enc2 [rpm],T2 [kN·m]"] + [f"{i},{1500 + i},0.{i + 1}" for i in range(5)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    log = read_log(path, channels={"t": "Time", "omega2": "Enc2", "tau2": "T2"})
    assert isinstance(log, RigLog)
    assert_allclose(log.t, np.arange(5) * 1e-3, rtol=1e-12)  # ms → s, exact decimal scaling
    assert_allclose(log["omega2"], (1500 + np.arange(5)) * 2 * math.pi / 60, rtol=1e-12)
    assert_allclose(log["tau2"], (np.arange(5) + 1) * 100.0, rtol=1e-12)  # 0.1 kN·m = 100 N·m
    assert log.runners() == [2]
    assert log.has("omega2", "tau2") and not log.has("omega1")
    assert log.notes == []
    assert len(log) == 5


@pytest.mark.parametrize("suffix", [".parquet", ".h5", ".csv"])
def test_read_log_formats(tmp_path, suffix):
    path = tmp_path / f"log{suffix}"
    write_table(_log_frame(), path)
    log = read_log(path)
    assert log.names == ["t", "omega1", "tau1", "tau_set1", "temp"]  # other numeric kept
    assert log.runners() == [1]
    assert_allclose(log.median_dt, 1e-3, rtol=1e-9)  # arange·1e-3 rounding only
    assert log.notes == []


def test_read_log_hdf5_group(tmp_path):
    path = tmp_path / "log.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("daq")
        g["t"] = np.arange(4) * 1e-3
        g["omega1"] = np.full(4, 10.0)
        g["omega2"] = np.full(4, 11.0)
    log = read_log(path, group="daq")
    assert log.runners() == [1, 2]


def test_require_names_missing_channel(tmp_path):
    path = tmp_path / "log.csv"
    write_table(_log_frame(10), path)
    log = read_log(path)
    with pytest.raises(InputError, match=r"log\.csv: no channel 'tau2' \(channels: t, omega1, "):
        log.require("omega1", "tau2")
    with pytest.raises(InputError, match="no channel 'omega2'"):
        log["omega2"]
    assert "t" in log and "tau1" in log and "tau2" not in log


def test_time_not_increasing_row(tmp_path):
    path = tmp_path / "log.csv"
    frame = _log_frame(2000)
    t = frame["t"].to_numpy().copy()
    t[1233] = t[1231]  # row 1234 (1-based) has a time before that of row 1233
    frame["t"] = t
    write_table(frame, path)
    with pytest.raises(InputError, match=r"log\.csv: column 't', row 1234: time not increasing "
                                         r"\(1\.231 after 1\.232"):
        read_log(path)


def test_repeated_time_is_not_increasing(tmp_path):
    frame = _log_frame(10)
    frame.loc[5, "t"] = frame.loc[4, "t"]
    with pytest.raises(InputError, match=r"row 6: time not increasing \(0\.004 after 0\.004\)"):
        log_from_frame(frame, "x.csv")


def test_missing_time_is_an_error(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("t,omega1\n0,1\n,2\n0.002,3\n")
    with pytest.raises(InputError, match=r"column 't', row 2: time missing"):
        read_log(path)


def test_no_time_column(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("omega1,tau1\n1,2\n")
    with pytest.raises(InputError, match=r"missing column 't' \(columns: omega1, tau1\)"):
        read_log(path)


def test_text_in_known_channel_gives_row(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("t,omega1\n0,1\n0.001,2\n0.002,oops\n")
    with pytest.raises(InputError, match=r"column 'omega1', row 3: not a number \('oops'\)"):
        read_log(path)


def test_gaps_and_missing_values_are_noted(tmp_path):
    frame = _log_frame(1000)
    t = frame["t"].to_numpy().copy()
    t[500:] += 0.049  # one step of 0.050 s = 50 median steps after t = 0.499 s
    frame["t"] = t
    omega = frame["omega1"].to_numpy().copy()
    omega[[10, 11, 700]] = np.nan
    frame["omega1"] = omega
    frame["comment"] = "x"
    path = tmp_path / "log.parquet"
    write_table(frame, path)
    log = read_log(path)
    assert np.isnan(log["omega1"][10]) and np.isfinite(log["omega1"][12])
    assert "gap of 0.050 s at t=0.499 s (row 500)" in log.notes
    assert any(n.startswith("channel 'omega1': 3 missing") and "row 11" in n for n in log.notes)
    assert "column 'comment' is not numeric; ignored" in log.notes
    assert "comment" not in log


def test_jitter_is_not_a_gap():
    rng = np.random.default_rng(1)
    dt = 1e-3 * (1.0 + 0.3 * rng.uniform(-1, 1, 5000))  # ±30 % jitter stays below 5× median
    frame = pd.DataFrame({"t": np.cumsum(dt), "omega1": np.ones(5000)})
    frame.attrs["path"] = "j.csv"
    assert log_from_frame(frame).notes == []
    assert GAP_FACTOR == 5.0


def test_many_gaps_summarised():
    steps = np.ones(199) * 1e-3
    steps[::5] = 0.01  # 40 gaps of 10 median steps
    t = np.concatenate([[0.0], np.cumsum(steps)])
    log = log_from_frame(pd.DataFrame({"t": t, "tau1": np.zeros(200)}), "g.csv")
    gap_notes = [n for n in log.notes if n.startswith("gap of")]
    assert len(gap_notes) == 10
    assert any(n.startswith("… and 30 more gaps") for n in log.notes)


def test_runners_from_torque_only():
    t = np.arange(3.0)
    log = RigLog(path="x", t=t, channels={"tau2": t, "tau_set1": t}, notes=[])
    assert log.runners() == [2]  # tau_set alone does not make a drivetrain
    assert_array_equal(log["t"], t)


# ------------------------------------------------------------------ lean path (issue 4)
# read_log reads all-numeric Parquet / HDF5 / MATLAB logs without a DataFrame
# (rptcal.io.tables.read_numeric_columns). It must give exactly what the general path
# (read_table + log_from_frame) gives: the same arrays bit for bit, the same notes, the same
# errors. The general path is forced by making the lean reader decline.


def _general(monkeypatch, path, **kw):
    with monkeypatch.context() as m:
        m.setattr(logs_module, "read_numeric_columns", lambda *a, **k: None)
        return _outcome(path, **kw)


def _outcome(path, **kw):
    """The log as comparable data, or the error message."""
    try:
        log = read_log(path, **kw)
    except InputError as exc:
        return ("error", str(exc))
    arrays = {name: (log[name].dtype.str, log[name].tobytes()) for name in log.names}
    return ("log", log.path, log.names, arrays, log.notes)


def _assert_same(monkeypatch, path, **kw):
    lean = _outcome(path, **kw)
    assert lean == _general(monkeypatch, path, **kw)
    return lean


def test_lean_path_is_taken_and_read_only(tmp_path):
    path = tmp_path / "log.parquet"
    frame = _log_frame(5000)
    frame["omega1"] = frame["omega1"].astype(np.float32)
    write_table(frame, path)
    cols = read_numeric_columns(path, required=("t",), booleans=())
    assert cols is not None and list(cols.columns) == ["t", "omega1", "tau1", "tau_set1", "temp"]
    assert all(v.dtype == np.float64 and not v.flags.writeable for v in cols.columns.values())
    log = read_log(path)
    assert not log["omega1"].flags.writeable  # as the general path (pandas copy-on-write)
    assert_array_equal(log["omega1"], frame["omega1"].to_numpy().astype(np.float64))


def test_lean_parquet_row_groups_units_and_channel_map(tmp_path, monkeypatch):
    # several row groups (and chunks) of unequal size, non-SI units, nulls in an int column,
    # a bool column and a channel map: every conversion must match the general path bit for bit
    n = 10_007
    rng = np.random.default_rng(3)
    enc = pa.array(rng.integers(1400, 1600, n), type=pa.int32(),
                   mask=rng.uniform(size=n) < 0.01)
    table = pa.table({"Time [ms]": np.arange(n) * 1.0 + rng.uniform(0, 0.3, n),
                      "Enc2 [rpm]": enc,
                      "T2 [kN·m]": rng.normal(0.1, 0.01, n).astype(np.float32),
                      "flag": rng.uniform(size=n) < 0.5,
                      "temp [degC]": rng.normal(20, 1, n)})
    path = tmp_path / "raw.parquet"
    pq.write_table(table, path, row_group_size=3000)
    cmap = {"t": "Time", "omega2": "Enc2", "tau2": "T2"}
    assert read_numeric_columns(path, channels=cmap, required=("t",), booleans=()) is not None
    kind, _, names, arrays, notes = _assert_same(monkeypatch, path, channels=cmap)
    assert kind == "log" and names == ["t", "omega2", "tau2", "flag", "temp"]
    log = read_log(path, channels=cmap)
    assert_allclose(log["temp"][:3], table["temp [degC]"].to_numpy()[:3] + 273.15, rtol=1e-15)
    assert any(n.startswith("channel 'omega2'") for n in notes)  # the nulls are NaN


@pytest.mark.parametrize("case", ["text", "named_index", "null_bool", "run_id", "csv"])
def test_lean_path_declines_and_general_path_reads(tmp_path, monkeypatch, case):
    frame = _log_frame(50)
    suffix = ".csv" if case == "csv" else ".parquet"
    path = tmp_path / f"log{suffix}"
    if case == "text":
        frame["comment"] = "x"
    if case == "run_id":
        frame["run_id"] = np.arange(50)  # numbers, but a text column by name
    if case == "null_bool":
        frame["flag"] = pd.array([True, None] * 25, dtype="boolean")
    if case == "named_index":
        frame.set_index("t").to_parquet(path)
    elif case == "csv":
        write_table(frame, path)
    else:
        frame.to_parquet(path)
    assert read_numeric_columns(path, required=("t",), booleans=()) is None
    kind, *_ = _assert_same(monkeypatch, path)
    assert kind == "log"


def test_lean_hdf5_and_mat_match_general_path(tmp_path, monkeypatch):
    import scipy.io

    t = np.arange(2000) * 1e-3
    h5 = tmp_path / "log.h5"
    with h5py.File(h5, "w") as f:
        g = f.create_group("daq")
        g["t"] = t
        g["omega1"] = np.linspace(0, 10, 2000).astype(np.float32)
        g["omega1"].attrs["unit"] = "rpm"
        g["tau1"] = np.where(np.arange(2000) % 97 == 0, np.nan, 1.5)
        g["count"] = np.arange(2000, dtype=np.uint16)
    mat = tmp_path / "log.mat"
    scipy.io.savemat(mat, {"t": t, "tau1": np.ones(2000), "ok": np.ones(2000, dtype=bool),
                           "gain": 2.0})
    for path, kw in ((h5, {"group": "daq"}), (h5, {}), (mat, {})):
        assert read_numeric_columns(path, required=("t",), booleans=(), **kw) is not None
        assert _assert_same(monkeypatch, path, **kw)[0] == "log"


@pytest.mark.parametrize("defect", ["nan_t", "inf_t", "decreasing", "no_t", "unknown_unit",
                                    "duplicate", "empty", "truncated", "missing_channel"])
def test_lean_path_errors_are_the_general_ones(tmp_path, monkeypatch, defect):
    frame = _log_frame(100)
    t = frame["t"].to_numpy().copy()
    kw = {}
    if defect == "nan_t":
        t[[7, 30]] = np.nan
    elif defect == "inf_t":
        t[9] = np.inf
    elif defect == "decreasing":
        t[[40, 60]] = 0.0
    frame["t"] = t
    if defect == "no_t":
        frame = frame.drop(columns="t")
    elif defect == "unknown_unit":
        frame = frame.rename(columns={"tau1": "tau1 [furlong]"})
    elif defect == "duplicate":
        frame = frame.rename(columns={"tau1": "tau_set1 [N·m]"})
    elif defect == "empty":
        frame = frame.iloc[:0]
    elif defect == "missing_channel":
        kw = {"channels": {"omega2": "Enc9"}}
    path = tmp_path / "log.parquet"
    frame.to_parquet(path)
    if defect == "truncated":
        path.write_bytes(path.read_bytes()[:-40])
    kind, message = _assert_same(monkeypatch, path, **kw)
    assert kind == "error" and message.startswith(str(path))


# every numeric type pandas writes to Parquet (and HDF5), with NaN, ±inf and unit suffixes
_DTYPES = ["float64", "float32", "int64", "int16", "uint8", "uint64", "bool"]


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), n=st.integers(1, 60), suffix=st.sampled_from([".parquet", ".h5"]))
def test_lean_path_matches_general_path(tmp_path_factory, monkeypatch, data, n, suffix):
    steps = data.draw(st.lists(st.sampled_from([1e-3, 1.001e-3, 2e-3, 0.01]), min_size=n,
                               max_size=n))
    frame = {"t": np.cumsum(steps)}
    defect = data.draw(st.sampled_from(["none"] * 6 + ["repeat", "nan", "inf"]))
    if n > 2 and defect != "none":  # a bad time somewhere: the same error on both paths
        k = data.draw(st.integers(1, n - 1))
        frame["t"][k] = {"repeat": frame["t"][k - 1], "nan": np.nan, "inf": np.inf}[defect]
    for j in range(data.draw(st.integers(0, 4))):
        dtype = data.draw(st.sampled_from(_DTYPES))
        if dtype == "bool":
            values = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
        elif dtype.startswith(("int", "uint")):
            info = np.iinfo(dtype)
            values = np.array(data.draw(st.lists(st.integers(int(info.min), int(info.max)),
                                                 min_size=n, max_size=n)), dtype=dtype)
        else:
            big = 2.0 ** 110 if dtype == "float32" else 1e300  # a unit factor of 1000 stays finite
            values = np.array(data.draw(st.lists(
                st.floats(-big, big, width=32 if dtype == "float32" else 64)
                | st.sampled_from([np.nan, np.inf, -np.inf]), min_size=n, max_size=n)),
                dtype=dtype)
        unit = data.draw(st.sampled_from(["", " [rpm]", " [kN·m]", " [degC]", " [ms]"]))
        name = data.draw(st.sampled_from(["omega1", "tau1", "tau_set2", "x"])) + f"{j}" + unit
        frame[name] = values
    path = tmp_path_factory.mktemp("lean") / f"log{suffix}"
    if suffix == ".parquet":
        pd.DataFrame(frame).to_parquet(path)
    else:
        with h5py.File(path, "w", track_order=True) as f:
            for name, values in frame.items():
                f[name] = values
    _assert_same(monkeypatch, path)


# ------------------------------------------------------------------ gap notes without sorting

def _reference_gap_notes(t):
    """The gap rule of SPEC §3.3 as first written: np.median of all steps."""
    dt = np.diff(t)
    notes = []
    if dt.size >= 2:
        median = float(np.median(dt))
        gaps = np.flatnonzero(dt > GAP_FACTOR * median)
        for i in gaps[:10]:
            notes.append(f"gap of {dt[i]:.3f} s at t={t[i]:.6g} s (row {i + 1})")
        if gaps.size > 10:
            notes.append(f"… and {gaps.size - 10} more gaps longer than "
                         f"{GAP_FACTOR:g} × the median step ({median:.3g} s)")
    return notes


@settings(max_examples=200, deadline=None)
@given(steps=st.lists(st.sampled_from([1e-3, 1.002e-3, 0.998e-3, 2e-3, 4.9e-3, 5e-3, 5.1e-3,
                                       0.01, 0.5]) | st.floats(1e-4, 1.0), min_size=2,
                      max_size=80),
       scale=st.sampled_from([1.0, 1e-3, 1e4]))
def test_gap_notes_equal_sorted_median_rule(steps, scale):
    # bimodal steps, steps right at 5 × the median, many gaps: the bracketed median must give
    # the notes of np.median exactly (same gaps, same printed median)
    t = np.concatenate([[0.0], np.cumsum(np.asarray(steps) * scale)])
    assert logs_module._check_time("x.csv", t) == _reference_gap_notes(t)


@pytest.mark.parametrize("case", ["jitter", "bimodal", "chunk_edges", "borderline", "clock"])
def test_gap_notes_of_long_logs(case):
    # longer than one chunk of steps (rptcal.io.logs._STEP_CHUNK): every path of the bracket
    rng = np.random.default_rng(7)
    n = 200_000
    dt = 1e-3 * (1.0 + rng.uniform(-0.01, 0.01, n))  # ±1 %: the narrow bracket fails
    if case == "bimodal":  # 1.0–1.4 ms and 2.0–2.4 ms: the median falls between them, no
        dt = 1e-3 * np.where(np.arange(n) % 2, 1.0, 2.0) + rng.uniform(0, 4e-4, n)  # bracket
    if case == "clock":  # a fixed clock: the narrow bracket holds, no sorting
        dt = np.full(n, 1e-3)
    gaps = rng.choice(n, 25, replace=False)
    dt[gaps] = 0.02  # 25 gaps: the note states the median
    if case == "chunk_edges":
        edge = logs_module._STEP_CHUNK
        dt[[edge - 1, edge, 2 * edge]] = 0.05
    if case == "borderline":  # steps right at 5 × the median: decided by the exact median
        dt[gaps[:5]] = 5.0 * 1e-3 * (1.0 + np.array([-1e-4, -1e-6, 0.0, 1e-6, 1e-4]))
    t = np.concatenate([[0.0], np.cumsum(dt)])
    notes = logs_module._check_time("x.csv", t)
    assert notes == _reference_gap_notes(t)
    assert sum(n_.startswith("gap of") for n_ in notes) == 10 and notes[-1].startswith("… and")


def test_time_not_increasing_in_a_late_chunk():
    t = np.arange(300_000) * 1e-3
    t[[150_001, 250_000]] = t[[150_000, 249_999]]  # rows 150 002 and 250 001 repeat a time
    with pytest.raises(InputError, match=r"x\.csv: column 't', row 150002: time not increasing "
                                         r"\(150\.0 after 150\.0; 2 such rows\)"):
        logs_module._check_time("x.csv", t)


def test_all_finite_handles_overflow():
    x = np.full(10, 1e200)  # x·x overflows: the elementwise test decides
    assert all_finite(x)
    assert not all_finite(np.r_[x, np.nan])
    assert not all_finite(np.r_[1.0, -np.inf])
    assert all_finite(np.empty(0))


@pytest.mark.parametrize("suffix", [".parquet", ".h5"])
def test_keep_float32_keeps_stored_float32_in_si(tmp_path, suffix):
    # fit-friction reads long logs with keep_float32: float32 channels in SI stay float32 (no
    # copy, half the memory); a converted unit, a float64 channel and t are float64; values,
    # notes and the finite checks are those of the default read.
    n = 5000
    rng = np.random.default_rng(3)
    tau = rng.normal(2.0, 0.2, n).astype(np.float32)
    tau[[7, 4000]] = np.nan
    frame = pd.DataFrame({"t": np.arange(n) * 1e-3,
                          "omega1 [rpm]": np.full(n, 1500.0, dtype=np.float32),
                          "omega2": np.full(n, 10.0, dtype=np.float32),
                          "tau1": tau, "tau2": rng.normal(1.0, 0.2, n)})
    path = tmp_path / f"log{suffix}"
    if suffix == ".parquet":
        write_table(frame, path)
    else:
        with h5py.File(path, "w") as fh:
            for name in frame.columns:
                fh[name] = frame[name].to_numpy()
    kept = read_log(path, keep_float32=True)
    plain = read_log(path)
    assert kept.t.dtype == np.float64
    assert kept["omega2"].dtype == np.float32 and kept["tau1"].dtype == np.float32
    assert kept["omega1"].dtype == np.float64 and kept["tau2"].dtype == np.float64
    for name in plain.channels:
        assert plain[name].dtype == np.float64
        np.testing.assert_array_equal(kept[name].astype(np.float64), plain[name])
    assert kept.notes == plain.notes
    assert any(note.startswith("channel 'tau1': 2 missing") for note in kept.notes)
    assert not kept["tau1"].flags.writeable


def test_reader_finds_non_finite_values_while_reading(tmp_path):
    # The Parquet reader checks each decoded chunk for NaN/inf (so read_log need not look again).
    path = tmp_path / "log.parquet"
    x = np.ones(3000, dtype=np.float32)
    x[2999] = np.inf
    frame = pd.DataFrame({"t": np.arange(3000) * 1e-3, "a": x, "b": np.ones(3000)})
    pq.write_table(pa.Table.from_pandas(frame, preserve_index=False), path, row_group_size=1000)
    cols = read_numeric_columns(path, keep_float32=True)
    assert cols.finite == {"t": True, "a": False, "b": True}
    assert cols.columns["a"].dtype == np.float32 and cols.columns["b"].dtype == np.float64
