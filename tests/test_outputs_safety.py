"""Nothing lost, nothing misleading (issue #14, reliability): no command writes over its inputs,
``--force`` on a folder replaces only an earlier output of the same command, a bundle version is
never replaced, suffixes match what is written, clear errors instead of "internal error", SIGINT
and stale temporary files, and ``bundle validate --chain``.

Every refusal is checked the same way: exit code 1, exactly one ``error:`` line, no traceback,
and the input (hashed) or the foreign files untouched.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from test_bundle_helpers import all_fragments, friction_hydraulic_fragment, tables_fragment, write_rig
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.commands.outputs import MARKER

ROOT = Path(__file__).resolve().parents[1]

SCENARIO = """mode = "pump"
fallhead = 1.0
duration = 1.0
dt = 0.001
[[profile]]
t = 0.0
omega1 = 50.0
omega2 = 50.0
"""


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def refused(res, *fragments: str) -> str:
    """Assert a clean refusal (exit 1, one ``error:`` line, no traceback); return the line."""
    assert res.exit_code == 1, (res.exit_code, res.output)
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, res.stderr
    assert "Traceback" not in res.output and "internal error" not in res.stderr, res.stderr
    for f in fragments:
        assert f in errors[0], errors[0]
    return errors[0]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A small bundle version ``bundles/calib-v0001.h5`` built from the helpers' fragments."""
    tmp = tmp_path_factory.mktemp("safety")
    frags, rig = all_fragments(tmp), write_rig(tmp)
    res = invoke("bundle", "build", *frags, "--rig", rig, "--name", "calib", "-o",
                 tmp / "bundles")
    assert res.exit_code == 0, res.stderr
    return tmp, frags, rig, tmp / "bundles" / "calib-v0001.h5"


@pytest.fixture()
def bundle(built, tmp_path):
    """A private copy of the bundle (a test may try to destroy it)."""
    dst = tmp_path / "B.h5"
    shutil.copyfile(built[3], dst)
    return dst


# --- 1. no command writes over any of its inputs ------------------------------------------------

