"""Table readers and writers (SPEC §3.1): every format, units, channel maps, bad inputs."""

from __future__ import annotations

import math

import h5py
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import scipy.io
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from rptcal.errors import ConfigError, InputError, OutputExistsError
from rptcal.io.channels import apply_channel_map, load_channel_map
from rptcal.io.tables import (
    bool_column,
    numeric_column,
    read_numeric_columns,
    read_table,
    write_table,
)

RPM = 2 * math.pi / 60  # rad/s per rpm

OMEGA_RPM = np.array([1500.0, 1450.0, 1400.0])
Q_LS = np.array([250.0, 240.0, 230.0])
TAU_KNM = np.array([0.12, 0.11, 0.10])


def _expected_si():
    return OMEGA_RPM * RPM, Q_LS * 1e-3, TAU_KNM * 1e3


def _check_si(df):
    omega, q, tau = _expected_si()
    # pure scalings of decimal inputs: float rounding only
    assert_allclose(df["omega1"], omega, rtol=1e-12)
    assert_allclose(df["Q"], q, rtol=1e-12)
    assert_allclose(df["tau1"], tau, rtol=1e-12)
    assert df.attrs["units"]["omega1"] == "rpm"


# ------------------------------------------------------------------------------------- CSV

def test_csv_units_and_text_columns(tmp_path):
    path = tmp_path / "cfd.csv"
    path.write_text(
        "run_id,mode,omega1 [rpm],Q [l/s],tau1 [kN·m],converged\n"
        "r1,pump,1500,250,0.12,true\n"
        "r2,turbine,1450,240,0.11,no\n"
        "r3,pump,1400,230,0.10,1\n", encoding="utf-8")
    df = read_table(path, required=("mode", "omega1"))
    _check_si(df)
    assert list(df.columns) == ["run_id", "mode", "omega1", "Q", "tau1", "converged"]
    assert df["mode"].tolist() == ["pump", "turbine", "pump"]
    assert df["run_id"].tolist() == ["r1", "r2", "r3"]
    assert_array_equal(df["converged"].to_numpy(), [True, False, True])
    assert df["omega1"].dtype == np.float64
    assert df.attrs["path"] == str(path)
    assert df.attrs["units"]["mode"] is None


def test_semicolon_decimal_comma_and_tsv(tmp_path):
    path = tmp_path / "eu.csv"
    path.write_text("t [s];omega1 [rpm]\n0,5;1500\n1,5;1,4e3\n", encoding="utf-8")
    df = read_table(path)
    assert_allclose(df["t"], [0.5, 1.5], rtol=0)
    assert_allclose(df["omega1"], np.array([1500.0, 1400.0]) * RPM, rtol=1e-12)
    tsv = tmp_path / "a.tsv"
    tsv.write_text("t\tomega1 [rad/s]\n0\t1\n1\t2\n")
    assert_allclose(read_table(tsv)["omega1"], [1.0, 2.0], rtol=0)
    txt = tmp_path / "a.txt"
    txt.write_text("t  omega1\n0  1\n1  2\n")
    assert_allclose(read_table(txt)["omega1"], [1.0, 2.0], rtol=0)


def test_latin1_csv_with_micro_sign(tmp_path):
    path = tmp_path / "l1.csv"
    path.write_bytes("t [µs],x\n1000,1\n2000,2\n".encode("latin-1"))
    assert_allclose(read_table(path)["t"], [1e-3, 2e-3], rtol=1e-12)


# ---------------------------------------------------------------------------------- Parquet

def test_parquet(tmp_path):
    path = tmp_path / "cfd.parquet"
    pd.DataFrame({"omega1 [rpm]": OMEGA_RPM, "Q [l/s]": Q_LS, "tau1 [kNm]": TAU_KNM,
                  "mode": ["pump"] * 3}).to_parquet(path)
    df = read_table(path)
    _check_si(df)
    assert df["mode"].tolist() == ["pump"] * 3


def test_parquet_named_index_becomes_column(tmp_path):
    path = tmp_path / "log.pq"
    pd.DataFrame({"t": [0.0, 0.001], "omega1": [1.0, 2.0]}).set_index("t").to_parquet(path)
    df = read_table(path, required=("t",))
    assert_allclose(df["t"], [0.0, 0.001], rtol=0)
    assert read_numeric_columns(path) is None  # the index needs the general path


