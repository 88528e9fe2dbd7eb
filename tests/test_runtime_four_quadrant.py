"""The runtime's four-quadrant path (issue #16): lookups, heads and torques through zero speed and
zero flow, the flow solve in reverse flow, the warning and fault states, the mirrored DTC map and
the direction-dependent minor losses.

The four-quadrant tables here are an analytic characteristic sampled on a grid (independent of
every rptcal table builder), so each runtime value is checked against the closed form.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator
from test_runtime_helpers import truth_params, truth_tables

from rptcal import hydraulics
from rptcal.four_quadrant import direction, magnitude2
from rptcal.rig import Rig
from rptcal.runtime import Emulator
from rptcal.runtime.conduit import HydraulicSystem, four_quadrant_flow, head_loss
from rptcal.runtime.lookup import Pack, lookup2d_odd, pack_table2d
from rptcal.runtime.rpt4q import four_quadrant_lookup

X = np.linspace(-0.5 * math.pi, 0.5 * math.pi, 61)
PSI = np.linspace(-math.pi, math.pi, 121)


def _turbine_frame(x, psi, mode):
    """(x, ψ, sign of WB) of the turbine frame for a direction of ``mode``'s frame."""
    if mode == "turbine":
        return x, psi, 1.0
    return -x, np.where(psi > 0.0, psi - math.pi, psi + math.pi), -1.0


def wh_true(x, psi, runner, mode="turbine"):
    """A smooth head characteristic, in the turbine frame a head drop that grows with the flow
    (a loss at standstill, ±0.45·c_m²/2g), ψ-independent at the poles (the cos x factors); the
    pump frame sees the same machine mirrored (rptcal.four_quadrant.mirror_mode)."""
    x, psi, s = _turbine_frame(x, psi, mode)
    k = 1.0 if runner == 1 else 0.8
    return k * (0.45 * np.sin(x) * np.abs(np.sin(x)) + 0.05 * np.cos(x)) \
        + 0.1 * np.cos(x) * np.cos(psi - 0.7)


def wb_true(x, psi, runner, mode="turbine"):
    x, psi, s = _turbine_frame(x, psi, mode)
    k = 1.0 if runner == 1 else 1.3
    return s * (k * (0.03 * np.sin(x) - 0.02) * np.cos(x) + 0.01 * np.sin(x)
                + 0.005 * np.cos(x) * np.sin(psi))


def _table(runner, mode, extended=None, undescribed=None):
    xx, pp = np.meshgrid(X, PSI)
    wh = wh_true(xx, pp, runner, mode)
    wb = wb_true(xx, pp, runner, mode)
    src = np.zeros_like(wh)
    if extended is not None:
        src[extended(xx, pp)] = 1.0
    if undescribed is not None:
        wh[undescribed(xx, pp)] = np.nan
    return SimpleNamespace(x=X, psi=PSI, WH=wh, WB=wb, source=src)


def with_four_quadrant(mode_tables, mode, **kw):
    fq = SimpleNamespace(runner1=_table(1, mode, **kw), runner2=_table(2, mode, **kw),
                         extrapolated_zones=())
    return SimpleNamespace(runner1=mode_tables.runner1, runner2=mode_tables.runner2,
                           four_quadrant=fq)


@pytest.fixture(scope="module")
def tables(truth):
    return truth_tables(truth)


def _interp(runner, x, psi, mode="pump"):
    xx, pp = np.meshgrid(X, PSI)
    f_h = RegularGridInterpolator((PSI, X), wh_true(xx, pp, runner, mode))
    f_b = RegularGridInterpolator((PSI, X), wb_true(xx, pp, runner, mode))
    return float(f_h([[psi, x]])[0]), float(f_b([[psi, x]])[0])


def test_lookup_is_the_bilinear_interpolation_of_the_nodes(tables):
    hs = HydraulicSystem(Rig(), "pump", 5.0, with_four_quadrant(tables["pump"], "pump"))
    from rptcal.runtime.rpt import R_FQ1, RPT_BASE
    o = int(hs.P[RPT_BASE + R_FQ1])
    rng = np.random.default_rng(3)
    for x, psi in zip(rng.uniform(-1.57, 1.57, 50), rng.uniform(-3.14, 3.14, 50), strict=True):
        wh, wb, ext, ok = four_quadrant_lookup(hs.P, o, x, psi)
        ref_h, ref_b = _interp(1, x, psi)
        assert wh == pytest.approx(ref_h, abs=1e-13) and wb == pytest.approx(ref_b, abs=1e-13)
        assert ok and not ext


