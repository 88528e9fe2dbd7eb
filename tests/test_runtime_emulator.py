"""The step API (SPEC §6): eq. (9) through the emulator, the safety layer, from_bundle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_runtime_helpers import reference_rig, truth_bundle, truth_params

from rptcal.errors import BundleError
from rptcal.rig import Limits, Rig
from rptcal.runtime import (
    FAULT_LAMBDA,
    FAULT_NONFINITE,
    FAULT_OVERSPEED,
    Emulator,
    EmulatorParams,
    EmulatorState,
    HydraulicSystem,
    fault_names,
)
from rptcal.runtime.derivative import filter_delay

PUMP = (120.0, 114.0)
TURBINE = (100.0, 85.0)


@pytest.fixture(scope="module")
def pump_params(truth):
    return truth_params(truth, "pump", 5.0, reference="shaft")


def _emulator(params, **kw) -> Emulator:
    return Emulator(params, **kw)


def test_steady_step_is_eq9_then_the_dtc_map(pump_params):
    """At constant speed: dω/dt = 0, so τ_r = τ_h + τ_fb − τ_fa and τ̂* = cal(τ_r, ω)."""
    emu = _emulator(pump_params)
    emu.reset(*PUMP, bumpless=True)
    for _ in range(5):
        tau1, tau2, state = emu.step(*PUMP)
    assert isinstance(state, EmulatorState) and state.fault == 0 and state.inside
    assert isinstance(tau1, float) and isinstance(state.Q, float)
    hyd = HydraulicSystem(pump_params.rig, "pump", 5.0, pump_params.tables)
    q = hyd.steady_flow(*PUMP)
    op = hyd.operating_point(q, *PUMP)
    assert state.Q == pytest.approx(q, rel=1e-12)         # the quasi-static start stays put
    p = pump_params
    for i, (w, tau) in enumerate(zip(PUMP, (tau1, tau2), strict=True)):
        tau_r = op[f"tau_h{i + 1}"] + p.friction_b[i](w) - p.friction_a[i](w)
        assert getattr(state, f"tau_r{i + 1}") == pytest.approx(tau_r, rel=1e-12)
        assert tau == pytest.approx(p.dtc[i](tau_r, w), rel=1e-12)
        # the load observer starts in the steady state: no acceleration beyond round-off
        assert getattr(state, f"domega{i + 1}") == pytest.approx(0.0, abs=1e-9)
    # pump: the water loads the runners (SPEC §1)
    assert state.tau_h1 < 0 and state.tau_h2 < 0


def test_eq9_inertia_term_on_a_speed_ramp(truth):
    """A ramp of ω1 at c rad/s²: the filtered dω/dt settles to c and τ_r gains (J_b − J_a)·c."""
    p = truth_params(truth, "turbine", 7.0, reference=None)   # no DTC: τ̂* = τ_r
    emu = _emulator(p, derivative_filter=0.02, estimator="derivative")
    dt, c = 1e-3, 5.0
    w1, w2 = TURBINE
    emu.reset(w1, w2, bumpless=True)
    n = 400                       # 0.4 s: 20 filter time constants, ω1 rises by 2 rad/s
    for k in range(1, n + 1):
        w = w1 + c * k * dt
        tau1, tau2, st_ = emu.step(w, w2)
    assert st_.domega1 == pytest.approx(c, rel=1e-6)
    assert st_.domega2 == 0.0
    expected = (st_.tau_h1 + (p.J_b[0] - p.J_a[0]) * c + p.friction_b[0](w)
                - p.friction_a[0](w))
    assert st_.tau_r1 == pytest.approx(expected, rel=1e-9)
    assert tau1 == pytest.approx(st_.tau_r1, rel=1e-12)
    assert st_.tau_h1 > 0 and st_.tau_h2 > 0            # turbine: the water drives
    # the stated delay is what the ramp sees: 19.5 ms for T_f = 20 ms at 1 ms
    assert filter_delay(dt, 0.02) == pytest.approx(0.0195, abs=5e-5)


def test_nan_speed_holds_then_ramps_to_zero_and_latches(pump_params):
    emu = _emulator(pump_params, fault_ramp_time=0.5)
    emu.reset(*PUMP, bumpless=True)
    t1, t2, good = emu.step(*PUMP)
    a1, a2, st_ = emu.step(math.nan, PUMP[1])
    assert st_.fault & FAULT_NONFINITE and fault_names(st_.fault) == ["non-finite value"]
    limits = pump_params.rig.limits
    step = limits.torque_max / 0.5 * 1e-3          # ramp: torque_max in 0.5 s
    assert a1 == pytest.approx(t1 + step, rel=1e-12)   # pump setpoints are negative: towards 0
    assert math.isfinite(a2) and abs(a2) < abs(t2)
    # the model's state holds the last valid values (no NaN leaks out)
    assert st_.Q == good.Q and st_.tau_r1 == good.tau_r1
    # latched: valid speeds again keep ramping down to exactly zero, and stay there
    seq = [emu.step(*PUMP)[0] for _ in range(1000)]
    assert all(math.isfinite(x) for x in seq)
    assert np.all(np.diff(seq) >= 0) and seq[-1] == 0.0
    assert emu.fault & FAULT_NONFINITE
    emu.reset(*PUMP, bumpless=True)
    assert emu.fault == 0 and emu.step(*PUMP)[2].fault == 0


@pytest.mark.parametrize("bad", [math.inf, -math.inf, 200.0, -170.0])
def test_overspeed_and_infinite_speed_trip(pump_params, bad):
    emu = _emulator(pump_params)
    emu.reset(*PUMP, bumpless=True)
    emu.step(*PUMP)
    tau1, tau2, st_ = emu.step(PUMP[0], bad)
    code = FAULT_NONFINITE if math.isinf(bad) else FAULT_OVERSPEED
    assert st_.fault == code
    assert math.isfinite(tau1) and math.isfinite(tau2)
    assert abs(tau1) <= pump_params.rig.limits.torque_max


def test_lambda_outside_the_tables_trips_after_the_fault_time(pump_params):
    """ζ far outside the table (ω2/ω1 = 0.4): finite held-boundary values, a trip after 0.3 s."""
    # the filtered-dω/dt estimator takes the measured speeds as they are (the observer would
    # filter the jump of ω2 first)
    emu = _emulator(pump_params, lambda_fault_time=0.3, estimator="derivative")
    emu.reset(*PUMP, bumpless=True)
    emu.step(*PUMP)
    outs = []
    for _ in range(600):
        tau1, tau2, st_ = emu.step(120.0, 48.0)
        outs.append((tau1, tau2, st_.fault, st_.inside))
    inside = [o[3] for o in outs]
    faults = np.array([o[2] for o in outs])
    assert not any(inside)
    first = int(np.flatnonzero(faults)[0])
    # the fault time is 0.3 s = 300 samples; the trip is on the first sample beyond it
    assert first == 300 and faults[first] == FAULT_LAMBDA
    taus = np.array([o[:2] for o in outs])
    assert np.isfinite(taus).all()
    assert np.all(np.abs(taus) <= pump_params.rig.limits.torque_max)


@pytest.mark.parametrize("estimator", ["derivative", "observer"])
def test_release_zeroes_the_hydraulic_torque(pump_params, estimator):
    emu = _emulator(pump_params, estimator=estimator)
    emu.reset(*PUMP, bumpless=True)
    before = emu.step(*PUMP)[2]
    emu.release()
    after = emu.step(*PUMP)[2]
    assert before.tau_h1 < -50 and after.tau_h1 == 0.0 and after.tau_h2 == 0.0
    p = pump_params
    fb, fa = p.friction_b[0](PUMP[0]), p.friction_a[0](PUMP[0])
    if estimator == "derivative":
        # eq. (9) keeps the friction correction: τ_r = τ_fb − τ_fa at constant measured speed
        assert after.tau_r1 == pytest.approx(fb - fa, rel=1e-12)
    else:
        # the release is a known step of the load to τ_fb (τ_m = 0): the model-following torque
        # makes the drivetrain decelerate as the hydraulic one, dω/dt = −τ_fa/J_a, i.e.
        # τ_r = τ_fb + (J_b/J_a)·(0 − τ_fb + τ_fb − τ_fa) = τ_fb − (J_b/J_a)·τ_fa (hand value)
        assert after.tau_r1 == pytest.approx(fb - p.J_b[0] / p.J_a[0] * fa, rel=1e-9)
    assert after.Q == pytest.approx(before.Q, rel=1e-6)     # the water column is still modelled


def test_start_without_bumpless_ramps_from_zero(pump_params):
    emu = _emulator(pump_params)
    emu.reset(*PUMP)
    rate = pump_params.rig.limits.torque_rate_max * 1e-3
    taus = [emu.step(*PUMP)[0] for _ in range(20)]
    assert taus[0] == pytest.approx(-rate, rel=1e-12)
    assert np.all(np.abs(np.diff(taus)) <= rate * (1 + 1e-12))


@settings(max_examples=60, deadline=None)
@given(seq=st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                              st.floats(0.0, 170.0)), min_size=2, max_size=80),
       torque_max=st.floats(20.0, 300.0), rate=st.floats(100.0, 50000.0))
def test_setpoints_are_always_finite_and_within_the_limits(truth, seq, torque_max, rate):
    """Whatever arrives (NaN, ±inf, huge, negative, out of the tables), never a bad setpoint."""
    rig = Rig(limits=Limits(torque_max=torque_max, torque_rate_max=rate, omega_max=165.0))
    p = truth_params(truth, "pump", 5.0, reference="shaft", rig=rig)
    emu = Emulator(p, lambda_fault_time=0.01)
    emu.reset(*PUMP, bumpless=True)
    last = (None, None)
    for i, w in enumerate(seq):
        w2 = seq[-1 - i] if i % 3 else PUMP[1]
        t1, t2, st_ = emu.step(w, w2)
        for t, prev in zip((t1, t2), last, strict=True):
            assert math.isfinite(t) and abs(t) <= torque_max * (1 + 1e-12)
            if prev is not None:
                assert abs(t - prev) <= rate * 1e-3 * (1 + 1e-9) + 1e-9
        last = (t1, t2)
        assert all(math.isfinite(x) for x in st_[:16])


def test_from_bundle_reads_the_truth(truth, tmp_path_factory):
    path = truth_bundle(tmp_path_factory.mktemp("emu_bundle"), truth, "shaft")
    emu = Emulator.from_bundle(path, "pump", 5.0, derivative_filter=0.015)
    rr = reference_rig(truth)
    p = emu.params
    assert p.J_a == (rr.hydraulic[0].inertia, rr.hydraulic[1].inertia)
    assert p.J_b == pytest.approx((rr.emulator[0].inertia, rr.emulator[1].inertia))
    assert p.friction_a[1].beta == rr.hydraulic[1].friction.beta
    # shaft calibration: eq. (9)'s τ_fb is the AF-PMSM friction alone (SPEC §6)
    w = np.array([20.0, 80.0, 140.0])
    np.testing.assert_allclose(p.friction_b[0](w), rr.true_friction("emulator", 1, "pmsm", w),
                               rtol=2e-3)
    assert emu.options.derivative_filter == 0.015
    emu.reset(*PUMP, bumpless=True)
    tau1, tau2, st_ = emu.step(*PUMP)
    assert st_.fault == 0 and tau1 < 0
    with pytest.raises(BundleError, match="no group /inertia/hydraulic/runner1"):
        from rptcal.bundle import load

        b = load(path)
        del b.tree["/inertia/hydraulic/runner1"]
        EmulatorParams.from_bundle(b, "pump", 5.0)


_SEQUENCE_SCRIPT = """
import json, math, sys
sys.path.insert(0, {tests!r})
from test_runtime_helpers import truth_params
from rptcal.runtime import Emulator
truth = json.load(open({truth!r}))
emu = Emulator(truth_params(truth, "pump", 5.0, reference="shaft"))
emu.reset(120.0, 114.0, bumpless=True)
out = []
for k in range(300):
    t1, t2, st = emu.step(120.0 + 3.0 * math.sin(0.02 * k), 114.0)
    out.append([t1, t2, *st[:16]])