def test_parquet_unnamed_index_is_dropped_and_text_kept(tmp_path):
    # row labels 10, 20, 30 (stored as __index_level_0__) used to misalign the text column
    path = tmp_path / "cfd.parquet"
    pd.DataFrame({"omega1": [1.0, 2.0, 3.0], "mode": ["pump", "turbine", "pump"]},
                 index=[10, 20, 30]).to_parquet(path)
    df = read_table(path)
    assert list(df.columns) == ["omega1", "mode"]
    assert df["mode"].tolist() == ["pump", "turbine", "pump"]
    assert_array_equal(df["omega1"].to_numpy(), [1.0, 2.0, 3.0])


# ------------------------------------------------------------- lean numeric reader (issue 4)

def _same_as_read_table(path, **kw):
    """read_numeric_columns gives read_table's columns, units and values bit for bit."""
    lean = read_numeric_columns(path, **kw)
    assert lean is not None
    df = read_table(path, **kw)
    assert list(lean.columns) == list(df.columns)
    assert lean.units == df.attrs["units"] and lean.path == df.attrs["path"]
    for name, values in lean.columns.items():
        assert values.dtype == np.float64 and not values.flags.writeable
        assert values.tobytes() == numeric_column(df, name, allow_nan=True).tobytes(), name
    return lean


def test_read_numeric_columns_parquet(tmp_path):
    path = tmp_path / "runs.parquet"
    rng = np.random.default_rng(0)
    pd.DataFrame({"omega1 [rpm]": rng.normal(1500, 10, 500).astype(np.float32),
                  "Q [l/s]": rng.normal(250, 5, 500),
                  "n": np.arange(500, dtype=np.int16),
                  "on": rng.uniform(size=500) < 0.5}).to_parquet(path)
    lean = _same_as_read_table(path, booleans=())
    assert len(lean) == 500 and lean.units["omega1"] == "rpm"
    # integers with missing values (no pandas metadata: pyarrow's own file) become NaN
    path = tmp_path / "temps.parquet"
    pq.write_table(pa.table({"T [degC]": pa.array([20, None, 21], type=pa.int64())}), path)
    lean = _same_as_read_table(path)
    assert np.isnan(lean.columns["T"][1]) and lean.columns["T"][0] == 20.0 + 273.15
    # a pandas nullable integer column is left to the general path
    pd.DataFrame({"T": pd.array([20, None], dtype="Int64")}).to_parquet(path)
    assert read_numeric_columns(path) is None


def test_read_numeric_columns_hdf5_and_mat(tmp_path):
    h5 = tmp_path / "cfd.h5"
    with h5py.File(h5, "w") as f:
        f.create_dataset("omega1 [rpm]", data=OMEGA_RPM.astype(np.float32))
        f.create_dataset("Q", data=Q_LS)
        f["Q"].attrs["unit"] = "l/s"
        f.create_dataset("tau1 [kN.m]", data=TAU_KNM.reshape(-1, 1))
    _same_as_read_table(h5)
    mat = tmp_path / "cfd.mat"
    scipy.io.savemat(mat, {"omega1": OMEGA_RPM.reshape(-1, 1), "Q": Q_LS, "fs": 1000.0})
    lean = _same_as_read_table(mat, channels={"omega1": "omega1 [rpm]"})
    assert lean.skipped == ["fs (scalar)"]


@pytest.mark.parametrize("case", ["csv", "text", "bool_column", "missing", "bad_unit", "required",
                                  "null_bool"])
def test_read_numeric_columns_declines(tmp_path, case):
    # None hands the file back to read_table, which reads it or raises its usual error
    frame = pd.DataFrame({"omega1": [1.0, 2.0], "converged": [True, False]})
    path = tmp_path / ("t.csv" if case == "csv" else "t.parquet")
    kw = {"booleans": ()}
    if case == "csv":
        frame.to_csv(path, index=False)
    elif case == "text":
        frame.assign(mode=["pump", "pump"]).to_parquet(path)
    elif case == "bool_column":
        frame.to_parquet(path)
        kw = {}  # 'converged' is parsed to bool by read_table
    elif case == "bad_unit":
        frame.rename(columns={"omega1": "omega1 [parsec]"}).to_parquet(path)
    elif case == "required":
        frame.to_parquet(path)
        kw["required"] = ("t",)
    elif case == "null_bool":  # found while decoding (no pandas metadata), in a worker thread
        pq.write_table(pa.table({"omega1": [1.0, 2.0, 3.0],
                                 "flag": pa.array([True, None, False])}), path,
                       row_group_size=1)
    assert read_numeric_columns(path, **kw) is None