@pytest.mark.parametrize("mode", ["pump", "turbine"])
def test_inside_the_limits_nothing_changes(tables, mode):
    """Points inside the stability limits give bit-identical values with and without 4Q tables."""
    old = HydraulicSystem(Rig(), mode, 5.0, tables[mode])
    new = HydraulicSystem(Rig(), mode, 5.0, with_four_quadrant(tables[mode], mode))
    r1 = tables[mode].runner1.Ch
    n = 0
    for j, z in enumerate(r1.zeta):
        for lam in np.linspace(r1.lambda_min[j], r1.lambda_max[j], 5)[1:-1]:
            w1 = 110.0
            q = Rig().machine.runner_radius * w1 * Rig().machine.runner_area / lam
            a = old.operating_point(q, w1, z * w1)
            b = new.operating_point(q, w1, z * w1)
            assert a["inside"] and b["inside"] and not b["extrapolated"]
            assert {k: a[k] for k in a} == {k: b[k] for k in a}
            n += 1
    assert n > 10


@pytest.mark.parametrize("mode", ["pump", "turbine"])
@pytest.mark.parametrize("point", [(0.0, 0.0, 0.0), (0.2, 0.0, 0.0), (-0.15, 0.0, 0.0),
                                   (0.0, 80.0, 70.0), (-0.2, 60.0, 50.0), (-0.1, -40.0, -30.0),
                                   (0.1, 30.0, -20.0), (0.3, 1e-4, -1e-4)])
def test_heads_and_torques_through_zero_are_the_closed_form(tables, mode, point):
    """h = N²·WH/(2g), τ_h = ρ·A·R·N²·WB at standstill, zero flow, reverse flow and rotation."""
    rig = Rig()
    m = rig.machine
    hs = HydraulicSystem(rig, mode, 5.0, with_four_quadrant(tables[mode], mode))
    Q, w1, w2 = point
    op = hs.operating_point(Q, w1, w2)
    n2 = float(magnitude2(Q, w1, w2, m.runner_radius, m.runner_area))
    if n2 == 0.0:
        assert op["h1"] == op["h2"] == op["tau_h1"] == op["tau_h2"] == 0.0
        return
    x, psi = (float(v) for v in direction(Q, w1, w2, m.runner_radius, m.runner_area))
    for i in (1, 2):
        wh, wb = _interp(i, x, psi, mode)
        assert op[f"h{i}"] == pytest.approx(n2 * wh / (2 * m.g), rel=1e-12, abs=1e-15)
        assert op[f"tau_h{i}"] == pytest.approx(m.rho * m.runner_area * m.runner_radius * n2 * wb,
                                                rel=1e-12, abs=1e-12)
    assert op["inside"] and not op["extrapolated"]
    for k in ("h1", "h2", "tau_h1", "tau_h2"):
        assert math.isfinite(op[k])


def test_standstill_hand_computed(tables):
    """Turbine at standstill with 0.2 m³/s: x = 90°, N² = (Q/A)², h1 = (Q/A)²·WH1(90°)/(2g)."""
    rig = Rig()
    m = rig.machine
    hs = HydraulicSystem(rig, "turbine", 5.0, with_four_quadrant(tables["turbine"], "turbine"))
    c = 0.2 / m.runner_area                                  # 3.343 m/s
    op = hs.operating_point(0.2, 0.0, 0.0)
    assert op["h1"] == pytest.approx(c * c * (0.25 + 0.2) / (2 * m.g), rel=1e-12)
    assert op["tau_h1"] == pytest.approx(m.rho * m.runner_area * m.runner_radius * c * c * 0.01,
                                         rel=1e-12)
    assert math.isnan(op["zeta"])                          # ζ = ω2/ω1 does not exist at standstill


def test_warning_and_undescribed_states(tables):
    mt = with_four_quadrant(tables["pump"], "pump", extended=lambda x, p: x < -0.5,
                            undescribed=lambda x, p: (x > 1.2))
    hs = HydraulicSystem(Rig(), "pump", 5.0, mt)
    a = hs.operating_point(-0.3, 20.0, 20.0)              # x ≈ −60°: extension nodes
    assert a["extrapolated"] and a["inside"]
    b = hs.operating_point(0.3, 1.0, 1.0)                 # x ≈ 80°: a node without a value
    assert not b["inside"]
    c = hs.operating_point(-0.01, 100.0, 95.0)            # reverse flow, near zero: data
    assert c["inside"] and not c["extrapolated"]


@pytest.mark.parametrize("mode,fallhead", [("pump", 5.0), ("turbine", 7.0)])
@pytest.mark.parametrize("speeds", [(0.0, 0.0), (0.5, 0.45), (30.0, 25.0), (-40.0, -35.0),
                                    (60.0, -10.0)])
def test_four_quadrant_flow_is_a_root_of_the_balance(tables, mode, fallhead, speeds):
    hs = HydraulicSystem(Rig(), mode, fallhead, with_four_quadrant(tables[mode], mode))
    w1, w2 = speeds
    q, ok = four_quadrant_flow(hs.P, w1, w2, 0.0)
    assert ok and math.isfinite(q)
    scale = hs.head_loss(abs(q)) + fallhead
    assert abs(hs.balance(q, w1, w2)) <= 1e-9 * scale
    # the runtime's solve falls back to it outside the limits
    assert hs.steady_flow(w1, w2) == pytest.approx(q, rel=1e-9, abs=1e-12)


