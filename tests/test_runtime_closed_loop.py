"""The closed loop offline (SPEC §6): the emulation follows the hydraulic setup, from the truth.

The emulator, the emulator-rig plant and the hydraulic-setup reference model are all built from
the synthetic rig's ground truth (tests/test_runtime_helpers.py), so what is checked is the
runtime itself: the emulated drivetrain must move like the hydraulic one (speed tracking, the
inertia J_a seen in the coast-down, eq. 11) and the emulated flow must be the conduit balance.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from test_runtime_helpers import (
    independent_steady_flow,
    short_scenario,
    truth_params,
    truth_plant,
)

from rptcal.rig import Conduit, Rig
from rptcal.runtime import ProfilePoint, Run, simulate
from rptcal.runtime.run import EXTRA_COLUMNS, RUN_COLUMNS


def _scenario(mode: str, **changes):
    """One speed step at 1 s, release at 3 s, a 5 s coast-down (8 s in all)."""
    return short_scenario(mode, duration=8.0, release_at=3.0, **changes)


@pytest.fixture(scope="module", params=[("pump", "shaft", 0), ("turbine", "airgap", 1024)],
                ids=["pump-shaft", "turbine-airgap-encoder"])
def case(request, truth):
    mode, reference, ppr = request.param
    sc = _scenario(mode)
    sc = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, encoder_ppr=ppr))
    params = truth_params(truth, mode, sc.fallhead, reference=reference)
    run = simulate(sc, params, truth_plant(truth, reference=reference), progress=False)
    return sc, params, run


def test_the_emulation_follows_the_hydraulic_setup(case):
    sc, params, run = case
    s = run.summary()
    assert set(s) == {"steady", "tracking", "inertia", "fidelity", "timing"}
    assert run.first_fault() is None
    steps = s["tracking"]["before_release"]
    # target of the issue: speed RMS difference < 1 rad/s through the speed steps (here one
    # 10 rad/s step of ω1 in 3 s; the emulated inertia lags by the dω/dt filter delay, ~20 ms)
    assert steps["omega1"]["rms"] < 1.0
    assert steps["omega2"]["rms"] < 1.0
    # the flow follows the emulated speeds, which differ by a few rad/s in the transient only:
    # RMS difference below 0.5 % of the mean flow (observed 0.1–0.3 %)
    q_mean = float(np.mean(run["Q"][run["t"] < sc.release_at]))
    assert steps["Q"]["rms"] < 0.005 * q_mean


def test_the_inertia_seen_in_the_coast_down_is_J_a(case):
    """Eq. (11) on the emulated coast-down with τ_fa gives J_a (paper §5: 0.45 vs 0.51)."""
    sc, params, run = case
    inertia = run.summary()["inertia"]
    for i in (1, 2):
        v = inertia[f"runner{i}"]
        assert v["J_a"] == params.J_a[i - 1]
        # the target of the issue, 5 %: J_seen includes the release transient (the drive torque
        # needs ~10 ms at torque_rate_max and its lag to drop, a speed step of ≈1 rad/s in a
        # 5 s coast-down of 30–50 rad/s)
        assert v["J_seen"] == pytest.approx(v["J_a"], rel=0.05)
        # after it, the inertia emulation alone: within 1 % (dω/dt filter delay, DTC residual)
        assert v["J_seen_settled"] == pytest.approx(v["J_a"], rel=0.01)
        # the hydraulic-setup model is eq. (7) itself: eq. (11) recovers its J_a to the
        # trapezoidal rule's error on 1 ms samples
        assert v["J_seen_ref_model"] == pytest.approx(v["J_a"], rel=1e-4)
        assert v["T0"] == pytest.approx(sc.release_at)


def test_steady_flow_equals_an_independent_solve(case):
    """Steady Q of the run vs scipy brentq on the table heads (independent of the runtime)."""
    sc, params, run = case
    steady = run.summary()["steady"]
    assert len(steady) == 2
    for seg in steady:
        ref = independent_steady_flow(sc.mode, seg["omega1"], seg["omega2"], sc.fallhead,
                                      params.rig, params.tables)
        # target of the issue: 0.5 % (the window mean at settled speeds; with the encoder the
        # emulator sees speeds quantised to 1.5 rad/s, which average out over the 1 s window)
        assert seg["Q"] == pytest.approx(ref, rel=0.005)
        assert seg["Q_ref_model"] == pytest.approx(ref, rel=0.005)


def test_signs_of_the_torques(case):
    """SPEC §1: turbine τ_h > 0 and the AF-PMSM generates (τ_m > 0); pump both < 0."""
    sc, params, run = case
    seg = run.steady()[0]
    t = run["t"]
    sel = (t >= seg["t_start"]) & (t < seg["t_end"])
    sign = 1.0 if sc.mode == "turbine" else -1.0
    for i in (1, 2):
        assert np.all(sign * run[f"tau_h{i}"][sel] > 0)
        assert np.all(sign * run[f"tau_m{i}"][sel] > 0)
    # after the release both torques are exactly zero
    after = t >= sc.release_at
    for name in ("tau_h1", "tau_h2", "tau_m1", "tau_m2"):
        assert np.all(run[name][after] == 0.0)


def test_the_reference_follows_the_profile(case):
    sc, params, run = case
    r1, r2 = sc.reference(run["t"])
    np.testing.assert_array_equal(run["omega_ref1"], r1)
    assert run["omega_ref1"][0] == sc.profile[0].omega1
    assert run["omega_ref1"][-1] == sc.profile[-1].omega1
    assert run["t"][1] - run["t"][0] == pytest.approx(sc.dt)
    assert len(run) == sc.n_steps


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".h5"])
def test_run_round_trips_through_each_format(case, tmp_path, suffix):
    sc, params, run = case
    path = run.save(tmp_path / f"run{suffix}")
    back = Run.read(path)
    frame = run.to_frame()
    assert list(frame.columns) == list(RUN_COLUMNS)
    got = back.to_frame()
    # CSV is written with full float precision (round-trip repr), the binary formats bit-exact
    pd.testing.assert_frame_equal(got, frame, check_exact=suffix != ".csv", rtol=1e-15)
    # the file alone gives the same summary (the release is found where τ_m = 0 to the end)
    assert back.release_at == pytest.approx(sc.release_at)
    assert back.tracking() == run.tracking()
    with pytest.raises(FileExistsError):
        run.save(path)
    run.save(path, force=True, extras=True)
    assert set(EXTRA_COLUMNS) <= set(Run.read(path).data)


def test_run_is_a_result_object(case):
    """The Python API's result: a frame, a figure and a file (issue #15, item 8)."""
    sc, params, run = case
    frame = run.to_frame()
    assert len(frame) == sc.n_steps and frame["t"].iloc[0] == 0.0
    fig = run.plot(title="a run")
    names = {a.get_ylabel() for a in fig.axes}
    assert len(fig.axes) >= 3 and any("rad/s" in n for n in names)


