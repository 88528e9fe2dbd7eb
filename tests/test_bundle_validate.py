"""``bundle validate`` and the loader: any change is caught, the physics checks of SPEC §5."""

from __future__ import annotations

import copy
import itertools
import shutil

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_bundle_helpers import all_fragments, write_rig

import rptcal.bundle as B
from rptcal.bundle.canonical import content_hash
from rptcal.bundle.schema import check_content, check_tree
from rptcal.errors import BundleError, InputError
from rptcal.io.hdf5tree import read_tree, write_tree


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bundle")
    res = B.build(all_fragments(tmp), write_rig(tmp), "calib", tmp / "out")
    return res.path, tmp


def _items(path):
    """Every attribute and every non-empty dataset of the file: (group, kind, name, size)."""
    out = []
    with h5py.File(path, "r") as fh:
        groups = [fh] + [fh[n] for n in _group_names(fh)]
        for g in groups:
            for a in g.attrs:
                out.append((g.name, "attr", a, 1))
            for n, obj in g.items():
                if isinstance(obj, h5py.Dataset) and obj.size:
                    out.append((g.name, "dataset", n, int(obj.size)))
    return out


def _group_names(fh):
    names = []
    fh.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Group) else None)
    return names


def _changed(v):
    """Another value of the same type: text + 'x', number changed, flag flipped."""
    if isinstance(v, bytes):
        return v.decode() + "x"
    if isinstance(v, str):
        return v + "x"
    if isinstance(v, np.bool_ | bool):
        return not bool(v)
    if isinstance(v, np.integer | int):
        return type(v)(v + 1)
    if isinstance(v, np.floating | float):
        return type(v)(0.0 if not np.isfinite(v) else v + max(1e-9 * abs(v), 1e-300) * 1e3)
    raise TypeError(type(v))


def _perturb(path, group, kind, name, k):
    with h5py.File(path, "r+") as fh:
        g = fh[group]
        if kind == "attr":
            v = g.attrs[name]
            if isinstance(v, np.ndarray):
                arr = v.copy()
                flat = arr.reshape(-1)
                if arr.dtype.kind == "O":
                    flat[k % flat.size] = _changed(flat[k % flat.size])
                    g.attrs[name] = np.array([str(x) if not isinstance(x, bytes) else x.decode()
                                              for x in flat],
                                             dtype=h5py.string_dtype()).reshape(arr.shape)
                else:
                    flat[k % flat.size] = _changed(flat[k % flat.size])
                    g.attrs[name] = arr
            else:
                g.attrs[name] = _changed(v)
        else:
            ds = g[name]
            idx = np.unravel_index(k % ds.size, ds.shape) if ds.shape else ()
            ds[idx] = _changed(ds[idx])


_counter = itertools.count()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_single_change_fails_validation(built, data):
    path, tmp = built
    item = data.draw(st.sampled_from(_items(path)))
    group, kind, name, size = item
    k = data.draw(st.integers(0, size - 1))
    copy_path = tmp / f"perturbed_{next(_counter)}.h5"
    shutil.copy(path, copy_path)
    copy_path.chmod(0o644)
    _perturb(copy_path, group, kind, name, k)
    v = B.validate(copy_path)
    assert not v["valid"], (item, k)
    assert not v["hash_ok"]
    with pytest.raises(BundleError, match="content hash mismatch|content_sha256|"
                       "not an rptcal bundle|schema version"):
        B.load(copy_path)
    copy_path.unlink()


def test_load_api(built):
    path, _ = built
    b = B.load(path)
    assert b.path == path and b.name == "calib" and b.version == 1
    assert b.attrs["content_sha256"] == b.content_sha256 == content_hash(b.tree)
    assert b.parent_sha256 == ""
    assert b.has("/dtc/runner1") and b.has("dtc/runner1/") and not b.has("/dtc/runner3")
    assert b.group("/inertia/emulator/runner2").attrs["J"] == 1.46
    with pytest.raises(BundleError, match="no group /dtc/runner3"):
        b.group("/dtc/runner3")
    assert b.rig.machine.runner_radius == 0.138
    assert {r.fragment for r in b.provenance} >= {"tables.h5", "dtc_shaft.h5"}


def _rewrite(tmp, path, edit, name):
    """A copy of the bundle with ``edit(tree)`` applied and the hash recomputed."""
    tree = read_tree(path)
    edit(tree)
    tree["/"].attrs["content_sha256"] = content_hash(tree)
    return write_tree(tmp / name, tree)


def test_load_refuses_schema_and_version(built):
    path, tmp = built
    p = _rewrite(tmp, path, lambda t: t["/"].attrs.update(schema_version="2.0"), "v2.h5")
    with pytest.raises(BundleError, match=r"schema version '2.0' is not supported"):
        B.load(p)
    assert not B.validate(p)["valid"]
    p = _rewrite(tmp, path, lambda t: t["/"].attrs.update(schema="other"), "other.h5")
    with pytest.raises(BundleError, match="not an rptcal bundle"):
        B.load(p)
    p = _rewrite(tmp, path, lambda t: t["/"].attrs.update(schema_version="1.7"), "v17.h5")
    assert B.load(p).version == 1                      # a minor version is readable
    with pytest.raises(InputError, match="file not found"):
        B.load(tmp / "none.h5")
    (tmp / "junk.h5").write_bytes(b"not hdf5")
    with pytest.raises(InputError, match="not a readable HDF5 file"):
        B.load(tmp / "junk.h5")


