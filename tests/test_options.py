"""One options dataclass per stage command (issue #15): the command line, the project file and the
stage functions all take the same options, checked the same way."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.errors import ConfigError, InputError
from rptcal.options import BuildTables, CalibrateDtc, FitFriction, IdentifyInertia, specs, values
from rptcal.pipeline.project import SECTIONS, load_project

runner = CliRunner()

#: Command-line options whose project key is implied by the section (the setup, the machine of
#: each emulator friction log) or that name inputs the section lists under their own key.
IMPLIED = {"setup", "component"}


def _cli_options(command: str) -> set[str]:
    """The option names (``--zeta-tol`` → ``zeta_tol``) of ``rptcal <command> --help``."""
    import typer.main

    cmd = typer.main.get_command(app).commands[command]
    return {p.name for p in cmd.params if p.param_type_name == "option"}


#: Command-line options that are no options of the stage (outputs and the run's behaviour).
NOT_OPTIONS = {"output", "plot", "json_out", "force", "help", "rig", "scenario", "friction"}


@pytest.mark.parametrize(("command", "sections"), [
    ("build-tables", ["tables"]),
    ("fit-friction", ["friction.hydraulic"]),
    ("identify-inertia", ["inertia.hydraulic", "inertia.emulator"]),
    ("calibrate-dtc", ["dtc"]),
    ("emulate", ["emulate"]),
])
def test_every_cli_option_is_a_project_key(command, sections):
    wanted = _cli_options(command) - NOT_OPTIONS - IMPLIED
    assert wanted
    for sec in sections:
        assert wanted <= set(SECTIONS[sec].keys()), (sec, wanted - set(SECTIONS[sec].keys()))


def test_emulator_friction_section_has_every_option_of_the_setup():
    keys = set(SECTIONS["friction.emulator"].keys())
    wanted = _cli_options("fit-friction") - NOT_OPTIONS - IMPLIED - {"offset_from"}
    assert wanted <= keys and "offset_from" not in keys   # hydraulic only


def test_cli_options_come_from_the_dataclass():
    for command, cls in (("build-tables", BuildTables), ("fit-friction", FitFriction),
                         ("identify-inertia", IdentifyInertia), ("calibrate-dtc", CalibrateDtc)):
        declared = {n for n, (_, s) in specs(cls).items() if s.cli}
        assert declared <= _cli_options(command), command


def test_defaults_and_checks_are_declared_once():
    assert BuildTables().zeta_tol == 0.005
    with pytest.raises(InputError, match=r"^--zeta-tol must be a positive number, got -1\.0$"):
        BuildTables(zeta_tol=-1.0)
    with pytest.raises(InputError, match=r"^--settle -1\.0: expected a number >= 0$"):
        FitFriction(setup="hydraulic", settle=-1.0)
    with pytest.raises(InputError, match="--offset-from applies to --setup hydraulic"):
        FitFriction(setup="emulator", offset_from=["x.parquet"])
    assert IdentifyInertia(setup="emulator").end_speed == 35.0
    with pytest.raises(InputError, match=r"^--reference 'x': expected shaft or airgap$"):
        CalibrateDtc(reference="x")


# --- the project file ---------------------------------------------------------------------------

def _write(tmp: Path, datasets: Path, body: str) -> Path:
    d = datasets.resolve()
    p = tmp / "project.toml"
    p.write_text(f'[project]\nname = "t"\nrig = "{d / "rig.toml"}"\nwork = "work"\n'
                 f'bundles = "bundles"\nreports = "reports"\n{body.format(d=d)}')
    return p


def test_project_sets_every_option(tmp_path, datasets_dir):
    p = _write(tmp_path, datasets_dir, """
