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
    # one self-contained file: every figure embedded, named by scenario, no folder of PNGs
    assert sorted(p.name for p in index.parent.iterdir()) == [".rptcal-output.json", "index.html"]
    for name in ("fig4_tables", "fig6_friction", "fig8_dtc_error", "short_fig9", "short_fig10",
                 "coastdown_hydraulic"):
        assert f'<figure id="{name}"><img src="data:image/png;base64,' in page, name
    assert "figures/" not in page and "run1_" not in page
    # no absolute local paths (the project folder, the datasets), one version string
    assert str(tmp) not in page and str(Path(__file__).resolve().parents[1]) not in page
    from rptcal.provenance import creator_version

    assert page.count(f"report by rptcal {creator_version()}") == 1
    assert oct(index.parent.stat().st_mode & 0o777) != oct(0o700)
    # tables: no grid reading of the union of λ, no always-zero RMSE column, error bars said
    assert "λ breakpoints (union of the lines)" in page and "RMSE C_h" not in page
    assert "not the standard error" in page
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
    assert "report" in {s["name"] for s in again["stages"]}     # the report is cached too
    assert again["bundle"]["version"] == 1
    assert "skipped" in res.stderr
    # change one option: that stage, the bundle and the runs downstream rerun, nothing else
    text = proj.read_text().replace("zeta_tol = 0.005", "zeta_tol = 0.006")
    proj.write_text(text)
    res = runner.invoke(app, ["pipeline", str(proj), "--json"])
    assert res.exit_code == 0, res.output
    third = json.loads(res.stdout)
    ran = {s["name"] for s in third["stages"] if not s["skipped"]}
    assert ran == {"build-tables", "bundle build", "emulate short", "report"}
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


def _chromium() -> str | None:
    import shutil

    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        if (path := shutil.which(name)) is not None:
            return path
    return None


def _broken_images(browser: str, page: Path, tmp: Path) -> tuple[int, int]:
    """(images, broken images) of ``page`` as headless Chromium renders it."""
    import re
    import subprocess

    probe = ("<script>window.addEventListener('load',()=>{const im=[...document.images];"
             "document.body.setAttribute('data-images',im.length);document.body.setAttribute("
             "'data-broken',im.filter(i=>!(i.complete&&i.naturalWidth>0)).length)})</script>")
    copy = tmp / "probe.html"
    copy.write_text(page.read_text(encoding="utf-8").replace("</body>", probe + "</body>"),
                    encoding="utf-8")
    res = subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu",
                          "--virtual-time-budget=20000", "--dump-dom", copy.as_uri()],
                         capture_output=True, text=True, timeout=180)
    m = re.search(r'data-images="(\d+)" data-broken="(\d+)"', res.stdout)
    assert m, f"no result from {browser}: {res.stderr[-500:]}"
    return int(m.group(1)), int(m.group(2))


def test_report_opens_in_chromium_with_every_figure(first_run, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("Chromium is not installed (apt-get install chromium): the headless "
                    "rendering check of the report needs it")
    _, _, summary = first_run
    index = Path(summary["report"])
    n_fig = index.read_text(encoding="utf-8").count("<figure ")
    images, broken = _broken_images(browser, index, tmp_path)
    assert images == n_fig >= 6 and broken == 0
    # the probe itself sees a broken image
    bad = tmp_path / "bad.html"
    bad.write_text('<html><body><img src="data:image/png;base64,AAAA"></body></html>')
    assert _broken_images(browser, bad, tmp_path) == (1, 1)