def test_load_refuses_physics_even_with_good_hash(built):
    path, tmp = built
    p = _rewrite(tmp, path, lambda t: t["/inertia/hydraulic/runner1"].attrs.update(J=0.0),
                 "j0.h5")
    with pytest.raises(BundleError, match=r"/inertia/hydraulic/runner1: J = 0 kg·m² must be"):
        B.load(p)
    assert B.load(p, check=False).version == 1
    v = B.validate(p)
    assert v["hash_ok"] and not v["valid"]


def test_dataset_attribute_is_foreign(built):
    path, tmp = built
    p = tmp / "foreign.h5"
    shutil.copy(path, p)
    p.chmod(0o644)
    with h5py.File(p, "r+") as fh:
        fh["/tables/pump/runner1/Ch"].attrs["note"] = "x"
    v = B.validate(p)
    assert v["hash_ok"] and not v["valid"]
    assert "dataset attributes are not part of a bundle" in v["error"]


# --------------------------------------------------------------------------------------------------
# physics and layout checks on trees
# --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def good_tree(built):
    return read_tree(built[0])


def _set(group, kind, name, value):
    def edit(t):
        (t[group].attrs if kind == "attr" else t[group].datasets)[name] = value
    return edit


def _setitem(group, name, index, value):
    def edit(t):
        a = np.array(t[group].datasets[name], dtype=float)
        a[index] = value
        t[group].datasets[name] = a
    return edit


def _drop(group, kind, name):
    def edit(t):
        del (t[group].attrs if kind == "attr" else t[group].datasets)[name]
    return edit


TP = "/tables/pump/runner1"
FE = "/friction/emulator/runner1"
CASES = [
    (_setitem(TP, "lambda", 3, 0.1), r"'lambda' is not strictly increasing at \[3\]"),
    (_setitem(TP, "zeta", 1, 0.8), r"'zeta' is not strictly increasing at \[1\]"),
    (_setitem(TP, "lambda", 0, np.nan), r"'lambda'\[0\] = nan is not finite"),
    (_setitem(TP, "eta", (1, 2), 1.02), r"'eta'\[1, 2\] = 1.02 is outside 0 < η ≤ 1"),
    (_setitem(TP, "eta", (0, 0), 0.0), r"'eta'\[0, 0\] = 0 is outside 0 < η ≤ 1"),
    (_setitem(TP, "Ch", (0, 0), np.inf), r"'Ch'\[0, 0\] = inf is infinite"),
    (_setitem(TP, "Ch", 1, np.nan), r"'Ch' has no finite value on line \[1\]"),
    (_set(TP, "ds", "Ch", np.zeros((3, 7))), r"'Ch' has shape \(3, 7\), expected"),
    (_set(TP, "ds", "lambda_min", np.array([0.5, 0.6])), r"'lambda_min' has shape \(2,\)"),
    (_setitem(TP, "lambda_max", 0, 0.4), r"lambda_min\[0\] = 0.5 > lambda_max\[0\] = 0.4"),
    (_setitem(TP, "lambda_max", 2, 3.5), r"lie outside the lambda grid"),
    (_drop(TP, "ds", "eta"), r"missing dataset\(s\) eta"),
    (_set("/friction/hydraulic/runner1", "attr", "alpha", -0.01), r"alpha = -0.01 must be"),
    (_set("/friction/hydraulic/runner2", "attr", "beta", np.nan), r"beta = nan must be"),
    (_drop("/friction/hydraulic/runner2", "attr", "beta_std"), r"missing attribute 'beta_std'"),
    (_set(FE, "attr", "beta_im", -1.0), r"beta_im = -1 must be finite and ≥ 0"),
    (_setitem(FE, "omega_pmsm", 2, 1.0), r"'omega_pmsm' is not strictly increasing"),
    (_setitem(FE, "tau_im", 0, np.nan), r"'tau_im'\[0\] = nan is not finite"),
    (_drop(FE, "ds", "tau"), r"'omega' and 'tau' must come together"),
    (_set(FE, "attr", "eq9_friction", "drivetrain"), r"DTC reference of runner1 is 'shaft'"),
    (_set(FE, "attr", "eq9_friction", "both"), r"eq9_friction = 'both', expected one of"),
    (_setitem(FE, "tau_fb", 1, 5.0), r"'tau_fb' differs from 'tau_pmsm'"),
    (_set("/dtc/runner1", "attr", "reference", "rotor"), r"reference = 'rotor', expected"),
    (_set("/inertia/emulator/runner1", "attr", "J", -2.0), r"J = -2 kg·m² must be finite"),
    (_set("/inertia/emulator/runner1", "attr", "n_tests", 0), r"n_tests = 0 must be a whole"),
    (_set("/inertia/emulator/runner2", "attr", "J_std", -0.1), r"J_std = -0.1 must be"),
    (_setitem("/dtc/runner2", "tau_setpoint", (2, 1), np.nan),
     r"'tau_setpoint'\[2, 1\] = nan is not finite"),
    (_set("/dtc/runner2", "ds", "tau_setpoint", np.zeros((4, 4))),
     r"'tau_setpoint' has shape \(4, 4\), expected \(n_tau_target, n_omega\) = \(5, 4\)"),
    (_setitem("/dtc/runner2", "omega", 1, 20.0), r"'omega' is not strictly increasing"),
    (_set("/rig/machine", "attr", "rho", 10.0), r"/rig: 'machine.rho' = 10.0 is out of range"),
    (_set("/rig/conduit", "attr", "typo", 1.0), r"unknown key 'conduit.typo'"),
    (_set("/provenance", "ds", "sha256", np.array(["x"] * 13, dtype=object)),
     r"/provenance: row 1: sha256 'x' is not 64 hex digits"),
]


