"""``rptcal build-tables``: input paths, the fragment, --json, --plot and every bad input.

The CFD sets are made from the synthetic meanline RPT (rptcal.synth.meanline) with the committed
rig file, so the derived dimensionless values are known exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from rptcal import hydraulics
from rptcal.cli import app
from rptcal.commands.build_tables import build_tables
from rptcal.errors import InputError
from rptcal.io.fragment import read_fragment
from rptcal.rig import Rig
from rptcal.synth.meanline import ZETA_RANGE, MeanlineRPT
from rptcal.tables import TableSet

RIG = Rig()
M = RIG.machine
MODEL = MeanlineRPT(R=M.runner_radius, A=M.runner_area, rho=M.rho, g=M.g)
RUNNER = CliRunner()
DL = ["lambda1", "lambda2", "zeta", "Ch1", "Ch2", "eta1", "eta2"]


def cfd_frame(modes=("pump", "turbine"), n=8, step=0.1, seed=0) -> pd.DataFrame:
    """Dimensional CFD runs of the model on ζ lines, at random runner-1 speeds."""
    rng = np.random.default_rng(seed)
    rows = []
    for mode in modes:
        z0, z1 = ZETA_RANGE[mode]
        for z in np.round(np.arange(z0, z1 + 1e-9, step), 10):
            lo, hi = MODEL.stability_limits(mode, z)
            for lam in np.linspace(lo, hi, n):
                om1 = float(rng.uniform(100.0, 160.0))
                om2 = float(z) * om1
                Q = float(hydraulics.flow_from_tip_speed_ratio(lam, om1, M.runner_radius,
                                                               M.runner_area))
                op = MODEL.operating_point(mode, om1, om2, Q)
                rows.append({"run_id": f"{mode[0].upper()}{len(rows) + 1:03d}", "mode": mode,
                             "omega1": om1, "omega2": om2, "Q": Q,
                             **{k: float(op[k]) for k in ("h1", "h2", "tau1", "tau2")},
                             "converged": True})
    return pd.DataFrame(rows)


def dimensionless_frame(df: pd.DataFrame) -> pd.DataFrame:
    """The same runs as dimensionless columns (eq. 1–3 with the rig's R, A, ρ, g)."""
    out = df[["run_id", "mode"]].copy()
    R, A, rho, g = M.runner_radius, M.runner_area, M.rho, M.g
    out["lambda1"] = hydraulics.tip_speed_ratio(df.omega1, df.Q, R, A)
    out["lambda2"] = hydraulics.tip_speed_ratio(df.omega2, df.Q, R, A)
    out["zeta"] = df.omega2 / df.omega1
    for i in ("1", "2"):
        out["Ch" + i] = hydraulics.head_coefficient(df["h" + i], df.Q, A, g)
        eta = np.empty(len(df))
        for mode in ("pump", "turbine"):
            sel = (df["mode"] == mode).to_numpy()
            eta[sel] = hydraulics.efficiency_from_torque(mode, df["tau" + i][sel],
                                                         df["omega" + i][sel], df.Q[sel],
                                                         df["h" + i][sel], rho, g)
        out["eta" + i] = eta
    return out


def write_csv(df: pd.DataFrame, path: Path) -> Path:
    df.to_csv(path, index=False, float_format="%.17g")
    return path


def invoke(*args):
    return RUNNER.invoke(app, ["build-tables", *map(str, args)])


def rig_file(tmp_path: Path) -> Path:
    p = tmp_path / "rig.toml"
    if not p.exists():
        p.write_text(RIG.to_toml())
    return p


def tables_of(path: Path) -> TableSet:
    return TableSet.from_fragment_tree(read_fragment(path, kind="tables").groups)


def assert_same_tables(a: TableSet, b: TableSet, rtol: float) -> None:
    assert list(a) == list(b)
    for mode in a:
        for r in (1, 2):
            for q in ("Ch", "eta"):
                ta, tb = a.table(mode, r, q), b.table(mode, r, q)
                for name in ("lambda_", "zeta", "values", "lambda_min", "lambda_max"):
                    np.testing.assert_allclose(getattr(ta, name), getattr(tb, name), rtol=rtol,
                                               atol=0, equal_nan=True)


# --------------------------------------------------------------------------------------------
# success paths
# --------------------------------------------------------------------------------------------

def test_cli_fragment_json_and_plot(tmp_path):
    cfd = write_csv(cfd_frame(), tmp_path / "cfd.csv")
    out, fig = tmp_path / "t.h5", tmp_path / "t.png"
    res = invoke(cfd, "--rig", rig_file(tmp_path), "-o", out, "--plot", fig, "--json")
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert list(summary) == ["pump", "turbine", "output", "warnings", "units"]
    assert summary["output"] == [str(out), str(fig)] and summary["units"]["n_runs"] == "1"
    for mode, zetas in (("pump", [0.7, 0.8, 0.9, 1.0, 1.1]), ("turbine", [0.7, 0.8, 0.9, 1.0])):
        assert list(summary[mode]) == ["runner1", "runner2"]
        for r in ("runner1", "runner2"):
            s = summary[mode][r]
            assert set(s) == {"lambda_range", "zeta_values", "n_runs", "fit_rmse_Ch",
                              "fit_rmse_eta"}
            # ζ = ω2/ω1 of dimensional runs: exact to round-off
            np.testing.assert_allclose(s["zeta_values"], zetas, rtol=1e-14)
            assert s["n_runs"] == 8 * len(zetas)
            # every measured λ is a breakpoint: the lookup reproduces the runs to round-off
            assert s["fit_rmse_Ch"] < 1e-12 and s["fit_rmse_eta"] < 1e-12
    assert "pump: 5 ζ lines" in res.stderr and "not resampled" in res.stderr
    frag = read_fragment(out, kind="tables")
    assert sorted(frag.groups) == ["/tables", "/tables/pump", "/tables/pump/runner1",
                                   "/tables/pump/runner2", "/tables/turbine",
                                   "/tables/turbine/runner1", "/tables/turbine/runner2"]
    node = frag.groups["/tables/turbine/runner2"]
    assert set(node.datasets) == {"lambda", "zeta", "Ch", "eta", "lambda_min", "lambda_max"}
    assert node.attrs["n_runs"] == 32 and node.attrs["n_excluded"] == 0
    assert node.attrs["resampled"] is False
    assert node.attrs["fit_rmse_Ch"] < 1e-12 and node.attrs["fit_rmse_eta"] < 1e-12
    assert node.datasets["Ch"].shape == (4, node.datasets["lambda"].size)
    # λ axis of runner 2 is λ2 = ζ·λ1: its range matches the JSON
    assert summary["turbine"]["runner2"]["lambda_range"] == pytest.approx(
        [node.datasets["lambda"][0], node.datasets["lambda"][-1]])
    # provenance: the CFD file and the rig file with their SHA-256
    assert [Path(p.path).name for p in frag.provenance] == ["cfd.csv", "rig.toml"]
    assert all(len(p.sha256) == 64 for p in frag.provenance)
    assert "build-tables" in frag.command
    assert frag.options["zeta_tol"] == 0.005
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_tables_match_model_on_lines(tmp_path):
    df = cfd_frame(seed=3)
    out = tmp_path / "t.h5"
    build_tables([write_csv(df, tmp_path / "c.csv")], rig=RIG, output=out)
    ts = tables_of(out)
    for mode in ("pump", "turbine"):
        sub = df[df["mode"] == mode]
        lam1 = hydraulics.tip_speed_ratio(sub.omega1, sub.Q, M.runner_radius, M.runner_area)
        zeta = (sub.omega2 / sub.omega1).to_numpy()
        truth = MODEL.coefficients(mode, lam1, zeta)
        mt = ts[mode]
        # the lines sit at the nominal ζ (round-off of ω2/ω1 removed)
        line_zeta = np.round(zeta, 10)
        np.testing.assert_array_equal(np.unique(line_zeta), mt.runner1.Ch.zeta)
        # at the runs the table holds the model's values (derived through h, τ: round-off)
        np.testing.assert_allclose(mt.runner1.Ch.lookup(lam1, line_zeta), truth["Ch1"],
                                   rtol=1e-12)
        lam2 = hydraulics.tip_speed_ratio(sub.omega2, sub.Q, M.runner_radius, M.runner_area)
        np.testing.assert_allclose(mt.runner2.eta.lookup(lam2, line_zeta),
                                   truth["eta2"], rtol=1e-12)


def test_unit_annotated_copy_gives_identical_tables(tmp_path):
    df = cfd_frame(seed=1)
    rig = rig_file(tmp_path)
    si, units = tmp_path / "si.h5", tmp_path / "units.h5"
    assert invoke(write_csv(df, tmp_path / "si.csv"), "--rig", rig, "-o", si).exit_code == 0
    conv = pd.DataFrame({
        "run_id": df.run_id, "mode": df["mode"],
        "omega1 [rpm]": df.omega1 * 60 / (2 * np.pi), "omega2 [rpm]": df.omega2 * 60 / (2 * np.pi),
        "Q [l/s]": df.Q * 1e3, "h1 [mm]": df.h1 * 1e3, "h2 [mm]": df.h2 * 1e3,
        "tau1 [kN·m]": df.tau1 / 1e3, "tau2 [kN·m]": df.tau2 / 1e3, "converged": df.converged})
    conv = conv.sample(frac=1.0, random_state=0)          # row order must not matter either
    res = invoke(write_csv(conv, tmp_path / "units.csv"), "--rig", rig, "-o", units)
    assert res.exit_code == 0, res.stderr
    # the unit conversions round twice (to the file's unit and back to SI): a few ulp
    assert_same_tables(tables_of(si), tables_of(units), rtol=1e-13)


def test_dimensionless_input_path(tmp_path):
    df = cfd_frame(seed=2)
    rig = rig_file(tmp_path)
    a, b = tmp_path / "dim.h5", tmp_path / "dl.h5"
    assert invoke(write_csv(df, tmp_path / "dim.csv"), "--rig", rig, "-o", a).exit_code == 0
    res = invoke(write_csv(dimensionless_frame(df), tmp_path / "dl.csv"), "--rig", rig, "-o", b)
    assert res.exit_code == 0, res.stderr
    # the same numbers, once derived by the command and once by the test: written with 17
    # significant digits, so identical up to the CSV round trip (exact)
    assert_same_tables(tables_of(a), tables_of(b), rtol=1e-15)


def test_both_column_sets_cross_checked(tmp_path):
    df = cfd_frame(modes=("turbine",), seed=4)
    both = pd.concat([df, dimensionless_frame(df)[DL]], axis=1)
    res = invoke(write_csv(both, tmp_path / "both.csv"), "--rig", rig_file(tmp_path),
                 "-o", tmp_path / "a.h5")
    assert res.exit_code == 0 and "warning" not in res.stderr
    # a wrong rig radius makes λ disagree by 10 %: warned, derived values used
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(RIG.to_toml().replace("runner_radius = 0.138", "runner_radius = 0.1518"))
    res = invoke(tmp_path / "both.csv", "--rig", wrong, "-o", tmp_path / "b.h5")
    assert res.exit_code == 0
    assert "differ from those derived" in res.stderr and "check --rig" in res.stderr


def test_channel_map_and_several_files(tmp_path):
    df = cfd_frame(seed=5)
    rig = rig_file(tmp_path)
    ref = tmp_path / "ref.h5"
    assert invoke(write_csv(df, tmp_path / "all.csv"), "--rig", rig, "-o", ref).exit_code == 0
    raw = df.rename(columns={"omega1": "Speed_A", "omega2": "Speed_B", "Q": "Flow"})
    raw["Speed_A"] *= 60 / (2 * np.pi)
    cmap = tmp_path / "map.toml"
    cmap.write_text('omega1 = "Speed_A [rpm]"\nomega2 = "Speed_B"\nQ = "Flow [m3/s]"\n')
    pump = write_csv(raw[raw["mode"] == "pump"], tmp_path / "pump.csv")
    turb = write_csv(raw[raw["mode"] == "turbine"], tmp_path / "turbine.csv")
    out = tmp_path / "split.h5"
    res = invoke(pump, turb, "--rig", rig, "--channels", cmap, "-o", out)
    assert res.exit_code == 0, res.stderr
    assert_same_tables(tables_of(ref), tables_of(out), rtol=1e-13)
    names = [Path(p.path).name for p in read_fragment(out).provenance]
    assert names == ["pump.csv", "turbine.csv", "rig.toml", "map.toml"]


def test_not_converged_runs_excluded(tmp_path):
    df = cfd_frame(modes=("turbine",), seed=6)
    bad = df.iloc[:3].copy()
    bad["run_id"] = ["X1", "X2", "X3"]
    bad["converged"] = False
    bad["h1"] = [-1.0, np.nan, 0.0]       # garbage of failed runs must not stop the build
    bad["tau2"] = 1e6
    out = tmp_path / "t.h5"
    res = invoke(write_csv(pd.concat([df, bad]), tmp_path / "c.csv"), "--rig", rig_file(tmp_path),
                 "-o", out, "--json")
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["turbine"]["runner1"]["n_runs"] == len(df)
    assert "3 excluded (not converged)" in res.stderr
    node = read_fragment(out).groups["/tables/turbine/runner1"]
    assert node.attrs["n_excluded"] == 3 and node.attrs["n_runs"] == len(df)


def test_duplicates_averaged_and_said(tmp_path):
    df = cfd_frame(modes=("pump",), seed=7)
    dup = df.iloc[[4]].copy()
    dup["run_id"] = "P-dup"
    dup["omega1"] *= 1.5            # the same λ and ζ at another speed: the same point
    dup["omega2"] *= 1.5
    dup["Q"] *= 1.5
    dup[["h1", "h2"]] *= 1.5**2
    dup[["tau1", "tau2"]] *= 1.5**2
    cfd = write_csv(pd.concat([df, dup]), tmp_path / "c.csv")
    res = invoke(cfd, "--rig", rig_file(tmp_path), "-o", tmp_path / "t.h5")
    assert res.exit_code == 0, res.stderr
    assert "warning: pump: 1 duplicated operating points averaged" in res.stderr
    assert "run_id P005" in res.stderr and "run_id P-dup" in res.stderr
    res = invoke(cfd, "--rig", rig_file(tmp_path), "-o", tmp_path / "s.h5", "--strict")
    assert res.exit_code == 1 and not (tmp_path / "s.h5").exists()
    assert "duplicated operating point" in res.stderr


def test_scattered_set_is_resampled_and_said(tmp_path):
    rng = np.random.default_rng(8)
    z = rng.uniform(0.7, 1.0, 120)
    lo, hi = MODEL.stability_limits("turbine", z)
    lam = lo + (hi - lo) * rng.uniform(0, 1, z.size)
    c = MODEL.coefficients("turbine", lam, z)
    df = pd.DataFrame({"mode": "turbine", "lambda1": lam, "lambda2": z * lam, "zeta": z, **c})
    out = tmp_path / "t.h5"
    res = invoke(write_csv(df, tmp_path / "s.csv"), "--rig", rig_file(tmp_path), "-o", out,
                 "--zeta-step", "0.05")
    assert res.exit_code == 0, res.stderr
    assert "resampled by linear Delaunay interpolation" in res.stderr and "step 0.05" in res.stderr
    node = read_fragment(out).groups["/tables/turbine/runner1"]
    assert node.attrs["resampled"] is True
    np.testing.assert_allclose(node.datasets["zeta"], [0.7, 0.75, 0.8, 0.85, 0.9, 0.95][
        int(z.min() > 0.7):], atol=1e-12)


def test_existing_output_and_force(tmp_path):
    cfd = write_csv(cfd_frame(modes=("pump",)), tmp_path / "c.csv")
    out = tmp_path / "t.h5"
    out.write_bytes(b"keep")
    res = invoke(cfd, "--rig", rig_file(tmp_path), "-o", out)
    assert res.exit_code == 1
    assert res.stderr.strip() == f"error: {out}: output exists (use --force to overwrite)"
    assert out.read_bytes() == b"keep"
    assert invoke(cfd, "--rig", rig_file(tmp_path), "-o", out, "--force").exit_code == 0
    assert read_fragment(out, kind="tables").kind == "tables"


def test_python_api_raises_input_error(tmp_path):
    df = dimensionless_frame(cfd_frame(modes=("pump",)))
    df.loc[2, "eta1"] = 1.5
    with pytest.raises(InputError, match=r"row 3 \(run_id P003\): efficiency eta1 = 1.5"):
        build_tables([write_csv(df, tmp_path / "c.csv")], rig=None, output=tmp_path / "t.h5")


# --------------------------------------------------------------------------------------------
# bad inputs: one ``error:`` line, exit code 1, no output file
# --------------------------------------------------------------------------------------------

def _dl(df):
    return dimensionless_frame(df)


def _set(column, row, value, dimensionless=False):
    def edit(df):
        df = _dl(df) if dimensionless else df.copy()
        df[column] = df[column].astype(object) if isinstance(value, str) else df[column]
        df.loc[row, column] = value
        return df
    return edit


def _stray(df):
    df = df.copy()
    df.loc[3, "omega2"] = df.loc[3, "omega1"] * 0.75    # ζ = 0.75 between the lines 0.7, 0.8
    return df


def _two_on_line(df):
    df = df.copy()
    df.loc[[3, 4], "omega2"] = df.loc[[3, 4], "omega1"] * 0.75
    return df


def _both_modes(df):
    df = df.copy()
    df.loc[df.index[-1], "run_id"] = "P001"              # a turbine run with a pump run's id
    return df


def _lambda2_off(df):
    df = _dl(df)
    df.loc[5, "lambda2"] *= 1.01
    return df


def _turbine_eta_above_one(df):
    df = df.copy()
    row = df.index[df["mode"] == "turbine"][0]
    df.loc[row, "tau1"] *= 2.0                           # η1 = τω/(ρgQh) doubles above 1
    return df


BAD = [
    ("eta above 1", _set("eta1", 2, 1.2, dimensionless=True),
     r"c\.csv: row 3 \(run_id P003\): efficiency eta1 = 1\.2 outside \(0, 1\]"),
    ("eta zero", _set("eta2", 4, 0.0, dimensionless=True),
     r"row 5 \(run_id P005\): efficiency eta2 = 0 outside \(0, 1\]"),
    ("turbine eta from torque", _turbine_eta_above_one,
     r"row 41 \(run_id T041\): efficiency eta1 = 1\.\d+ outside \(0, 1\] \(from tau1"),
    ("negative head", _set("h1", 6, -2.0),
     r"row 7 \(run_id P007\): non-positive head h1 = -2 m, must be > 0"),
    ("zero torque", _set("tau2", 7, 0.0),
     r"row 8 \(run_id P008\): non-positive torque tau2 = 0 N·m, must be > 0"),
    ("non-positive head coefficient", _set("Ch2", 1, -0.5, dimensionless=True),
     r"row 2 \(run_id P002\): non-positive head coefficient Ch2 = -0\.5"),
    ("stray speed ratio", _stray,
     r"row 4 \(run_id P004\): speed ratio ζ = 0\.75 is on no ζ line"),
    ("line with two runs", _two_on_line,
     r"pump mode: the ζ line at ζ = 0\.75 has only 2 runs \(.*row 4 \(run_id P004\), "
     r".*row 5 \(run_id P005\)\); a line needs at least 3"),
    ("unknown mode", _set("mode", 9, "generating"),
     r"row 10 \(run_id P010\): unknown mode 'generating' \(expected pump or turbine\)"),
    ("empty mode", _set("mode", 9, ""), r"row 10 \(run_id P010\): empty mode"),
    ("run_id in both modes", _both_modes,
     r"c\.csv: run_id P001 appears in both modes \(pump in row 1, turbine in row 72\)"),
    ("not a number", _set("Q", 3, "fast"), r"column 'Q', row 4: not a number \('fast'\)"),
    ("missing value", _set("Q", 3, np.nan), r"row 4 \(run_id P004\): column 'Q': missing value"),
    ("lambda2 not zeta lambda1", _lambda2_off,
     r"row 6 \(run_id P006\): lambda2 = .* is not zeta·lambda1"),
    ("missing columns", lambda df: df.drop(columns=["tau2"]),
     r"need the dimensional columns .* \(missing tau2\) or the dimensionless columns"),
    ("no mode column", lambda df: df.drop(columns=["mode"]), r"c\.csv: missing column 'mode'"),
]


@pytest.mark.parametrize("edit,message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input(tmp_path, edit, message):
    df = edit(cfd_frame())
    cfd = write_csv(df, tmp_path / "c.csv")
    out, fig = tmp_path / "t.h5", tmp_path / "t.png"
    res = invoke(cfd, "--rig", rig_file(tmp_path), "-o", out, "--plot", fig, "--json")
    assert res.exit_code == 1, res.stderr
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len([ln for ln in lines if ln.startswith("error:")]) == 1
    assert lines[-1].startswith("error: ")
    import re
    assert re.search(message, lines[-1]), lines[-1]
    assert not out.exists() and not fig.exists()
    assert list(tmp_path.iterdir()) == sorted(tmp_path.iterdir()) and \
        {p.name for p in tmp_path.iterdir()} == {"c.csv", "rig.toml"}


@pytest.mark.parametrize("args,message", [
    (["-o", "{tmp}/t.h5", "--zeta-tol", "-0.1"], "--zeta-tol must be a positive number"),
    (["-o", "{tmp}/t.h5", "--zeta-step", "0"], "--zeta-step must be a positive number"),
    (["-o", "{tmp}/t.h5", "--plot", "{tmp}/fig.jpg"], "unknown figure format '.jpg'"),
    (["-o", "{tmp}/t.png", "--plot", "{tmp}/t.png"], "--plot and -o name the same file"),
    (["-o", "{tmp}/c.csv"], "is an input of this command; choose another output"),
    (["-o", "{tmp}/t.csv"], "the output is an HDF5 fragment, but its suffix is '.csv'"),
])
def test_bad_options(tmp_path, args, message):
    cfd = write_csv(cfd_frame(modes=("pump",)), tmp_path / "c.csv")
    args = [a.format(tmp=tmp_path) for a in args]
    res = invoke(cfd, "--rig", rig_file(tmp_path), *args, "--force")
    assert res.exit_code == 1
    assert res.stderr.startswith("error: ") and message in res.stderr
    assert {p.name for p in tmp_path.iterdir()} == {"c.csv", "rig.toml"}


def test_missing_input_file_and_usage(tmp_path):
    res = invoke(tmp_path / "nope.csv", "--rig", rig_file(tmp_path), "-o", tmp_path / "t.h5")
    assert res.exit_code == 1
    assert res.stderr.strip() == f"error: {tmp_path / 'nope.csv'}: no such file"
    res = invoke(tmp_path / "nope.csv", "-o", tmp_path / "t.h5")   # --rig missing
    assert res.exit_code == 2


def test_plot_formats(tmp_path):
    cfd = write_csv(cfd_frame(modes=("turbine",)), tmp_path / "c.csv")
    for suffix, magic in ((".pdf", b"%PDF"), (".svg", b"<?xml")):
        fig = tmp_path / f"f{suffix}"
        res = invoke(cfd, "--rig", rig_file(tmp_path), "-o", tmp_path / f"t{suffix}.h5",
                     "--plot", fig)
        assert res.exit_code == 0, res.stderr
        assert fig.read_bytes()[:len(magic)] == magic


# --------------------------------------------------------------------------------------------
# the committed synthetic CFD set
# --------------------------------------------------------------------------------------------

def test_dataset_cli_and_unit_annotated_copy(tmp_path, datasets_dir, truth):
    cfd, rig = datasets_dir / "cfd_runs.parquet", datasets_dir / "rig.toml"
    ref = tmp_path / "ref.h5"
    res = invoke(cfd, "--rig", rig, "-o", ref, "--json")
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    cfd_truth = truth["cfd"]
    for mode in ("pump", "turbine"):
        n_bad = sum(r.startswith(mode[0].upper()) for r in cfd_truth["unconverged_run_ids"])
        for r in ("runner1", "runner2"):
            assert summary[mode][r]["zeta_values"] == cfd_truth["zeta_lines"][mode]
            assert summary[mode][r]["n_runs"] == (len(cfd_truth["zeta_lines"][mode])
                                                  * cfd_truth["runs_per_line"][mode] - n_bad)
            assert summary[mode][r]["fit_rmse_Ch"] == 0.0
        assert f"{n_bad} excluded (not converged)" in res.stderr

    df = pd.read_parquet(cfd)
    rpm = 60.0 / (2.0 * np.pi)
    conv = pd.DataFrame({
        "run_id": df.run_id, "mode": df["mode"].str.upper(),     # case does not matter
        "omega1 [rpm]": df.omega1 * rpm, "omega2 [rpm]": df.omega2 * rpm,
        "Q [l/s]": df.Q * 1e3, "h1 [mm]": df.h1 * 1e3, "h2 [cm]": df.h2 * 1e2,
        "tau1 [kN·m]": df.tau1 / 1e3, "tau2 [N·m]": df.tau2,
        "converged": df.converged.map({True: "yes", False: "no"}),
        "region": df.region})         # the shipped set has four-quadrant runs (issue #16)
    annotated = tmp_path / "cfd_units.parquet"
    conv.to_parquet(annotated)
    out = tmp_path / "units.h5"
    res = invoke(annotated, "--rig", rig, "-o", out)
    assert res.exit_code == 0, res.stderr
    # each value is converted to the file's unit and back to SI: rounded twice, a few ulp
    assert_same_tables(tables_of(ref), tables_of(out), rtol=1e-13)
