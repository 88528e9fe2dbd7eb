"""``rptcal bundle …`` on the command line: exit codes, error lines, ``--json``."""

from __future__ import annotations

import json
import shutil

import h5py
import pytest
from test_bundle_helpers import all_fragments, tables_fragment, write_rig
from typer.testing import CliRunner

from rptcal.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli")
    return tmp, all_fragments(tmp), write_rig(tmp)


def _build(tmp, frags, rig, out="out", *extra):
    return runner.invoke(app, ["bundle", "build", *map(str, frags), "--rig", str(rig),
                               "--name", "calib", "-o", str(tmp / out), *extra])


def test_build_json_and_versions(files):
    tmp, frags, rig = files
    res = _build(tmp, frags, rig, "o1", "--json")
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert set(summary) == {"path", "version", "content_sha256", "output", "warnings", "units"}
    assert summary["output"] == summary["path"] and summary["units"]["version"] == "1"
    assert summary["version"] == 1 and summary["path"].endswith("calib-v0001.h5")
    assert "wrote" in res.stderr
    res2 = _build(tmp, frags, rig, "o1", "--json")
    assert json.loads(res2.stdout)["version"] == 2
    plain = _build(tmp, frags, rig, "o1")
    assert plain.exit_code == 0 and plain.stdout == ""          # human output on stderr only


def test_build_errors(files):
    tmp, frags, rig = files
    res = _build(tmp, [tmp / "missing.h5"], rig, "o2")
    assert res.exit_code == 1
    assert res.stderr.strip().splitlines()[-1] == f"error: {tmp / 'missing.h5'}: file not found"
    assert not (tmp / "o2").exists()
    a = tables_fragment(tmp, "cli_a.h5")
    b = tables_fragment(tmp, "cli_b.h5", shift=0.5)
    res = _build(tmp, [a, b], rig, "o3")
    assert res.exit_code == 1
    line = res.stderr.strip().splitlines()[-1]
    assert line.startswith(f"error: conflicting fragments: {a} and {b} both set dataset ")
    assert "in /tables/pump/runner1 to different values" in line
    assert not (tmp / "o3").exists() or not any((tmp / "o3").iterdir())
    res = _build(tmp, [a, b], rig, "o3", "--prefer", str(b), "--json")
    assert res.exit_code == 0 and json.loads(res.stdout)["version"] == 1
    res = runner.invoke(app, ["bundle", "build", str(a), "--rig", str(rig), "-o", str(tmp)])
    assert res.exit_code == 2                                   # --name missing
    res = _build(tmp, [a], rig, "o4", "--require-complete")
    assert res.exit_code == 1 and "incomplete (--require-complete)" in res.stderr


def test_validate_inspect_diff_export(files):
    tmp, frags, rig = files
    path = json.loads(_build(tmp, frags, rig, "o5", "--json").stdout)["path"]
    res = runner.invoke(app, ["bundle", "validate", path, "--json"])
    assert res.exit_code == 0
    v = json.loads(res.stdout)
    assert v["valid"] and v["complete"] and v["hash_ok"]
    res = runner.invoke(app, ["bundle", "inspect", path, "--json"])
    assert res.exit_code == 0
    s = json.loads(res.stdout)
    assert s["groups"]["/friction/hydraulic/runner1"]["parameters"]["alpha"] == \
        {"value": 2.57e-2, "std": 1e-4}
    assert "alpha = 0.0257 ± 0.0001" in res.stderr
    path2 = json.loads(_build(tmp, frags, rig, "o5", "--json").stdout)["path"]
    res = runner.invoke(app, ["bundle", "diff", path, path2, "--json"])
    assert res.exit_code == 0
    d = json.loads(res.stdout)
    assert d["bundle"]["version"] == {"old": 1, "new": 2}
    out = tmp / "x.mat"
    res = runner.invoke(app, ["bundle", "export", path, "--format", "mat", "-o", str(out),
                              "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout)["format"] == "mat" and out.exists()
    res = runner.invoke(app, ["bundle", "export", path, "--format", "mat", "-o", str(out)])
    assert res.exit_code == 1
    assert res.stderr.strip() == f"error: {out}: output exists (use --force to overwrite)"
    res = runner.invoke(app, ["bundle", "export", path, "--format", "mat", "-o", str(out),
                              "--force"])
    assert res.exit_code == 0
    res = runner.invoke(app, ["bundle", "export", path, "--format", "xls", "-o", str(out)])
    assert res.exit_code == 2


def test_validate_tampered_exit_1(files):
    tmp, frags, rig = files
    path = json.loads(_build(tmp, frags, rig, "o6", "--json").stdout)["path"]
    bad = tmp / "tampered.h5"
    shutil.copy(path, bad)
    bad.chmod(0o644)
    with h5py.File(bad, "r+") as fh:
        fh["/friction/hydraulic/runner1"].attrs["alpha"] = 0.03
    res = runner.invoke(app, ["bundle", "validate", str(bad), "--json"])
    assert res.exit_code == 1
    assert json.loads(res.stdout)["valid"] is False           # the report is still printed
    line = res.stderr.strip().splitlines()[-1]
    assert line.startswith(f"error: {bad}: content hash mismatch (stored ")
    assert line.endswith("the file was modified after it was written")
    res = runner.invoke(app, ["bundle", "validate", str(tmp / "none.h5")])
    assert res.exit_code == 1 and res.stderr.strip() == f"error: {tmp / 'none.h5'}: file not found"
    res = runner.invoke(app, ["bundle", "inspect", str(frags[0])])
    assert res.exit_code == 1 and "not an rptcal bundle (schema 'rptcal.fragment'" in res.stderr
    res = runner.invoke(app, ["bundle", "validate"])
    assert res.exit_code == 2


def test_help_has_examples():
    for cmd in ("build", "inspect", "validate", "diff", "export"):
        res = runner.invoke(app, ["bundle", cmd, "--help"])
        assert res.exit_code == 0 and "Example: rptcal bundle" in " ".join(res.stdout.split())
