"""The package frame: CLI conventions, HDF5 trees, fragments, provenance and the integrator."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from rptcal import __version__
from rptcal.cli import app
from rptcal.errors import BundleError, InputError, OutputExistsError
from rptcal.integrator import integrate, rk4_step
from rptcal.io.fragment import make_fragment, read_fragment, write_fragment
from rptcal.io.hdf5tree import Node, read_tree, write_tree
from rptcal.provenance import file_sha256

runner = CliRunner()


def test_version_flag():
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0
    assert res.stdout.strip() == f"rptcal {__version__}"


def test_unknown_option_is_usage_error():
    res = runner.invoke(app, ["--no-such-option"])
    assert res.exit_code == 2


def test_every_command_has_help_with_example():
    import typer.main

    cmd = typer.main.get_command(app)

    def walk(group, prefix):
        for name, sub in getattr(group, "commands", {}).items():
            if hasattr(sub, "commands"):
                yield from walk(sub, [*prefix, name])
            else:
                yield [*prefix, name], sub

    for path, sub in walk(cmd, []):
        assert sub.help, f"{' '.join(path)} has no help text"
        assert "Example" in sub.help or "example" in sub.help, f"{' '.join(path)}: no example"


def test_sha256_known_value(tmp_path):
    p = tmp_path / "a.txt"
    p.write_bytes(b"abc")
    # SHA-256("abc") from FIPS 180-2, appendix B.1
    assert file_sha256(p) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"


def test_sha256_missing_file(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        file_sha256(tmp_path / "nope.csv")


def test_tree_round_trip(tmp_path):
    tree = {
        "/": Node(attrs={"name": "x", "version": 3, "flag": True}),
        "/a/b": Node(attrs={"alpha": 0.0257, "labels": ["p", "q"]},
                     datasets={"v": np.linspace(0, 1, 200), "s": np.array(["u", "vw"], dtype=object),
                               "m": np.arange(6.0).reshape(2, 3)}),
    }
    path = write_tree(tmp_path / "t.h5", tree)
    back = read_tree(path)
    assert back["/"].attrs["name"] == "x" and back["/"].attrs["version"] == 3
    assert back["/"].attrs["flag"] is True
    assert back["/a/b"].attrs["labels"] == ["p", "q"]
    np.testing.assert_array_equal(back["/a/b"].datasets["v"], tree["/a/b"].datasets["v"])
    np.testing.assert_array_equal(back["/a/b"].datasets["m"], tree["/a/b"].datasets["m"])
    assert list(back["/a/b"].datasets["s"]) == ["u", "vw"]
    with pytest.raises(OutputExistsError):
        write_tree(path, tree)


@settings(max_examples=30, deadline=None)
@given(values=st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=0,
                       max_size=100),
       # HDF5 variable-length strings cannot hold NUL, nor a lone surrogate (not encodable as
       # UTF-8, so not text a file could carry); no rptcal attribute ever does
       attr=st.one_of(st.integers(-2**40, 2**40), st.floats(allow_nan=False),
                      st.text(st.characters(exclude_characters="\x00", exclude_categories=("Cs",)),
                              max_size=20)))
def test_tree_round_trip_hypothesis(tmp_path_factory, values, attr):
    d = tmp_path_factory.mktemp("h")
    arr = np.array(values, dtype=float)
    write_tree(d / "t.h5", {"/g": Node(attrs={"x": attr}, datasets={"v": arr})})
    back = read_tree(d / "t.h5")["/g"]
    np.testing.assert_array_equal(back.datasets["v"], arr)
    assert back.attrs["x"] == attr


def test_truncated_hdf5_is_clean_error(tmp_path):
    path = write_tree(tmp_path / "t.h5", {"/g": Node(datasets={"v": np.arange(10_000.0)})})
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    with pytest.raises(InputError, match="not a readable HDF5 file"):
        read_tree(path)


def test_fragment_round_trip_and_provenance(tmp_path):
    src = tmp_path / "in.csv"
    src.write_text("t,omega1\n0,1\n")
    frag = make_fragment("friction", {"/friction/hydraulic/runner1": Node(attrs={"alpha": 0.02})},
                         [src], options={"setup": "hydraulic"})
    out = write_fragment(tmp_path / "f.h5", frag)
    back = read_fragment(out, kind="friction")
    assert back.group("/friction/hydraulic/runner1").attrs["alpha"] == 0.02
    assert back.options == {"setup": "hydraulic"}
    assert back.provenance[0].sha256 == file_sha256(src)
    assert back.provenance[0].fragment == "f.h5"
    with pytest.raises(BundleError, match="expected a 'tables' fragment"):
        read_fragment(out, kind="tables")
    with pytest.raises(BundleError, match="no group /dtc/runner1"):
        back.group("/dtc/runner1")


def test_not_a_fragment(tmp_path):
    write_tree(tmp_path / "x.h5", {"/": Node(attrs={"schema": "other"})})
    with pytest.raises(BundleError, match="not an rptcal fragment"):
        read_fragment(tmp_path / "x.h5")


def test_rk4_exponential_decay():
    # dx/dt = -x/τ has x(t) = exp(-t/τ); RK4's global error is O(dt^4): with dt = τ/100 the relative
    # error after one time constant is ~ (dt/τ)^4/120 ≈ 1e-10, so 1e-8 is a safe bound.
    tau = 0.5
    t = np.linspace(0.0, tau, 101)
    x = integrate(lambda _t, x: -x / tau, np.array([1.0]), t)
    assert math.isclose(x[-1, 0], math.exp(-1.0), rel_tol=1e-8)


def test_rk4_step_constant_acceleration_exact():
    # J·dω/dt = τ constant: RK4 integrates a polynomial of degree ≤ 4 exactly.
    J, tau = 1.46, 3.0
    x = rk4_step(lambda _t, x: np.array([tau / J]), 0.0, np.array([10.0]), 0.25)
    assert x[0] == pytest.approx(10.0 + tau / J * 0.25, rel=1e-14)


def test_json_emitter_handles_numpy_and_nan(capsys):
    from rptcal.cli import emit_json

    emit_json({"a": np.float64(1.5), "b": np.array([1, 2]), "c": float("nan"), "d": np.bool_(True)})
    # every summary also says what it wrote, what it warned about and its units
    assert json.loads(capsys.readouterr().out) == {"a": 1.5, "b": [1, 2], "c": None, "d": True,
                                                   "output": None, "warnings": [], "units": {}}
