"""The runtime's per-step physics against hand values and independent implementations.

eq. (1)–(3) (QSS RPT model, signs of SPEC §1), eq. (4)–(6) (conduit), eq. (9), eq. (10), the DTC
lookups, the derivative filter, and the steady flow against an independent scipy solve.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_runtime_helpers import (
    dtc_maps,
    friction_tables,
    independent_steady_flow,
    truth_tables,
)

from rptcal import hydraulics
from rptcal.friction import FrictionTable, friction_torque
from rptcal.rig import Conduit, ConduitSegment, Rig
from rptcal.runtime.conduit import HydraulicSystem, head_loss
from rptcal.runtime.correction import (
    calibrated_setpoint,
    friction_table_torque,
    linear_friction,
    runner_torque,
)
from rptcal.runtime.derivative import filter_coefficient, filter_delay, filtered_derivative
from rptcal.runtime.lookup import Pack, lookup2d, pack_table1d, pack_table2d
from rptcal.runtime.rpt import (
    R_ETA_MIN,
    R_G,
    R_OMEGA_MIN,
    R_RHO,
    R_TAB1,
    R_TAB2,
    R_TURBINE,
    RPT_SIZE,
    hydraulic_torque,
    runner_coefficients,
)


@pytest.fixture(scope="module")
def tables(truth):
    return truth_tables(truth)


@pytest.fixture(scope="module", params=["pump", "turbine"])
def system(request, tables):
    fallhead = 5.0 if request.param == "pump" else 7.0
    return HydraulicSystem(Rig(), request.param, fallhead, tables[request.param])


# --- eq. (3): signs and hand values -----------------------------------------------------------

def test_eq3_hand_values_and_signs():
    m = Rig().machine
    for mode, sign in (("turbine", 1.0), ("pump", -1.0)):
        pack = Pack(RPT_SIZE)        # the RPT block alone is enough for eq. (3)
        pack.set(R_RHO, m.rho)
        pack.set(R_G, m.g)
        pack.set(R_TURBINE, 1.0 if mode == "turbine" else 0.0)
        pack.set(R_OMEGA_MIN, 1e-3)
        pack.set(R_ETA_MIN, 1e-3)
        P = pack.buffer()
        Q, h, eta, w = 0.29, 3.0, 0.9, 100.0
        # hand values: ρgQh = 998·9.81·0.29·3 = 8517.6306 W per (m³/s·m) …
        # turbine ρgQhη/ω = 8517.6306·0.9/100 = 76.658675 N·m;
        # pump −ρgQh/(ηω) = −8517.6306/(0.9·100) = −94.640340 N·m
        expected = 76.658675 if mode == "turbine" else -94.640340
        tau = hydraulic_torque(P, Q, h, eta, w)
        assert tau == pytest.approx(expected, abs=1e-6)
        assert math.copysign(1.0, tau) == sign
        assert tau == pytest.approx(hydraulics.hydraulic_torque(mode, Q, h, eta, w, m.rho, m.g),
                                    rel=1e-14)


def test_operating_point_is_eq1_to_3_on_the_tables(system, tables):
    """λ (eq. 2), C_h, η from the tables, h (eq. 1), τ_h (eq. 3) at a point inside the limits."""
    rig = system.rig
    m = rig.machine
    w1, w2 = (120.0, 114.0) if system.mode == "pump" else (100.0, 85.0)
    q = system.steady_flow(w1, w2)
    op = system.operating_point(q, w1, w2)
    lam1 = hydraulics.tip_speed_ratio(w1, q, m.runner_radius, m.runner_area)
    lam2 = hydraulics.tip_speed_ratio(w2, q, m.runner_radius, m.runner_area)
    zeta = w2 / w1
    mt = tables[system.mode]
    ch1, eta1 = mt.runner1(lam1, zeta)
    ch2, eta2 = mt.runner2(lam2, zeta)
    h1 = hydraulics.head_from_coefficient(ch1, q, m.runner_area, m.g)
    h2 = hydraulics.head_from_coefficient(ch2, q, m.runner_area, m.g)
    # the same formulas in another order: agreement to rounding
    assert op["inside"]
    for key, ref in (("lambda1", lam1), ("lambda2", lam2), ("zeta", zeta), ("Ch1", ch1),
                     ("Ch2", ch2), ("eta1", eta1), ("eta2", eta2), ("h1", h1), ("h2", h2)):
        assert op[key] == pytest.approx(ref, rel=1e-12), key
    t1 = hydraulics.hydraulic_torque(system.mode, q, h1, eta1, w1, m.rho, m.g)
    t2 = hydraulics.hydraulic_torque(system.mode, q, h2, eta2, w2, m.rho, m.g)
    assert op["tau_h1"] == pytest.approx(t1, rel=1e-12)
    assert op["tau_h2"] == pytest.approx(t2, rel=1e-12)
    # SPEC §1: turbine τ_h > 0 (the water drives), pump τ_h < 0 (the water loads)
    assert (op["tau_h1"] > 0) == (system.mode == "turbine")
    assert (op["tau_h2"] > 0) == (system.mode == "turbine")


# --- the table lookups ---------------------------------------------------------------------------

@settings(max_examples=300, deadline=None)
@given(u=st.floats(-0.2, 1.2), v=st.floats(-0.2, 1.2), mode=st.sampled_from(["pump", "turbine"]),
       runner=st.sampled_from([1, 2]), on_line=st.booleans())
def test_lookup_equals_table2d_inside_and_holds_the_boundary_outside(truth, u, v, mode, runner,
                                                                     on_line):
    tables = truth_tables(truth)
    system = HydraulicSystem(Rig(), mode, 5.0, tables[mode])
    rt = tables[mode].runner(runner)
    z = rt.Ch.zeta
    zeta = z[0] + v * (z[-1] - z[0])
    if on_line:
        zeta = float(z[int(np.clip(round(v * (z.size - 1)), 0, z.size - 1))])
    lo, hi = rt.Ch.lambda_[0], rt.Ch.lambda_[-1]
    lam = lo + u * (hi - lo)
    ot = int(system.P[R_TAB1 if runner == 1 else R_TAB2])
    ch, eta, inside = runner_coefficients(system.P, ot, float(lam), float(zeta))
    assert inside == rt.Ch.inside(lam, zeta)
    assert math.isfinite(ch) and math.isfinite(eta)
    if inside:
        # the same bilinear formula on the same nodes: equal to rounding
        ref_ch, ref_eta = rt(lam, zeta)
        assert ch == pytest.approx(ref_ch, rel=1e-12, abs=1e-14)
        assert eta == pytest.approx(ref_eta, rel=1e-12, abs=1e-14)
    else:
        # outside: the values at the nearest usable point (ζ clamped, then λ clamped)
        zc = float(np.clip(zeta, z[0], z[-1]))
        lo_z, hi_z = rt.Ch.limits(zc)
        j = int(np.clip(np.searchsorted(z, zc, side="right") - 1, 0, z.size - 2))
        if zc not in (z[j], z[j + 1]):
            lo_z = max(rt.Ch.lambda_min[j], rt.Ch.lambda_min[j + 1])
            hi_z = min(rt.Ch.lambda_max[j], rt.Ch.lambda_max[j + 1])
        lc = float(np.clip(lam, lo_z, hi_z))
        ref_ch, ref_eta = rt(lc, zc)
        assert ch == pytest.approx(ref_ch, rel=1e-9)
        assert eta == pytest.approx(ref_eta, rel=1e-9)


def test_friction_and_dtc_lookups(truth):
    pack = Pack(0)
    w = np.array([10.0, 30.0, 70.0, 150.0])
    tau = np.array([1.2, 1.6, 2.1, 3.4])
    o1 = pack_table1d(pack, w, tau, odd=True)
    cals, emaps, _ = dtc_maps(truth, "shaft")
    o2 = pack_table2d(pack, cals[0].tau_target, cals[0].omega, cals[0].tau_setpoint)
    o3 = pack_table2d(pack, emaps[1].tau_set_meas, emaps[1].omega_meas, emaps[1].error)
    P = pack.buffer()
    ref = FrictionTable(w, tau)
    for x in (10.0, 12.5, 30.0, 149.0, 200.0, 3.0):    # inside, on nodes, extrapolated
        assert friction_table_torque(P, o1, x) == pytest.approx(ref(x), rel=1e-13)
    # an odd extension brakes in both directions
    assert friction_table_torque(P, o1, -50.0) == pytest.approx(-ref(50.0), rel=1e-13)
    assert friction_table_torque(P, o1, 0.0) == 0.0
    rng = np.random.default_rng(3)
    for t_, w_ in zip(rng.uniform(-260, 260, 200), rng.uniform(-5, 180, 200), strict=True):
        assert calibrated_setpoint(P, o2, t_, w_) == pytest.approx(cals[0](t_, w_), rel=1e-12,
                                                                    abs=1e-10)
        assert lookup2d(P, o3, t_, w_) == pytest.approx(emaps[1](t_, w_), rel=1e-12, abs=1e-12)
    assert calibrated_setpoint(P, -1, 12.5, 80.0) == 12.5       # no calibration: identity


def test_eq9_and_eq10_hand_values():
    # eq. (9): τ_r = τ_h + (J_b − J_a)·dω/dt + (τ_fb − τ_fa)
    #         = −120 + (1.46 − 0.51)·(−8) + (2.9 − 5.06) = −129.76 N·m
    assert runner_torque(-120.0, 0.51, 1.46, -8.0, 2.9, 5.06) == pytest.approx(-129.76,
                                                                               abs=1e-12)
    # eq. (10): α·ω + sign(ω)·β = 0.0257·100 + 2.49 = 5.06 N·m; sign(0) = 0
    assert linear_friction(0.0257, 2.49, 100.0) == pytest.approx(5.06, abs=1e-12)
    assert linear_friction(0.0257, 2.49, -100.0) == pytest.approx(-5.06, abs=1e-12)
    assert linear_friction(0.0257, 2.49, 0.0) == 0.0
    for x in (-30.0, 0.0, 42.0):
        assert linear_friction(0.03, 3.59, x) == friction_torque(x, 0.03, 3.59)


# --- eq. (4)–(6) -------------------------------------------------------------------------------

@pytest.mark.parametrize("friction_factor", ["rough", "colebrook"])
def test_head_loss_equals_hydraulics(tables, friction_factor):
    """Both friction-factor options, several segments, laminar to turbulent Reynolds numbers."""
    conduit = Conduit(segments=(ConduitSegment(8.0, 0.5), ConduitSegment(4.05, 0.4),
                                ConduitSegment(4.0, 0.6)),
                      friction_factor=friction_factor)
    rig = Rig(conduit=conduit)
    system = HydraulicSystem(rig, "pump", 5.0, tables["pump"])
    # Q = 1e-4 m³/s gives Re ≈ 250 (laminar branch), 0.4 m³/s Re ≈ 1e6
    for q in (0.0, 1e-4, 2e-3, 0.05, 0.3, 0.4, -0.3):
        ref = float(hydraulics.conduit_head_loss(q, rig))
        assert head_loss(system.P, q) == pytest.approx(ref, rel=1e-12, abs=1e-15)


# --- steady flow against an independent solve ---------------------------------------------------

@pytest.mark.parametrize("colebrook", [False, True])
def test_quasi_static_flow_equals_independent_solve(tables, colebrook):
    rig = Rig(conduit=Conduit(friction_factor="colebrook")) if colebrook else Rig()
    for mode, dh, pts in (("pump", 5.0, [(120.0, 114.0), (110.0, 104.5), (125.0, 118.75)]),
                          ("turbine", 7.0, [(100.0, 85.0), (90.0, 85.0), (105.0, 85.0)])):
        system = HydraulicSystem(rig, mode, dh, tables[mode])
        for w1, w2 in pts:
            q = system.steady_flow(w1, w2)
            ref = independent_steady_flow(mode, w1, w2, dh, rig, tables[mode])
            # both converge to machine precision on the same piecewise-linear heads
            assert q == pytest.approx(ref, rel=1e-9)


def test_quasi_static_flow_never_fails(tables):
    """No steady point inside the limits: a finite flow at the edge of the range, flagged."""
    system = HydraulicSystem(Rig(), "pump", 40.0, tables["pump"])   # far too high a fallhead
    q = system.steady_flow(120.0, 114.0, strict=False)
    lo, hi = system.flow_limits(120.0, 114.0)
    assert q in (lo, hi)
    from rptcal.errors import ComputationError

    with pytest.raises(ComputationError, match="no steady flow inside the stability limits"):
        system.steady_flow(120.0, 114.0)


# --- the derivative filter ------------------------------------------------------------------------

@pytest.mark.parametrize("tf", [0.0, 0.01, 0.02])
def test_derivative_filter_follows_a_quadratic_with_its_stated_delay(tf):
    """ω = ½·c·t²: the estimate settles to c·(t − delay) with delay = filter_delay(dt, T_f)."""
    dt, c = 1e-3, 12.0
    a = filter_coefficient(dt, tf)
    s = d = 0.0
    w_prev = 0.0
    n = 2000
    for k in range(1, n + 1):
        w = 0.5 * c * (k * dt) ** 2
        s, d = filtered_derivative(s, d, w, w_prev, dt, a)
        w_prev = w
    delay = filter_delay(dt, tf)
    # after 2 s (≥ 100 filter time constants) the transient is below 1e-12 of the value
    assert d == pytest.approx(c * (n * dt - delay), rel=1e-10)
    # the stated delay: Δt/2 for the plain backward difference, ≈ T_f with the filter
    # (2a/(1−a) = T_f/Δt − 1 + Δt/(3T_f) + O((Δt/T_f)³), so delay = T_f − Δt/2 + Δt²/(3T_f))
    expected = dt / 2 if tf == 0.0 else tf - dt / 2 + dt**2 / (3 * tf)
    assert delay == pytest.approx(expected, abs=1e-3 * dt)


def test_derivative_filter_never_amplifies():
    """|D(e^{iθ})| ≤ |θ|/Δt for every frequency: the inertia correction cannot over-compensate."""
    dt = 1e-3
    a = filter_coefficient(dt, 0.02)
    theta = np.linspace(1e-3, np.pi, 500)
    z = np.exp(1j * theta)
    D = (1 - 1 / z) / dt * ((1 - a) / (1 - a / z)) ** 2
    assert np.all(np.abs(D) <= theta / dt * (1 + 1e-12))


def test_friction_tables_of_the_truth_are_consistent(truth):
    """The helper's drivetrain table is the sum of the machine tables (what the bundle stores)."""
    im, pm, dt_ = (friction_tables(truth, c) for c in ("im", "pmsm", "drivetrain"))
    for i in (0, 1):
        np.testing.assert_allclose(dt_[i].tau, im[i].tau + pm[i].tau, rtol=1e-12)


