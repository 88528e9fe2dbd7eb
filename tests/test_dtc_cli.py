"""Tests of ``rptcal calibrate-dtc``: outputs, --json, errors, and the committed synthetic dataset.

The dataset tests check the calibration of ``datasets/dtc_map.parquet`` against the true drive of
the synthetic rig (``truth.json``): the issue's targets are 0.1 N·m RMS inside the measured range
and 0.5 N·m up to 10 % beyond it, against an uncalibrated error of about 1–3 N·m.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.commands.calibrate_dtc import calibrate_dtc
from rptcal.dtc import DTCCalibration, DTCErrorMap
from rptcal.io.fragment import make_fragment, read_fragment, write_fragment
from rptcal.io.hdf5tree import Node
from rptcal.synth.rig_model import ReferenceRig

RIG = ReferenceRig.default()
SPEEDS = (30.0, 60.0, 90.0, 120.0)
SETPOINTS = (-150.0, -50.0, 0.0, 50.0, 150.0)


def _truth1(tau_set, omega):
    return RIG.true_drive_torque(1, tau_set, omega)


def write_log(path: Path, response=_truth1, speeds=SPEEDS, setpoints=SETPOINTS, *, hold=0.9,
              runner=1, columns=None, nan_rows=None, seed=0) -> Path:
    """A simple DTC-map log: exact holds and steps, a 10 ms torque lag, 0.2 N·m noise."""
    rng = np.random.default_rng(seed)
    n_hold = int(hold * 1000)
    w = np.repeat(np.repeat(np.asarray(speeds, float), len(setpoints)), n_hold)
    s = np.repeat(np.tile(np.asarray(setpoints, float), len(speeds)), n_hold)
    t = np.arange(w.size) * 1e-3
    tau = response(s, w)
    starts = np.flatnonzero(np.diff(s) != 0) + 1
    k = np.arange(w.size) - np.concatenate(([0], starts))[np.searchsorted(starts, np.arange(
        w.size), side="right")]
    prev = np.concatenate(([s[0]], s[:-1]))[np.concatenate(([0], starts))][
        np.searchsorted(starts, np.arange(w.size), side="right")]
    tau = tau - (s - prev) * np.exp(-k / 10.0) + rng.normal(0.0, 0.2, w.size)
    if nan_rows is not None:
        tau[nan_rows] = np.nan
    cols = {"t": t, f"omega{runner}": w + rng.normal(0.0, 0.3, w.size),
            f"tau{runner}": tau, f"tau_set{runner}": s}
    frame = pd.DataFrame({k: v for k, v in cols.items() if columns is None or k in columns})
    frame.to_csv(path, index=False)
    return path


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    return write_log(tmp_path_factory.mktemp("dtc") / "dtc_log.csv")


def test_help_has_an_example():
    res = invoke("calibrate-dtc", "--help")
    assert res.exit_code == 0
    assert "Example: rptcal calibrate-dtc" in res.stdout


def test_json_fragment_and_plot(log, tmp_path):
    out, fig = tmp_path / "dtc.h5", tmp_path / "dtc.png"
    res = invoke("calibrate-dtc", log, "-o", out, "--json", "--plot", fig)
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert list(summary) == ["runner1", "output", "warnings", "units"]
    assert summary["output"] == [str(out), str(fig)]
    r1 = summary["runner1"]
    # SPEC §4 keys, plus the drive lag identified from the setpoint steps where there are steps
    assert {"omega_range", "tau_range", "raw_rmse", "calibrated_rmse"} <= set(r1)
    assert set(r1) - {"omega_range", "tau_range", "raw_rmse", "calibrated_rmse"} <= {
        "drive_lag", "drive_lag_std", "J_im_steps"}
    # omega noise 0.3 rad/s averaged over ~400 samples: the holds within 0.05 rad/s.
    np.testing.assert_allclose(r1["omega_range"], [SPEEDS[0], SPEEDS[-1]], atol=0.05)
    assert 1.0 < r1["raw_rmse"] < 3.0
    assert r1["calibrated_rmse"] < 0.3 * r1["raw_rmse"]
    assert "runner1:" in res.stderr and "dropped" in res.stderr
    frag = read_fragment(out, kind="dtc")
    node = frag.group("/dtc/runner1")
    assert node.attrs["reference"] == "shaft"
    assert set(node.datasets) >= {"omega", "tau_target", "tau_setpoint", "omega_meas",
                                  "tau_set_meas", "error"}
    assert node.datasets["error"].shape == (len(SETPOINTS), len(SPEEDS))
    assert [p.path for p in frag.provenance] == [str(log)]
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The runtime objects build from the group and agree with the true drive at a hold.
    cal = DTCCalibration.from_node(node)
    emap = DTCErrorMap.from_node(node)
    ts = cal(100.0, 90.0)
    # Noise 0.2/√400 per segment, a 0.01 N·m logging of nothing else: 0.1 N·m is the target.
    assert RIG.true_drive_torque(1, ts, 90.0) == pytest.approx(100.0, abs=0.1)
    assert emap.response(ts, 90.0) == pytest.approx(100.0, abs=0.05)


def test_refuses_to_overwrite(log, tmp_path):
    out = tmp_path / "dtc.h5"
    assert invoke("calibrate-dtc", log, "-o", out).exit_code == 0
    before = out.read_bytes()
    res = invoke("calibrate-dtc", log, "-o", out)
    assert res.exit_code == 1
    assert res.stderr == f"error: {out}: output exists (use --force to overwrite)\n"
    assert out.read_bytes() == before
    assert invoke("calibrate-dtc", log, "-o", out, "--force").exit_code == 0


def test_existing_plot_refused_before_anything_is_written(log, tmp_path):
    out, fig = tmp_path / "dtc.h5", tmp_path / "dtc.png"
    fig.write_bytes(b"old")
    res = invoke("calibrate-dtc", log, "-o", out, "--plot", fig)
    assert res.exit_code == 1
    assert res.stderr == f"error: {fig}: output exists (use --force to overwrite)\n"
    assert not out.exists() and fig.read_bytes() == b"old"


def _fails(args, tmp_path, message):
    out = tmp_path / "dtc.h5"
    res = invoke("calibrate-dtc", *args, "-o", out)
    assert res.exit_code == 1, res.stdout
    assert res.stderr.strip().splitlines()[-1] == message
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.suffix == ".h5"] == []


def test_missing_tau_set_channel(tmp_path):
    path = write_log(tmp_path / "no_set.csv", columns=("t", "omega1", "tau1"))
    _fails([path], tmp_path, f"error: {path}: no channel 'tau_set1' (a DTC map log needs "
                             f"omega1, tau1, tau_set1; channels: t, omega1, tau1)")


def test_one_setpoint_only(tmp_path):
    path = write_log(tmp_path / "one_set.csv", setpoints=(40.0,), hold=2.0)
    _fails([path], tmp_path, f"error: {path}: runner1: only one torque setpoint (40 N·m); a "
                             f"DTC map needs a staircase of at least two setpoints at each speed")


def test_one_speed_only(tmp_path):
    path = write_log(tmp_path / "one_speed.csv", speeds=(80.0,))
    res = invoke("calibrate-dtc", path, "-o", tmp_path / "x.h5")
    assert res.exit_code == 1
    # The hold's mean speed is 80 ± 0.02 rad/s.
    assert re.fullmatch(rf"error: {re.escape(str(path))}: runner1: only one held speed "
                        r"\((79\.9\d|80|80\.0\d) rad/s\); a DTC map needs at least two speeds "
                        r"to interpolate between\n", res.stderr)
    assert not (tmp_path / "x.h5").exists()


def test_non_monotonic_response(tmp_path):
    def response(s, w):
        # At the 90 rad/s hold the 50 N·m step gives 70 N·m less torque than 0 N·m.
        return s - 1.0 - 0.01 * w - 120.0 * ((s == 50.0) & (w == 90.0))
    path = write_log(tmp_path / "bad.csv", response=response)
    res = invoke("calibrate-dtc", path, "-o", tmp_path / "x.h5")
    assert res.exit_code == 1
    # The hold's mean speed is 90 ± 0.02 rad/s (noise 0.3 rad/s over ~400 samples).
    assert re.fullmatch(
        rf"error: {re.escape(str(path))}: runner1: the drive's response is not strictly "
        r"increasing at ω = (89\.9\d|90|90\.0\d) rad/s between the setpoints 0 and 50 N·m "
        r"\(τ = -1\.\d+ and -71\.\d+ N·m\); the DTC map cannot be inverted \(drop these "
        r"setpoints or repeat the test\)\n", res.stderr)
    assert not (tmp_path / "x.h5").exists()


def test_nan_segment(tmp_path):
    # Rows of the third step (setpoint 0 at 30 rad/s): 0.9 s holds of 900 samples.
    path = write_log(tmp_path / "nan.csv", nan_rows=slice(1800, 2700))
    _fails([path], tmp_path, f"error: {path}: channel 'tau1', rows 1801–2700 (t = 1.8–2.699 s):"
                             f" no finite value in this segment")


def test_missing_log_file(tmp_path):
    path = tmp_path / "absent.csv"
    res = invoke("calibrate-dtc", path, "-o", tmp_path / "x.h5")
    assert res.exit_code == 1
    assert res.stderr == f"error: {path}: no such file\n"


def test_bad_reference_is_a_usage_error(log, tmp_path):
    res = invoke("calibrate-dtc", log, "-o", tmp_path / "x.h5", "--reference", "rotor")
    assert res.exit_code == 2


def test_airgap_needs_friction(log, tmp_path):
    _fails([log, "--reference", "airgap"], tmp_path,
           "error: --reference airgap needs --friction F (the emulator friction of the induction "
           "machine: a friction fragment or a bundle)")


def test_friction_must_be_a_friction_fragment(log, tmp_path):
    dtc = tmp_path / "other" / "dtc.h5"
    assert invoke("calibrate-dtc", log, "-o", dtc).exit_code == 0
    _fails([log, "--reference", "airgap", "--friction", dtc], tmp_path,
           f"error: {dtc}: a 'dtc' fragment, expected a 'friction' fragment")


def im_friction_fragment(path: Path, rig: ReferenceRig, runners=(1, 2)) -> Path:
    """A friction fragment holding the true IM friction as a fine 1-D table."""
    w = np.linspace(0.5, 170.0, 340)
    groups = {f"/friction/emulator/runner{r}": Node(
        attrs={"alpha": 0.0, "beta": 0.0},
        datasets={"omega_im": w, "tau_im": rig.true_friction("emulator", r, "im", w)})
        for r in runners}
    write_fragment(path, make_fragment("friction", groups, [], options={"setup": "emulator",
                                                                       "component": "im"}))
    return path


def test_airgap_with_friction_fragment(log, tmp_path):
    fric = im_friction_fragment(tmp_path / "fric_im.h5", RIG, runners=(1,))
    out = tmp_path / "dtc.h5"
    res = invoke("calibrate-dtc", log, "--reference", "airgap", "--friction", fric, "-o", out,
                 "--json")
    assert res.exit_code == 0, res.stderr
    node = read_fragment(out, kind="dtc").group("/dtc/runner1")
    assert node.attrs["reference"] == "airgap"
    cal = DTCCalibration.from_node(node)
    for d, w in ((100.0, 90.0), (-120.0, 45.0)):
        got = RIG.true_drive_torque(1, cal(d, w), w) + RIG.true_friction("emulator", 1, "im", w)
        # Air-gap torque reached; 0.1 N·m target (segment noise ≈ 0.01 N·m, interpolation).
        assert got == pytest.approx(d, abs=0.1)
    prov = [p.path for p in read_fragment(out).provenance]
    assert prov == [str(log), str(fric)]


def test_channel_map(tmp_path):
    raw = tmp_path / "raw.csv"
    write_log(raw)
    frame = pd.read_csv(raw).rename(columns={"omega1": "Enc1 [rpm]", "tau1": "T40B_1",
                                             "tau_set1": "Tref_1"})
    frame["Enc1 [rpm]"] *= 60.0 / (2.0 * np.pi)
    frame.to_csv(raw, index=False)
    cmap = tmp_path / "map.toml"
    cmap.write_text('[channels]\nomega1 = "Enc1 [rpm]"\ntau1 = "T40B_1"\ntau_set1 = "Tref_1"\n')
    res = invoke("calibrate-dtc", raw, "--channels", cmap, "-o", tmp_path / "dtc.h5", "--json")
    assert res.exit_code == 0, res.stderr
    np.testing.assert_allclose(json.loads(res.stdout)["runner1"]["omega_range"],
                               [SPEEDS[0], SPEEDS[-1]], atol=0.05)


# --- the committed synthetic dataset against the truth --------------------------------------------

@pytest.fixture(scope="module")
def truth_rig(truth) -> ReferenceRig:
    return ReferenceRig.from_truth(truth["rig_model"])


@pytest.fixture(scope="module")
def dataset_fits(datasets_dir, truth_rig, tmp_path_factory):
    log_path = datasets_dir / "dtc_map.parquet"
    if not log_path.exists():
        pytest.skip("datasets/dtc_map.parquet not generated")
    tmp = tmp_path_factory.mktemp("dtc_dataset")
    fric = im_friction_fragment(tmp / "fric_im.h5", truth_rig)
    out = {}
    for ref in ("shaft", "airgap"):
        path = tmp / f"dtc_{ref}.h5"
        summary = calibrate_dtc([log_path], output=path, reference=ref,
                                friction=fric if ref == "airgap" else None)
        out[ref] = (summary, read_fragment(path, kind="dtc"))
    return out


def _errors_vs_truth(rig, node, runner, reference):
    cal = DTCCalibration.from_node(node)
    w_meas = node.datasets["omega"]
    wl, wh = float(w_meas[0]), float(w_meas[-1])
    tg = node.datasets["tau_target"]
    lo, hi = float(tg[0]), float(tg[-1])
    d, w = np.meshgrid(np.linspace(lo - 0.1 * abs(lo), hi + 0.1 * abs(hi), 161),
                       np.linspace(wl - 0.1 * abs(wl), wh + 0.1 * abs(wh), 81))
    extra = rig.true_friction("emulator", runner, "im", w) if reference == "airgap" else 0.0
    err = rig.true_drive_torque(runner, cal.evaluate(d, w), w) + extra - d
    raw = rig.true_drive_torque(runner, d, w) + extra - d
    inside = (d >= lo) & (d <= hi) & (w >= wl) & (w <= wh)
    return (float(np.sqrt(np.mean(err[inside] ** 2))), float(np.abs(err[~inside]).max()),
            float(np.sqrt(np.mean(raw[inside] ** 2))))


@pytest.mark.parametrize("reference", ["shaft", "airgap"])
@pytest.mark.parametrize("runner", [1, 2])
def test_dataset_calibration_meets_targets(dataset_fits, truth_rig, runner, reference):
    summary, frag = dataset_fits[reference]
    node = frag.group(f"/dtc/runner{runner}")
    assert node.attrs["reference"] == reference
    rms_in, max_out, raw = _errors_vs_truth(truth_rig, node, runner, reference)
    # Targets: 0.1 N·m RMS inside the measured (desired torque, ω) range, 0.5 N·m (max) up to
    # 10 % beyond it. The sensor's zero offset (≤ 0.08 N·m, truth) is part of the measured
    # torque and cannot be calibrated away, so it is inside this budget.
    assert rms_in < 0.1
    assert max_out < 0.5
    if reference == "shaft":
        # The uncalibrated error of the shaft torque is about 1–3 N·m (paper Fig. 8).
        assert 1.0 < raw < 3.0
        assert 1.0 < summary[f"runner{runner}"]["raw_rmse"] < 3.0
    cal = summary[f"runner{runner}"]["calibrated_rmse"]
    assert cal is not None and cal < 0.2 * summary[f"runner{runner}"]["raw_rmse"]


@pytest.mark.parametrize("runner", [1, 2])
def test_dataset_error_map_and_precision(dataset_fits, truth, truth_rig, runner):
    _, frag = dataset_fits["shaft"]
    node = frag.group(f"/dtc/runner{runner}")
    offset = truth["measurement"]["torque_offsets"]["emulator"][f"runner{runner}"]
    grid = truth["dtc"][f"runner{runner}"]["grid"]
    # The measured map lies on the true grid (holds and setpoints within the clustering).
    np.testing.assert_allclose(node.datasets["omega_meas"], grid["omega"], rtol=0, atol=0.05)
    np.testing.assert_allclose(node.datasets["tau_set_meas"], grid["tau_set"], rtol=0, atol=1e-9)
    # Measured ε = true ε + the sensor's zero offset; per segment ~300 samples of 0.2 N·m noise
    # (σ ≈ 0.012 N·m), so 0.06 N·m is about 5 σ for the worst of the 255 cells.
    diff = node.datasets["error"] - (np.asarray(grid["error"]) + offset)
    assert np.abs(diff).max() < 0.06
    assert np.sqrt(np.mean(diff ** 2)) < 0.025
    # Apart from that unobservable offset the calibration is much finer than the 0.1 N·m target:
    # the bilinear interpolation between 10 rad/s and 25 N·m nodes of the smooth true map adds
    # ~0.01 N·m, the segment noise another ~0.01 N·m.
    cal = DTCCalibration.from_node(node)
    tg, w = node.datasets["tau_target"], node.datasets["omega"]
    d, om = np.meshgrid(np.linspace(tg[0], tg[-1], 161), np.linspace(w[0], w[-1], 81))
    err = truth_rig.true_drive_torque(runner, cal.evaluate(d, om), om) - d
    assert np.sqrt(np.mean((err + offset) ** 2)) < 0.03


def test_the_drive_lag_goes_into_the_fragment_and_the_summary(datasets_dir, truth, tmp_path):
    out = tmp_path / "dtc.h5"
    res = invoke("calibrate-dtc", datasets_dir / "dtc_map.parquet", "-o", out, "--json")
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    frag = read_fragment(out)
    for r in (1, 2):
        lag = truth["rig_model"]["emulator"][f"runner{r}"]["drive"]["lag"]
        node = frag.groups[f"/dtc/runner{r}"]
        # identified from the setpoint steps (tests/test_dtc_lag.py): within 5 % of the truth
        assert node.attrs["drive_lag"] == pytest.approx(lag, rel=0.05)
        assert summary[f"runner{r}"]["drive_lag"] == node.attrs["drive_lag"]
        assert node.attrs["drive_lag_n_steps"] > 200
        assert "drive torque lag" in res.stderr