def test_quasi_static_conduit_gives_the_same_steady_state(truth):
    """water_inertia = false: Q solved every step; the same steady flows, no water-column lag."""
    rig = Rig(conduit=Conduit(water_inertia=False))
    sc = short_scenario("pump", duration=2.0, release_at=None,
                        profile=(ProfilePoint(0.0, 120.0, 114.0),
                                 ProfilePoint(0.5, 110.0, 104.5)))
    params = truth_params(truth, "pump", sc.fallhead, reference="shaft", rig=rig)
    # the filtered-dω/dt estimator feeds the measured speeds to the conduit as they are (the
    # load observer would feed its filtered speed estimate)
    sc = dataclasses.replace(sc, emulator=dataclasses.replace(sc.emulator,
                                                              estimator="derivative"))
    run = simulate(sc, params, truth_plant(truth), progress=False)
    assert run.first_fault() is None and run.summary()["inertia"] is None
    for seg in run.steady():
        ref = independent_steady_flow("pump", seg["omega1"], seg["omega2"], sc.fallhead, rig,
                                      params.tables)
        assert seg["Q"] == pytest.approx(ref, rel=1e-3)
    # quasi-static: at every sample Q is the balance at the speeds the emulator measured (exact
    # speeds here, no encoder), also during the step
    from rptcal.runtime import HydraulicSystem

    hyd = HydraulicSystem(rig, "pump", sc.fallhead, params.tables)
    for k in (0, 510, 530, 600, 1999):
        q = hyd.steady_flow(run["omega1"][k], run["omega2"][k])
        assert run["Q"][k] == pytest.approx(q, rel=1e-9)