# ------------------------------------------------------------------------------------- HDF5

def _write_columns(group):
    group.create_dataset("omega1 [rpm]", data=OMEGA_RPM)
    group.create_dataset("Q", data=Q_LS)
    group["Q"].attrs["unit"] = "l/s"  # unit as an attribute
    group.create_dataset("tau1 [kN.m]", data=TAU_KNM.reshape(-1, 1))  # (n, 1) is a column too
    group.create_dataset("mode", data=["pump", "turbine", "pump"],
                         dtype=h5py.string_dtype("utf-8"))


def test_hdf5_columns_at_root(tmp_path):
    path = tmp_path / "cfd.h5"
    with h5py.File(path, "w") as f:
        _write_columns(f)
        f.attrs["note"] = "x"
        f.create_dataset("map2d", data=np.zeros((3, 4)))  # not a column: skipped, reported
    df = read_table(path)
    _check_si(df)
    assert df["mode"].tolist() == ["pump", "turbine", "pump"]
    assert any("map2d" in s for s in df.attrs["skipped"])


def test_hdf5_columns_under_group(tmp_path):
    path = tmp_path / "cfd.hdf5"
    with h5py.File(path, "w") as f:
        _write_columns(f.create_group("data/run1"))
        _write_columns(f.create_group("other"))
    _check_si(read_table(path, group="data/run1"))
    with pytest.raises(InputError, match="no group 'nope'"):
        read_table(path, group="nope")


def test_hdf5_single_group_found_automatically(tmp_path):
    path = tmp_path / "cfd.h5"
    with h5py.File(path, "w") as f:
        _write_columns(f.create_group("log"))
    _check_si(read_table(path))


def test_hdf5_several_groups_need_a_choice(tmp_path):
    path = tmp_path / "cfd.h5"
    with h5py.File(path, "w") as f:
        _write_columns(f.create_group("a"))
        _write_columns(f.create_group("b"))
    with pytest.raises(InputError, match=r"several groups hold columns \(a, b\)"):
        read_table(path)


def test_hdf5_pandas_fixed_layout(tmp_path):
    """The on-disk layout of ``DataFrame.to_hdf(format='fixed')`` (pandas BlockManagerFixed):
    axis0 = column names, axis1 = index, blockN_items / blockN_values stored (rows × items)."""
    path = tmp_path / "pd.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("df")
        g.attrs["pandas_type"] = np.bytes_("frame")
        g.attrs["nblocks"] = 2
        g.create_dataset("axis0", data=np.array([b"t", b"omega1 [rpm]", b"n"]))
        g.create_dataset("axis1", data=np.arange(3))
        g.create_dataset("block0_items", data=np.array([b"t", b"omega1 [rpm]"]))
        g.create_dataset("block0_values", data=np.column_stack([[0.0, 0.1, 0.2], OMEGA_RPM]))
        g["block0_values"].attrs["transposed"] = True
        g.create_dataset("block1_items", data=np.array([b"n"]))
        g.create_dataset("block1_values", data=np.array([[1], [2], [3]], dtype=np.int64))
    df = read_table(path)
    assert list(df.columns) == ["t", "omega1", "n"]
    assert_allclose(df["omega1"], OMEGA_RPM * RPM, rtol=1e-12)
    assert_allclose(df["n"], [1.0, 2.0, 3.0], rtol=0)


def test_hdf5_pandas_pickled_strings_refused(tmp_path):
    path = tmp_path / "pd.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("df")
        g.attrs["pandas_type"] = "frame"
        g.create_dataset("axis0", data=np.array([b"mode"]))
        g.create_dataset("block0_items", data=np.array([b"mode"]))
        g.create_dataset("block0_values", shape=(1,), dtype=h5py.vlen_dtype(np.uint8))
    with pytest.raises(InputError, match="pickled Python objects"):
        read_table(path)


