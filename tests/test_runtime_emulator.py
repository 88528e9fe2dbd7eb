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
        assert getattr(state, f"domega{i + 1}") == 0.0
    # pump: the water loads the runners (SPEC §1)
    assert state.tau_h1 < 0 and state.tau_h2 < 0


def test_eq9_inertia_term_on_a_speed_ramp(truth):
    """A ramp of ω1 at c rad/s²: the filtered dω/dt settles to c and τ_r gains (J_b − J_a)·c."""
    p = truth_params(truth, "turbine", 7.0, reference=None)   # no DTC: τ̂* = τ_r
    emu = _emulator(p, derivative_filter=0.02)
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
    emu = _emulator(pump_params, lambda_fault_time=0.3)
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


def test_release_zeroes_the_hydraulic_torque(pump_params):
    emu = _emulator(pump_params)
    emu.reset(*PUMP, bumpless=True)
    before = emu.step(*PUMP)[2]
    emu.release()
    after = emu.step(*PUMP)[2]
    assert before.tau_h1 < -50 and after.tau_h1 == 0.0 and after.tau_h2 == 0.0
    # eq. (9) keeps the friction correction: τ_r = τ_fb − τ_fa at constant speed
    p = pump_params
    assert after.tau_r1 == pytest.approx(p.friction_b[0](PUMP[0]) - p.friction_a[0](PUMP[0]),
                                         rel=1e-12)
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