@pytest.mark.parametrize("edit, message", CASES)
def test_physics_and_layout_checks(good_tree, edit, message):
    assert check_tree(good_tree).errors == []
    tree = copy.deepcopy(good_tree)
    edit(tree)
    errors = check_content(tree).errors
    assert errors, message
    assert any(__import__("re").search(message, e) for e in errors), errors


def test_error_map_may_hold_nan_but_not_inf(good_tree):
    tree = copy.deepcopy(good_tree)
    _setitem("/dtc/runner1", "error", (0, 0), np.nan)(tree)
    assert check_content(tree).errors == []         # an unmeasured point of the error map
    _setitem("/dtc/runner1", "error", (0, 1), np.inf)(tree)
    assert any("'error'[0, 1] = inf is infinite" in e for e in check_content(tree).errors)


@pytest.mark.parametrize("attrs, message", [
    ({"version": 0}, "'version' = 0 must be a whole number"),
    ({"version": 2}, "version 2 with parent_sha256 'empty'"),
    ({"parent_sha256": "abc"}, "'parent_sha256' = 'abc' must be"),
    ({"content_sha256": "zz"}, "'content_sha256' = 'zz' is not 64 hex digits"),
    ({"name": ""}, "root attribute 'name' missing"),
])
def test_root_checks(good_tree, attrs, message):
    tree = copy.deepcopy(good_tree)
    tree["/"].attrs.update(attrs)
    assert any(message in e for e in check_tree(tree).errors)


def test_unknown_groups_warn(good_tree):
    from rptcal.io.hdf5tree import Node

    tree = copy.deepcopy(good_tree)
    tree["/extras"] = Node(attrs={"a": 1})
    tree["/tables/axial"] = Node()
    tree["/inertia/hydraulic/runner1/tests"] = Node(attrs={"n": 3})   # a stage's own subgroup
    rep = check_content(tree)
    assert rep.errors == []
    assert any(w.startswith("/extras: unknown group") for w in rep.warnings)
    assert any(w.startswith("/tables/axial: unknown group") for w in rep.warnings)
    assert not any("runner1/tests" in w for w in rep.warnings)


@pytest.mark.parametrize("n_tests", [1, np.int64(1)])
def test_inertia_of_a_single_test_may_have_no_spread(good_tree, n_tests):
    # identify-inertia writes J_std = NaN for one coast-down (no sample standard deviation)
    tree = copy.deepcopy(good_tree)
    tree["/inertia/hydraulic/runner1"].attrs.update(J_std=np.nan, n_tests=n_tests)
    assert check_content(tree).errors == []


def test_inertia_of_several_tests_needs_a_spread(good_tree):
    tree = copy.deepcopy(good_tree)
    tree["/inertia/emulator/runner2"].attrs.update(J_std=np.nan, n_tests=3)
    errors = check_content(tree).errors
    assert errors == ["/inertia/emulator/runner2: J_std = nan with n_tests = 3: the spread of 3 "
                      "tests must be finite and ≥ 0 (NaN only for a single test)"]
    tree["/inertia/emulator/runner2"].attrs.update(J_std=-0.1, n_tests=1)  # NaN, not negative
    assert any("J_std = -0.1 must be finite and ≥ 0" in e for e in check_content(tree).errors)


def test_single_test_inertia_fragment_builds_a_valid_bundle(tmp_path, datasets_dir):
    # end to end: a real one-test identify-inertia fragment (J_std NaN) passes build + validate
    from rptcal.commands.fit_friction import fit_friction
    from rptcal.commands.identify_inertia import identify_inertia

    friction = tmp_path / "friction.h5"
    fit_friction([datasets_dir / "friction_hydraulic.parquet"], setup="hydraulic",
                 output=friction)
    inertia = tmp_path / "inertia.h5"
    summary = identify_inertia([datasets_dir / "coastdown_hydraulic_1.parquet"],
                               friction=[friction], setup="hydraulic", output=inertia)
    assert summary["runner1"]["n_tests"] == 1 and np.isnan(summary["runner1"]["J_std"])
    res = B.build([friction, inertia], write_rig(tmp_path), "one", tmp_path / "out")
    assert B.validate(res.path)["valid"]