def test_hdf5_pandas_table_format_refused(tmp_path):
    path = tmp_path / "pd.h5"
    with h5py.File(path, "w") as f:
        f.create_group("df").attrs["pandas_type"] = "frame_table"
    with pytest.raises(InputError, match="needs PyTables"):
        read_table(path)


def test_hdf5_columns_of_different_length(tmp_path):
    path = tmp_path / "bad.h5"
    with h5py.File(path, "w") as f:
        f["a"] = np.arange(3.0)
        f["b"] = np.arange(4.0)
    with pytest.raises(InputError, match=r"columns differ in length \('a' has 3 rows, 'b' has 4"):
        read_table(path)


def test_truncated_hdf5(tmp_path):
    path = tmp_path / "log.h5"
    write_table(pd.DataFrame({"t": np.arange(20000.0), "x": np.ones(20000)}), path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"log\.h5: cannot read as HDF5 \(truncated or corrupt"):
        read_table(path)


def test_corrupt_hdf5_data(tmp_path):
    path = tmp_path / "log.h5"
    write_table(pd.DataFrame({"t": np.linspace(0.0, 1.0, 20000)}), path)
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 500] = b"\xff" * 500  # inside the gzip-compressed chunk
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"log\.h5: cannot read as HDF5"):
        read_table(path)


def test_not_hdf5_at_all(tmp_path):
    path = tmp_path / "x.h5"
    path.write_text("not hdf5")
    with pytest.raises(InputError, match="cannot read as HDF5"):
        read_table(path)


# ---------------------------------------------------------------------------------- MATLAB

def test_mat_v5_one_variable_per_column(tmp_path):
    path = tmp_path / "cfd.mat"
    # MATLAB column vectors are (n, 1); a scalar beside vectors is metadata
    scipy.io.savemat(path, {"omega1": (OMEGA_RPM * RPM).reshape(-1, 1), "Q": Q_LS.reshape(1, -1)
                            * 1e-3, "mode": np.array(["pump", "turbine", "pump"], dtype=object),
                            "fs": 1000.0})
    df = read_table(path)
    assert_allclose(df["omega1"], OMEGA_RPM * RPM, rtol=1e-12)
    assert_allclose(df["Q"], Q_LS * 1e-3, rtol=1e-12)
    assert df["mode"].tolist() == ["pump", "turbine", "pump"]
    assert "fs (scalar)" in df.attrs["skipped"]


def test_mat_v5_struct_with_units_in_char_matrix(tmp_path):
    path = tmp_path / "cfd.mat"
    # a char matrix (rows padded with blanks) is one string per row
    scipy.io.savemat(path, {"data": {"omega1": OMEGA_RPM, "Q": Q_LS * 1e-3,
                                     "mode": np.array(["pump   ", "turbine", "pump   "])}})
    df = read_table(path, channels={"omega1": "omega1 [rpm]"})
    assert_allclose(df["omega1"], OMEGA_RPM * RPM, rtol=1e-12)
    assert df["mode"].tolist() == ["pump", "turbine", "pump"]


def test_mat_v5_columns_of_different_length(tmp_path):
    path = tmp_path / "bad.mat"
    scipy.io.savemat(path, {"a": np.arange(3.0), "b": np.arange(5.0)})
    with pytest.raises(InputError, match="columns differ in length"):
        read_table(path)


def _mat73(path, build):
    """A MATLAB v7.3 file: HDF5 with a 512-byte user block holding the MATLAB header."""
    with h5py.File(path, "w", userblock_size=512) as f:
        build(f)
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5"
    header = header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    with open(path, "r+b") as handle:
        handle.write(header.ljust(512, b"\x00"))


def _mat73_char(parent, name, text):
    ds = parent.create_dataset(name, data=np.array([[ord(c)] for c in text], dtype=np.uint16))
    ds.attrs["MATLAB_class"] = np.bytes_("char")
    return ds


def _mat73_double(parent, name, values):
    # MATLAB writes an n×1 column as HDF5 shape (1, n)
    ds = parent.create_dataset(name, data=np.asarray(values, dtype=float).reshape(1, -1))
    ds.attrs["MATLAB_class"] = np.bytes_("double")
    return ds