def test_emulate_refuses_to_write_its_run_over_the_bundle(bundle, tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text(SCENARIO)
    before = sha(bundle)
    res = invoke("emulate", bundle, "--scenario", scen, "-o", bundle, "--force")
    assert refused(res) == f"error: {bundle}: is an input of this command; choose another output"
    assert sha(bundle) == before
    res = invoke("emulate", bundle, "--scenario", scen, "-o", tmp_path / "r.csv",
                 "--plot", scen, "--force")
    refused(res)
    assert scen.read_text() == SCENARIO


def test_bundle_export_refuses_to_write_over_its_bundle(bundle):
    before = sha(bundle)
    res = invoke("bundle", "export", bundle, "--format", "mat", "-o", bundle, "--force")
    refused(res, f"{bundle}: is an input of this command; choose another output")
    assert sha(bundle) == before


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_an_input_reached_through_a_link_is_refused(bundle, tmp_path, link):
    alias = tmp_path / "alias.mat"
    (os.symlink if link == "symlink" else os.link)(bundle, alias)
    before = sha(bundle)
    res = invoke("bundle", "export", bundle, "--format", "mat", "-o", alias, "--force")
    refused(res, f"{alias}: is an input of this command")
    assert sha(bundle) == before and alias.exists()


def test_stage_commands_refuse_to_write_over_their_inputs(built, tmp_path):
    _, frags, rig, _ = built
    log = tmp_path / "log.csv"
    log.write_text("t,omega1,tau1\n0,1,1\n")
    fric = tmp_path / "fric.h5"
    shutil.copyfile(frags[1], fric)
    cases = [
        ("fit-friction", log, "--setup", "hydraulic", "-o", log),
        ("calibrate-dtc", log, "-o", log),
        ("identify-inertia", log, "--friction", fric, "--setup", "hydraulic", "-o", fric),
        ("build-tables", log, "--rig", rig, "-o", rig),
        ("fit-friction", log, "--setup", "hydraulic", "-o", tmp_path / "f.h5", "--plot", log),
    ]
    hashes = {p: sha(p) for p in (log, fric, rig)}
    for args in cases:
        refused(invoke(*args, "--force"), "is an input of this command; choose another output")
    assert {p: sha(p) for p in hashes} == hashes


def test_a_bundle_version_is_never_replaced(built, tmp_path):
    version = tmp_path / "calib-v0003.h5"
    shutil.copyfile(built[3], version)
    other = tmp_path / "current.h5"                 # a bundle under another name
    shutil.copyfile(built[3], other)
    log = tmp_path / "log.csv"
    log.write_text("t,omega1,tau1\n0,1,1\n")
    for target in (version, other):
        before = sha(target)
        res = invoke("calibrate-dtc", log, "-o", target, "--force")
        refused(res, f"{target}: is a bundle version, and bundles are never replaced")
        assert sha(target) == before


def test_report_force_refuses_a_folder_of_foreign_files(built, tmp_path):
    bundle = built[3]
    out = tmp_path / "bundles"                      # other bundle versions, notes, no marker
    out.mkdir()
    shutil.copyfile(bundle, out / "calib-v0001.h5")
    (out / "notes.txt").write_text("mine")
    res = invoke("report", bundle, "-o", out, "--force")
    refused(res, f"{out}: not an earlier output of rptcal report (no {MARKER})")
    assert sorted(p.name for p in out.iterdir()) == ["calib-v0001.h5", "notes.txt"]
    res = invoke("report", out / "calib-v0001.h5", "-o", out, "--force")   # holds the input
    refused(res, f"{out}: holds {out / 'calib-v0001.h5'}, an input of this command")
    assert sorted(p.name for p in out.iterdir()) == ["calib-v0001.h5", "notes.txt"]


def test_report_force_replaces_only_its_own_earlier_report(built, tmp_path):
    bundle = built[3]
    out = tmp_path / "rep"
    res = invoke("report", bundle, "-o", out)
    assert res.exit_code == 0, res.stderr
    assert json.loads((out / MARKER).read_text())["command"] == "report"
    res = invoke("report", bundle, "-o", out, "--force")          # its own: replaced
    assert res.exit_code == 0, res.stderr
    (out / "mine.txt").write_text("keep")
    res = invoke("report", bundle, "-o", out, "--force")          # now holds a foreign file
    refused(res, f"{out}: holds mine.txt, not written by rptcal report")
    assert (out / "mine.txt").read_text() == "keep"
    marker = json.loads((out / MARKER).read_text())
    marker["command"] = "synth"
    (out / "mine.txt").unlink()
    (out / MARKER).write_text(json.dumps(marker))
    res = invoke("report", bundle, "-o", out, "--force")          # another command's folder
    refused(res, "not an earlier output of rptcal report (an output of rptcal synth)")
    assert (out / "index.html").exists()


def test_synth_force_replaces_only_its_own_files(tmp_path, monkeypatch):
    from test_synth_logs import TINY

    import rptcal.commands.synth as command
    from rptcal.synth import generate

    monkeypatch.setattr(command, "generate", functools.partial(generate, plan=TINY))
    out = tmp_path / "data"
    out.mkdir()
    (out / "cfd_runs.parquet").write_bytes(b"somebody else's CFD set")
    (out / "README.md").write_text("mine")
    res = invoke("synth", out, "--force")
    refused(res, f"{out}: not an earlier output of rptcal synth (no {MARKER})")
    assert (out / "cfd_runs.parquet").read_bytes() == b"somebody else's CFD set"
    (out / "cfd_runs.parquet").unlink()
    res = invoke("synth", out, "--force")           # nothing of synth to replace: writes
    assert res.exit_code == 0, res.stderr
    assert "cfd_runs.parquet" in json.loads((out / MARKER).read_text())["files"]
    res = invoke("synth", out, "--seed", "1", "--force")           # its own files: replaced
    assert res.exit_code == 0, res.stderr
    assert json.loads((out / "truth.json").read_text())["seed"] == 1
    assert (out / "README.md").read_text() == "mine"


def test_synth_recognises_a_folder_of_an_older_rptcal_by_its_truth(tmp_path, monkeypatch):
    from test_synth_logs import TINY

    import rptcal.commands.synth as command
    from rptcal.synth import generate

    monkeypatch.setattr(command, "generate", functools.partial(generate, plan=TINY))
    out = tmp_path / "data"
    assert invoke("synth", out).exit_code == 0
    (out / MARKER).unlink()                         # as written before the marker existed
    res = invoke("synth", out, "--force")
    assert res.exit_code == 0, res.stderr


# --- 2. the caller's mistakes are errors, not "internal error" ----------------------------------

def test_report_output_below_a_file(built, tmp_path):
    f = tmp_path / "f.txt"
    f.write_text("x")
    res = invoke("report", built[3], "-o", f / "rep")
    refused(res, f"{f / 'rep'}: cannot create the output folder ({f} is a file, not a folder)")
    assert f.read_text() == "x"


def _project(tmp: Path, rig: Path, body: str) -> Path:
    p = tmp / "project.toml"
    p.write_text(f'[project]\nname = "t"\nrig = "{rig}"\n{body}')
    return p


def test_pipeline_work_is_a_file(built, tmp_path):
    work = tmp_path / "work"
    work.write_text("not a folder")
    res = invoke("pipeline", _project(tmp_path, built[2], f'work = "{work}"\n'))
    refused(res, f"{work}: the output folder is a file")
    assert work.read_text() == "not a folder"


def test_pipeline_work_folder_of_foreign_files_is_refused(built, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    (work / "bundle.json").write_text("mine")
    res = invoke("pipeline", _project(tmp_path, built[2], f'work = "{work}"\n'))
    refused(res, f"{work}: not an earlier output of rptcal pipeline")
    assert (work / "bundle.json").read_text() == "mine"
    res = invoke("pipeline", _project(tmp_path, built[2], f'work = "{tmp_path}"\n'))
    refused(res, f"{tmp_path}: holds {tmp_path / 'project.toml'}, an input of this command")


def test_pipeline_section_without_inputs_is_skipped(built, tmp_path):
    body = (f'work = "{tmp_path / "work"}"\nbundles = "{tmp_path / "bundles"}"\n'
            f'reports = "{tmp_path / "reports"}"\n[tables]\nzeta_tol = 0.01\n'
            '[dtc]\nreference = "shaft"\n')
    proj = _project(tmp_path, built[2], body)
    from rptcal.pipeline.project import load_project

    p = load_project(proj)
    assert p.stage("tables") is None and p.stage("dtc") is None
    assert set(p.skipped) == {"tables", "dtc"}
    res = invoke("pipeline", proj)
    refused(res, "no fragment given")            # every stage skipped: nothing to bundle
    assert "pipeline: [tables] names no input ('cfd'); stage skipped" in res.stderr
    assert "pipeline: [dtc] names no input ('logs'); stage skipped" in res.stderr


# --- 3. the suffix must match what is written ---------------------------------------------------

def test_output_suffix_must_match_what_is_written(built, bundle, tmp_path):
    _, frags, rig, _ = built
    log = tmp_path / "log.csv"
    log.write_text("t,omega1,tau1\n0,1,1\n")
    cases = [
        (("build-tables", log, "--rig", rig, "-o", tmp_path / "t.csv"),
         "the output is an HDF5 fragment, but its suffix is '.csv' (use .h5, .hdf5, .hdf)"),
        (("fit-friction", log, "--setup", "hydraulic", "-o", tmp_path / "f.json"),
         "the output is an HDF5 fragment, but its suffix is '.json'"),
        (("calibrate-dtc", log, "-o", tmp_path / "d.parquet"),
         "the output is an HDF5 fragment, but its suffix is '.parquet'"),
        (("identify-inertia", log, "--friction", frags[1], "--setup", "hydraulic", "-o",
          tmp_path / "i.mat"), "the output is an HDF5 fragment, but its suffix is '.mat'"),
        (("bundle", "export", bundle, "--format", "mat", "-o", tmp_path / "x.json"),
         "the output is a MATLAB .mat export, but its suffix is '.json' (use .mat)"),
        (("bundle", "export", bundle, "--format", "json", "-o", tmp_path / "x.mat"),
         "the output is a JSON export, but its suffix is '.mat' (use .json)"),
    ]
    for args, message in cases:
        line = refused(invoke(*args), message)
        assert str(args[args.index("-o") + 1]) in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["B.h5", "log.csv"]


# --- 4. errors that name what is wrong ----------------------------------------------------------

def test_a_one_row_cfd_set_names_the_file(datasets_dir, tmp_path):
    one = tmp_path / "one.csv"
    pd.read_parquet(datasets_dir / "cfd_runs.parquet").iloc[:1].to_csv(one, index=False)
    res = invoke("build-tables", one, "--rig", datasets_dir / "rig.toml", "-o", tmp_path / "t.h5")
    refused(res, f"error: {one}: ", "1 run,")
    assert not (tmp_path / "t.h5").exists()


def test_omega_end_above_the_start_speed_says_so(datasets_dir, tmp_path):
    log = datasets_dir / "coastdown_hydraulic_1.parquet"
    fric = friction_hydraulic_fragment(tmp_path)
    res = invoke("identify-inertia", log, "--friction", fric, "--setup", "hydraulic",
                 "--omega-end", "500", "-o", tmp_path / "i.h5")
    line = refused(res, f"{log}: runner", "the end speed 500 rad/s (--omega-end) is not below "
                   "the start speed")
    assert "release" not in line
    assert not (tmp_path / "i.h5").exists()


# --- 5. SIGINT and stale temporary files --------------------------------------------------------

def _run_interrupted(code: str, *args) -> subprocess.CompletedProcess:
    """Run the CLI in a fresh process, after ``code`` has patched it to send itself SIGINT."""
    prog = ("import os, signal, rptcal.cli as cli\n"
            "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
            "def kill():\n    os.kill(os.getpid(), signal.SIGINT)\n"
            f"{code}\ncli.main()\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", prog, *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=120)


def test_sigint_after_the_output_is_complete_exits_0(bundle, tmp_path):
    out = tmp_path / "x.json"
    # SIGINT once the summary is printed, i.e. after the output is complete
    res = _run_interrupted("orig = cli.emit_json\n"
                           "cli.emit_json = lambda obj, **kw: (orig(obj, **kw), kill())",
                           "bundle", "export", bundle, "-o", out, "--json")
    assert res.returncode == 0, (res.returncode, res.stderr)
    assert json.loads(res.stdout)["path"] == str(out) and json.loads(out.read_text())


def test_sigint_during_the_work_exits_130_and_leaves_nothing(bundle, tmp_path):
    out = tmp_path / "x.json"
    res = _run_interrupted("import rptcal.io.atomic as a\n"
                           "orig = a._commit\n"
                           "a._commit = lambda *x: (kill(), orig(*x))",
                           "bundle", "export", bundle, "-o", out)
    assert res.returncode == 130, (res.returncode, res.stderr)
    assert res.stderr.strip().splitlines()[-1] == "error: interrupted"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["B.h5"]


def test_in_process_commands_leave_the_sigint_handler_as_they_found_it(bundle, tmp_path):
    import signal

    before = signal.getsignal(signal.SIGINT)
    res = invoke("bundle", "export", bundle, "-o", tmp_path / "x.json", "--json")
    assert res.exit_code == 0, res.stderr
    assert signal.getsignal(signal.SIGINT) is before


def test_stale_temporary_files_of_a_killed_run_are_cleaned(bundle, tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = [tmp_path / f".x.{dead.pid}-0badf00d.tmp.json",      # its writer is gone
             tmp_path / ".x.deadbeef.tmp.json"]                # an older rptcal's name
    alive = tmp_path / f".x.{os.getpid()}-12345678.tmp.json"    # a write still under way
    other = tmp_path / f".y.{dead.pid}-0badf00d.tmp.json"       # another output's
    for p in (*stale, alive, other):
        p.write_text("partial")
    res = invoke("bundle", "export", bundle, "-o", tmp_path / "x.json")
    assert res.exit_code == 0, res.stderr
    assert "removed 2 stale temporary file(s) of an interrupted run" in res.stderr
    assert not any(p.exists() for p in stale) and alive.exists() and other.exists()


def test_stale_temporary_folder_of_a_killed_report_is_cleaned(built, tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".rep.{dead.pid}-0badf00d.tmp"
    (stale / "figures").mkdir(parents=True)
    old = tmp_path / ".rep.old"                                 # an older rptcal's aside
    old.mkdir()
    res = invoke("report", built[3], "-o", tmp_path / "rep")
    assert res.exit_code == 0, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


# --- 6. bundle validate --chain -----------------------------------------------------------------

def test_validate_chain_reports_a_break_naming_both_files(built, tmp_path):
    _, frags, rig, _ = built
    folder = tmp_path / "bundles"

    def build(out, *fragments):
        res = invoke("bundle", "build", *fragments, "--rig", rig, "--name", "calib", "-o", out)
        assert res.exit_code == 0, res.stderr

    build(folder, *frags)
    build(folder, *frags)
    v1, v2 = folder / "calib-v0001.h5", folder / "calib-v0002.h5"
    res = invoke("bundle", "validate", v2, "--chain", "--json")
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["chain"]["complete"] is True
    assert "parent chain intact over 2 version(s)" in res.stderr

    other = tmp_path / "other"                      # another version 1, put in v1's place
    (tmp_path / "shifted").mkdir()
    shifted = tables_fragment(tmp_path / "shifted", shift=0.01)
    build(other, shifted, *frags[1:])
    os.replace(other / "calib-v0001.h5", v1)
    before = sha(v2)
    res = invoke("bundle", "validate", v2, "--chain")
    line = refused(res, f"{v2}: parent_sha256 ", "is not the content_sha256 ",
                   f"of {v1}: the chain is broken")
    assert line.startswith("error: ")
    assert sha(v2) == before
    res = invoke("bundle", "validate", v2)           # without --chain: v2 itself is fine
    assert res.exit_code == 0, res.stderr


def test_validate_chain_stops_where_the_parent_is_not_beside_it(built, tmp_path):
    _, frags, rig, _ = built
    folder = tmp_path / "bundles"
    for _ in range(2):
        res = invoke("bundle", "build", *frags, "--rig", rig, "--name", "calib", "-o", folder)
        assert res.exit_code == 0, res.stderr
    os.unlink(folder / "calib-v0001.h5")
    res = invoke("bundle", "validate", folder / "calib-v0002.h5", "--chain", "--json")
    assert res.exit_code == 0, res.stderr
    chain = json.loads(res.stdout)["chain"]
    assert chain["complete"] is False and chain["breaks"] == []
    assert "version 1 of calib (calib-v0001.h5) is not beside it" in res.stderr