# --- the per-step speed context (issue #17/#18: speed-only parts once per step) ------------------

def _bilinear_tables(x, psi, a, b, undescribed=()):
    """A four-quadrant table with WH = a0 + a1·x + a2·ψ + a3·x·ψ (and WB likewise with b): the
    bilinear interpolation of its nodes is the function itself, the ground truth."""
    xx, pp = np.meshgrid(x, psi)
    wh = a[0] + a[1] * xx + a[2] * pp + a[3] * xx * pp
    wb = b[0] + b[1] * xx + b[2] * pp + b[3] * xx * pp
    for j, i in undescribed:
        wh[j, i] = math.nan
    from types import SimpleNamespace
    return SimpleNamespace(x=x, psi=psi, WH=wh, WB=wb, source=np.zeros_like(wh))


@pytest.mark.parametrize("shared", [True, False])
def test_four_quadrant_heads_and_torques_with_the_speed_context_are_the_bilinear_truth(
        tables, shared):
    from types import SimpleNamespace

    from rptcal.runtime.rpt import R_FQ1, R_FQ2, RPT_BASE, operating_point, speed_context
    from rptcal.runtime.rpt import heads as rpt_heads
    from rptcal.runtime.rpt4q import Q_AP, Q_AX, Q_FINITE

    x1 = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 41)
    p1 = np.linspace(-math.pi, math.pi, 73)
    x2 = x1 if shared else np.concatenate([x1[:1], x1[1:-1] + 0.01, x1[-1:]])
    p2 = p1 if shared else np.concatenate([p1[:1], p1[1:-1] - 0.02, p1[-1:]])
    a1, b1 = (0.3, -0.2, 0.05, 0.01), (0.1, 0.04, -0.03, 0.02)
    a2, b2 = (-0.1, 0.5, 0.02, -0.03), (0.2, -0.06, 0.01, 0.05)
    fq = SimpleNamespace(runner1=_bilinear_tables(x1, p1, a1, b1),
                         runner2=_bilinear_tables(x2, p2, a2, b2, undescribed=[(0, 0)]))
    mt = SimpleNamespace(runner1=tables["pump"].runner1, runner2=tables["pump"].runner2,
                         four_quadrant=fq)
    hs = HydraulicSystem(Rig(), "pump", 5.0, mt)
    P = hs.P
    o1, o2 = int(P[RPT_BASE + R_FQ1]), int(P[RPT_BASE + R_FQ2])
    assert (P[o2 + Q_AX] == P[o1 + Q_AX]) == shared and (P[o2 + Q_AP] == P[o1 + Q_AP]) == shared
    assert P[o1 + Q_FINITE] == 1.0 and P[o2 + Q_FINITE] == 0.0      # runner 2 has a NaN node
    m = Rig().machine
    R, A, rho, g = m.runner_radius, m.runner_area, m.rho, m.g
    rng = np.random.default_rng(7)
    described = 0
    # reverse flow: outside the C_h tables' limits, so always from the four-quadrant tables
    for w1, w2, Q in zip(rng.uniform(-150, 150, 40), rng.uniform(-150, 150, 40),
                         rng.uniform(-0.3, -0.01, 40), strict=True):
        c, u1, u2 = Q / A, R * w1, R * w2
        n2 = c * c + u1 * u1 + u2 * u2
        x, psi = math.atan2(c, math.hypot(u1, u2)), math.atan2(w2, w1)
        truth = [(k[0] + k[1] * x + k[2] * psi + k[3] * x * psi) for k in (a1, a2, b1, b2)]
        op = operating_point(P, Q, w1, w2)
        h1, h2, ok = rpt_heads(P, Q, w1, w2)
        if op[11]:          # described (not at runner 2's NaN node)
            described += 1
            assert op[7] == pytest.approx(n2 * truth[0] / (2 * g), rel=1e-12, abs=1e-12)
            assert op[8] == pytest.approx(n2 * truth[1] / (2 * g), rel=1e-12, abs=1e-12)
            assert op[9] == pytest.approx(rho * A * R * n2 * truth[2], rel=1e-12, abs=1e-9)
            assert op[10] == pytest.approx(rho * A * R * n2 * truth[3], rel=1e-12, abs=1e-9)
        assert (h1, h2, ok) == (op[7], op[8], op[11])       # the heads-only path, same bits
        sc = speed_context(P, w1, w2)
        assert sc[5][2] == psi and sc[5][1] == pytest.approx(math.hypot(u1, u2), rel=1e-15)
    assert described >= 35
    # the NaN node of runner 2 (ψ = −π, x = −π/2): not described there
    _, _, ok = rpt_heads(P, -1e3, -100.0, -1e-9)
    assert not ok