def test_mat_v73_variables(tmp_path):
    path = tmp_path / "log.mat"

    def build(f):
        _mat73_double(f, "omega1", OMEGA_RPM * RPM)
        _mat73_double(f, "Q", Q_LS * 1e-3)
        ok = f.create_dataset("converged", data=np.array([[1, 0, 1]], dtype=np.uint8))
        ok.attrs["MATLAB_class"] = np.bytes_("logical")
        refs = f.create_group("#refs#")
        words = ["pump", "turbine", "pump"]
        targets = [_mat73_char(refs, f"r{i}", w) for i, w in enumerate(words)]
        cell = f.create_dataset("mode", shape=(3, 1), dtype=h5py.ref_dtype)
        for i, target in enumerate(targets):
            cell[i, 0] = target.ref
        cell.attrs["MATLAB_class"] = np.bytes_("cell")
        _mat73_char(f, "title", "run A")  # a single string: scalar metadata, skipped

    _mat73(path, build)
    df = read_table(path)
    assert_allclose(df["omega1"], OMEGA_RPM * RPM, rtol=1e-12)
    assert_allclose(df["Q"], Q_LS * 1e-3, rtol=1e-12)
    assert df["mode"].tolist() == ["pump", "turbine", "pump"]
    assert_array_equal(df["converged"].to_numpy(), [True, False, True])
    assert "title (scalar)" in df.attrs["skipped"]


def test_mat_v73_struct(tmp_path):
    path = tmp_path / "log.mat"

    def build(f):
        s = f.create_group("log")
        s.attrs["MATLAB_class"] = np.bytes_("struct")
        _mat73_double(s, "t", [0.0, 0.001, 0.002])
        _mat73_double(s, "omega1", OMEGA_RPM)

    _mat73(path, build)
    df = read_table(path, channels={"omega1": "omega1 [rpm]"})
    assert_allclose(df["t"], [0.0, 0.001, 0.002], rtol=0)
    assert_allclose(df["omega1"], OMEGA_RPM * RPM, rtol=1e-12)


# ---------------------------------------------------------------------------- channel maps

def test_channel_map_file_with_units(tmp_path):
    cmap_path = tmp_path / "map.toml"
    cmap_path.write_text('[channels]\nomega1 = "Enc1_Speed [rpm]"\nQ = "FT_01"\n'
                         'tau1 = "T40B_1 [kN.m]"\n')
    data = tmp_path / "raw.csv"
    # the file gives rpm in its header, the map gives the torque unit of a unit-less column
    data.write_text("Enc1_Speed [rpm],FT_01,T40B_1,extra\n1500,0.25,0.12,7\n1450,0.24,0.11,8\n")
    df = read_table(data, channels=cmap_path)
    assert list(df.columns) == ["omega1", "Q", "tau1", "extra"]
    assert_allclose(df["omega1"], OMEGA_RPM[:2] * RPM, rtol=1e-12)
    assert_allclose(df["tau1"], TAU_KNM[:2] * 1e3, rtol=1e-12)
    assert df.attrs["units"]["tau1"] == "kN.m"


def test_channel_map_top_level(tmp_path):
    cmap_path = tmp_path / "map.toml"
    cmap_path.write_text('omega1 = "Enc1"\n')
    assert load_channel_map(cmap_path) == {"omega1": "Enc1"}
    assert load_channel_map(cmap_path).path == str(cmap_path)


def test_channel_map_missing_raw_channel(tmp_path):
    cmap_path = tmp_path / "map.toml"
    cmap_path.write_text('tau2 = "T40B_2"\n')
    data = tmp_path / "raw.csv"
    data.write_text("t,T40B_1\n0,1\n")
    with pytest.raises(InputError, match=r"raw\.csv: no channel 'T40B_2' \(mapped to 'tau2' by "
                                         r".*map\.toml\); columns: 't', 'T40B_1'"):
        read_table(data, channels=cmap_path)


