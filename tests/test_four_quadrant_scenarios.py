"""Issue #16's targets, end to end: pump trip, load rejection to runaway, start-up from standstill.

The bundle's tables are built by ``build-tables`` from a synthetic CFD set with four-quadrant runs;
everything else in the bundle is the synthetic rig's truth (so what is judged is the four-quadrant
physics). The plant is the synthetic rig's truth (``datasets/plant.toml``, independent of the bundle)
and the runaway is judged against the meanline model's own four-quadrant truth
(:func:`rptcal.synth.truth.runaway`), not against the tables under test.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_runtime_helpers import truth_bundle
from typer.testing import CliRunner

import rptcal.bundle as B
from rptcal.cli import app
from rptcal.commands.build_tables import build_tables
from rptcal.runtime.params import EmulatorParams
from rptcal.runtime.plant_file import load_plant
from rptcal.runtime.scenario import load_scenario
from rptcal.runtime.simulate import simulate
from rptcal.synth import truth as synth_truth
from rptcal.synth.cfd import cfd_result_set
from rptcal.synth.meanline import MeanlineRPT

SCENARIOS = Path(__file__).parents[1] / "datasets" / "scenarios"


def _bundle(tmp: Path, truth: dict, cfd: Path) -> Path:
    """The truth bundle with its tables replaced by ``build-tables`` on ``cfd``."""
    truth_bundle(tmp / "truth", truth, reference="airgap")
    build_tables([cfd], rig=tmp / "truth" / "rig.toml", output=tmp / "tables4q.h5")
    frags = [tmp / "tables4q.h5"] + [tmp / "truth" / n for n in
                                     ("fh.h5", "fe.h5", "inertia.h5", "dtc.h5")]
    return B.build(frags, tmp / "truth" / "rig.toml", "fourq", tmp / "bundles",
                   require_complete=True).path


@pytest.fixture(scope="module")
def shipped(tmp_path_factory, truth, datasets_dir):
    """Bundle from the shipped CFD set (seed 0) and the shipped plant."""
    tmp = tmp_path_factory.mktemp("fourq")
    return B.load(_bundle(tmp, truth, datasets_dir / "cfd_runs.parquet")), \
        load_plant(datasets_dir / "plant.toml")


def _run(bundle, plant, name: str):
    sc = load_scenario(SCENARIOS / name)
    params = EmulatorParams.from_bundle(bundle, sc.mode, sc.fallhead)
    return sc, simulate(sc, params, plant, progress=False)


def _within_limits(run, torque_max: float) -> None:
    for c in ("tau_set1", "tau_set2"):
        v = run[c]
        assert np.all(np.isfinite(v)) and np.max(np.abs(v)) <= torque_max + 1e-9


def _after(run, t0, col):
    sel = run["t"] >= t0
    return run[col][sel]


def test_pump_trip_follows_the_hydraulic_setup_through_zero(shipped):
    bundle, plant = shipped
    sc, run = _run(bundle, plant, "pump-trip.toml")
    assert bundle.tables["pump"].four_quadrant is not None
    assert np.all(run["fault"] == 0)
    _within_limits(run, bundle.rig.limits.torque_max)
    t0 = sc.trip_at
    q0 = abs(float(_after(run, t0, "Q_ref_model")[0]))
    # the transient the issue asks for: Q through zero into reverse flow, both runners through
    # zero into reverse rotation, in the emulation and in the hydraulic setup
    for col in ("Q", "omega1", "omega2", "Q_ref_model", "omega1_ref_model", "omega2_ref_model"):
        v = _after(run, t0, col)
        assert v[0] > 0.0 and v[-1] < 0.0, col
    # targets (issue #16): ω RMS ≤ 1 rad/s, Q RMS ≤ 2 % of the initial Q over the 20 s after
    for i in (1, 2):
        e = _after(run, t0, f"omega{i}") - _after(run, t0, f"omega{i}_ref_model")
        assert np.sqrt(np.mean(e**2)) <= 1.0
    eq = _after(run, t0, "Q") - _after(run, t0, "Q_ref_model")
    assert np.sqrt(np.mean(eq**2)) <= 0.02 * q0
    summary = run.summary()["transient"]
    assert summary["zero_crossings"]["Q"] is not None and summary["first_fault"] is None


@pytest.fixture(scope="module")
def meanline(truth):
    return MeanlineRPT.from_truth(truth)


def _true_runaway(truth, meanline, rig, fallhead):
    f = truth["friction"]["hydraulic"]
    fr = tuple((f[r]["alpha"], f[r]["beta"]) for r in ("runner1", "runner2"))
    return synth_truth.runaway("turbine", fallhead=fallhead, rig=rig, model=meanline, friction=fr)


def test_load_rejection_runs_away_to_the_true_speed(shipped, truth, meanline):
    bundle, plant = shipped
    sc, run = _run(bundle, plant, "load-rejection.toml")
    assert np.all(run["fault"] == 0)
    _within_limits(run, bundle.rig.limits.torque_max)
    w1, w2, q = _true_runaway(truth, meanline, bundle.rig, sc.fallhead)
    end = run["t"] >= run["t"][-1] - 1.0
    # target: within 2 % of the synthetic truth (the bundle's tables at 0.25°–3° nodes give
    # ≈ 0.2 %; 2 % leaves room for another CFD set's jitter)
    for col, ref in (("omega1", w1), ("omega2", w2), ("omega1_ref_model", w1),
                     ("omega2_ref_model", w2)):
        assert np.mean(run[col][end]) == pytest.approx(ref, rel=0.02), col
    assert np.mean(run["Q"][end]) == pytest.approx(q, rel=0.02)
    # the speed has settled (runaway is a steady state, not a passing value)
    assert np.ptp(run["omega2"][end]) < 0.01 * w2


def test_turbine_startup_from_standstill(shipped):
    bundle, plant = shipped
    sc, run = _run(bundle, plant, "turbine-startup.toml")
    assert run["omega1"][0] == 0.0 and run["omega2"][0] == 0.0
    assert np.all(run["fault"] == 0)
    _within_limits(run, bundle.rig.limits.torque_max)
    # water passes the stationary runners (the issue: 0.005 m³/s at 0.5 rad/s before)
    assert run["Q"][0] > 0.1
    end = run["t"] >= 14.0
    assert np.mean(run["omega1"][end]) == pytest.approx(100.0, abs=0.5)
    assert np.mean(run["omega2"][end]) == pytest.approx(75.0, abs=0.5)
    for i in (1, 2):
        e = run[f"omega{i}"] - run[f"omega{i}_ref_model"]
        assert np.sqrt(np.mean(e**2)) <= 0.2


def test_runaway_from_another_cfd_set(tmp_path, truth, meanline, datasets_dir):
    """Seed 1's CFD set (other jitter, other runs near runaway) gives the same runaway."""
    cfd = cfd_result_set(np.random.default_rng(1), model=meanline, four_quadrant=True)
    path = tmp_path / "cfd1.parquet"
    cfd.to_parquet(path)
    bundle = B.load(_bundle(tmp_path, truth, path))
    plant = load_plant(datasets_dir / "plant.toml")
    sc, run = _run(bundle, plant, "load-rejection.toml")
    w1, w2, q = _true_runaway(truth, meanline, bundle.rig, sc.fallhead)
    end = run["t"] >= run["t"][-1] - 1.0
    assert np.mean(run["omega1"][end]) == pytest.approx(w1, rel=0.02)
    assert np.mean(run["omega2"][end]) == pytest.approx(w2, rel=0.02)


