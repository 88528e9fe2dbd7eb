"""``rptcal pipeline`` checks every input before any stage runs, and trusts a stage's output only
while it is the file the stage wrote (issue #14, Reliability)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import pytest
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.pipeline.cache import remember, stage_key, stage_state

runner = CliRunner()


def _project(tmp: Path, datasets: Path, extra: str = "") -> Path:
    d = datasets.resolve()
    p = tmp / "project.toml"
    p.write_text(f"""
[project]
name = "c"
rig = "{d / 'rig.toml'}"
bundles = "bundles"
reports = "reports"
work = "work"

[tables]
cfd = ["{d / 'cfd_runs.parquet'}"]

[friction.hydraulic]
logs = ["{d / 'friction_hydraulic.parquet'}"]
{extra}
""")
    return p


def _one_error(res) -> str:
    assert res.exit_code == 1, (res.exit_code, res.stderr)
    assert "Traceback" not in res.stderr and res.stdout == ""
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, res.stderr
    return lines[0]


def _nothing_made(tmp: Path) -> None:
    """No stage ran: no work folder, no bundle version, no report."""
    for name in ("work", "bundles", "reports"):
        assert not (tmp / name).exists(), name


def _scenario(tmp: Path, datasets: Path, edit=None) -> Path:
    text = (datasets / "scenarios" / "pump.toml").read_text()
    if edit is not None:
        text = edit(text)
    p = tmp / "scen.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("fallhead = 5.0", "falhead = 5.0"), "unknown key 'falhead'"),
    (lambda t: t.replace("omega1 = 120.0", "omega1 = 999.0"), "exceeds the rig's omega_max"),
    (lambda t: t.replace('mode = "pump"', 'mode = "pumpe"'), "'mode' must be 'pump' or"),
    (lambda t: t + "\n[[profile\n", "TOML syntax error"),
])
def test_bad_scenario_is_an_error_before_any_stage(tmp_path, datasets_dir, edit, message):
    scen = _scenario(tmp_path, datasets_dir, edit)
    proj = _project(tmp_path, datasets_dir, f'[emulate]\nscenarios = ["{scen}"]\n')
    res = runner.invoke(app, ["pipeline", str(proj)])
    line = _one_error(res)
    assert str(scen) in line and message in line
    assert "pipeline: build-tables" not in res.stderr
    _nothing_made(tmp_path)


def test_bad_plant_channels_or_truth_is_an_error_before_any_stage(tmp_path, datasets_dir):
    scen = _scenario(tmp_path, datasets_dir)
    plant = tmp_path / "plant.toml"
    plant.write_text('format = "rptcal.plantx"\n')
    proj = _project(tmp_path, datasets_dir,
                    f'[emulate]\nscenarios = ["{scen}"]\nplant = "{plant}"\n')
    line = _one_error(runner.invoke(app, ["pipeline", str(proj)]))
    assert str(plant) in line and "'format'" in line
    _nothing_made(tmp_path)

    cmap = tmp_path / "map.toml"
    cmap.write_text("[channels\n")
    proj.write_text(proj.read_text().replace("[friction.hydraulic]",
                                             f'[friction.hydraulic]\nchannels = "{cmap}"'))
    proj.write_text(proj.read_text().replace(f'plant = "{plant}"\n', ""))
    line = _one_error(runner.invoke(app, ["pipeline", str(proj)]))
    assert str(cmap) in line
    _nothing_made(tmp_path)

    proj = _project(tmp_path, datasets_dir)
    truth = tmp_path / "truth.json"
    truth.write_text('{"friction": {"emulator": {}}}')
    proj.write_text(proj.read_text().replace('work = "work"', f'work = "work"\ntruth = "{truth}"'))
    line = _one_error(runner.invoke(app, ["pipeline", str(proj)]))
    assert str(truth) in line and "missing key 'friction.hydraulic'" in line
    _nothing_made(tmp_path)


def test_folder_or_unreadable_input_is_an_error_before_any_stage(tmp_path, datasets_dir):
    folder = tmp_path / "logs.parquet"
    folder.mkdir()
    proj = _project(tmp_path, datasets_dir, f'[dtc]\nlogs = ["{folder}"]\n')
    line = _one_error(runner.invoke(app, ["pipeline", str(proj)]))
    assert "'dtc.logs'" in line and str(folder) in line and "folder" in line
    _nothing_made(tmp_path)
    if os.geteuid() == 0:
        return  # root reads a file of mode 000
    locked = tmp_path / "locked.parquet"
    locked.write_bytes(b"x")
    locked.chmod(0)
    proj = _project(tmp_path, datasets_dir, f'[dtc]\nlogs = ["{locked}"]\n')
    line = _one_error(runner.invoke(app, ["pipeline", str(proj)]))
    assert "'dtc.logs'" in line and "cannot read" in line
    _nothing_made(tmp_path)


def test_edited_fragment_reruns_its_stage_and_makes_no_bundle_version(tmp_path, datasets_dir):
    proj = _project(tmp_path, datasets_dir)
    res = runner.invoke(app, ["pipeline", str(proj), "--json"])
    assert res.exit_code == 0, res.stderr
    first = json.loads(res.stdout)
    frag = tmp_path / "work" / "friction_hydraulic.h5"
    with h5py.File(frag, "r") as f:
        alpha = float(f["/friction/hydraulic/runner1"].attrs["alpha"])
    with h5py.File(frag, "a") as f:       # an edit by hand: +40 %
        f["/friction/hydraulic/runner1"].attrs["alpha"] = 1.4 * alpha

    res = runner.invoke(app, ["pipeline", str(proj), "--json"])
    assert res.exit_code == 0, res.stderr
    second = json.loads(res.stdout)
    ran = {s["name"] for s in second["stages"] if not s["skipped"]}
    assert ran == {"fit-friction hydraulic"}
    info = [ln for ln in res.stderr.splitlines() if "friction_hydraulic.h5 changed" in ln]
    assert len(info) == 1 and "runs again" in info[0] and not info[0].startswith("warning")
    with h5py.File(frag, "r") as f:          # the stage's own result is back
        assert float(f["/friction/hydraulic/runner1"].attrs["alpha"]) == pytest.approx(alpha)
    assert second["bundle"] == first["bundle"]   # still version 1, nothing built on the edit
    assert sorted(p.name for p in (tmp_path / "bundles").iterdir()) == ["c-v0001.h5"]

    res = runner.invoke(app, ["pipeline", str(proj), "--json"])
    assert res.exit_code == 0, res.stderr
    assert all(s["skipped"] for s in json.loads(res.stdout)["stages"])

    # an edited report is replaced as well
    index = Path(first["report"])
    index.write_text(index.read_text() + "<!-- edited -->")
    res = runner.invoke(app, ["pipeline", str(proj), "--json"])
    assert res.exit_code == 0, res.stderr
    assert {s["name"] for s in json.loads(res.stdout)["stages"] if not s["skipped"]} == {"report"}
    assert "edited" not in index.read_text()


def test_stage_state_unit(tmp_path):
    inp, out, extra = tmp_path / "in.txt", tmp_path / "out.txt", tmp_path / "out.json"
    inp.write_text("a")
    key = stage_key("s", [inp], {"x": 1})
    assert stage_state([out, extra], key)[0] == "new"
    out.write_text("result")
    extra.write_text("{}")
    remember([out, extra], key)
    assert stage_state([out, extra], key) == ("fresh", "")
    assert stage_state([out, extra], stage_key("s", [inp], {"x": 2}))[0] == "changed"
    # an output of an earlier stage counts by that stage's key, not its bytes
    k1 = stage_key("t", [out], {}, produced={out: key})
    extra.write_text('{"edited": true}')
    state, reason = stage_state([out, extra], key)
    assert state == "edited" and "out.json changed" in reason
    assert stage_key("t", [out], {}, produced={out: key}) == k1
    # a key file of an older rptcal (the key alone) is not trusted
    (tmp_path / "out.txt.key").write_text(key + "\n")
    assert stage_state([out], key)[0] == "edited"
