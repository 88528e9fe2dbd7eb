"""The lean readers and writers of ``rptcal emulate``'s start-up (issue 18, item 1).

Each is checked against the slower path it replaces, as ground truth: :mod:`tomllib` for the
TOML reader (documents and errors), pandas' Parquet writer for the columnar one (the bytes),
h5py's object walk for the bundle's tree and its foreign-object check.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rptcal.io import toml_fast
from rptcal.io.formats.parquet import write_parquet, write_parquet_columns
from rptcal.io.hdf5tree import _read_group, read_tree

ROOT = Path(__file__).resolve().parents[1]


# --- TOML ------------------------------------------------------------------------------------

def _exact(obj):
    """The document with each float as its bits (NaN equals NaN, -0.0 differs from 0.0)."""
    if isinstance(obj, dict):
        return {k: _exact(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_exact(v) for v in obj]
    if isinstance(obj, float):
        return ("float", struct.pack("<d", obj).hex())
    return (type(obj).__name__, obj)


def _outcome(fn, text):
    try:
        return "ok", _exact(fn(text))
    except tomllib.TOMLDecodeError as exc:
        return "error", str(exc)


@pytest.mark.parametrize("path", sorted((ROOT / "datasets").rglob("*.toml")),
                         ids=lambda p: p.name)
def test_shipped_toml_files_read_as_tomllib_reads_them(path):
    text = path.read_text(encoding="utf-8")
    assert _outcome(toml_fast.loads, text) == _outcome(tomllib.loads, text)


_number = st.one_of(
    st.integers(-10**20, 10**20).map(str),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.floats(-1e6, 1e6).map(lambda x: f"{x:.6e}"),
    st.sampled_from(["+1.5", "1_000", "inf", "-nan", "01", "1.", ".5", "-0.0", "1e05", "2E+3"]))
_array = st.recursive(st.lists(_number, max_size=40).map(lambda xs: "[" + ", ".join(xs) + "]"),
                      lambda inner: st.lists(inner, max_size=4).map(
                          lambda xs: "[\n  " + ",\n  ".join(xs) + ",\n]"), max_leaves=60)
_value = st.one_of(_array, _number, st.sampled_from(['"x = [1.0, 2.0]"', "'a # b'", "true",
                                                     '"say \\"= [3]\\""', "[1, [2, 3],]",
                                                     "[,]", "[1,,2]", "{ a = [1.5, 2.5] }"]))


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["a", "b", "c", '"q k"', "d.e"]), _value,
                          st.sampled_from(["", "  # comment = [1, 2]", "\t"])),
                min_size=1, max_size=6),
       st.sampled_from(["", "[t]\n", "[[arr]]\n"]))
def test_generated_documents_read_as_tomllib_reads_them(entries, header):
    """Arrays long and short, nested, with trailing commas, invalid numbers and strings or
    comments that look like arrays: the same document, or the same error."""
    text = header + "".join(f"{k} = {v}{c}\n" for k, v, c in entries)
    long = f"x = [{', '.join(['1.25e-3'] * 30)}]\n"       # above the fast path's threshold
    for doc in (text, long + text, text + long):
        assert _outcome(toml_fast.loads, doc) == _outcome(tomllib.loads, doc)


def test_a_syntax_error_keeps_its_line_and_column():
    text = "a = [" + ", ".join(["1.5"] * 40) + "]\nb = [1.5, 2.5,, 3]\n"
    with pytest.raises(tomllib.TOMLDecodeError) as fast:
        toml_fast.loads(text)
    with pytest.raises(tomllib.TOMLDecodeError) as ref:
        tomllib.loads(text)
    assert str(fast.value) == str(ref.value) and "line 2" in str(fast.value)


# --- Parquet ---------------------------------------------------------------------------------

def _columns(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    x = rng.normal(size=n)
    x[::97] = np.nan
    return {"t": np.arange(n) * 1e-3, "x": x, "fault": rng.integers(0, 3, n),
            "small": rng.normal(size=n).astype(np.float32), "flag": rng.random(n) < 0.3,
            "u8": rng.integers(0, 255, n).astype(np.uint8)}


@pytest.mark.parametrize("metadata", [None, '{"meta": {"scenario": "pump"}, "release_at": 15.0}'])
def test_columns_are_written_as_pandas_writes_them(tmp_path, metadata):
    cols = _columns(5003)
    ours, theirs = tmp_path / "ours.parquet", tmp_path / "theirs.parquet"
    write_parquet_columns(cols, ours, metadata)
    write_parquet(pd.DataFrame(cols), theirs, metadata)
    assert ours.read_bytes() == theirs.read_bytes()


def test_a_run_is_written_without_importing_pandas(tmp_path):
    code = ("import sys, numpy as np; from rptcal.io.arrays import write_columns; "
            f"write_columns({{'t': np.arange(10.0), 'k': np.arange(10)}}, {str(tmp_path / 'r.parquet')!r},"
            " metadata='{}'); print('pandas' in sys.modules)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "False"
    frame = pd.read_parquet(tmp_path / "r.parquet")
    assert list(frame.columns) == ["t", "k"] and frame["k"].dtype == np.int64


# --- HDF5 trees and the bundle's foreign objects -----------------------------------------------

def _slow_tree(path: Path) -> dict:
    """read_tree as it was: every group through h5py's objects, its datasets as members."""
    tree = {}
    with h5py.File(path, "r") as fh:
        def visit(name, obj):
            if isinstance(obj, h5py.Group):
                tree["/" + name] = _read_group(obj)
        tree["/"] = _read_group(fh)
        fh.visititems(visit)
    return tree