[tables]
cfd = ["{d}/cfd_runs.parquet"]
zeta_tol = 0.004
zeta_step = 0.05
strict = true
[friction.hydraulic]
logs = ["{d}/friction_hydraulic.parquet"]
offset_from = ["{d}/coastdown_hydraulic_1.parquet"]
robust = "huber"
f_scale = 0.2
settle = 1.5
min_duration = 0.8
omega_min = 3.0
accept_poor_fit = true
rate = 100.0
[friction.emulator]
im = ["{d}/friction_emulator_im.parquet"]
pmsm = ["{d}/friction_emulator_pmsm.parquet"]
robust = true
offset = "none"
[inertia.hydraulic]
logs = ["{d}/coastdown_hydraulic_1.parquet"]
torque_steps = ["{d}/torquestep_hydraulic.parquet"]
t0 = [1.0]
omega_end = 2.0
[inertia.emulator]
logs = ["{d}/coastdown_emulator_1.parquet"]
t0 = 1.5
[dtc]
logs = ["{d}/dtc_map.parquet"]
settle = 0.7
reference = "airgap"
""")
    proj = load_project(p)
    o = proj.options
    assert (o["tables"].zeta_tol, o["tables"].zeta_step, o["tables"].strict) == (0.004, 0.05, True)
    fh = o["friction.hydraulic"]
    assert (fh.setup, fh.robust, fh.f_scale, fh.settle, fh.min_duration, fh.omega_min,
            fh.accept_poor_fit, fh.rate) == ("hydraulic", "huber", 0.2, 1.5, 0.8, 3.0, True, 100.0)
    assert [x.name for x in fh.offset_from] == ["coastdown_hydraulic_1.parquet"]
    fe = o["friction.emulator"]
    assert (fe.setup, fe.robust, fe.offset, list(fe.component)) == (
        "emulator", "soft_l1", "none", ["im", "pmsm"])     # robust = true: soft_l1, as before
    assert (o["inertia.hydraulic"].t0, o["inertia.hydraulic"].omega_end) == ([1.0], 2.0)
    assert o["inertia.emulator"].t0 == [1.5] and o["inertia.emulator"].setup == "emulator"
    assert (o["dtc"].settle, o["dtc"].reference) == (0.7, "airgap")
    assert proj.stage("inertia.hydraulic")["torque_steps"][0].name == "torquestep_hydraulic.parquet"


def test_robust_false_is_ordinary_least_squares(tmp_path, datasets_dir):
    p = _write(tmp_path, datasets_dir, '[friction.hydraulic]\nlogs = ["{d}/friction_hydraulic.parquet"]'
                                       '\nrobust = false\n')
    assert load_project(p).options["friction.hydraulic"].loss == "linear"


@pytest.mark.parametrize(("body", "message"), [
    ('[friction.hydraulic]\nlogs = ["{d}/friction_hydraulic.parquet"]\nsetle = 1.0\n',
     "unknown key 'friction.hydraulic.setle' (did you mean 'settle'?)"),
    ('[tables]\ncfd = ["{d}/cfd_runs.parquet"]\nzeta_stp = 0.1\n',
     "unknown key 'tables.zeta_stp' (did you mean 'zeta_step'?)"),
    ('[inertia.emulator]\nlogs = ["{d}/coastdown_emulator_1.parquet"]\nomega_min = 1.0\n',
     "unknown key 'inertia.emulator.omega_min'"),
    ('[friction.emulator]\nim = ["{d}/friction_emulator_im.parquet"]\n'
     'offset_from = ["{d}/coastdown_emulator_1.parquet"]\n',
     "unknown key 'friction.emulator.offset_from'"),
])
def test_unknown_option_key_is_one_line_naming_file_and_key(tmp_path, datasets_dir, body, message):
    p = _write(tmp_path, datasets_dir, body)
    with pytest.raises(ConfigError) as err:
        load_project(p)
    assert str(err.value).startswith(f"{p}: ") and message in str(err.value)
    res = runner.invoke(app, ["pipeline", str(p)])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {p}: ") and message in lines[0]


@pytest.mark.parametrize(("body", "message"), [
    ('[tables]\ncfd = ["{d}/cfd_runs.parquet"]\nzeta_tol = -1.0\n',
     "[tables] --zeta-tol must be a positive number, got -1.0"),
    ('[friction.hydraulic]\nlogs = ["{d}/friction_hydraulic.parquet"]\nsettle = -2.0\n',
     "[friction.hydraulic] --settle -2.0: expected a number >= 0"),
    ('[friction.hydraulic]\nlogs = ["{d}/friction_hydraulic.parquet"]\nrobust = "hubber"\n',
     "did you mean 'huber'"),
    ('[friction.hydraulic]\nlogs = ["{d}/friction_hydraulic.parquet"]\nsettle = "1"\n',
     "'friction.hydraulic.settle' must be a number"),
])
def test_bad_option_value_fails_before_any_stage(tmp_path, datasets_dir, body, message):
    p = _write(tmp_path, datasets_dir, body)
    res = runner.invoke(app, ["pipeline", str(p)])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {p}: ") and message in lines[0]
    assert not (tmp_path / "work").exists()


# --- the options reach the stage ----------------------------------------------------------------

class _Stop(Exception):
    pass


def test_pipeline_passes_every_option_to_the_stage(tmp_path, datasets_dir, monkeypatch):
    """run.py hands each stage its dataclass's fields: nothing is picked by hand."""
    import rptcal.commands.build_tables as bt
    import rptcal.commands.calibrate_dtc as cd
    import rptcal.commands.fit_friction as ff
    import rptcal.commands.identify_inertia as ii

    seen: dict[str, dict] = {}

    def fake(name, stop=False):
        def stage(*args, output, **kw):
            seen.setdefault(name, []).append(kw)
            Path(output).write_bytes(b"x")
            if stop:
                raise _Stop
            return {}
        return stage

    monkeypatch.setattr(bt, "build_tables", fake("tables"))
    monkeypatch.setattr(ff, "fit_friction", fake("friction"))
    monkeypatch.setattr(ii, "identify_inertia", fake("inertia"))
    monkeypatch.setattr(cd, "calibrate_dtc", fake("dtc", stop=True))
    p = _write(tmp_path, datasets_dir, """
[tables]
cfd = ["{d}/cfd_runs.parquet"]
zeta_step = 0.05
[friction.hydraulic]
logs = ["{d}/friction_hydraulic.parquet"]
settle = 1.5
omega_min = 3.0
f_scale = 0.2
robust = "cauchy"
[friction.emulator]
im = ["{d}/friction_emulator_im.parquet"]
pmsm = ["{d}/friction_emulator_pmsm.parquet"]
min_duration = 0.7
[inertia.hydraulic]
logs = ["{d}/coastdown_hydraulic_1.parquet"]
t0 = 1.25
accept_poor_fit = true
[dtc]
logs = ["{d}/dtc_map.parquet"]
settle = 0.9
rate = 50.0
""")
    from rptcal.pipeline.run import run_pipeline

    with pytest.raises(_Stop):
        run_pipeline(p)
    assert seen["tables"][0]["zeta_step"] == 0.05 and seen["tables"][0]["zeta_tol"] == 0.005
    hyd, emu = seen["friction"]
    assert (hyd["setup"], hyd["settle"], hyd["omega_min"], hyd["f_scale"], hyd["robust"]) == (
        "hydraulic", 1.5, 3.0, 0.2, "cauchy")
    assert (emu["setup"], emu["min_duration"], emu["component"]) == ("emulator", 0.7, ["im", "pmsm"])
    assert seen["inertia"][0]["t0"] == [1.25] and seen["inertia"][0]["accept_poor_fit"] is True
    assert (seen["dtc"][0]["settle"], seen["dtc"][0]["rate"]) == (0.9, 50.0)
    for kw, cls in ((seen["tables"][0], BuildTables), (hyd, FitFriction),
                    (seen["inertia"][0], IdentifyInertia), (seen["dtc"][0], CalibrateDtc)):
        assert {f.name for f in dataclasses.fields(cls)} <= set(kw)


