"""Rig logs (SPEC §3.3): validation of time, channels, gaps and notes."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from rptcal.errors import InputError
from rptcal.io.logs import GAP_FACTOR, RigLog, log_from_frame, read_log
from rptcal.io.tables import write_table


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