def _same_tree(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        assert json.dumps(a[k].attrs, default=repr, sort_keys=False) == \
            json.dumps(b[k].attrs, default=repr, sort_keys=False), k
        assert list(a[k].datasets) == list(b[k].datasets), k
        for d, x in a[k].datasets.items():
            y = b[k].datasets[d]
            assert type(x) is type(y), (k, d)
            xa, ya = np.asarray(x), np.asarray(y)
            assert xa.dtype == ya.dtype and xa.shape == ya.shape, (k, d)
            assert (xa.tolist() == ya.tolist()) if xa.dtype.kind == "O" else \
                xa.tobytes() == ya.tobytes(), (k, d)


def _crafted(path: Path, *, links: bool) -> Path:
    with h5py.File(path, "w") as f:
        f.attrs["name"] = "x"
        f.attrs["version"] = 3
        g = f.create_group("a/b")
        g["scalar"] = 2.5
        g["ints"] = np.arange(7, dtype=np.int32)
        g["grid"] = np.arange(12.0).reshape(3, 4)
        g["flags"] = np.array([True, False])
        g["text"] = np.array(["é", "b"], dtype=h5py.string_dtype("utf-8"))
        g["empty"] = np.zeros(0)
        g.attrs["unit"] = "N·m"
        f["z"] = np.float32(1.5)
        if links:
            f["a/again"] = f["a/b/grid"]                    # a second hard link
            f["soft"] = h5py.SoftLink("/a/b/ints")
            f["far"] = h5py.ExternalLink("elsewhere.h5", "/x")
            f["a/b/grid"].attrs["note"] = "y"
            f["dtype"] = np.dtype("<f8")
    return path


@pytest.mark.parametrize("links", [False, True], ids=["plain", "links"])
def test_the_tree_is_read_as_before(tmp_path, links):
    path = _crafted(tmp_path / "f.h5", links=links)
    _same_tree(read_tree(path), _slow_tree(path))


def test_the_bundle_tree_is_read_as_before():
    bundles = sorted(ROOT.glob("bundles/*.h5"))
    if not bundles:
        pytest.skip("no bundle (make demo)")
    _same_tree(read_tree(bundles[-1]), _slow_tree(bundles[-1]))


def test_foreign_objects_are_found_as_before(tmp_path):
    from rptcal.bundle import _foreign_objects

    path = _crafted(tmp_path / "f.h5", links=True)
    before: list[str] = []       # the check as it was, through h5py's objects
    with h5py.File(path, "r") as fh:
        def visit(name, link):
            if isinstance(link, h5py.SoftLink | h5py.ExternalLink):
                before.append(f"/{name}: a link ({type(link).__name__}) is not allowed in a "
                              "bundle")
                return
            obj = fh.get(name)
            if isinstance(obj, h5py.Dataset) and len(obj.attrs):
                before.append(f"/{name}: dataset attributes are not part of a bundle")
            elif isinstance(obj, h5py.Datatype):
                before.append(f"/{name}: a named datatype is not part of a bundle")
        fh.visititems_links(visit)
    assert len(before) == 5
    found = _foreign_objects(path)
    # the same objects in the same order; an attribute's line now also names it
    assert len(found) == len(before)
    assert all(f.startswith(b) for f, b in zip(found, before, strict=True)), found