print(json.dumps([emu.backend, out]))
"""


def test_compiled_and_interpreted_kernels_agree(tmp_path, datasets_dir):
    """With numba present, the compiled kernels equal the plain-Python ones bit for bit."""
    pytest.importorskip("numba")
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = _SEQUENCE_SCRIPT.format(tests=str(Path(__file__).parent),
                                     truth=str(datasets_dir / "truth.json"))
    runs = {}
    for jit in ("1", "0"):
        env = {**os.environ, "RPTCAL_JIT": jit}
        res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                             env=env, check=True)
        backend, out = json.loads(res.stdout)
        runs[backend] = out
    assert set(runs) == {"numba", "python"}
    assert runs["numba"] == runs["python"]


# --- the measured inputs of SPEC §7.1 and the load observer ----------------------------------------

def _split_params(params):
    import dataclasses

    return dataclasses.replace(params, J_im=(0.9, 0.88))


@pytest.mark.parametrize("bad", ["tau_shaft1", "tau_shaft2", "theta1", "theta2"])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_optional_input_is_a_fault(pump_params, bad, value):
    emu = _emulator(_split_params(pump_params))
    emu.reset(*PUMP, bumpless=True)
    kw = {"tau_shaft1": -100.0, "tau_shaft2": -80.0, "theta1": 0.0, "theta2": 0.0}
    t1, t2, good = emu.step(*PUMP, **kw)
    kw[bad] = value
    a1, a2, st_ = emu.step(*PUMP, **kw)
    assert st_.fault & FAULT_NONFINITE
    assert math.isfinite(a1) and math.isfinite(a2)
    assert abs(a1) <= abs(t1) and abs(a2) <= abs(t2)        # held, then ramped towards zero
    assert st_.tau_r1 == good.tau_r1


def test_wrapped_angles_equal_the_speeds_they_come_from(pump_params):
    """An encoder angle wrapped to [0, 2π) gives what the count-difference speeds give: the
    runtime unwraps it, and the running sum of ω·Δt is the same angle."""
    rng = np.random.default_rng(4)
    q = 2 * math.pi / 4096
    a = _emulator(pump_params)
    b = _emulator(pump_params)
    for emu in (a, b):
        emu.reset(*PUMP, bumpless=True)
    theta = np.array([1.0, 2.0])
    counts = np.floor(theta / q)
    for k in range(300):
        w_true = np.array(PUMP) + 2.0 * math.sin(k * 0.02) + rng.normal(0.0, 0.1, 2)
        theta = theta + w_true * 1e-3
        new = np.floor(theta / q)
        w_meas = (new - counts) * q / 1e-3
        counts = new
        ra = a.step(*w_meas)
        rb = b.step(*w_meas, theta1=float((new[0] * q) % (2 * math.pi)),
                    theta2=float((new[1] * q) % (2 * math.pi)))
        assert ra[0] == pytest.approx(rb[0], abs=1e-6) and ra[1] == pytest.approx(rb[1], abs=1e-6)


@pytest.mark.parametrize("shaft", [False, True])
def test_observer_finds_the_load_of_a_drivetrain_it_does_not_drive(shaft):
    """The observer kernels on a simulated drivetrain J·dω/dt = τ_d − τ_L with a known drive
    torque τ_d(t) (a 3 Hz sine) and a load τ_L that steps from 10 to 40 N·m: read through a
    1024-ppr encoder (and a shaft sensor with 0.2 N·m noise), the load estimate settles to the
    true load; with the shaft torque faster and tighter."""
    from rptcal.integrator import kernel_buffer
    from rptcal.runtime.lookup import Pack
    from rptcal.runtime.observer import design_observer, observer_predict, observer_update

    J, J_im, dt = 1.46, 0.9, 1e-3
    q = 2 * math.pi / 4096
    d = design_observer(J, dt, bandwidth=12.0, angle_quantum=q, shaft_noise=0.2,
                        J_im=J_im if shaft else None)
    assert np.all(np.abs(d.poles_angle) < 1.0)
    pack = Pack(0)
    from rptcal.runtime.observer import pack_observer_block

    o = pack_observer_block(pack, d, J_b=J, J_im=J_im if shaft else None, drive_lag=0.0, dt=dt,
                            horizon=0.0)
    P = pack.buffer()
    S = kernel_buffer(np.zeros(8))
    S[1] = 100.0
    S[2] = 10.0
    rng = np.random.default_rng(1)
    theta, w = 0.0, 100.0
    est = []
    for k in range(3000):
        t = k * dt
        load = 10.0 if t < 1.0 else 40.0
        tau_d = 10.0 + 20.0 * math.sin(2 * math.pi * 3.0 * t)
        # exact over the sample: constant torques
        a = (tau_d - load) / J
        theta += w * dt + 0.5 * a * dt * dt
        w += a * dt
        observer_predict(P, o, S, 0, tau_d)
        meas = math.floor(theta / q) * q
        shaft_reading = (J - J_im) / J * tau_d + J_im / J * load + rng.normal(0.0, 0.2)
        y2 = shaft_reading - (J - J_im) / J * tau_d
        observer_update(P, o, S, 0, meas, y2, shaft)
        est.append((t, S[2], load))
    est = np.array(est)
    settled = est[(est[:, 0] > 1.5)]
    tol = 0.3 if shaft else 2.0            # observed std 0.05 / 0.6 N·m
    assert abs(np.mean(settled[:, 1]) - 40.0) < tol / 2
    assert np.std(settled[:, 1]) < tol
    # the step is found within 60 ms with the shaft torque, 250 ms from the angle alone
    after = est[(est[:, 0] > 1.0)]
    first = after[np.abs(after[:, 1] - 40.0) < 3.0][0, 0] - 1.0
    assert first < (0.06 if shaft else 0.25)
