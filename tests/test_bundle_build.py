"""``bundle build``: merging, versions, parents, concurrency, friction resolution, provenance."""

from __future__ import annotations

import importlib
import multiprocessing
import os
import re
import shutil
import stat
import threading
import traceback
from pathlib import Path

import numpy as np
import pytest
from test_bundle_helpers import (
    all_fragments,
    dtc_fragment,
    friction_emulator_fragment,
    friction_hydraulic_fragment,
    inertia_fragment,
    machine_table,
    tables_fragment,
    write_rig,
)

import rptcal.bundle as B
from rptcal.bundle.canonical import content_hash
from rptcal.bundle.schema import EXPECTED_GROUPS, rig_from_bundle
from rptcal.errors import BundleError, ConfigError, InputError
from rptcal.io.fragment import make_fragment, read_fragment, write_fragment
from rptcal.io.hdf5tree import Node, read_tree
from rptcal.provenance import file_sha256, git_revision
from rptcal.rig import Rig, load_rig

# rptcal.bundle.build is also the name of the public function, so take the module from importlib
build_mod = importlib.import_module("rptcal.bundle.build")


@pytest.fixture()
def setup(tmp_path):
    frags = all_fragments(tmp_path)
    rig = write_rig(tmp_path)
    return tmp_path, frags, rig


def test_complete_build(setup):
    tmp, frags, rig = setup
    res = B.build(frags, rig, "calib", tmp / "out")
    assert res.path == tmp / "out" / "calib-v0001.h5"
    assert res.summary() == {"path": str(res.path), "version": 1,
                             "content_sha256": res.content_sha256}
    assert res.report.complete and res.report.missing == []
    tree = read_tree(res.path)
    root = tree["/"].attrs
    assert root["schema"] == "rptcal.bundle" and root["schema_version"] == "1.0"
    assert root["name"] == "calib" and root["version"] == 1 and root["parent_sha256"] == ""
    assert root["content_sha256"] == content_hash(tree) == res.content_sha256
    # the checkout's revision (not compared with a fresh git_revision(): the lead may commit
    # meanwhile); creator_version carries its first 12 digits
    rev = root["git_revision"]
    assert re.fullmatch(r"([0-9a-f]{40}(-dirty)?)?", rev)
    assert (f"+g{rev[:12]}" in root["creator_version"]) if rev else True
    assert rev == "" or git_revision().split("-")[0] != ""   # built from this checkout
    assert root["created"].endswith("Z")
    assert set(EXPECTED_GROUPS) <= set(tree)
    # immutable: no write permission left on the file
    assert not stat.S_IMODE(res.path.stat().st_mode) & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)
    v = B.validate(res.path)
    assert v["valid"], v["errors"]


def test_versions_count_up_never_overwrite_and_chain(setup):
    tmp, frags, rig = setup
    out = tmp / "out"
    results = [B.build(frags, rig, "calib", out) for _ in range(3)]
    assert [r.version for r in results] == [1, 2, 3]
    assert [r.path.name for r in results] == ["calib-v0001.h5", "calib-v0002.h5",
                                              "calib-v0003.h5"]
    first_bytes = results[0].path.read_bytes()
    B.build(frags, rig, "calib", out)
    assert results[0].path.read_bytes() == first_bytes        # never rewritten
    hashes = [read_tree(p)["/"].attrs for p in sorted(out.glob("calib-v*.h5"))]
    assert hashes[0]["parent_sha256"] == ""
    for prev, cur in zip(hashes, hashes[1:], strict=False):
        assert cur["parent_sha256"] == prev["content_sha256"]
    # another name in the same folder starts its own chain
    other = B.build(frags, rig, "other", out)
    assert other.version == 1 and other.parent_sha256 == ""


def test_same_fragments_same_content_hash(setup, monkeypatch):
    tmp, frags, rig = setup
    # the code revision is content too: hold it fixed in case a commit lands between the builds
    monkeypatch.setattr(build_mod, "git_revision", lambda: "0" * 40)
    monkeypatch.setattr(build_mod, "creator_version", lambda: "0.1.0+g000000000000")
    a = B.build(frags, rig, "calib", tmp / "out")
    b = B.build(frags, rig, "calib", tmp / "out")
    ta, tb = read_tree(a.path), read_tree(b.path)
    assert a.content_sha256 != b.content_sha256                # version and parent differ
    exclude = ("created", "version", "parent_sha256")
    assert content_hash(ta, exclude=exclude) == content_hash(tb, exclude=exclude)


