"""Implausible inputs refused (or warned about) where they are made (issue #14, Reliability).

Each case goes through the command line: exit code, exactly one ``error:`` (or ``warning:``)
line naming the file, key or channel, no traceback and no output file.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from test_build_tables_cli import cfd_frame, dimensionless_frame, rig_file, write_csv
from test_friction_cli import staircase_frame
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.errors import ComputationError, InputError
from rptcal.friction import fit_linear_friction
from rptcal.io.fragment import make_fragment, read_fragment, write_fragment
from rptcal.io.hdf5tree import Node
from rptcal.io.logs import read_log
from rptcal.tables import Table2D

LEVELS = [20, 35, 50, 65, 80, 95, 110]


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def one_line(res, kind: str = "error", code: int = 1) -> str:
    """The single ``kind: …`` line of a run; no traceback, nothing on stdout for an error."""
    assert res.exit_code == code, (res.exit_code, res.stderr)
    assert "Traceback" not in res.stderr and "RuntimeWarning" not in res.stderr, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith(f"{kind}:")]
    assert len(lines) == 1, res.stderr
    if kind == "error":
        assert res.stdout == ""
    return lines[0]


# -- friction with torques that overflow ---------------------------------------------------------

def test_fit_friction_refuses_non_finite_fit_naming_the_log(tmp_path):
    df = staircase_frame(LEVELS)
    df["tau1"] *= 1e306
    log = tmp_path / "huge.parquet"
    df.to_parquet(log)
    out = tmp_path / "f.h5"
    for extra in ([], ["--accept-poor-fit"]):    # not a quality gate: never kept
        res = run("fit-friction", log, "--setup", "hydraulic", "-o", out, *extra)
        line = one_line(res)
        assert str(log) in line and "runner1" in line and "not finite" in line
        assert not out.exists()
    # the emulator setup (no alpha/beta gate) refuses it too
    res = run("fit-friction", log, "--setup", "emulator", "--component", "im", "-o", out)
    assert "not finite" in one_line(res) and not out.exists()


def test_fit_linear_friction_non_finite_is_a_computation_error():
    w = np.array([10.0, 20.0, 30.0, 40.0])
    with pytest.raises(ComputationError, match="not finite"):
        fit_linear_friction(w, 1e306 * (1.0 + 0.3 * np.array([0.0, 1.0, -1.0, 2.0])))
    fit = fit_linear_friction(w, 0.02 * w + 2.0)       # a plain fit is unaffected
    assert fit.alpha == pytest.approx(0.02) and fit.beta == pytest.approx(2.0)


# -- boolean and float16 channels ----------------------------------------------------------------

@pytest.mark.parametrize("fmt", ["parquet", "csv", "h5"])
@pytest.mark.parametrize("kind", ["bool", "float16"])
def test_bool_or_float16_speed_or_torque_channel_is_refused(tmp_path, fmt, kind):
    if fmt == "csv" and kind == "float16":
        pytest.skip("a CSV has no float16")
    df = staircase_frame(LEVELS)
    channel = "tau1" if kind == "bool" else "omega1"
    df[channel] = df[channel] > 0 if kind == "bool" else df[channel].astype(np.float16)
    log = tmp_path / f"log.{fmt}"
    if fmt == "parquet":
        df.to_parquet(log)
    elif fmt == "csv":
        df.to_csv(log, index=False)
    else:
        with h5py.File(log, "w") as f:
            for c in df.columns:
                f[c] = df[c].to_numpy()
    out = tmp_path / "f.h5"
    line = one_line(run("fit-friction", log, "--setup", "hydraulic", "-o", out))
    assert str(log) in line and f"'{channel}'" in line
    if fmt != "csv":            # a CSV's true/false is text, refused as not a number
        assert f"channel '{channel}'" in line
        assert ("boolean" if kind == "bool" else "float16") in line
    assert not out.exists()
    with pytest.raises(InputError, match=channel):
        read_log(log)


def test_float32_and_integer_channels_and_flags_elsewhere_still_read(tmp_path):
    df = staircase_frame(LEVELS)
    df["tau1"] = df["tau1"].astype(np.float32)
    df["omega1"] = np.round(df["omega1"]).astype(np.int64)
    df["fault"] = df["omega1"] > 50           # a flag that is no speed or torque
    df["temp"] = np.float16(20.0)
    log = tmp_path / "ok.parquet"
    df.to_parquet(log)
    got = read_log(log)
    assert got["omega1"].dtype == np.float64 and "fault" in got


# -- one log for both machines ----------------------------------------------------------------

def test_same_log_as_im_and_pmsm_is_refused(tmp_path, datasets_dir):
    im = datasets_dir / "friction_emulator_im.parquet"
    copy = tmp_path / "run_pmsm.parquet"
    shutil.copy(im, copy)
    out = tmp_path / "f.h5"
    line = one_line(run("fit-friction", im, copy, "--setup", "emulator", "-o", out))
    assert str(copy) in line and str(im) in line and "SHA-256" in line
    line = one_line(run("fit-friction", im, im, "--setup", "emulator", "--component", "im",
                        "--component", "pmsm", "-o", out))
    assert "the same file" in line and str(im) in line
    assert not out.exists()


# -- ζ lines without a common λ -------------------------------------------------------------

def test_build_tables_warns_about_disjoint_zeta_lines(tmp_path):
    df = cfd_frame(modes=("pump",), n=8)
    lam = dimensionless_frame(df)["lambda1"].to_numpy()
    zeta = np.round((df.omega2 / df.omega1).to_numpy(), 6)
    drop = ((zeta == 0.9) & (lam > 3.2)) | ((zeta == 1.0) & (lam < 3.5))
    cfd = write_csv(df[~drop], tmp_path / "c.csv")
    out = tmp_path / "t.h5"
    res = run("build-tables", cfd, "--rig", rig_file(tmp_path), "-o", out)
    line = one_line(res, "warning", 0)
    assert line.startswith("warning: pump:") and "ζ = 0.9 and 1" in line and "NaN" in line
    assert out.exists()
    # lines that share λ values: no warning
    res = run("build-tables", write_csv(df, tmp_path / "all.csv"), "--rig", rig_file(tmp_path),
              "-o", tmp_path / "all.h5")
    assert res.exit_code == 0 and "warning:" not in res.stderr, res.stderr


def test_disjoint_lines_of_a_table():
    t = Table2D([1.0, 2.0, 3.0, 4.0], [0.5, 0.6, 0.7],
                [[1, 1, np.nan, np.nan], [np.nan, np.nan, 1, 1], [np.nan, 1, 1, 1]])
    assert t.disjoint_lines() == [(0, 1)]


# -- report --truth of the wrong structure -----------------------------------------------------

@pytest.fixture(scope="module")
def small_bundle(tmp_path_factory, datasets_dir):
    tmp = tmp_path_factory.mktemp("b")
    frag = tmp / "fh.h5"
    res = run("fit-friction", datasets_dir / "friction_hydraulic.parquet", "--setup",
              "hydraulic", "-o", frag)
    assert res.exit_code == 0, res.stderr
    res = run("bundle", "build", frag, "--rig", datasets_dir / "rig.toml", "--name", "b", "-o",
              tmp / "bundles", "--json")
    assert res.exit_code == 0, res.stderr
    return Path(json.loads(res.stdout)["path"])


@pytest.mark.parametrize("doc, key", [
    ({"friction": {"emulator": {}}}, "friction.hydraulic"),
    ({"friction": {"hydraulic": {"runner1": {"alpha": 0.02}}}}, "friction.hydraulic.runner1.beta"),
    ({"inertia": {}}, "friction"),
])
def test_report_refuses_truth_without_the_compared_keys(tmp_path, small_bundle, doc, key):
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps(doc))
    out = tmp_path / "rep"
    line = one_line(run("report", small_bundle, "-o", out, "--truth", truth))
    assert str(truth) in line and f"missing key '{key}'" in line
    assert not out.exists()


def test_report_refuses_truth_that_is_no_object_or_not_numbers(tmp_path, small_bundle,
                                                                datasets_dir):
    truth = tmp_path / "truth.json"
    truth.write_text("[1, 2]")
    assert "not a truth.json" in one_line(run("report", small_bundle, "-o", tmp_path / "r",
                                              "--truth", truth))
    doc = json.loads((datasets_dir / "truth.json").read_text())
    doc["friction"]["hydraulic"]["runner2"]["alpha"] = "0.03"
    truth.write_text(json.dumps(doc))
    line = one_line(run("report", small_bundle, "-o", tmp_path / "r", "--truth", truth))
    assert "'friction.hydraulic.runner2.alpha' must be a number" in line


# -- calibrate-dtc --friction with several files ----------------------------------------------

@pytest.fixture(scope="module")
def im_fragments(tmp_path_factory, datasets_dir):
    """The IM friction of the datasets, split into one fragment per drivetrain, and the PMSM."""
    tmp = tmp_path_factory.mktemp("im")
    both = tmp / "im.h5"
    res = run("fit-friction", datasets_dir / "friction_emulator_im.parquet", "--setup",
              "emulator", "--component", "im", "-o", both)
    assert res.exit_code == 0, res.stderr
    pmsm = tmp / "pmsm.h5"
    res = run("fit-friction", datasets_dir / "friction_emulator_pmsm.parquet", "--setup",
              "emulator", "--component", "pmsm", "-o", pmsm)
    assert res.exit_code == 0, res.stderr
    groups = read_fragment(both, kind="friction").groups
    parts = {}
    for r in (1, 2):
        g = groups[f"/friction/emulator/runner{r}"]
        node = Node(attrs=dict(g.attrs), datasets={k: g.datasets[k] for k in ("omega_im",
                                                                             "tau_im")})
        parts[r] = tmp / f"im_runner{r}.h5"
        write_fragment(parts[r], make_fragment("friction", {f"/friction/emulator/runner{r}":
                                                            node}, [both]))
    return both, pmsm, parts


def test_calibrate_dtc_merges_im_tables_of_several_friction_files(tmp_path, im_fragments,
                                                                  datasets_dir):
    both, pmsm, parts = im_fragments
    log = datasets_dir / "dtc_map.parquet"
    ref = tmp_path / "ref.h5"
    res = run("calibrate-dtc", log, "--reference", "airgap", "--friction", both, "-o", ref)
    assert res.exit_code == 0, res.stderr
    split = tmp_path / "split.h5"
    res = run("calibrate-dtc", log, "--reference", "airgap", "--friction", parts[1],
              "--friction", pmsm, "--friction", parts[2], "-o", split, "--json")
    assert res.exit_code == 0, res.stderr
    assert set(json.loads(res.stdout)) >= {"runner1", "runner2"}
    a, b = read_fragment(ref).groups, read_fragment(split).groups
    for r in (1, 2):
        np.testing.assert_array_equal(a[f"/dtc/runner{r}"].datasets["tau_setpoint"],
                                      b[f"/dtc/runner{r}"].datasets["tau_setpoint"])
    used = {row.path for row in read_fragment(split).provenance}
    assert str(parts[1]) in used and str(parts[2]) in used and str(pmsm) not in used


def test_calibrate_dtc_runner_in_two_friction_files_is_an_error(tmp_path, im_fragments,
                                                                datasets_dir):
    both, pmsm, parts = im_fragments
    out = tmp_path / "d.h5"
    line = one_line(run("calibrate-dtc", datasets_dir / "dtc_map.parquet", "--reference",
                        "airgap", "--friction", both, "--friction", parts[1], "-o", out))
    assert "runner1" in line and str(both) in line and str(parts[1]) in line
    line = one_line(run("calibrate-dtc", datasets_dir / "dtc_map.parquet", "--reference",
                        "airgap", "--friction", pmsm, "--friction", pmsm, "-o", out))
    assert str(pmsm) in line and "no IM friction table" in line
    line = one_line(run("calibrate-dtc", datasets_dir / "dtc_map.parquet", "--reference",
                        "airgap", "--friction", parts[1], "-o", out))
    assert "runner2" in line and str(parts[1]) in line
    assert not out.exists()