def test_speed_context_in_the_state_is_reused_for_the_same_bits_only(tables):
    from types import SimpleNamespace

    from rptcal.runtime.rpt import (
        SC_PSI,
        SC_SIZE,
        SC_W2,
        speed_context,
        speed_context_in,
        store_speed_context,
    )

    x = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 11)
    p = np.linspace(-math.pi, math.pi, 13)
    fq = SimpleNamespace(runner1=_bilinear_tables(x, p, (1, 0, 0, 0), (1, 0, 0, 0)),
                         runner2=_bilinear_tables(x, p, (1, 0, 0, 0), (1, 0, 0, 0)))
    mt = SimpleNamespace(runner1=tables["pump"].runner1, runner2=tables["pump"].runner2,
                         four_quadrant=fq)
    P = HydraulicSystem(Rig(), "pump", 5.0, mt).P
    S = np.zeros(3 + SC_SIZE)
    store_speed_context(S, 3, speed_context(P, -50.0, 0.0))
    assert S[3 + SC_PSI] == math.pi and math.copysign(1.0, S[3 + SC_W2]) == 1.0
    S[3 + SC_PSI] = 1.25                                   # marks the kept context
    assert speed_context_in(P, S, 3, -50.0, 0.0)[5][2] == 1.25          # the same bits: kept
    sc = speed_context_in(P, S, 3, -50.0, -0.0)            # −0.0 is another speed to atan2
    assert sc[5][2] == -math.pi and S[3 + SC_PSI] == -math.pi
    assert math.copysign(1.0, S[3 + SC_W2]) == -1.0
    assert speed_context_in(P, S, 3, math.nan, 0.0)[0] != speed_context_in(P, S, 3, 1.0, 0.0)[0]