def test_channel_map_errors(tmp_path):
    with pytest.raises(ConfigError, match="channel map not found"):
        load_channel_map(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('omega1 = "a"\ntau1 = \n')
    with pytest.raises(ConfigError, match=r"bad\.toml: invalid TOML: .*line 2"):
        load_channel_map(bad)
    bad.write_text("omega1 = 3\n")
    with pytest.raises(ConfigError, match="key 'omega1': expected a string"):
        load_channel_map(bad)
    bad.write_text('omega1 = "Enc1 [rpm]"\nomega2 = "Enc1"\n')
    with pytest.raises(ConfigError, match="'omega1' and 'omega2' are both mapped to the raw "
                                          "channel 'Enc1'"):
        load_channel_map(bad)
    bad.write_text('[channels]\nomega1 = "a"\n[other]\nx = 1\n')
    with pytest.raises(ConfigError, match="unknown key 'other'"):
        load_channel_map(bad)


def test_channel_map_unit_conflict(tmp_path):
    with pytest.raises(InputError, match=r"unit \[rpm\] disagrees with \[rad/s\]"):
        apply_channel_map(["Enc1 [rpm]"], {"omega1": "Enc1 [rad/s]"}, "f.csv")
    assert apply_channel_map(["Enc1 [rpm]"], {"omega1": "Enc1"}, "f.csv") == {
        "Enc1 [rpm]": "omega1 [rpm]"}


# ------------------------------------------------------------------------------ bad inputs

def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"nope\.csv: no such file"):
        read_table(tmp_path / "nope.csv")


def test_unknown_suffix(tmp_path):
    path = tmp_path / "a.xlsx"
    path.write_text("x")
    with pytest.raises(InputError, match=r"unknown table format '\.xlsx'"):
        read_table(path)


@pytest.mark.parametrize("suffix", [".h5", ".parquet", ".mat", ".txt"])
def test_zero_byte_file_any_format(tmp_path, suffix):
    path = tmp_path / f"e{suffix}"
    path.write_bytes(b"")
    with pytest.raises(InputError, match=r"e\.\w+: empty file"):
        read_table(path)


def test_parquet_without_rows(tmp_path):
    path = tmp_path / "e.parquet"
    pd.DataFrame({"t": np.array([], dtype=float)}).to_parquet(path)
    with pytest.raises(InputError, match=r"e\.parquet: no data rows"):
        read_table(path)


def test_not_parquet(tmp_path):
    path = tmp_path / "x.parquet"
    path.write_text("t,x\n1,2\n")
    with pytest.raises(InputError, match=r"x\.parquet: cannot read as Parquet"):
        read_table(path)


@pytest.mark.parametrize("content", ["", "\n\n", "t,omega1\n"])
def test_empty_file(tmp_path, content):
    path = tmp_path / "e.csv"
    path.write_text(content)
    with pytest.raises(InputError, match=r"e\.csv: (empty file|no data rows)"):
        read_table(path)


