"""``bundle diff`` and ``bundle export`` (.mat for Simulink, JSON for scripts)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io
from test_bundle_helpers import (
    all_fragments,
    dtc_fragment,
    friction_emulator_fragment,
    friction_hydraulic_fragment,
    inertia_fragment,
    tables_fragment,
    write_rig,
)

import rptcal.bundle as B
from rptcal.bundle.export import hold_line_ends
from rptcal.errors import BundleError, InputError, OutputExistsError
from rptcal.io.hdf5tree import read_tree


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("exp")
    res = B.build(all_fragments(tmp), write_rig(tmp), "calib", tmp / "out")
    return res.path, tmp


def test_diff_reports_changed_alpha(tmp_path):
    rig = write_rig(tmp_path)
    common = [tables_fragment(tmp_path), inertia_fragment(tmp_path)]
    old = friction_hydraulic_fragment(tmp_path, "f_old.h5", alpha=(2.57e-2, 3.07e-2))
    new = friction_hydraulic_fragment(tmp_path, "f_new.h5", alpha=(2.83e-2, 3.07e-2))
    a = B.build([*common, old], rig, "calib", tmp_path / "out").path
    b = B.build([*common, new], rig, "calib", tmp_path / "out").path
    d = B.diff(a, b)
    assert not d["identical"] and not d["same_content"]
    assert d["bundle"]["version"] == {"old": 1, "new": 2}
    alpha = [p for p in d["parameters"] if p["name"] == "alpha"]
    assert len(alpha) == 1
    p = alpha[0]
    assert p["group"] == "/friction/hydraulic/runner1"
    assert (p["old"], p["new"]) == (2.57e-2, 2.83e-2)
    # (0.0283 − 0.0257)/0.0257 = 0.10117 (hand value; float rounding only)
    assert p["rel_change"] == pytest.approx(0.0026 / 0.0257, rel=1e-9)
    assert p["abs_change"] == pytest.approx(0.0026, rel=1e-9)
    # the plateau torques moved with α: runner 1's largest change is at ω = 40 rad/s, 0.0026·40
    t = [e for e in d["tables"] if e["name"] == "plateau_tau"]
    assert len(t) == 1 and t[0]["group"] == "/friction/hydraulic/runner1"
    assert t[0]["max_abs_change"] == pytest.approx(0.0026 * 40.0, rel=1e-9)
    assert t[0]["at"] == [3] and t[0]["n_changed"] == 4
    assert {r["path"] for r in d["provenance"]["added"]} >= {str(new)}
    assert {r["path"] for r in d["provenance"]["removed"]} >= {str(old)}


def test_diff_tables_order_shape_and_nan(tmp_path):
    rig = write_rig(tmp_path)
    a = B.build([tables_fragment(tmp_path, "ta.h5", shift=0.0), dtc_fragment(tmp_path)], rig,
                "calib", tmp_path / "out").path
    b = B.build([tables_fragment(tmp_path, "tb.h5", shift=0.02),
                 friction_emulator_fragment(tmp_path, ("im",))], rig, "calib",
                tmp_path / "out").path
    d = B.diff(a, b)
    ch = [e for e in d["tables"] if e["name"] == "Ch"]
    assert len(ch) == 4                                    # 2 modes × 2 runners, all shifted
    for e in ch:
        assert e["max_abs_change"] == pytest.approx(0.02, rel=1e-9)
        assert e["n_became_nan"] == 0 and not e["shape_changed"]
    assert "/dtc/runner1" in d["removed"] and "/friction/emulator/runner1" in d["added"]
    changes = [e["max_abs_change"] for e in d["tables"] if e["max_abs_change"] is not None]
    assert changes == sorted(changes, reverse=True)
    same = B.diff(a, a)
    assert same["identical"] and same["parameters"] == [] and same["tables"] == []


def test_diff_shape_change(tmp_path):
    from rptcal.bundle.diff import diff_trees
    from rptcal.io.hdf5tree import Node

    a = {"/": Node(), "/dtc/runner1": Node(datasets={"omega": np.array([1.0, 2.0])})}
    b = {"/": Node(), "/dtc/runner1": Node(datasets={"omega": np.array([1.0, 2.0, 3.0])})}
    d = diff_trees(a, b)
    assert d["tables"][0]["shape_changed"] and d["tables"][0]["shape_new"] == [3]
    c = {"/": Node(), "/dtc/runner1": Node(datasets={"omega": np.array([1.0, np.nan])})}
    e = diff_trees(a, c)["tables"][0]
    assert e["n_became_nan"] == 1 and e["n_changed"] == 1


def test_mat_export_reproduces_tables(built):
    path, tmp = built
    out = tmp / "calib.mat"
    s = B.export(path, out, "mat")
    assert s["path"] == str(out) and s["format"] == "mat"
    m = scipy.io.loadmat(out, simplify_cells=True)
    tree = read_tree(path)
    for mode in ("pump", "turbine"):
        for r in ("runner1", "runner2"):
            node = tree[f"/tables/{mode}/{r}"]
            got = m["tables"][mode][r]
            for name in ("lambda", "zeta", "Ch", "eta", "lambda_min", "lambda_max"):
                np.testing.assert_array_equal(np.atleast_1d(got[name]), node.datasets[name])
            assert got["Ch"].shape == (node.datasets["zeta"].size, node.datasets["lambda"].size)
            assert "Breakpoints 1 = zeta" in got["layout"]
            filled = got["Ch_filled"]
            assert np.isfinite(filled).all()
            fin = np.isfinite(node.datasets["Ch"])
            np.testing.assert_array_equal(filled[fin], node.datasets["Ch"][fin])
    dtc = m["dtc"]["runner1"]
    np.testing.assert_array_equal(dtc["tau_setpoint"],
                                  tree["/dtc/runner1"].datasets["tau_setpoint"])
    assert "Breakpoints 1 = tau_target" in dtc["layout"] and dtc["reference"] == "shaft"
    fe = m["friction"]["emulator"]["runner1"]
    np.testing.assert_array_equal(fe["tau_fb"], tree["/friction/emulator/runner1"]
                                  .datasets["tau_fb"])
    assert fe["eq9_friction"] == "pmsm"
    assert m["inertia"]["emulator"]["runner2"]["J"] == 1.46
    assert m["rig"]["machine"]["runner_radius"] == 0.138
    assert m["rig"]["conduit"]["minor_losses"]["cfd_domain"] == 5.21
    assert m["bundle"]["content_sha256"] == tree["/"].attrs["content_sha256"]
    prov = m["provenance"]
    assert len(prov["path"]) == tree["/provenance"].datasets["path"].size
    assert list(prov["sha256"]) == list(tree["/provenance"].datasets["sha256"])


def test_hold_line_ends_by_hand():
    lam = np.array([1.0, 2.0, 3.0, 4.0])
    t = np.array([[np.nan, 2.0, 4.0, np.nan],
                  [1.0, np.nan, 3.0, 5.0]])
    f = hold_line_ends(t, lam)
    # issue #15: one NaN-fill rule for the runtime and the export, the runtime's — each line
    # continued linearly beyond its measured range (line 0: slope 2 → 0 and 6); line 1: the gap
    # at λ = 2 interpolated between 1 and 3
    np.testing.assert_array_equal(f, [[0.0, 2.0, 4.0, 6.0], [1.0, 2.0, 3.0, 5.0]])
    with pytest.raises(BundleError, match=r"line \[0\] has no finite value"):
        hold_line_ends(np.full((1, 4), np.nan), lam)


def test_json_export(built):
    path, tmp = built
    out = tmp / "calib.json"
    B.export(path, out)                                  # format from the suffix
    j = json.loads(out.read_text())
    tree = read_tree(path)
    ch = tree["/tables/pump/runner1"].datasets["Ch"]
    got = np.array([[np.nan if v is None else v for v in row]
                    for row in j["tables"]["pump"]["runner1"]["Ch"]])
    np.testing.assert_array_equal(got, ch)
    assert any(v is None for row in j["tables"]["pump"]["runner1"]["Ch"] for v in row)
    assert j["friction"]["hydraulic"]["runner2"]["beta"] == 3.59
    assert j["bundle"]["version"] == 1 and j["bundle"]["source"] == str(path)
    assert j["provenance"][-1]["role"] == "rig"
    # strict JSON: no NaN/Infinity literals anywhere
    json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"JSON holds {c}"))


def test_export_refuses_overwrite_and_bad_format(built):
    path, tmp = built
    out = tmp / "once.mat"
    B.export(path, out)
    before = out.read_bytes()
    with pytest.raises(OutputExistsError, match="once.mat: output exists"):
        B.export(path, out)
    assert out.read_bytes() == before
    B.export(path, out, force=True)
    with pytest.raises(InputError, match="cannot tell the export format"):
        B.export(path, tmp / "x.txt")
    with pytest.raises(InputError, match="--format 'csv'"):
        B.export(path, tmp / "x.csv", "csv")
    assert not (tmp / "x.txt").exists() and not (tmp / "x.csv").exists()


def test_export_refuses_invalid_bundle(built):
    import shutil

    import h5py

    path, tmp = built
    bad = tmp / "bad.h5"
    shutil.copy(path, bad)
    bad.chmod(0o644)
    with h5py.File(bad, "r+") as fh:
        fh["/inertia/emulator/runner1"].attrs["J"] = 9.0
    with pytest.raises(BundleError, match="content hash mismatch"):
        B.export(bad, tmp / "bad.mat")
    assert not (tmp / "bad.mat").exists()
