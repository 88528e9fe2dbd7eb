"""The main job: ``rptcal pipeline`` on the committed datasets, its stage cache, and ``report``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.errors import ConfigError
from rptcal.pipeline.project import load_project

runner = CliRunner()


def _project(tmp: Path, datasets: Path, *, extra: str = "", zeta_tol: float = 0.005) -> Path:
    d = datasets.resolve()
    text = f"""
[project]
name = "t"
rig = "{d / 'rig.toml'}"
bundles = "bundles"
reports = "reports"
work = "work"
truth = "{d / 'truth.json'}"

[tables]
cfd = ["{d / 'cfd_runs.parquet'}"]
zeta_tol = {zeta_tol}

[friction.hydraulic]
logs = ["{d / 'friction_hydraulic.parquet'}"]

[friction.emulator]
im = ["{d / 'friction_emulator_im.parquet'}"]
pmsm = ["{d / 'friction_emulator_pmsm.parquet'}"]

[inertia.hydraulic]
logs = ["{d / 'coastdown_hydraulic_1.parquet'}", "{d / 'coastdown_hydraulic_2.parquet'}"]

[inertia.emulator]
logs = ["{d / 'coastdown_emulator_1.parquet'}"]
omega_end = 35.0

[dtc]
logs = ["{d / 'dtc_map.parquet'}"]
reference = "airgap"
{extra}
"""
    p = tmp / "project.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def first_run(tmp_path_factory, datasets_dir):
    tmp = tmp_path_factory.mktemp("pipe")
    scen = tmp / "short.toml"
    src = (datasets_dir / "scenarios" / "pump.toml").read_text()
    # a copy of the shipped pump scenario, under the name the assertions use
    scen.write_text(src)
    proj = _project(tmp, datasets_dir, extra=f'\n[emulate]\nscenarios = ["{scen}"]\n')
    res = runner.invoke(app, ["pipeline", str(proj), "--json"])
    assert res.exit_code == 0, res.output
    return tmp, proj, json.loads(res.stdout)


def test_pipeline_builds_bundle_runs_and_report(first_run):
    tmp, _, summary = first_run
    assert summary["bundle"]["version"] == 1
    assert Path(summary["bundle"]["path"]) == tmp / "bundles" / "t-v0001.h5"
    assert all(not s["skipped"] for s in summary["stages"])
    index = Path(summary["report"])
    assert index == tmp / "reports" / "t" / "index.html"
    page = index.read_text()
    for section in ("Identified parameters", "Fig. 4", "Fig. 6", "Fig. 8", "Fig. 9", "Provenance"):
        assert section in page
    figs = sorted(p.name for p in (index.parent / "figures").iterdir())
    assert {"fig4_tables.png", "fig6_friction.png", "fig8_dtc_error.png", "run1_fig9.png",
            "run1_fig10.png", "coastdown_hydraulic.png"} <= set(figs)
    # the identified values are compared with the truth and pass their targets
    assert "FAIL" not in page.split('id="tables"')[0]
    run = summary["runs"]["short"]
    assert run["tracking"]["before_release"]["omega1"]["rms"] < 1.0


def test_pipeline_skips_unchanged_and_reruns_changed(first_run, datasets_dir):
    tmp, proj, _ = first_run
    res = runner.invoke(app, ["pipeline", str(proj), "--json"])
    assert res.exit_code == 0, res.output
    again = json.loads(res.stdout)
    assert all(s["skipped"] for s in again["stages"])
    assert again["bundle"]["version"] == 1
    assert "skipped" in res.stderr
    # change one option: that stage, the bundle and the runs downstream rerun, nothing else
    text = proj.read_text().replace("zeta_tol = 0.005", "zeta_tol = 0.006")
    proj.write_text(text)
    res = runner.invoke(app, ["pipeline", str(proj), "--json"])
    assert res.exit_code == 0, res.output
    third = json.loads(res.stdout)
    ran = {s["name"] for s in third["stages"] if not s["skipped"]}
    assert ran == {"build-tables", "bundle build", "emulate short"}
    assert third["bundle"]["version"] == 2
    from rptcal.bundle import load

    b2, b1 = load(third["bundle"]["path"]), load(again["bundle"]["path"])
    assert b2.parent_sha256 == b1.content_sha256


def test_project_file_errors(tmp_path, datasets_dir):
    p = _project(tmp_path, datasets_dir, extra="\n[dtc.extra]\nx = 1\n")
    with pytest.raises(ConfigError, match="unknown"):
        load_project(p)
    p.write_text(p.read_text().replace("[dtc.extra]\nx = 1\n", "").replace("zeta_tol", "zeta_tool"))
    with pytest.raises(ConfigError, match="did you mean 'zeta_tol'"):
        load_project(p)
    p.write_text('[project]\nname = "x"\n[tables]\ncfd = ["nope.parquet"]\n')
    with pytest.raises(ConfigError, match="nope.parquet: file not found"):
        load_project(p)
    res = runner.invoke(app, ["pipeline", str(tmp_path / "missing.toml")])
    assert res.exit_code == 1
    assert res.stderr.strip().startswith("error: ") and "file not found" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_report_refuses_existing_and_leaves_nothing_on_error(first_run, tmp_path):
    tmp, _, summary = first_run
    bundle = summary["bundle"]["path"]
    out = tmp_path / "rep"
    res = runner.invoke(app, ["report", bundle, str(tmp_path / "nope.parquet"), "-o", str(out)])
    assert res.exit_code == 1 and "nope.parquet: file not found" in res.stderr
    assert not out.exists() and not list(tmp_path.glob(".rep.*"))
    res = runner.invoke(app, ["report", bundle, "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    assert Path(json.loads(res.stdout)["index"]).exists()
    res = runner.invoke(app, ["report", bundle, "-o", str(out)])
    assert res.exit_code == 1 and "output exists" in res.stderr


def test_fig6_draws_the_drivetrain_table_where_both_machines_were_measured(first_run):
    # The IM is measured in both directions, the PMSM in one: their sum is drawn only where
    # both are measured (outside it one table would be extrapolated, not measured).
    import matplotlib

    matplotlib.use("Agg")
    from rptcal.bundle import load
    from rptcal.report.figures import friction_figure

    tmp, _, summary = first_run
    bundle = load(summary["bundle"]["path"])
    fig = friction_figure(bundle)
    for ax in fig.axes:
        lines = [ln for ln in ax.get_lines() if "drivetrain" in (ln.get_label() or "")]
        assert len(lines) == 1
        x = lines[0].get_xdata()
        assert x.min() > 0.0 and x.max() == pytest.approx(157.2, abs=0.1)