def test_missing_required_column(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("t,omega1\n0,1\n")
    with pytest.raises(InputError, match=r"a\.csv: missing column 'tau1' \(columns: t, omega1\)"):
        read_table(path, required=("t", "tau1"))


def test_two_columns_same_name(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("omega1 [rpm],omega1 [rad/s]\n1,2\n")
    with pytest.raises(InputError, match=r"columns 'omega1 \[rpm\]' and 'omega1 \[rad/s\]' both "
                                         r"give the column 'omega1'"):
        read_table(path)


def test_non_numeric_cell_row_number(tmp_path):
    path = tmp_path / "a.csv"
    rows = "\n".join(f"{i},{i * 2}" for i in range(20))
    path.write_text("t,omega1\n" + rows.replace("16,32", "16,abc") + "\n")
    df = read_table(path)
    # "16,abc" is the 17th data row (the header is not counted)
    with pytest.raises(InputError,
                       match=r"a\.csv: column 'omega1', row 17: not a number \('abc'\)"):
        numeric_column(df, "omega1")
    assert_allclose(numeric_column(df, "t"), np.arange(20.0), rtol=0)


def test_non_numeric_cell_with_unit_fails_at_read(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("t,omega1 [rpm]\n0,1\n1,x1\n")
    with pytest.raises(InputError, match=r"column 'omega1 \[rpm\]', row 2: not a number \('x1'\)"):
        read_table(path)


def test_unknown_unit_in_file(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("t,Q [gal/min]\n0,1\n")
    with pytest.raises(InputError, match=r"a\.csv: column 'Q \[gal/min\]': unknown unit"):
        read_table(path)


def test_nan_not_allowed(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("t,x\n0,1\n1,\n2,3\n")
    df = read_table(path)
    with pytest.raises(InputError, match=r"column 'x', row 2: missing value"):
        numeric_column(df, "x")
    assert np.isnan(numeric_column(df, "x", allow_nan=True)[1])


def test_bad_boolean(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("mode,converged\npump,true\npump,maybe\n")
    with pytest.raises(InputError, match=r"column 'converged', row 2: not a boolean \('maybe'"):
        read_table(path)
    path.write_text("mode,flag\npump,yes\npump,no\n")
    assert_array_equal(bool_column(read_table(path), "flag"), [True, False])


def test_duplicate_header(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("t,x,x\n0,1,2\n")
    with pytest.raises(InputError, match=r"a\.csv: columns 2 and 3 are both named 'x'"):
        read_table(path)


def test_numeric_run_ids_stay_text(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("run_id,mode,omega1\n1,pump,1\n2,turbine,2\n")
    df = read_table(path)
    assert df["run_id"].tolist() == ["1", "2"]
    assert df["omega1"].dtype == np.float64


def test_ragged_csv_row(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("t,x\n0,1\n1,2,3\n")
    with pytest.raises(InputError, match=r"a\.csv: .*(row|line)"):
        read_table(path)


# ---------------------------------------------------------------------------------- writing

def test_write_refuses_existing_and_forces(tmp_path):
    path = tmp_path / "o.csv"
    df = pd.DataFrame({"a": [1.0]})
    write_table(df, path)
    with pytest.raises(OutputExistsError):
        write_table(df, path)
    write_table(pd.DataFrame({"a": [2.0]}), path, force=True)
    assert_allclose(read_table(path)["a"], [2.0], rtol=0)


def test_write_h5_layout(tmp_path):
    path = tmp_path / "o.h5"
    write_table(pd.DataFrame({"z": [1.0, 2.0], "mode": ["pump", "turbine"], "n": [1, 2]}), path)
    with h5py.File(path, "r") as f:
        assert f["z"].compression == "gzip"
        assert h5py.check_string_dtype(f["mode"].dtype).encoding == "utf-8"
    df = read_table(path)
    assert list(df.columns) == ["z", "mode", "n"]  # column order kept


def test_write_unknown_suffix(tmp_path):
    with pytest.raises(InputError, match="cannot write a table"):
        write_table(pd.DataFrame({"a": [1.0]}), tmp_path / "o.xlsx")


_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


def _not_number_or_na(word: str) -> bool:
    """Words a CSV reader must keep as text (not 'nan', 'null', 'inf', …)."""
    try:
        float(word)
    except ValueError:
        return word.lower() not in {"na", "nan", "null", "none", "n/a"}
    return False


_word = st.text(alphabet="abcdefghijklmnopqrstuvwxyzéü_", min_size=1, max_size=8).filter(
    _not_number_or_na)


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.lists(st.tuples(_finite, _finite, _word), min_size=1, max_size=30),
       suffix=st.sampled_from([".csv", ".parquet", ".h5"]))
def test_round_trip(tmp_path_factory, rows, suffix):
    folder = tmp_path_factory.mktemp("rt")
    df = pd.DataFrame(rows, columns=["omega1", "tau1", "mode"])
    path = folder / f"t{suffix}"
    write_table(df, path)
    back = read_table(path)
    assert list(back.columns) == ["omega1", "tau1", "mode"]
    # every format stores float64 exactly (CSV with shortest round-trip repr)
    assert_array_equal(back["omega1"].to_numpy(), df["omega1"].to_numpy())
    assert_array_equal(back["tau1"].to_numpy(), df["tau1"].to_numpy())
    assert back["mode"].tolist() == df["mode"].tolist()


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(values=st.lists(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False), min_size=1,
                       max_size=20),
       unit=st.sampled_from(["rpm", "kN·m", "l/s", "ms", "%"]))
def test_unit_header_round_trip(tmp_path_factory, values, unit):
    from rptcal.io.units import unit_factor

    path = tmp_path_factory.mktemp("u") / "u.csv"
    pd.DataFrame({f"x [{unit}]": values}).to_csv(path, index=False)
    got = read_table(path)["x"].to_numpy()
    # one multiplication per value: relative rounding of ~1 ulp
    assert_allclose(got, np.asarray(values) * unit_factor(unit), rtol=1e-15, atol=0)
