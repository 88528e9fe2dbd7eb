"""The synthetic reference rig: its logs obey the true physics they were simulated from.

The generator runs once per session with :meth:`ExperimentPlan.quick` (the same tests, fewer
plateaus, lower coast-down speeds, a 2 × 5 DTC grid); a second, tiny plan checks determinism.
Statistical bounds: a plateau mean is compared with the truth in units of its standard error,
estimated from 20 (DTC: 10) consecutive block means of the plateau, which also covers the slightly
coloured noise that the speed controller feeds into the torque. With N plateaus the largest of N
|z| values of a correct generator stays below 5 (a t-distributed |z| > 5 has probability < 1e-3
even with 9 degrees of freedom), and their RMS near 1; a bias of a few standard errors (about
0.03 N·m) fails the RMS bound of 2.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from rptcal.cli import app
from rptcal.errors import ConfigError, OutputExistsError
from rptcal.synth import OUTPUT_FILES, ExperimentPlan, ReferenceRig, generate
from rptcal.synth.experiments import emulator_run, simulate
from rptcal.synth.measurement import (
    MeasurementModel,
    encoder_counts,
    encoder_speed,
    sample_times,
    torque_sensor,
)
from rptcal.synth.rig_model import true_drive_torque, true_friction

RIG = ReferenceRig.default()
#: 2π/(4096 counts · 1 ms), by hand: 6.283185307179586 / 4.096
SPEED_QUANTUM = 1.5339807878856412

TINY = ExperimentPlan(n_steps=1, plateau_hold=1.5, hydraulic_starts=((9.0, 8.0),) * 3,
                      emulator_starts=((45.0, 44.0),) * 3, emulator_end_speed=38.0,
                      coastdown_hold=1.5, hydraulic_rest=1.0, dtc_speeds=(30.0,),
                      dtc_setpoints=(-50.0, 50.0), dtc_settle=0.5,
                      torquestep_speeds=(40.0,), torquestep_cycles=1, torquestep_hold=0.6)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth_quick")
    result = generate(out, seed=0, plan=ExperimentPlan.quick())
    return out, result


def _frame(quick, name: str) -> pd.DataFrame:
    return pd.read_parquet(quick[0] / name)


def _clean(df: pd.DataFrame, truth: dict, name: str, channel: str) -> np.ndarray:
    """The channel with the recorded outliers removed (NaN)."""
    x = df[channel].to_numpy(dtype=float).copy()
    for o in truth["measurement"]["outliers"][name]:
        if o["channel"] == channel:
            x[o["row"] - 1] = np.nan
    return x


def _mean_and_se(x: np.ndarray, blocks: int) -> tuple[float, float]:
    x = x[np.isfinite(x)]
    n = x.size // blocks * blocks
    means = x[:n].reshape(blocks, -1).mean(axis=1)
    return float(x.mean()), float(means.std(ddof=1) / math.sqrt(blocks))


def _assert_z(z: list[float]) -> None:
    z = np.asarray(z)
    assert np.max(np.abs(z)) < 5.0, z
    assert math.sqrt(np.mean(z * z)) < 2.0, z


# ------------------------------------------------------------------------------------------
# the files and truth.json
# ------------------------------------------------------------------------------------------

def test_writes_every_file_and_truth(quick):
    out, result = quick
    assert [Path(p).name for p in result["files"]] == list(OUTPUT_FILES)
    truth = json.loads((out / "truth.json").read_text())
    assert truth == result["truth"]
    for key in ("seed", "generator", "rig_model", "friction", "inertia", "dtc", "cfd",
                "measurement", "logs"):
        assert key in truth
    # Table 2, hydraulic setup, exactly (eq. 10)
    assert truth["friction"]["hydraulic"]["runner1"] == {"alpha": 2.57e-2, "beta": 2.49}
    assert truth["friction"]["hydraulic"]["runner2"] == {"alpha": 3.07e-2, "beta": 3.59}
    assert truth["inertia"] == {"hydraulic": {"runner1": 0.51, "runner2": 1.08},
                                "emulator": {"runner1": 1.46, "runner2": 1.46}}
    # the emulator's linear fit is only designed to be close to Table 2 (within 3 %)
    for r, (a, b) in {"runner1": (1.01e-2, 1.86), "runner2": (1.07e-2, 1.80)}.items():
        e = truth["friction"]["emulator"][r]
        assert e["alpha"] == pytest.approx(a, rel=0.03) and e["beta"] == pytest.approx(b, rel=0.03)
    text = (out / "truth.json").read_text()
    assert text == json.dumps(truth, indent=2, sort_keys=True) + "\n"


def test_logs_have_spec_channels_and_dtypes(quick):
    out, result = quick
    for name, info in result["truth"]["logs"].items():
        if info["kind"] == "cfd":
            continue
        df = _frame(quick, name)
        assert list(df.columns) == info["channels"] and len(df) == info["rows"]
        expected = ["t", "omega1", "omega2", "tau1", "tau2"]
        if info["kind"] in ("coastdown", "dtc_map", "torque_steps"):
            expected += ["tau_set1", "tau_set2"]
        assert list(df.columns) == expected
        assert df["t"].dtype == np.float64 and df["tau1"].dtype == np.float32


def test_truth_round_trip_rebuilds_the_true_functions(quick):
    truth = json.loads((quick[0] / "truth.json").read_text())
    rig = ReferenceRig.from_truth(truth)
    assert rig == RIG
    assert ReferenceRig.from_truth(truth["rig_model"]) == RIG
    w = np.linspace(-150, 150, 31)
    for r in (1, 2):
        for comp in ("drivetrain", "im", "pmsm"):
            np.testing.assert_array_equal(rig.true_friction("emulator", r, comp, w),
                                          true_friction("emulator", r, comp, w))
        np.testing.assert_array_equal(rig.true_drive_torque(r, w[:, None], np.abs(w) + 10),
                                      true_drive_torque(r, w[:, None], np.abs(w) + 10))
        grid = truth["dtc"][f"runner{r}"]["grid"]
        np.testing.assert_allclose(
            grid["sensor_torque"],
            rig.true_drive_torque(r, np.array(grid["tau_set"])[:, None],
                                  np.array(grid["omega"])[None, :]), rtol=0, atol=1e-12)
    bad = json.loads(json.dumps(truth["rig_model"]))
    bad["emulator"]["runner1"]["friction_im"]["alfa"] = 1.0
    with pytest.raises(ConfigError, match="alfa"):
        ReferenceRig.from_truth(bad)


# ------------------------------------------------------------------------------------------
# physics of the logs
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["friction_hydraulic.parquet", "friction_emulator_im.parquet",
                                  "friction_emulator_pmsm.parquet"])
def test_friction_plateau_mean_is_true_friction(quick, name):
    truth = quick[1]["truth"]
    info = truth["logs"][name]
    df = _frame(quick, name)
    t = df["t"].to_numpy()
    z = []
    for r in (1, 2):
        tau = _clean(df, truth, name, f"tau{r}")
        omega = df[f"omega{r}"].to_numpy(dtype=float)
        for p in info["plateaus"]:
            m = (t > p["t_start"] + 1.0) & (t < p["t_end"])  # 1 s for the PI transient to settle
            # the encoder mean speed is the plateau speed within its quantisation noise
            assert abs(omega[m].mean() - p["omega"]) < 0.05
            mean, se = _mean_and_se(tau[m], 20)
            true = (true_friction(info["setup"], r, info["component"], p["omega"])
                    + info["torque_offset"][f"tau{r}"])
            z.append((mean - true) / se)
    assert {p["omega"] for p in info["plateaus"]} >= {5.24, 10.48, 15.72}
    if name == "friction_emulator_im.parquet":
        assert min(p["omega"] for p in info["plateaus"]) < 0  # negative direction too
    _assert_z(z)


def test_friction_staircase_shows_inertia_spikes(quick):
    # between plateaus the characterised part is accelerated: torque = τ_f + J·dω/dt, with a
    # peak dω/dt of (π/2)·5.24/0.3 s = 27.4 rad/s² for a cosine ramp → spike ≈ J·27 N·m
    truth = quick[1]["truth"]
    df = _frame(quick, "friction_hydraulic.parquet")
    plateaus = truth["logs"]["friction_hydraulic.parquet"]["plateaus"]
    t = df["t"].to_numpy()
    ramp = (t > plateaus[0]["t_end"]) & (t < plateaus[1]["t_start"])
    tau2 = _clean(df, truth, "friction_hydraulic.parquet", "tau2")
    spike = np.nanmax(tau2[ramp]) - float(true_friction("hydraulic", 2, "drivetrain", 8.0))
    assert 0.5 * 1.08 * 27.4 < spike < 1.5 * 1.08 * 27.4


@pytest.mark.parametrize("test", [1, 2, 3])
@pytest.mark.parametrize("setup", ["hydraulic", "emulator"])
def test_coastdown_obeys_eq11(quick, setup, test):
    name = f"coastdown_{setup}_{test}.parquet"
    info = quick[1]["truth"]["logs"][name]
    df = _frame(quick, name)
    t = df["t"].to_numpy()
    for r in (1, 2):
        T0 = info["T0"][f"runner{r}"]
        w = df[f"omega{r}"].to_numpy(dtype=float)
        tau_set = df[f"tau_set{r}"].to_numpy()
        assert np.all(tau_set[t > T0 + 1e-5] == 0.0) and tau_set[t < T0 - 0.01].min() > 0.0
        w0 = w[(t > T0 - 1.0) & (t < T0)].mean()  # steady speed held before T0
        if setup == "hydraulic":
            T = t[np.flatnonzero(w != 0.0)[-1] + 1]  # from here on the encoder stands still
            wT = 0.0
            assert np.all(w >= 0.0)  # comes to rest, no oscillation through zero
        else:
            T = t[np.flatnonzero((t > T0) & (w <= info["omega_T"]))[0]]
            around = (t > T - 0.25) & (t < T + 0.25)
            wT = np.polyfit(t[around] - T, w[around], 1)[1]  # averages the ±1.5 rad/s steps
        seg = (t >= T0) & (t <= T)
        fr = RIG.friction_model(setup, r)
        # the shaft turns forward until T, so sign(ω) = +1 on [T0, T] (ω_meas reads 0 for a
        # shaft slower than one count per ms, which would wrongly drop β)
        integral = np.trapezoid(fr.alpha * w[seg] + fr.beta + fr.gamma * w[seg] ** 2, t[seg])
        J = RIG.true_inertia(setup, r)
        # eq. (11); 1 %: the residual drive impulse after T0 (τ·lag ≈ 0.02 N·m·s), the last
        # encoder count before standstill and the speed averaging are each < 0.3 %
        assert J * (w0 - wT) == pytest.approx(integral, rel=0.01)


def test_dtc_map_steady_torque_is_true_drive_torque(quick):
    truth = quick[1]["truth"]
    name = "dtc_map.parquet"
    info = truth["logs"][name]
    df = _frame(quick, name)
    t = df["t"].to_numpy()
    z = []
    for r in (1, 2):
        tau = _clean(df, truth, name, f"tau{r}")
        tau_set = df[f"tau_set{r}"].to_numpy()
        for h in info["holds"]:
            m = (t > h["t_start"] + 0.4) & (t < h["t_end"])  # after the speed loop's transient
            assert np.all(tau_set[m] == h["tau_set"])
            mean, se = _mean_and_se(tau[m], 10)
            true = true_drive_torque(r, h["tau_set"], h["omega"]) + info["torque_offset"][f"tau{r}"]
            z.append((mean - true) / se)
    assert {h["tau_set"] for h in info["holds"]} == {-200.0, -100.0, 0.0, 100.0, 200.0}
    _assert_z(z)


def test_dtc_drive_lag_is_first_order():
    # one emulator drivetrain, speed held by the AF-PMSM, setpoint step 0 → 100 N·m at 0.3 s:
    # the air-gap torque reaches 1 − e⁻¹ = 63.2 % of its steady value one lag later
    tr = RIG.emulator_drivetrain(1)
    n = 600
    step = np.where(np.arange(n) * 1e-3 >= 0.3, 100.0, 0.0)
    run = emulator_run(tr, RIG, n, pi_actuator="b", bandwidth=25.0, omega_ref=50.0,
                       setpoint_a=step, omega0=50.0)
    sim = simulate([run], dt=1e-3, substeps=4, stop_width=RIG.stop_width, torque_limit=235.0,
                   feedback_noise=0.0, rng=np.random.default_rng(0))
    ta = sim.torque_a[:, 0]
    start, end = ta[299], float(tr.drive.airgap_torque(100.0, 50.0))
    k = 300 + int(round(tr.drive.lag / 1e-3))
    # 1 %: the speed dips by < 0.1 rad/s during the step, which moves e(τ̂, ω) by < 1e-3 N·m
    assert (ta[k] - start) / (end - start) == pytest.approx(1 - math.exp(-1), rel=0.01)


def test_true_dtc_error_shape_fig8():
    w = np.linspace(10, 150, 57)
    tau = np.linspace(-200, 200, 33)[:, None]
    for r in (1, 2):
        eps = RIG.true_dtc_error(r, tau, w)
        assert 0.5 < np.abs(eps).min() and np.abs(eps).max() < 5.0  # Fig. 8: 1–3 N·m, ~4 corners
        # steady torque strictly increasing in the setpoint with slope >= 0.8 (invertible)
        h = 1e-3
        slope = (RIG.true_drive_torque(r, tau + h, w) - RIG.true_drive_torque(r, tau - h, w)) / (2 * h)
        assert slope.min() >= 0.8
        # linear in ω above 57.6 rad/s: residual of a line over 70–150 rad/s < 0.02 N·m (the
        # IM friction's γ·ω² adds < 0.01 N·m curvature there)
        hi = w >= 70
        for row in eps:
            c = np.polyfit(w[hi], row[hi], 1)
            assert np.max(np.abs(np.polyval(c, w[hi]) - row[hi])) < 0.02
        # stronger in generating (τ̂ < 0) than in motoring at the same |τ̂|, at top speed
        assert abs(eps[0, -1]) > abs(eps[-1, -1])
        # low speed, pump mode: slope dε/dω positive for small setpoints, negative for -200 N·m
        assert eps[16, 4] > eps[16, 0] and eps[0, 4] < eps[0, 0]


# ------------------------------------------------------------------------------------------
# measurement
# ------------------------------------------------------------------------------------------

def test_encoder_quantisation_step(quick):
    assert MeasurementModel().speed_quantum == pytest.approx(SPEED_QUANTUM, rel=1e-15)
    for name, info in quick[1]["truth"]["logs"].items():
        if info["kind"] == "cfd":
            continue
        df = _frame(quick, name)
        for c in ("omega1", "omega2"):
            counts = df[c].to_numpy(dtype=float) / SPEED_QUANTUM
            # float32 storage: relative precision 6e-8 on at most ~110 counts
            np.testing.assert_allclose(counts, np.round(counts), atol=1e-4)
            steps = np.diff(np.unique(np.round(counts)))
            assert steps.min() == 1.0


def test_sample_times_gaps_and_outliers(quick):
    truth = quick[1]["truth"]
    m = truth["measurement"]
    n_gaps = 0
    for name, info in truth["logs"].items():
        if info["kind"] == "cfd":
            continue
        df = _frame(quick, name)
        t = df["t"].to_numpy()
        dt = np.diff(t)
        assert dt.min() > 0  # strictly increasing
        jitter = t - np.round(t / 1e-3) * 1e-3
        assert np.abs(jitter).max() <= m["jitter_max"] + 1e-9
        assert 0.5e-6 < jitter.std() < 5e-6  # a few µs
        gap = m["gaps"][name]
        if gap is None:
            assert dt.max() < 1.1e-3
        else:
            n_gaps += 1
            assert 30 <= gap["rows_missing"] <= 80
            i = gap["after_row"] - 1
            assert t[i] == gap["t_before"] and t[i + 1] == gap["t_after"]
            assert dt.max() == pytest.approx((gap["rows_missing"] + 1) * 1e-3, abs=2e-5)
        outliers = m["outliers"][name]
        assert 3 <= len(outliers) <= 6
        for o in outliers:
            x = df[o["channel"]].to_numpy(dtype=float)
            row = o["row"] - 1
            assert t[row] == o["t"] and 20 <= abs(o["delta"]) <= 60
            neighbours = np.median(x[max(row - 5, 0): row + 6])
            assert abs(x[row] - neighbours - o["delta"]) < 5.0  # the spike stands out
    assert n_gaps >= 1


def test_measurement_functions_by_hand():
    # 10 counts in 1 ms at 4096 counts/rev: 10·2π/4.096 rad/s
    assert encoder_speed(np.array([5, 15]), 4096, 1e-3)[0] == pytest.approx(10 * SPEED_QUANTUM)
    theta = np.array([0.0, 2 * np.pi / 4096 * 0.999, 2 * np.pi / 4096 * 1.001, -1e-9])
    np.testing.assert_array_equal(encoder_counts(theta, 4096), [0, 0, 1, -1])
    model = MeasurementModel()
    rng = np.random.default_rng(1)
    x = torque_sensor(np.full(200_000, 10.0), 0.05, model, rng)
    # std of a std estimate from 2e5 samples: σ/√(2n) = 0.2/632 = 3e-4 → 1 % of 0.2 is 6 σ;
    # the 0.01 N·m rounding adds 0.01²/12 to the variance (0.03 % of σ)
    assert x.std() == pytest.approx(0.2, rel=0.01)
    assert x.mean() == pytest.approx(10.05, abs=0.002)
    np.testing.assert_allclose(x * 100, np.round(x * 100), atol=1e-6)
    t = sample_times(np.arange(1, 10_001), model, rng)
    assert np.all(np.diff(t) > 0) and np.abs(t - np.arange(1, 10_001) * 1e-3).max() <= 8e-6


# ------------------------------------------------------------------------------------------
# determinism and the no-overwrite rule
# ------------------------------------------------------------------------------------------

def test_same_seed_gives_identical_files(tmp_path):
    a = generate(tmp_path / "a", seed=3, plan=TINY)
    b = generate(tmp_path / "b", seed=3, plan=TINY)
    for pa, pb in zip(a["files"], b["files"], strict=True):
        assert Path(pa).read_bytes() == Path(pb).read_bytes(), Path(pa).name
    c = generate(tmp_path / "c", seed=4, plan=TINY)
    assert (tmp_path / "c" / "truth.json").read_bytes() != (tmp_path / "a" / "truth.json"
                                                          ).read_bytes()
    assert c["truth"]["seed"] == 4
    assert not pd.read_parquet(tmp_path / "c" / "dtc_map.parquet").equals(
        pd.read_parquet(tmp_path / "a" / "dtc_map.parquet"))


def test_refuses_existing_output_before_writing_anything(tmp_path):
    existing = tmp_path / "dtc_map.parquet"
    existing.write_bytes(b"not mine")
    with pytest.raises(OutputExistsError, match="dtc_map.parquet"):
        generate(tmp_path, plan=TINY)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dtc_map.parquet"]
    assert existing.read_bytes() == b"not mine"


def test_cli_refuses_existing_output(tmp_path):
    (tmp_path / "truth.json").write_text("{}")
    res = CliRunner().invoke(app, ["synth", str(tmp_path), "--json"])
    assert res.exit_code == 1
    assert "error:" in res.output and "truth.json" in res.output and "exists" in res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["truth.json"]
    res = CliRunner().invoke(app, ["synth", str(tmp_path), "--seed", "x"])
    assert res.exit_code == 2


def test_cli_json_and_summary(tmp_path, monkeypatch):
    import rptcal.commands.synth as command

    # the command-level function with the tiny plan (the full plan takes minutes)
    monkeypatch.setattr(command, "generate", functools.partial(generate, plan=TINY))
    res = CliRunner().invoke(app, ["synth", str(tmp_path / "out"), "--seed", "2", "--json"])
    assert res.exit_code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert set(summary) == {"files", "truth", "output", "warnings", "units"}
    assert [Path(p).name for p in summary["files"]] == list(OUTPUT_FILES)
    assert summary["truth"] == json.loads((tmp_path / "out" / "truth.json").read_text())
    assert summary["truth"]["seed"] == 2
    assert "SYNTHETIC" in res.stderr and "dtc_map.parquet" in res.stderr
    assert "alpha=0.0257" in res.stderr  # a few true values in the human summary


# ------------------------------------------------------------------------------------------
# the committed datasets
# ------------------------------------------------------------------------------------------

def test_committed_datasets_match_the_code(datasets_dir, truth):
    # every output of the generator is shipped (seed 0; the files that predate the torque-step
    # tests are byte-identical to the earlier generator's, checked when they were regenerated)
    shipped = list(OUTPUT_FILES)
    sizes = {name: (datasets_dir / name).stat().st_size for name in shipped}
    assert sum(sizes.values()) <= 15e6
    assert truth["seed"] == 0
    assert ReferenceRig.from_truth(truth) == RIG
    assert set(truth["logs"]) == {n for n in shipped if n.endswith(".parquet")}
    assert truth["logs"]["friction_hydraulic.parquet"]["plateau_speeds"][29] == pytest.approx(
        157.2)