def test_an_old_bundle_trips_instead_of_a_silent_lambda(tmp_path, truth, datasets_dir):
    """Without four-quadrant tables (schema 1.0) the pump trip is a fault, not λ ≈ 10⁵."""
    bundle = B.load(truth_bundle(tmp_path, truth, reference="airgap"))
    assert bundle.tables["pump"].four_quadrant is None
    sc, run = _run(bundle, load_plant(datasets_dir / "plant.toml"), "pump-trip.toml")
    assert np.any(run["fault"] != 0)
    _within_limits(run, bundle.rig.limits.torque_max)


@pytest.mark.parametrize("line,message", [
    ("trip_at = 30.0", "'trip_at' = 30.0 is out of range (allowed: in (0, 22] s)"),
    ("trip_at = 22.0", "'trip_at' = 22 s must be before the end of the run (duration = 22 s)"),
    ("trip_at = -1.0", "'trip_at' = -1.0 is out of range (allowed: in (0, 22] s)"),
])
def test_trip_at_outside_the_run_is_one_line(tmp_path, line, message):
    sc = tmp_path / "trip.toml"
    sc.write_text((SCENARIOS / "pump-trip.toml").read_text().replace("trip_at = 2.0", line))
    bundle = tmp_path / "missing.h5"        # the scenario is checked before the bundle is read
    out = tmp_path / "run.parquet"
    res = CliRunner().invoke(app, ["emulate", str(bundle), "--scenario", str(sc), "-o", str(out)])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]
    assert str(sc) in lines[0] or sc.name in lines[0]
    assert "Traceback" not in res.output and not out.exists()
