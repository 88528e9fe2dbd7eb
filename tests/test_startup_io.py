"""The lean readers and writers of ``rptcal emulate``'s start-up (issue 18, item 1).

Each is checked against the slower path it replaces, as ground truth: :mod:`tomllib` for the
TOML reader (documents and errors), pandas' Parquet writer for the columnar one (the bytes),
h5py's object walk for the bundle's tree and its foreign-object check.
"""

from __future__ import annotations

import inspect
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


def test_a_table_of_rows_and_what_follows_it_read_as_tomllib_reads_them():
    """A 2-D table (the scanner skips it whole) followed by strings and comments that look
    like arrays, an array that is not numeric and an unclosed one."""
    rows = ",\n ".join("[" + ", ".join(f"{(i * 7 + j) * 0.125 - 3:.6g}" for j in range(40)) + "]"
                        for i in range(30))
    text = (f"error = [{rows}]\nnote = \"b = [1.5, 2.5] # x\"  # c = [3.5]\n"
            f"[t]\nnames = ['a = [1]', \"b\"]\nx = [{', '.join(['2.5'] * 40)}]\n"
            f"y = [[{', '.join(['1e-3'] * 40)}], [2.0]]\n")
    assert _outcome(toml_fast.loads, text) == _outcome(tomllib.loads, text)
    assert _outcome(toml_fast.loads, text + "z = [1.5, [2.5,\n") == \
        _outcome(tomllib.loads, text + "z = [1.5, [2.5,\n")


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


# --- the run file without dictionary pages (issue 18, item 2) --------------------------------

@pytest.mark.parametrize("metadata", [None, '{"meta": {"scenario": "pump"}, "release_at": 15.0}'])
def test_plain_encoded_columns_are_written_as_pandas_writes_them(tmp_path, metadata):
    cols = _columns(5003)
    ours, theirs = tmp_path / "ours.parquet", tmp_path / "theirs.parquet"
    write_parquet_columns(cols, ours, metadata, dictionary=False)
    write_parquet(pd.DataFrame(cols), theirs, metadata, dictionary=False)
    assert ours.read_bytes() == theirs.read_bytes()


def test_a_run_file_without_dictionary_holds_the_same_table(tmp_path):
    """The run writer's plain encoding changes the bytes, not the table: the columns, their
    values bit for bit (NaN as null, as before), dtypes and the schema metadata."""
    import pyarrow.parquet as pq

    from rptcal.io.arrays import write_columns

    cols = _columns(20_011)
    meta = '{"meta": {"scenario": "pump"}, "release_at": 15.0}'
    plain = write_columns(cols, tmp_path / "plain.parquet", metadata=meta)
    encoded = write_columns(cols, tmp_path / "dict.parquet", metadata=meta, dictionary=True)
    chunk = pq.ParquetFile(plain).metadata.row_group(0).column(1)
    assert "RLE_DICTIONARY" not in chunk.encodings and not chunk.has_dictionary_page
    assert "RLE_DICTIONARY" in pq.ParquetFile(encoded).metadata.row_group(0).column(1).encodings
    assert pq.read_schema(plain).equals(pq.read_schema(encoded), check_metadata=True)
    frame = pd.read_parquet(plain)
    assert list(frame.columns) == list(cols)
    for name, values in cols.items():      # the input arrays are the ground truth
        got = frame[name].to_numpy()
        assert got.dtype == values.dtype
        assert np.array_equal(got.view(np.uint8), values.view(np.uint8)) if name != "x" \
            else np.array_equal(got, values, equal_nan=True)


# --- the command line's lean parameter coercion (issue 18, item 2) ---------------------------

def _cli_outcome(args):
    from typer.testing import CliRunner

    from rptcal.cli import app

    res = CliRunner().invoke(app, args)
    return res.exit_code, res.output