# --- the plant's cached friction cells (rptcal.runtime.plant._friction_cached) ---------------------

@settings(max_examples=60, deadline=None)
@given(knots=st.lists(st.floats(0.5, 40.0), min_size=2, max_size=9, unique=True),
       values=st.lists(st.floats(-5.0, 5.0), min_size=9, max_size=9),
       odd=st.booleans(),
       walk=st.lists(st.floats(-60.0, 60.0) | st.sampled_from([math.nan, math.inf, -math.inf]),
                     min_size=1, max_size=40),
       jitter=st.floats(1e-9, 1e-3))
def test_cached_friction_cells_are_friction_table_torque_bit_for_bit(knots, values, odd, walk,
                                                                     jitter):
    """The cache must never change a number: any sequence of speeds (cell hits, cell changes,
    the ends that extrapolate, 0, NaN, ±inf, tiny steps as in the RK4 stages) gives exactly what
    the uncached lookup gives."""
    from rptcal.integrator import kernel_buffer
    from rptcal.runtime.correction import friction_table_torque
    from rptcal.runtime.plant import _friction_cached

    x = np.sort(np.asarray(knots))
    pack = Pack(1)
    o = pack_table1d(pack, x, np.asarray(values[:x.size]), "t", odd=odd)
    P = pack.buffer()
    S = kernel_buffer(np.zeros(5))
    speeds = []
    for w in walk:                      # each speed, then four RK4-like stages next to it
        speeds += [w, w + jitter, w + jitter, w + 2 * jitter, -w, 0.0]
    speeds += [float(x[0]), float(x[-1]), float(x[1]), -float(x[0])]   # on the breakpoints
    for w in speeds:
        want = friction_table_torque(P, o, w)
        got = _friction_cached(P, o, S, 0, w)
        assert (math.isnan(want) and math.isnan(got)) or got == want, (w, got, want)