def test_version_taken_meanwhile_is_retried(setup, monkeypatch):
    # Another build links v0001 between our scan and our write: we must get v0002, chained to it.
    tmp, frags, rig = setup
    out = tmp / "out"
    competitor = B.build(frags, rig, "calib", tmp / "elsewhere").path
    real = build_mod.write_tree
    calls = []

    def racing_write(path, tree, force=False):
        if not calls:
            os.makedirs(out, exist_ok=True)
            shutil.copy(competitor, out / "calib-v0001.h5")
        calls.append(Path(path).name)
        return real(path, tree, force=force)

    monkeypatch.setattr(build_mod, "write_tree", racing_write)
    res = B.build(frags, rig, "calib", out)
    assert calls == ["calib-v0001.h5", "calib-v0002.h5"]
    assert res.version == 2
    assert res.parent_sha256 == read_tree(competitor)["/"].attrs["content_sha256"]
    assert (out / "calib-v0001.h5").read_bytes() == competitor.read_bytes()


def _build_many(args):
    frags, rig, out, n = args
    return [B.build(frags, rig, "calib", out).version for _ in range(n)]


def _check_chain(out: Path, n: int) -> None:
    files = sorted(out.glob("calib-v*.h5"))
    assert [f.name for f in files] == [f"calib-v{i:04d}.h5" for i in range(1, n + 1)]
    attrs = [read_tree(f)["/"].attrs for f in files]
    for i, a in enumerate(attrs):
        assert a["version"] == i + 1
        assert a["parent_sha256"] == (attrs[i - 1]["content_sha256"] if i else "")
    assert not list(out.glob(".*tmp*")), "temporary file left"


def test_concurrent_builds_threads(setup):
    tmp, frags, rig = setup
    out = tmp / "out"
    got: list[int] = []
    barrier = threading.Barrier(3)
    errors = []

    def work():
        barrier.wait()
        try:
            got.extend(_build_many((frags, rig, out, 3)))
        except Exception:  # pragma: no cover - reported below with its traceback
            errors.append(traceback.format_exc())

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert sorted(got) == list(range(1, 10))
    _check_chain(out, 9)


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="needs fork")
def test_concurrent_builds_processes(setup):
    tmp, frags, rig = setup
    out = tmp / "out"
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(2) as pool:
        lists = pool.map(_build_many, [(frags, rig, out, 4)] * 2)
    versions = sorted(v for lst in lists for v in lst)
    assert versions == list(range(1, 9))
    _check_chain(out, 8)


def test_conflicting_fragments_and_prefer(tmp_path):
    rig = write_rig(tmp_path)
    a = tables_fragment(tmp_path, "tab_a.h5", shift=0.0)
    b = tables_fragment(tmp_path, "tab_b.h5", shift=0.05)
    with pytest.raises(BundleError) as exc:
        B.build([a, b], rig, "calib", tmp_path / "out")
    msg = str(exc.value)
    assert "conflicting fragments" in msg and str(a) in msg and str(b) in msg
    assert "/tables/" in msg and "--prefer" in msg
    assert not (tmp_path / "out").exists() or not list((tmp_path / "out").iterdir())

    res = B.build([a, b], rig, "calib", tmp_path / "out", prefer=[b])
    ch = read_tree(res.path)["/tables/pump/runner1"].datasets["Ch"]
    np.testing.assert_array_equal(ch, read_fragment(b).groups["/tables/pump/runner1"]
                                  .datasets["Ch"])
    assert any("--prefer" in n for n in res.notes)
    res = B.build([a, b], rig, "calib", tmp_path / "out", prefer=[a])
    np.testing.assert_array_equal(read_tree(res.path)["/tables/pump/runner1"].datasets["Ch"],
                                  read_fragment(a).groups["/tables/pump/runner1"].datasets["Ch"])
    with pytest.raises(BundleError, match="both are given with --prefer"):
        B.build([a, b], rig, "calib", tmp_path / "out", prefer=[a, b])
    with pytest.raises(InputError, match="not one of the fragments"):
        B.build([a, b], rig, "calib", tmp_path / "out", prefer=[tmp_path / "zz.h5"])


