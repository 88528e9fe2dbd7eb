"""``rptcal fit-friction`` and ``rptcal identify-inertia`` through the command line (SPEC §4)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.io.fragment import read_fragment

QUANTUM = 2 * np.pi / (4096 * 1e-3)


def run(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def one_error_line(res) -> str:
    """The single ``error: …`` line of a failed run (exit 1, nothing else on stderr)."""
    assert res.exit_code == 1, (res.exit_code, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, res.stderr
    assert res.stdout == ""
    return lines[0]


def encoder(w, dt=1e-3):
    counts = np.floor((np.cumsum(w) * dt + 0.2) * 4096 / (2 * np.pi))
    return np.diff(counts, prepend=counts[0] - w[0] * dt * 4096 / (2 * np.pi)) * QUANTUM


def staircase_frame(levels, hold=2.5, ramp=0.4, dt=1e-3, seed=0):
    rng = np.random.default_rng(seed)
    parts, w_now = [], 0.0
    for level in levels:
        x = np.arange(int(ramp / dt)) / int(ramp / dt)
        parts += [w_now + (level - w_now) * 0.5 * (1 - np.cos(np.pi * x)),
                  np.full(int(hold / dt), float(level))]
        w_now = level
    w = np.concatenate(parts)
    tau = 0.02 * w + 2.0 * np.sign(w) + 0.5 * np.gradient(w, dt) + rng.normal(0, 0.2, w.size)
    return pd.DataFrame({"t": np.arange(w.size) * dt, "omega1": encoder(w), "tau1": tau})


def coastdown_frame(*, w0=120.0, J=0.5, alpha=0.02, beta=2.0, T0=1.0, end=22.0, release=True,
                    dt=1e-3):
    t = np.arange(0.0, end, dt)
    tt = np.clip(t - T0, 0.0, None)
    w = np.maximum((w0 + beta / alpha) * np.exp(-alpha * tt / J) - beta / alpha, 0.0)
    hold = alpha * w0 + beta
    if not release:
        w = np.full(t.size, w0)
    tau_set = np.where((t < T0) | (not release), hold, 0.0)
    return pd.DataFrame({"t": t, "omega1": encoder(w), "tau_set1": tau_set})


def write(frame, path):
    frame.to_parquet(path, index=False) if path.suffix == ".parquet" else \
        frame.to_csv(path, index=False)
    return path


# --- success on the committed datasets -----------------------------------------------------------

@pytest.fixture(scope="module")
def hydraulic_run(datasets_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli_h")
    frag, fig = out / "friction_h.h5", out / "friction_h.png"
    res = run("fit-friction", datasets_dir / "friction_hydraulic.parquet", "--setup", "hydraulic",
              "-o", frag, "--plot", fig, "--json")
    return res, frag, fig


def test_fit_friction_hydraulic(hydraulic_run, truth):
    res, frag, fig = hydraulic_run
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    keys = {"alpha", "beta", "alpha_std", "beta_std", "n_plateaus", "rmse", "lut_omega",
            "lut_tau", "omega", "tau"}     # lut_*: the old names, kept for one release
    assert set(summary) == {"runner1", "runner2", "output", "warnings", "units"}
    assert summary["units"]["alpha"] == "N·m·s" and summary["units"]["omega"] == "rad/s"
    for r in ("runner1", "runner2"):
        entry = summary[r]
        assert keys <= set(entry)
        assert entry["beta"] == pytest.approx(truth["friction"]["hydraulic"][r]["beta"], rel=0.02)
        assert len(entry["lut_omega"]) == len(entry["lut_tau"]) >= 3
    assert "plateaus" in res.stderr and "left out" in res.stderr  # says what it dropped
    assert fig.stat().st_size > 1000
    fragment = read_fragment(frag, kind="friction")
    assert fragment.options["setup"] == "hydraulic"
    node = fragment.group("/friction/hydraulic/runner1")
    for a in ("alpha", "beta", "alpha_std", "beta_std", "n_plateaus", "rmse"):
        assert a in node.attrs
    n = node.attrs["n_plateaus"]
    for d in ("plateau_omega", "plateau_tau", "plateau_std", "plateau_duration"):
        assert node.datasets[d].shape == (n,)
    assert node.attrs["alpha"] == pytest.approx(summary["runner1"]["alpha"])


def test_fit_friction_refuses_to_overwrite(hydraulic_run, datasets_dir):
    _, frag, _ = hydraulic_run
    before = frag.read_bytes()
    res = run("fit-friction", datasets_dir / "friction_hydraulic.parquet", "--setup", "hydraulic",
              "-o", frag)
    assert one_error_line(res) == f"error: {frag}: output exists (use --force to overwrite)"
    assert frag.read_bytes() == before


def test_fit_friction_emulator_combined_and_inertia(datasets_dir, tmp_path, truth):
    im, pm = (datasets_dir / "friction_emulator_im.parquet",
              datasets_dir / "friction_emulator_pmsm.parquet")
    frag = tmp_path / "fe.h5"
    res = run("fit-friction", im, pm, "--setup", "emulator", "-o", frag, "--json")  # names → im, pmsm
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["runner1"]["component"] == "im+pmsm"
    assert set(summary["runner1"]["im"]) >= {"alpha", "beta", "lut_omega", "lut_tau"}
    node = read_fragment(frag, kind="friction").group("/friction/emulator/runner2")
    for d in ("omega", "tau", "omega_im", "tau_im", "omega_pmsm", "tau_pmsm",
              "plateau_omega_im", "plateau_tau_pmsm", "plateau_std_im", "plateau_duration_pmsm"):
        assert d in node.datasets
    for a in ("alpha", "beta", "alpha_im", "beta_im", "alpha_im_std", "beta_pmsm_std",
              "n_plateaus_im", "rmse_pmsm"):
        assert a in node.attrs
    assert read_fragment(frag).options["component"] == "im+pmsm"

    # one component per call, then identify-inertia with both fragments (drivetrain_table)
    f_im, f_pm = tmp_path / "im.h5", tmp_path / "pm.h5"
    assert run("fit-friction", im, "--setup", "emulator", "--component", "im",
               "-o", f_im).exit_code == 0
    assert run("fit-friction", pm, "--setup", "emulator", "--component", "pmsm",
               "-o", f_pm).exit_code == 0
    node_im = read_fragment(f_im).group("/friction/emulator/runner1")
    assert "omega_im" in node_im.datasets and "omega" not in node_im.datasets
    out = tmp_path / "inertia.h5"
    res = run("identify-inertia", datasets_dir / "coastdown_emulator_1.parquet", "--friction",
              f_im, "--friction", f_pm, "--setup", "emulator", "-o", out, "--json",
              "--plot", tmp_path / "cd.svg")
    assert res.exit_code == 0, res.stderr
    s = json.loads(res.stdout)
    assert set(s["runner1"]) >= {"J", "J_std", "n_tests", "T0", "T"}
    assert s["runner1"]["n_tests"] == 1 and s["runner1"]["J_std"] is None  # one test: no spread
    # 2 %: the target (see test_inertia for the reasons of the measured 0.05 %)
    assert s["runner1"]["J"] == pytest.approx(truth["inertia"]["emulator"]["runner1"], rel=0.02)
    node = read_fragment(out, kind="inertia").group("/inertia/emulator/runner1")
    assert {"J", "J_std", "n_tests", "J_fit"} <= set(node.attrs)
    assert {"J_tests", "J_fit_tests", "T0", "T"} <= set(node.datasets)
    assert (tmp_path / "cd.svg").read_text().lstrip().startswith("<?xml")


def test_identify_inertia_hydraulic(hydraulic_run, datasets_dir, tmp_path, truth):
    _, frag, _ = hydraulic_run
    out = tmp_path / "ih.h5"
    res = run("identify-inertia", datasets_dir / "coastdown_hydraulic_1.parquet",
              datasets_dir / "coastdown_hydraulic_2.parquet", "--friction", frag,
              "--setup", "hydraulic", "-o", out, "--json")
    assert res.exit_code == 0, res.stderr
    s = json.loads(res.stdout)
    for r in ("runner1", "runner2"):
        assert s[r]["n_tests"] == 2 and len(s[r]["T0"]) == 2
        assert s[r]["J"] == pytest.approx(truth["inertia"]["hydraulic"][r], rel=0.02)
    assert "tau_set1 falls to its zero level" in res.stderr
    assert s["runner1"]["release_by"] == ["torque", "torque"]
    assert s["runner1"]["J_u"] > 0.0


# --- bad input: exit 1, one error line, no output ------------------------------------------------

def test_no_plateau(tmp_path):
    t = np.arange(0.0, 40.0, 1e-3)
    w = 4.0 * t  # a steady ramp, never a plateau
    log = write(pd.DataFrame({"t": t, "omega1": encoder(w), "tau1": 0.02 * w + 2.0}),
                tmp_path / "ramp.parquet")
    out = tmp_path / "f.h5"
    line = one_error_line(run("fit-friction", log, "--setup", "hydraulic", "-o", out))
    assert line.startswith(f"error: {log}: runner1: no speed plateau found")
    assert not out.exists()


def test_fewer_than_three_plateaus(tmp_path):
    log = write(staircase_frame([10.48, 20.96]), tmp_path / "two.parquet")
    out = tmp_path / "f.h5"
    line = one_error_line(run("fit-friction", log, "--setup", "hydraulic", "-o", out))
    assert line == (f"error: {log}: runner1: only 2 plateaus found, at least 3 are needed")
    assert not out.exists()


@pytest.fixture
def small_friction(tmp_path):
    log = write(staircase_frame([10.48, 20.96, 31.44, 41.92]), tmp_path / "stairs.parquet")
    frag = tmp_path / "fh.h5"
    res = run("fit-friction", log, "--setup", "hydraulic", "-o", frag)
    assert res.exit_code == 0, res.stderr
    return frag


def test_coastdown_without_release(tmp_path, small_friction):
    log = write(coastdown_frame(release=False), tmp_path / "held.parquet")
    out = tmp_path / "i.h5"
    line = one_error_line(run("identify-inertia", log, "--friction", small_friction,
                              "--setup", "hydraulic", "-o", out))
    assert line.startswith(f"error: {log}: runner1: no release found: the torque never falls")
    assert not out.exists()


def test_coastdown_never_reaching_the_end_speed(tmp_path, small_friction):
    log = write(coastdown_frame(end=6.0), tmp_path / "short.parquet")  # ends at ~70 rad/s
    out = tmp_path / "i.h5"
    line = one_error_line(run("identify-inertia", log, "--friction", small_friction,
                              "--setup", "hydraulic", "-o", out))
    assert line.startswith(f"error: {log}: runner1: the coast-down never reaches the end speed "
                           "0.5 rad/s (lowest")
    assert not out.exists()


def test_friction_of_the_wrong_setup(tmp_path, small_friction):
    log = write(coastdown_frame(), tmp_path / "cd.parquet")
    out = tmp_path / "i.h5"
    line = one_error_line(run("identify-inertia", log, "--friction", small_friction,
                              "--setup", "emulator", "-o", out))
    assert line == (f"error: {small_friction}: no emulator friction (/friction/emulator/runnerN; "
                    "it holds hydraulic friction)")
    assert not out.exists()


def test_emulator_needs_both_machines(tmp_path, datasets_dir):
    f_im = tmp_path / "im.h5"
    assert run("fit-friction", datasets_dir / "friction_emulator_im.parquet", "--setup",
               "emulator", "-o", f_im).exit_code == 0
    out = tmp_path / "i.h5"
    line = one_error_line(run("identify-inertia", datasets_dir / "coastdown_emulator_1.parquet",
                              "--friction", f_im, "--setup", "emulator", "-o", out))
    assert "only the im friction; the emulator drivetrain also needs the pmsm friction" in line
    assert not out.exists()


def test_log_without_the_runner_channels(tmp_path, small_friction):
    log = write(pd.DataFrame({"t": np.arange(100) * 1e-3, "temp": np.ones(100)}),
                tmp_path / "temp.csv")
    out = tmp_path / "f.h5"
    line = one_error_line(run("fit-friction", log, "--setup", "hydraulic", "-o", out))
    assert line.startswith(f"error: {log}: no drivetrain channels (need omega1 and tau1")
    half = write(pd.DataFrame({"t": np.arange(100) * 1e-3, "omega1": np.ones(100)}),
                 tmp_path / "half.csv")
    line = one_error_line(run("fit-friction", half, "--setup", "hydraulic", "-o", out))
    assert line.startswith(f"error: {half}: no channel 'tau1'")
    line = one_error_line(run("identify-inertia", log, "--friction", small_friction,
                              "--setup", "hydraulic", "-o", out))
    assert line.startswith(f"error: {log}: no channel 'omega1'")
    assert not out.exists()


def test_time_not_increasing(tmp_path, small_friction):
    frame = staircase_frame([10.48, 20.96, 31.44])
    frame.loc[500, "t"] = frame.loc[499, "t"]
    log = write(frame, tmp_path / "dup.csv")
    out = tmp_path / "f.h5"
    line = one_error_line(run("fit-friction", log, "--setup", "hydraulic", "-o", out))
    assert line.startswith(f"error: {log}: column 't', row 501: time not increasing")
    line = one_error_line(run("identify-inertia", log, "--friction", small_friction,
                              "--setup", "hydraulic", "-o", out))
    assert "time not increasing" in line
    assert not out.exists()


def test_component_errors(tmp_path):
    a = write(staircase_frame([10.48, 20.96, 31.44]), tmp_path / "run_a.parquet")
    # another staircase (seed): one log given as both machines is refused (issue #14)
    b = write(staircase_frame([10.48, 20.96, 31.44], seed=1), tmp_path / "run_b.parquet")
    out = tmp_path / "f.h5"
    line = one_error_line(run("fit-friction", a, "--setup", "emulator", "-o", out))
    assert line.startswith(f"error: {a}: cannot tell whether this log characterises the 'im'")
    line = one_error_line(run("fit-friction", a, b, tmp_path / "x.csv", "--setup", "emulator",
                              "--component", "im", "--component", "pmsm", "-o", out))
    assert line.startswith("error: --component given 2 times for 3 logs")
    line = one_error_line(run("fit-friction", a, "--setup", "hydraulic", "--component", "im",
                              "-o", out))
    assert "--component applies to --setup emulator only" in line
    assert not out.exists()
    # two logs of one machine, components once per log: pooled per component
    res = run("fit-friction", a, b, "--setup", "emulator", "--component", "im", "--component",
              "pmsm", "-o", out, "--json")
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["runner1"]["component"] == "im+pmsm"


def test_malformed_command_line(tmp_path):
    assert run("fit-friction", "x.csv", "--setup", "water", "-o", tmp_path / "f.h5"
               ).exit_code == 2
    assert run("fit-friction", "x.csv", "-o", tmp_path / "f.h5").exit_code == 2  # no --setup
    assert run("identify-inertia", "x.csv", "--setup", "hydraulic", "-o", tmp_path / "f.h5"
               ).exit_code == 2  # no --friction


def test_missing_log_file(tmp_path):
    out = tmp_path / "f.h5"
    line = one_error_line(run("fit-friction", tmp_path / "nope.csv", "--setup", "hydraulic",
                              "-o", out))
    assert line == f"error: {tmp_path / 'nope.csv'}: no such file"
    assert not out.exists()


def test_robust_option(tmp_path):
    log = write(staircase_frame([10.48, 20.96, 31.44, 41.92]), tmp_path / "s.parquet")
    res = run("fit-friction", log, "--setup", "hydraulic", "--robust", "huber", "--f-scale",
              "0.05", "-o", tmp_path / "f.h5", "--json")
    assert res.exit_code == 0, res.stderr
    r = json.loads(res.stdout)["runner1"]
    # the generator's friction is 0.02 ω + 2: four plateaus with σ_mean ≈ 0.005 N·m give
    # σ_α ≈ 2e-4 N·m·s (1 %) and σ_β ≈ 0.006 N·m (0.3 %); 3 % and 1 % are 3 σ
    assert r["alpha"] == pytest.approx(0.02, rel=0.03)
    assert r["beta"] == pytest.approx(2.0, rel=0.01)
    assert read_fragment(tmp_path / "f.h5").options["loss"] == "huber"
    assert run("fit-friction", log, "--setup", "hydraulic", "--robust", "l7",
               "-o", tmp_path / "g.h5").exit_code == 2


def test_friction_from_a_bundle_and_wrong_kind(tmp_path, small_friction):
    from rptcal.commands.identify_inertia import load_friction
    from rptcal.errors import BundleError
    from rptcal.friction import FrictionTable
    from rptcal.io.hdf5tree import Node, write_tree

    bundle = tmp_path / "b.h5"
    write_tree(bundle, {"/": Node(attrs={"schema": "rptcal.bundle"}),
                        "/friction/emulator/runner1": Node(
                            attrs={"alpha": 0.01, "beta": 1.8},
                            datasets={"omega": np.array([10.0, 150.0]),
                                      "tau": np.array([1.9, 3.3])})})
    models = load_friction([bundle], "emulator")
    assert isinstance(models[1], FrictionTable) and models[1](80.0) == pytest.approx(2.6)
    with pytest.raises(BundleError, match="no hydraulic friction"):
        load_friction([bundle], "hydraulic")
    # an inertia fragment is not friction
    log = write(coastdown_frame(), tmp_path / "cd.parquet")
    inertia = tmp_path / "i.h5"
    assert run("identify-inertia", log, "--friction", small_friction, "--setup", "hydraulic",
               "-o", inertia, "--t0", "1.5").exit_code == 0
    out = tmp_path / "i2.h5"
    line = one_error_line(run("identify-inertia", log, "--friction", inertia, "--setup",
                              "hydraulic", "-o", out))
    assert line == f"error: {inertia}: a 'inertia' fragment, expected a 'friction' fragment"
    assert read_fragment(inertia).group("/inertia/hydraulic/runner1").datasets["T0"][0] == 1.5


def test_channel_map_and_figure_checks(tmp_path):
    frame = staircase_frame([10.48, 20.96, 31.44])
    raw = pd.DataFrame({"Time [ms]": frame["t"] * 1000.0,
                        "Enc1 [rpm]": frame["omega1"] * 60.0 / (2 * np.pi),
                        "T40B_1": frame["tau1"]})
    log = write(raw, tmp_path / "logger.csv")
    cmap = tmp_path / "map.toml"
    cmap.write_text('[channels]\nt = "Time"\nomega1 = "Enc1"\ntau1 = "T40B_1 [N·m]"\n')
    out = tmp_path / "f.h5"
    res = run("fit-friction", log, "--setup", "hydraulic", "--channels", cmap, "-o", out,
              "--json")
    assert res.exit_code == 0, res.stderr
    # the generator's friction 0.02 ω + 2: three plateaus of 1.7 s with σ = 0.2 N·m give
    # σ_mean ≈ 0.005 N·m and σ_α ≈ 3e-4 N·m·s (1.6 %); 5 % is 3 σ
    r = json.loads(res.stdout)["runner1"]
    assert r["alpha"] == pytest.approx(0.02, rel=0.05) and r["n_plateaus"] == 3
    line = one_error_line(run("fit-friction", log, "--setup", "hydraulic", "--channels", cmap,
                              "-o", tmp_path / "g.h5", "--plot", tmp_path / "fig.xyz"))
    assert line.startswith(f"error: {tmp_path / 'fig.xyz'}: unknown figure format '.xyz'")
    assert not (tmp_path / "g.h5").exists()