def test_plant_lag_factors_are_the_exact_first_order_lag(truth):
    """exp(−s/lag) at the three RK4 times of a sample, from pack_plant, against the formula
    (0 without a lag: the torque is its target at once), and the stage of a derivative call
    from its time into the sample as RK4 forms it (t0 + Δt/2 − t0 is not exactly Δt/2)."""
    import dataclasses

    from test_runtime_helpers import truth_plant

    from rptcal.runtime.plant import PL_DECAY, PLANT_BASE, SIM_SIZE, SpeedController, _stage, pack_plant

    dt, lags = 1e-3, (2e-3, 0.0, 5e-4)          # drive 1, drive 2, AF-PMSMs [s]
    rig = dataclasses.replace(truth_plant(truth), drive_lags=(lags[0], lags[1]),
                              pmsm_lag=lags[2])
    pack = Pack(SIM_SIZE)
    ctl = SpeedController(kp=10.0, ki=100.0, torque_max=200.0)
    pack_plant(pack, rig, (ctl, ctl), dt)
    P = pack.buffer()
    for j, lag in enumerate(lags):
        for k, s in enumerate((0.0, 0.5 * dt, dt)):
            want = math.exp(-s / lag) if lag > 0.0 else 0.0
            assert P[PLANT_BASE + PL_DECAY + 3 * j + k] == pytest.approx(want, rel=1e-15, abs=0)
    t0 = 12.345
    for t, k in ((t0, 0), (t0 + 0.5 * dt, 1), (t0 + dt, 2)):
        assert _stage(P, t - t0) == k