def test_equal_values_and_disjoint_groups_merge(tmp_path):
    rig = write_rig(tmp_path)
    pump = tables_fragment(tmp_path, "pump.h5", modes=("pump",))
    turbine = tables_fragment(tmp_path, "turbine.h5", modes=("turbine",))
    twin = tmp_path / "pump_copy.h5"
    shutil.copy(pump, twin)
    res = B.build([pump, turbine, twin], rig, "calib", tmp_path / "out")
    tree = read_tree(res.path)
    assert {"/tables/pump/runner1", "/tables/turbine/runner2"} <= set(tree)
    prov = tree["/provenance"].datasets
    assert list(prov["role"]).count("fragment") == 2            # the copy is merged once


def test_fragment_outside_its_kind(tmp_path):
    rig = write_rig(tmp_path)
    src = tmp_path / "x.csv"
    src.write_text("a\n1\n")
    frag = make_fragment("inertia", {"/dtc/runner1": Node(attrs={"reference": "shaft"})}, [src])
    path = write_fragment(tmp_path / "bad.h5", frag)
    with pytest.raises(BundleError, match="may only hold groups under /inertia"):
        B.build([path], rig, "calib", tmp_path / "out")


def _emulator_group(tmp, frags, dtc_ref=None):
    rig = write_rig(tmp)
    if dtc_ref:
        frags = [*frags, dtc_fragment(tmp, dtc_ref)]
    res = B.build(frags, rig, "calib", tmp / "out")
    return read_tree(res.path), res


@pytest.mark.parametrize("ref, expected", [("shaft", "pmsm"), ("airgap", "drivetrain"),
                                           (None, "drivetrain")])
def test_drivetrain_and_eq9(tmp_path, ref, expected):
    frags = [friction_emulator_fragment(tmp_path, ("im",)),
             friction_emulator_fragment(tmp_path, ("pmsm",))]
    tree, res = _emulator_group(tmp_path, frags, ref)
    for r in (1, 2):
        node = tree[f"/friction/emulator/runner{r}"]
        w_im, t_im, a_im, b_im = machine_table("im", r)
        w_pm, t_pm, a_pm, b_pm = machine_table("pmsm", r)
        w = node.datasets["omega"]
        np.testing.assert_array_equal(w, np.union1d(w_im, w_pm))
        # both machine tables are eq. (10) lines sampled at ω > 0, and linear extrapolation
        # continues them, so the drivetrain table is exactly (α_im + α_pm)·ω + β_im + β_pm and the
        # least-squares α, β recover the sums (rounding only: 1e-12)
        np.testing.assert_allclose(node.datasets["tau"], (a_im + a_pm) * w + b_im + b_pm,
                                   rtol=1e-12)
        assert node.attrs["alpha"] == pytest.approx(a_im + a_pm, rel=1e-9)
        assert node.attrs["beta"] == pytest.approx(b_im + b_pm, rel=1e-9)
        assert node.attrs["n_plateaus"] == w_im.size + w_pm.size
        assert node.attrs["fit_offset"] == 0.0          # one direction of rotation: no offset
        assert node.attrs["eq9_friction"] == expected
        assert node.attrs["eq9_dtc_reference"] == (ref or "none")
        src = ("omega", "tau") if expected == "drivetrain" else ("omega_pmsm", "tau_pmsm")
        np.testing.assert_array_equal(node.datasets["omega_fb"], node.datasets[src[0]])
        np.testing.assert_array_equal(node.datasets["tau_fb"], node.datasets[src[1]])
    assert B.validate(res.path)["valid"]


