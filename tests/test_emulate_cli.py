"""``rptcal emulate`` on the command line: outputs, --json, --plot, errors and exit codes."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from test_runtime_helpers import scenario_text, truth_bundle
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.runtime.run import RUN_COLUMNS


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def bundle(truth, tmp_path_factory):
    return truth_bundle(tmp_path_factory.mktemp("cli_bundle"), truth, "airgap")


@pytest.fixture()
def scenario(tmp_path):
    p = tmp_path / "turbine.toml"
    p.write_text(scenario_text("turbine", duration=2.5, release_at=1.5))
    return p


def test_emulate_writes_the_run_and_prints_the_summary(bundle, scenario, tmp_path):
    out = tmp_path / "runs" / "run.parquet"
    plot = tmp_path / "runs" / "run.png"
    res = invoke("emulate", bundle, "--scenario", scenario, "-o", out, "--plot", plot, "--json")
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)              # stdout holds the JSON object only
    assert list(summary) == ["steady", "tracking", "inertia", "fidelity", "timing", "output",
                             "plot", "warnings", "units"]
    assert summary["output"] == str(out)
    assert summary["fidelity"]["plant"] == "bundle"
    assert "plant: built from the bundle itself" in res.stderr
    assert summary["timing"]["steps"] == 2501 and summary["timing"]["us_per_step"] > 0
    assert set(summary["inertia"]) == {"runner1", "runner2"}
    for part in (summary["tracking"], summary["tracking"]["before_release"]):
        assert {k: set(part[k]) for k in ("omega1", "omega2", "Q")} == \
            {k: {"rms", "max"} for k in ("omega1", "omega2", "Q")}
        assert all(part[k]["rms"] >= 0.0 for k in ("omega1", "omega2", "Q"))
    df = pd.read_parquet(out)
    # SPEC §6's columns first, then the extras (sensor torques, excitation, reference torques)
    assert list(df.columns)[:len(RUN_COLUMNS)] == list(RUN_COLUMNS)
    from rptcal.runtime.run import EXTRA_COLUMNS

    assert set(df.columns[len(RUN_COLUMNS):]) <= set(EXTRA_COLUMNS)
    assert len(df) == 2501 and df["fault"].dtype.kind == "i" and (df["fault"] == 0).all()
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out}" in res.stderr and "inertia seen in the release" in res.stderr


@pytest.mark.parametrize("suffix", [".csv", ".h5"])
def test_other_formats(bundle, scenario, tmp_path, suffix):
    out = tmp_path / f"run{suffix}"
    res = invoke("emulate", bundle, "--scenario", scenario, "-o", out)
    assert res.exit_code == 0, res.stderr
    assert res.stdout == ""                         # no --json: nothing on stdout
    from rptcal.runtime import Run

    assert len(Run.read(out)) == 2501


def test_existing_output_needs_force(bundle, scenario, tmp_path):
    out = tmp_path / "run.csv"
    out.write_text("keep me\n")
    res = invoke("emulate", bundle, "--scenario", scenario, "-o", out)
    assert res.exit_code == 1
    assert res.stderr.strip() == f"error: {out}: output exists (use --force to overwrite)"
    assert out.read_text() == "keep me\n"
    res = invoke("emulate", bundle, "--scenario", scenario, "-o", out, "--force")
    assert res.exit_code == 0, res.stderr
    assert out.read_text().startswith("t,omega_ref1,omega_ref2,omega1,omega2,")


def test_bad_scenario_fails_with_one_line_and_no_output(bundle, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(scenario_text("pump").replace("drive_lag", "drive_lagg"))
    out = tmp_path / "run.parquet"
    res = invoke("emulate", bundle, "--scenario", bad, "-o", out)
    assert res.exit_code == 1
    assert res.stderr.strip() == (f"error: {bad}: unknown key 'plant.drive_lagg' (did you mean "
                                  "'plant.drive_lag'?)")
    assert not out.exists()


def test_start_outside_the_stability_limits_fails_before_writing(bundle, tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(scenario_text("pump").replace("fallhead = 5.0", "fallhead = 40.0"))
    out = tmp_path / "run.parquet"
    res = invoke("emulate", bundle, "--scenario", sc, "-o", out, "--plot", tmp_path / "p.png")
    assert res.exit_code == 1
    line = res.stderr.strip().splitlines()[-1]
    assert line.startswith(f"error: {sc}: 'profile[1]' (omega1 = 120, omega2 = 114 rad/s) has no "
                           "steady flow inside the stability limits at fallhead 40 m")
    assert not out.exists() and not (tmp_path / "p.png").exists()


@pytest.mark.parametrize(("args", "message"), [
    (["-o", "{tmp}/run.txt"], "error: {tmp}/run.txt: unknown run format '.txt' (use .csv, "
                              ".parquet or .h5)"),
    (["-o", "{tmp}/run.csv", "--plot", "{tmp}/fig.xyz"], "error: {tmp}/fig.xyz: unsupported "
                                                         "figure format '.xyz'"),
])
def test_bad_output_names(bundle, scenario, tmp_path, args, message):
    res = invoke("emulate", bundle, "--scenario", scenario,
                 *[a.format(tmp=tmp_path) for a in args])
    assert res.exit_code == 1
    assert res.stderr.strip().startswith(message.format(tmp=tmp_path))
    assert not any(p.suffix in (".txt", ".csv", ".xyz") for p in tmp_path.iterdir())


def test_missing_or_invalid_bundle(scenario, tmp_path):
    res = invoke("emulate", tmp_path / "none.h5", "--scenario", scenario, "-o", tmp_path / "r.csv")
    assert res.exit_code == 1
    assert res.stderr.strip() == f"error: {tmp_path / 'none.h5'}: file not found"
    fake = tmp_path / "fake.h5"
    fake.write_bytes(b"not hdf5")
    res = invoke("emulate", fake, "--scenario", scenario, "-o", tmp_path / "r.csv")
    assert res.exit_code == 1 and res.stderr.startswith(f"error: {fake}: ")
    assert not (tmp_path / "r.csv").exists()


def test_malformed_command_line_exits_2(bundle, tmp_path):
    res = invoke("emulate", bundle, "-o", tmp_path / "r.csv")          # no --scenario
    assert res.exit_code == 2
    res = invoke("emulate", bundle, "--scenario", "s.toml", "-o", "r.csv", "--bogus")
    assert res.exit_code == 2


def test_help_has_an_example():
    res = invoke("emulate", "--help")
    assert res.exit_code == 0
    assert "Example: rptcal emulate" in " ".join(res.stdout.split())


def test_delivered_torque_of_a_saved_run_matches_the_sensor(bundle, tmp_path):
    """Fig. 10 from a run file: the drive's steady response to the logged setpoints equals the
    sensor torque of the run in memory over the constant-speed windows."""
    scenario = tmp_path / "turbine.toml"
    # 2 s after the step, so that the speed controller has settled in the last 1 s window
    scenario.write_text(scenario_text("turbine", duration=4.0, release_at=3.0))
    from rptcal.bundle import load
    from rptcal.commands.emulate import delivered_torque
    from rptcal.report.emulate_plot import plot_emulation
    from rptcal.runtime import EmulatorParams, EmulatorRig, Run, load_scenario, simulate

    b = load(bundle)
    sc = load_scenario(scenario)
    run = simulate(sc, EmulatorParams.from_bundle(b, sc.mode, sc.fallhead),
                   EmulatorRig.from_bundle(b, drive_lag=sc.plant.drive_lag), progress=False)
    saved = Run.read(run.save(tmp_path / "run.h5"))
    assert "tau1" not in saved.data
    live, from_file = delivered_torque(b, run), delivered_torque(b, saved)
    t = run["t"]
    for seg in run.steady():
        sel = (t >= seg["t_start"]) & (t < seg["t_end"])
        for r in ("runner1", "runner2"):
            # the sensor lags the steady response by the drive lag (4 ms) times the torque's
            # residual drift while the speed controller settles (≲ 10 N·m/s): ≲ 0.05 N·m
            assert np.mean(from_file[r][sel]) == pytest.approx(np.mean(live[r][sel]), abs=0.05)
            # and the calibration delivers τ_r (Fig. 10) within 0.1 N·m
            assert np.mean(live[r][sel]) == pytest.approx(
                seg["tau_r" + r[-1]], abs=0.1)
    fig = plot_emulation(saved, delivered=from_file, title="x")
    assert len(fig.get_axes()) == 8     # Fig. 9: 4 panels (with τ̂_r − τ_h), Fig. 10: 4


def test_emulate_with_an_independent_plant(bundle, scenario, tmp_path, datasets_dir):
    out = tmp_path / "run.h5"
    plant = datasets_dir / "plant.toml"
    res = invoke("emulate", bundle, "--scenario", scenario, "--plant", plant, "-o", out, "--json")
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    fid = summary["fidelity"]
    assert fid["plant"] == str(plant) and fid["estimator"] == "observer"
    assert "plant: built from the bundle" not in res.stderr
    assert f"plant: {plant} (independent of the bundle" in res.stderr
    # the one speed step of the scenario, emulated and hydraulic setup
    assert [s["runner"] for s in fid["steps"]] == [1]
    # the run file keeps the metadata: read back, the fidelity is the same
    from rptcal.runtime.run import Run

    back = Run.read(out)
    assert back.meta["plant"] == str(plant)
    assert back.fidelity()["steps"][0]["overshoot"] == pytest.approx(
        fid["steps"][0]["overshoot"], rel=1e-12)


def test_emulate_with_a_bad_plant_file(bundle, scenario, tmp_path, datasets_dir):
    bad = tmp_path / "plant.toml"
    bad.write_text((datasets_dir / "plant.toml").read_text().replace("J_pmsm = ", "J_pmms = ", 1))
    out = tmp_path / "run.parquet"
    res = invoke("emulate", bundle, "--scenario", scenario, "--plant", bad, "-o", out)
    assert res.exit_code == 1
    assert res.stderr.strip() == (f"error: {bad}: unknown key 'runner1.J_pmms' (did you mean "
                                  "'runner1.J_pmsm'?)")
    assert "Traceback" not in res.stderr and not out.exists()