@pytest.mark.parametrize("args", [
    ["synth", "OUT", "--seed", "abc"], ["synth", "OUT", "--seed", "-1"],
    ["synth", "OUT", "--seed", "1.5"], ["synth", "OUT", "--seed", ""],
    ["sweep", "S.toml", "-o", "s.parquet", "--jobs", "0"],
    ["sweep", "S.toml", "-o", "s.parquet", "--jobs", "x"],
    ["sweep", "S.toml", "-o", "s.parquet", "--jobs", "2"],
    ["fit-friction", "L.parquet", "--setup", "hydraulic", "-o", "f.h5", "--settle", "abc"],
    ["fit-friction", "L.parquet", "--setup", "hydraulic", "-o", "f.h5", "--settle", "-1"],
    ["fit-friction", "L.parquet", "--setup", "hydraulic", "-o", "f.h5", "--settle", "1e400"],
    ["fit-friction", "L.parquet", "M.parquet", "--setup", "hydraulic", "-o", "f.h5",
     "--settle", ".5", "--min-duration", "2", "--component", "im", "--component", "pmsm"],
    ["emulate", "B.h5", "--scenario", "S.toml", "-o", "r.parquet", "--plot", "r.png"],
    ["emulate", "B.h5", "-o", "r.parquet"],
    ["emulate", "--help"],
], ids=lambda a: " ".join(a))
def test_the_lean_coercion_parses_as_typer_does(tmp_path, monkeypatch, args):
    """Each command line gives the same exit code and output (values, errors, messages) with
    the lean coercion as with Typer's own pydantic-based one (the ground truth)."""
    import typer.core as tc
    from typer import _coercion

    monkeypatch.chdir(tmp_path)
    lean = _cli_outcome(args)

    def typers_own(self):
        if self._runtime_param is None:
            self._runtime_param = _coercion.build_runtime_param(self.type_descriptor)
        return self._runtime_param

    monkeypatch.setattr(tc._TyperParameter, "get_runtime_param", typers_own)
    assert lean == _cli_outcome(args)


def test_a_command_line_is_parsed_without_pydantic(tmp_path):
    """... and the process still ends as before: the exit code, the error line, the ``atexit``
    handlers (the objects left are only frozen out of the last garbage collection)."""
    code = ("import atexit, sys; import rptcal.cli as cli\n"
            "atexit.register(lambda: print('atexit ran', flush=True))\n"
            "sys.argv = ['rptcal', 'fit-friction', 'nolog.parquet', '--setup', 'hydraulic', "
            "'-o', 'f.h5', '--settle', '0.5', '--rate', '100']\n"
            "try:\n    cli.main()\nexcept SystemExit as exc:\n    code = exc.code\n"
            "print(code, 'pydantic' in sys.modules)\n"
            "cli.main()")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path)
    assert res.stdout.split() == ["1", "False", "atexit", "ran"], res.stdout + res.stderr
    assert res.returncode == 1
    assert res.stderr.startswith("error: ") and res.stderr.count("error: ") == 2


# --- only the invoked command is built (rptcal.cli.core.invoked_only, issue 18 item 2) ----------

@pytest.mark.parametrize("args", [
    ["emulate", "B.h5", "-o", "r.parquet"], ["-q", "emulate", "B.h5", "-o", "r.parquet"],
    ["emulate", "--help"], ["emulate"], ["--debug", "fit-friction", "--help"],
    ["emulate", "B.h5", "-o", "r.parquet", "--no-such-option"],
    ["synth", "OUT", "--seed", "abc"], ["bundle", "--help"], ["bundle", "validate", "X.h5"],
    ["bundle", "nonsense"], ["emulat", "B.h5"], ["--help"], [], ["--version"], ["-q"],
    ["--bogus", "emulate"], ["warmup", "--help"], ["sweep", "--help"], ["emulate", "--", "x"],
], ids=lambda a: " ".join(a) or "(none)")
def test_building_only_the_invoked_command_changes_nothing(tmp_path, monkeypatch, args):
    """Exit code and output (help texts, usage errors, library errors) are the same as with
    every command built (the ground truth), and the app's commands are all back afterwards."""
    from rptcal.cli import app
    from rptcal.cli.core import invoked_only

    monkeypatch.chdir(tmp_path)
    before = (list(app.registered_commands), list(app.registered_groups))
    every = _cli_outcome(args)
    with invoked_only(app, args):
        narrowed = len(app.registered_commands) + len(app.registered_groups)
        only = _cli_outcome(args)
    assert only == every
    assert (app.registered_commands, app.registered_groups) == before
    named = bool(args) and args[0] in ("emulate", "synth", "bundle", "warmup", "sweep") \
        or args[:1] in (["-q"], ["--debug"]) and len(args) > 1
    assert narrowed == (1 if named else len(before[0]) + len(before[1]))