def test_turbine_passes_flow_at_standstill(tables):
    """Issue #16: at 0.5 rad/s the quasi-static turbine passed 0.005 m³/s (the stability range)."""
    hs = HydraulicSystem(Rig(), "turbine", 7.0, with_four_quadrant(tables["turbine"], "turbine"))
    q = hs.steady_flow(0.5, 0.45)
    # hand check: Δh = h1 + h2 + K·Q² at (almost) standstill, h_i = (Q/A)²·WH_i(90°)/(2g)
    m = Rig().machine
    k_rpt = (0.45 + 0.8 * 0.45) / (2 * m.g * m.runner_area**2)
    k = k_rpt + hs.head_loss(1.0)
    assert q == pytest.approx(math.sqrt(7.0 / k), rel=1e-2)   # 0.5 rad/s: x ≈ 88°, not 90°
    assert q > 0.1


def test_dtc_map_is_mirrored_into_reverse_rotation():
    """e(τ, −ω) = −e(−τ, ω): the map measured at ω ≥ 0 is continued by symmetry."""
    tau = np.linspace(-200.0, 200.0, 9)
    omega = np.linspace(0.0, 150.0, 7)
    v = tau[:, None] * (1.0 + 0.001 * omega[None, :]) + 3.0 + 0.02 * omega[None, :]
    pack = Pack(0)
    o = pack_table2d(pack, tau, omega, v, "map", odd=True)
    o2 = pack_table2d(pack, tau, omega, v, "map2", odd=False)
    P = pack.buffer()
    for t, w in ((50.0, -40.0), (-120.0, -100.0), (10.0, -1e-3)):
        assert lookup2d_odd(P, o, t, w) == pytest.approx(-lookup2d_odd(P, o, -t, -w), rel=1e-14)
        # a map without the flag extrapolates linearly across zero instead
        assert lookup2d_odd(P, o2, t, w) != pytest.approx(lookup2d_odd(P, o, t, w))
    assert lookup2d_odd(P, o, 50.0, 40.0) == pytest.approx(50.0 * 1.04 + 3.8, rel=1e-12)


def test_minor_losses_swap_with_the_flow_direction(tables):
    rig = Rig()
    rig_swap = Rig(conduit=rig.conduit.__class__(**{**rig.conduit.__dict__, "minor_losses": {
        **dict(rig.conduit.minor_losses), "entrance_reverse": 0.2, "exit_reverse": 0.8}}))
    k_fwd, k_rev = hydraulics.minor_loss_sums(rig_swap.conduit.minor_losses)
    base = dict(rig.conduit.minor_losses)
    assert k_fwd == pytest.approx(sum(base.values()))
    assert k_rev == pytest.approx(sum(base.values()) - base["entrance"] - base["exit"] + 0.2 + 0.8)
    # without the *_reverse keys the ends are alike: the loss is odd in Q
    assert hydraulics.conduit_head_loss(-0.3, rig) == pytest.approx(
        -hydraulics.conduit_head_loss(0.3, rig), rel=1e-14)
    # with them, reverse flow differs by (Σk_rev − Σk_fwd)·v|v|/(2g) at the reference section
    v = 0.3 / (0.25 * math.pi * rig.conduit.segments[0].diameter ** 2)
    diff = (k_rev - k_fwd) * v * v / (2 * rig.machine.g)
    assert hydraulics.conduit_head_loss(-0.3, rig_swap) == pytest.approx(
        -hydraulics.conduit_head_loss(0.3, rig_swap) - diff, rel=1e-12)
    hs = HydraulicSystem(rig_swap, "pump", 5.0, tables["pump"])
    assert head_loss(hs.P, -0.3) == pytest.approx(hydraulics.conduit_head_loss(-0.3, rig_swap),
                                                  rel=1e-12)


def test_step_api_through_zero_speed_and_reverse_flow(truth, tables):
    """Speeds swept through zero and back: finite setpoints within the limits, no fault, the
    flow reverses; without 4Q tables the same sweep trips the λ watchdog."""
    p = truth_params(truth, "pump", 5.0)
    p4 = p.__class__(**{**p.__dict__, "tables": with_four_quadrant(p.tables, "pump")})
    lim = p.rig.limits.torque_max
    for params, expect_fault in ((p4, False), (p, True)):
        emu = Emulator(params)
        emu.reset(90.0, 99.0, bumpless=True)
        qs = []
        fault = 0
        for k in range(4000):
            w = 90.0 * math.cos(math.pi * k / 4000.0)      # 90 → −90 rad/s over 4 s
            a, b, st = emu.step(w, 1.1 * w)
            assert math.isfinite(a) and math.isfinite(b) and abs(a) <= lim and abs(b) <= lim
            qs.append(st.Q)
            fault = st.fault
        assert (fault != 0) == expect_fault
        if not expect_fault:
            assert min(qs) < 0.0 < max(qs)