def test_fragment_with_both_machines_keeps_its_drivetrain(tmp_path):
    tree, _ = _emulator_group(tmp_path, [friction_emulator_fragment(tmp_path, ("im", "pmsm"))],
                              "shaft")
    node = tree["/friction/emulator/runner1"]
    assert node.attrs["alpha"] == 0.02 and node.attrs["beta"] == 1.9   # as the fragment gave
    assert node.attrs["eq9_friction"] == "pmsm"


def test_one_machine_only_is_unresolved(tmp_path, capsys):
    tree, res = _emulator_group(tmp_path, [friction_emulator_fragment(tmp_path, ("im",))],
                                "shaft")
    node = tree["/friction/emulator/runner1"]
    assert "omega" not in node.datasets and "eq9_friction" not in node.attrs
    assert "omega_fb" not in node.datasets
    err = capsys.readouterr().err
    assert "only the IM friction table" in err and "not resolved" in err
    v = B.validate(res.path)
    assert v["valid"] and not v["complete"] and v["unresolved"]
    with pytest.raises(BundleError, match="incomplete"):
        B.build([friction_emulator_fragment(tmp_path, ("im",), name="again.h5")],
                write_rig(tmp_path), "calib", tmp_path / "out2", require_complete=True)
    assert not (tmp_path / "out2").exists()


def test_rig_round_trip(tmp_path):
    text = ("[machine]\nrunner_radius = 0.15\n[conduit]\nroughness = 1e-4\n"
            "friction_factor = \"colebrook\"\nwater_inertia = false\nminor_losses = {}\n"
            "[[conduit.segment]]\nlength = 8.0\ndiameter = 0.5\n"
            "[[conduit.segment]]\nlength = 4.5\ndiameter = 0.4\n"
            "[limits]\ntorque_max = 200.0\n")
    rig = write_rig(tmp_path, "two.toml", text)
    res = B.build([inertia_fragment(tmp_path)], rig, "calib", tmp_path / "out")
    tree = read_tree(res.path)
    assert rig_from_bundle(tree) == load_rig(rig)
    np.testing.assert_array_equal(tree["/rig/conduit"].datasets["segment_length"], [8.0, 4.5])
    np.testing.assert_array_equal(tree["/rig/conduit"].datasets["segment_diameter"], [0.5, 0.4])
    assert tree["/rig/conduit/minor_losses"].attrs == {}
    assert B.load(res.path).rig == load_rig(rig)
    default = B.build([inertia_fragment(tmp_path, "i2.h5")], write_rig(tmp_path), "d",
                      tmp_path / "out")
    assert read_tree(default.path)["/rig/conduit/minor_losses"].attrs == \
        dict(Rig().conduit.minor_losses)


def test_provenance_rows(setup):
    tmp, frags, rig = setup
    res = B.build(frags, rig, "calib", tmp / "out")
    cols = read_tree(res.path)["/provenance"].datasets
    rows = list(zip(*(list(cols[c]) for c in ("path", "sha256", "fragment", "command",
                                               "creator_version", "role", "kind")), strict=True))
    for f in frags:
        frag = read_fragment(f)
        own = [r for r in rows if r[5] == "fragment" and r[0] == str(f)]
        assert len(own) == 1
        assert own[0][1] == file_sha256(f) and own[0][2] == f.name
        assert own[0][3] == frag.command and own[0][6] == frag.kind
        assert own[0][4] == frag.attrs["creator_version"]
        for p in frag.provenance:                      # every input carried through
            assert (p.path, p.sha256, f.name, p.command) in [r[:4] for r in rows
                                                              if r[5] == "input"]
            assert p.sha256 == file_sha256(p.path)
    rig_rows = [r for r in rows if r[5] == "rig"]
    assert len(rig_rows) == 1 and rig_rows[0][0] == str(rig)
    assert rig_rows[0][1] == file_sha256(rig) and "bundle build" in rig_rows[0][3]