# --- packages whose names are imported when asked for (rptcal.lazy) ----------------------------

@pytest.mark.parametrize("package", ["rptcal.tables", "rptcal.dtc", "rptcal.friction", "rptcal.io",
                                     "rptcal.inertia", "rptcal.options"])
def test_a_lazy_package_gives_every_name_from_its_module(package):
    """Every name of ``__all__`` is the object its defining module has, also after every
    submodule has been imported (a submodule named like a function must not shadow it), and
    ``dir()`` lists it; an unknown name is an AttributeError."""
    import importlib
    import pkgutil

    pkg = importlib.import_module(package)
    for info in pkgutil.iter_modules(pkg.__path__):
        importlib.import_module(f"{package}.{info.name}")
    for name in pkg.__all__:
        home = getattr(pkg, "_EXPORTS", {}).get(name)
        obj = getattr(pkg, name)
        assert not inspect.ismodule(obj), name
        if home is not None:
            assert obj is getattr(importlib.import_module(home), name), name
        assert name in dir(pkg)
    with pytest.raises(AttributeError):
        pkg.no_such_name  # noqa: B018


# --- imports ahead of need (rptcal.lazy.import_ahead) ------------------------------------------

_AHEAD = r"""
import json, sys, threading
from rptcal.lazy import import_ahead
from rptcal.io.arrays import writer_modules
names = list(writer_modules(sys.argv[1]))
before = {n: n in sys.modules for n in names}
thread = import_ahead(["rptcal_no_such_module", *names])
thread.join()
again = import_ahead(names)              # everything there now: no thread
try:
    import rptcal_no_such_module          # skipped in the thread, raised here
    raised = False
except ModuleNotFoundError:
    raised = True
print(json.dumps({"names": names, "before": before, "after": {n: n in sys.modules for n in names},
                  "again": again is None, "daemon": thread.daemon, "raised": raised}))
"""


@pytest.mark.parametrize(("suffix", "expected"), [
    (".parquet", {"pyarrow", "pyarrow.parquet"}), (".pq", {"pyarrow", "pyarrow.parquet"}),
    (".h5", {"pandas"}), (".csv", {"pandas"})])
def test_the_writer_of_a_run_file_is_imported_ahead(tmp_path, suffix, expected):
    """In a fresh process: the modules :func:`write_columns` needs for the suffix are imported
    by the background thread (none of them before), a module that does not exist is skipped
    there and raises in the main thread, and a second call with nothing left to import starts
    no thread."""
    res = subprocess.run([sys.executable, "-c", _AHEAD, str(tmp_path / f"run{suffix}")],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert expected <= set(out["names"])
    assert not any(out["before"][n] for n in expected)
    assert all(out["after"].values()) and out["again"] and out["daemon"] and out["raised"]


def test_an_unknown_suffix_has_no_writer_to_import():
    from rptcal.io.arrays import writer_modules

    assert writer_modules("run.xlsx") == ()


def test_emulate_imports_its_writer_while_the_loop_runs(monkeypatch, tmp_path, truth):
    """``emulate`` asks for the run file's writer after the loop's set-up, before the loop."""
    from test_runtime_helpers import scenario_text, truth_bundle

    import rptcal.commands.emulate as E
    import rptcal.runtime.simulate  # noqa: F401
    sim = sys.modules["rptcal.runtime.simulate"]

    order = []
    monkeypatch.setattr(E, "import_ahead", lambda names: order.append(("ahead", list(names))))
    prepare, run_loop = sim.prepare_loop, sim.run_loop
    monkeypatch.setattr(sim, "prepare_loop", lambda *a, **k: order.append("prepare") or
                        prepare(*a, **k))
    monkeypatch.setattr(sim, "run_loop", lambda *a, **k: order.append("loop") or run_loop(*a, **k))
    scenario = tmp_path / "pump.toml"
    scenario.write_text(scenario_text("pump", duration=1.5, release_at=1.2))
    E.emulate(truth_bundle(tmp_path / "b", truth), scenario=scenario,
              output=tmp_path / "r.parquet", plant=ROOT / "datasets" / "plant.toml",
              progress=False)
    assert order[0] == "prepare" and order[2] == "loop"
    assert order[1][0] == "ahead" and "pyarrow.parquet" in order[1][1]
    assert (tmp_path / "r.parquet").is_file()