# --- the plant's noise generator without fmod (rptcal.runtime.plant._remainder) -----------------

def test_the_generators_remainder_is_pythons_modulo():
    """``_remainder(16807·x, 2³¹−1)`` equals Python's ``%`` bit for bit (the ground truth) for
    every state the Park–Miller generator can have, at the multiples of the modulus and their
    neighbours (where the quotient's floor is off by one), for non-integer states, and along a
    long run of the generator itself (compiled as the closed loop uses it)."""
    hypothesis = pytest.importorskip("hypothesis")
    st = hypothesis.strategies
    from rptcal.runtime.plant import _remainder, _uniform

    m = 2147483647.0

    @hypothesis.settings(max_examples=3000, deadline=None)
    @hypothesis.given(st.one_of(st.integers(1, 2**31 - 2).map(float),
                                st.floats(1.0, m, allow_nan=False),
                                st.integers(0, 16806).flatmap(
                                    lambda q: st.integers(-3, 3).map(lambda d: (q * m + d) / 16807.0))))
    def check(x):
        y = 16807.0 * x
        if 0.0 <= y < 2.0 ** 53:
            assert _remainder(y, m) == y % m

    check()
    S = np.zeros(3)
    S[1] = 12345.0
    x = 12345.0
    for _ in range(20000):
        u = _uniform(S, 1)
        x = (16807.0 * x) % m
        assert S[1] == x and u == x / m