def test_physics_failure_writes_nothing(tmp_path):
    rig = write_rig(tmp_path)
    src = tmp_path / "x.csv"
    src.write_text("a\n1\n")
    frag = make_fragment("inertia", {"/inertia/emulator/runner1": Node(
        attrs={"J": -1.0, "J_std": 0.0, "n_tests": 2})}, [src])
    path = write_fragment(tmp_path / "neg.h5", frag)
    with pytest.raises(BundleError, match=r"/inertia/emulator/runner1: J = -1 kg·m² must be"):
        B.build([path], rig, "calib", tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_bad_inputs(tmp_path):
    rig = write_rig(tmp_path)
    frag = inertia_fragment(tmp_path)
    with pytest.raises(InputError, match="bundle name"):
        B.build([frag], rig, "a/b", tmp_path / "out")
    with pytest.raises(InputError, match="no fragment"):
        B.build([], rig, "calib", tmp_path / "out")
    with pytest.raises(InputError, match="missing.h5: file not found"):
        B.build([tmp_path / "missing.h5"], rig, "calib", tmp_path / "out")
    with pytest.raises(ConfigError, match="nope.toml: file not found"):
        B.build([frag], tmp_path / "nope.toml", "calib", tmp_path / "out")
    res = B.build([frag], rig, "calib", tmp_path / "out")
    with pytest.raises(BundleError, match="not an rptcal fragment"):
        B.build([res.path], rig, "calib", tmp_path / "out")


def test_modified_previous_version_blocks_chain(setup):
    import h5py

    tmp, frags, rig = setup
    res = B.build(frags, rig, "calib", tmp / "out")
    res.path.chmod(0o644)
    with h5py.File(res.path, "r+") as fh:
        fh["/inertia/emulator/runner1"].attrs["J"] = 2.0
    with pytest.raises(BundleError, match="previous version fails its content hash"):
        B.build(frags, rig, "calib", tmp / "out")
    assert sorted(p.name for p in (tmp / "out").iterdir()) == ["calib-v0001.h5"]


def test_incomplete_bundle_warns(tmp_path, capsys):
    res = B.build([inertia_fragment(tmp_path)], write_rig(tmp_path), "calib", tmp_path / "out")
    assert "stage groups absent" in capsys.readouterr().err
    v = B.validate(res.path)
    assert v["valid"] and not v["complete"]
    assert v["groups_present"] == [g for g in EXPECTED_GROUPS if g.startswith("/inertia/")]
    assert "/tables/pump/runner1" in v["groups_missing"]
    v = B.validate(res.path, require_complete=True)
    assert not v["valid"] and "incomplete" in v["error"]


def test_friction_hydraulic_and_inertia_values_pass_through(setup):
    tmp, frags, rig = setup
    tree = read_tree(B.build(frags, rig, "calib", tmp / "out").path)
    fh = read_fragment(frags[1]).groups["/friction/hydraulic/runner2"]
    assert tree["/friction/hydraulic/runner2"].attrs["alpha"] == fh.attrs["alpha"]
    np.testing.assert_array_equal(tree["/friction/hydraulic/runner2"].datasets["plateau_tau"],
                                  fh.datasets["plateau_tau"])
    assert friction_hydraulic_fragment  # (imported factory used by all_fragments)


def test_negative_drivetrain_fit_is_constrained(tmp_path, capsys):
    # Torque falling with speed gives α < 0 by least squares; the bundle keeps α, β ≥ 0 (SPEC §5)
    # with the constrained fit: α = 0 and β = the mean torque over the overlap (one direction,
    # no offset), here mean(1.9 - 0.004·ω) at ω = 20, 30, 40 = 1.9 - 0.004·30 = 1.78.
    src = tmp_path / "log.csv"
    src.write_text("t\n0\n")
    w = np.array([20.0, 30.0, 40.0])
    groups = {"/friction/emulator/runner1": Node(datasets={
        "omega_im": w, "tau_im": 1.0 - 0.002 * w, "omega_pmsm": w, "tau_pmsm": 0.9 - 0.002 * w})}
    frag = write_fragment(tmp_path / "neg.h5", make_fragment("friction", groups, [src]))
    res = B.build([frag], write_rig(tmp_path), "calib", tmp_path / "out")
    node = read_tree(res.path)["/friction/emulator/runner1"]
    assert node.attrs["alpha"] == 0.0
    assert node.attrs["beta"] == pytest.approx(1.78, rel=1e-12)
    assert "constrained to alpha, beta >= 0" in capsys.readouterr().err