def test_project_option_changes_the_result_as_the_cli_option(tmp_path, datasets_dir):
    """settle, omega_min, f_scale and robust set in a project give the CLI's fragment values."""
    from rptcal.commands.fit_friction import fit_friction

    log = datasets_dir / "friction_hydraulic.parquet"
    p = _write(tmp_path, datasets_dir, f"""
[friction.hydraulic]
logs = ["{log.resolve()}"]
settle = 1.2
omega_min = 5.0
robust = "huber"
f_scale = 0.05
""")
    opts = load_project(p).options["friction.hydraulic"]
    from_project = fit_friction([log], output=tmp_path / "p.h5", **values(opts))
    res = runner.invoke(app, ["fit-friction", str(log), "--setup", "hydraulic", "-o",
                              str(tmp_path / "c.h5"), "--settle", "1.2", "--omega-min", "5.0",
                              "--robust", "huber", "--f-scale", "0.05", "--json"])
    assert res.exit_code == 0, res.stderr
    from_cli = json.loads(res.stdout)
    default = fit_friction([log], setup="hydraulic", output=tmp_path / "d.h5")
    for r in ("runner1", "runner2"):
        assert from_project[r]["alpha"] == from_cli[r]["alpha"]
        assert from_project[r]["beta"] == from_cli[r]["beta"]
        assert from_project[r]["n_plateaus"] == from_cli[r]["n_plateaus"]
    assert any(from_project[r]["alpha"] != default[r]["alpha"] for r in ("runner1", "runner2"))


def test_zeta_tol_in_a_project_gives_the_tables_of_the_cli_option(tmp_path, datasets_dir):
    from rptcal.commands.build_tables import build_tables

    d = datasets_dir.resolve()
    p = _write(tmp_path, datasets_dir, '[tables]\ncfd = ["{d}/cfd_runs.parquet"]\nzeta_tol = 0.02\n')
    opts = load_project(p).options["tables"]
    a = build_tables([d / "cfd_runs.parquet"], rig=d / "rig.toml", output=tmp_path / "a.h5",
                     **values(opts))
    res = runner.invoke(app, ["build-tables", str(d / "cfd_runs.parquet"), "--rig",
                              str(d / "rig.toml"), "-o", str(tmp_path / "b.h5"), "--zeta-tol",
                              "0.02", "--json"])
    assert res.exit_code == 0, res.stderr
    b = json.loads(res.stdout)
    assert a["pump"]["runner1"]["zeta_values"] == b["pump"]["runner1"]["zeta_values"]