# --- Pack: the buffer under construction, against a plain list of floats ------------------------

_PACK_OPS = st.lists(st.one_of(
    st.tuples(st.just("append"), st.lists(st.floats(allow_nan=True, allow_infinity=True),
                                          max_size=6)),
    st.tuples(st.just("set"), st.integers(0, 40), st.floats(allow_nan=False)),
    st.tuples(st.just("get"), st.integers(0, 40))), max_size=30)


@settings(max_examples=200, deadline=None)
@given(size=st.integers(0, 5), ops=_PACK_OPS)
def test_a_pack_holds_what_a_list_of_floats_would(size, ops):
    """Ground truth: the list of floats Pack used to keep (``[0.0] * size``, ``extend``, item
    assignment). Offsets, values (bit for bit, NaN and -0.0 included) and the buffer agree; a
    position outside the pack is an IndexError (a list would wrap a negative one), and
    :meth:`Pack.of` copies its values."""
    pack, model = Pack(size), [0.0] * size
    for op in ops:
        if op[0] == "append":
            assert pack.append(np.array(op[1])) == len(model)
            model.extend(float(v) for v in op[1])
        elif op[1] < len(model):
            if op[0] == "set":
                pack.set(op[1], op[2])
                model[op[1]] = float(op[2])
            else:
                assert np.float64(pack.get(op[1])).tobytes() == np.float64(model[op[1]]).tobytes()
        else:
            with pytest.raises(IndexError):
                pack.set(op[1], 0.0) if op[0] == "set" else pack.get(op[1])
        assert len(pack) == len(model)
    want = np.array(model, dtype=float)
    assert pack.values().tobytes() == want.tobytes()
    assert np.asarray(pack.buffer(), dtype=float).tobytes() == want.tobytes()
    assert np.array(pack.data, dtype=float).tobytes() == want.tobytes()
    with pytest.raises(IndexError):
        pack.get(-1)
    values = pack.values()
    copy = Pack.of(values)
    values[:] = 7.0
    assert copy.values().tobytes() == want.tobytes()


def test_appending_copies_the_values():
    """An array appended and changed afterwards does not change the pack (as the list did)."""
    src = np.array([1.0, 2.0, 3.0])
    pack = Pack(1)
    o = pack.append(src)
    src[:] = 0.0
    assert o == 1 and pack.values().tolist() == [0.0, 1.0, 2.0, 3.0]
