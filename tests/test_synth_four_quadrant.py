"""The synthetic rig's four-quadrant truth (issue 16 item 6): the meanline model at any signs of
flow and speeds (rptcal.synth.four_quadrant), its CFD runs outside the stability regions
(rptcal.synth.cfd) and the steady states used as ground truth (rptcal.synth.truth).

Ground truth here is today's meanline model (MeanlineRPT.operating_point, through C_h and η and
eq. 1–3), hand-computed velocity triangles and closed-form limits (homogeneity, resistance at
standstill, the zero-torque direction)."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest
from numpy.testing import assert_allclose
from scipy.interpolate import LinearNDInterpolator
from scipy.optimize import root

from rptcal import four_quadrant as fq
from rptcal import hydraulics as hy
from rptcal.rig import load_rig
from rptcal.synth import four_quadrant as s4
from rptcal.synth.cfd import (
    COLUMNS,
    FQ_EXCLUDED_ZONE,
    FQ_FLOW_MAX,
    FQ_SPEED_MAX,
    cfd_result_set,
    cfd_truth,
    four_quadrant_stream,
)
from rptcal.synth.meanline import ZETA_RANGE, MeanlineRPT, steady_flow
from rptcal.synth.truth import runaway, steady_flow_four_quadrant, steady_flows

RIG = load_rig(None)
M = RIG.machine
R, A, RHO, G = M.runner_radius, M.runner_area, M.rho, M.g
MODEL = MeanlineRPT(R=R, A=A, rho=RHO, g=G)
MODES = ("pump", "turbine")
SEEDS = (0, 1, 2)
#: the hydraulic setup's friction (truth.json, eq. 10): (α [N·m·s/rad], β [N·m]) per runner
FRICTION = ((2.57e-2, 2.49), (3.07e-2, 3.59))


def normal_points(rng, mode, n):
    """Random (ω1, ω2, Q) inside ``mode``'s stability limits, speeds 1–157 rad/s."""
    zeta = rng.uniform(*ZETA_RANGE[mode], n)
    lo, hi = MODEL.stability_limits(mode, zeta)
    lam1 = lo + (hi - lo) * rng.uniform(0.0, 1.0, n)
    omega1 = rng.uniform(1.0, 157.0, n) / np.maximum(1.0, zeta)
    return omega1, zeta * omega1, hy.flow_from_tip_speed_ratio(lam1, omega1, R, A)


def any_points(rng, n, scale=(0.2, 157.0)):
    """Random signed (ω1, ω2, Q) of every zone."""
    w = rng.uniform(-1.0, 1.0, (3, n)) * rng.uniform(*scale, n)
    return w[0], w[1], w[2] * A * R       # Q such that c_m is comparable to R·ω


# ---------------------------------------------------------------------------------------------
# the surrogate against today's model
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("mode", MODES)
def test_equals_operating_point_inside_the_stability_limits(mode, seed):
    rng = np.random.default_rng(seed)
    w1, w2, Q = normal_points(rng, mode, 3000)
    op = MODEL.operating_point(mode, w1, w2, Q)
    r = MODEL.four_quadrant(mode, w1, w2, Q)
    sign = -1.0 if mode == "pump" else 1.0        # SPEC §1: τ_h < 0 in pump mode
    for i in ("1", "2"):
        # measured: ≤ 1.6e-14 relative (rounding through C_h, η and eq. 1–3)
        assert_allclose(r["h" + i], op["h" + i], rtol=1e-12, atol=0)
        assert_allclose(r["tau_h" + i], sign * op["tau" + i], rtol=1e-12, atol=0)
    # the pump branch alone (weight exactly 1 / 0): no blend inside the region
    s = 1.0 if mode == "pump" else -1.0
    pf = s4.pump_frame(MODEL, s * w1, s * w2, s * Q)
    assert np.all(pf["weight"] == (1.0 if mode == "pump" else 0.0))


@pytest.mark.parametrize("mode", MODES)
def test_stability_regions_lie_outside_the_blend_band(mode):
    z = np.linspace(*ZETA_RANGE[mode], 401)
    _, hi = MODEL.stability_limits(mode, z)
    # the smallest flow angle of the region is at λ1 = λ1_max (largest speed for the flow)
    x_min = np.arctan(1.0 / (hi * np.sqrt(1.0 + z * z)))
    # measured: 10.01° (pump), 12.66° (turbine); the band ends at 6°
    assert np.degrees(x_min.min()) > s4.BLEND_HALF_WIDTH_DEG + 3.0
    # and in_stability_region agrees with the limits on both sides of the λ_max edge
    psi = np.arctan(z)
    for f, inside in ((0.999, True), (1.001, False)):
        x = np.arctan(np.cos(psi) / (f * hi))          # λ1 = cos ψ / tan x = f·λ1_max
        assert np.all(s4.in_stability_region(MODEL, mode, x, psi) == inside)


def test_coefficients_equal_today_s_through_the_shared_conventions():
    """WH, WB of the surrogate = rptcal.four_quadrant.coefficients_from_ch_eta of today's C_h, η."""
    rng = np.random.default_rng(5)
    for mode in MODES:
        zeta = rng.uniform(*ZETA_RANGE[mode], 400)
        lo, hi = MODEL.stability_limits(mode, zeta)
        lam1 = lo + (hi - lo) * rng.uniform(0.0, 1.0, 400)
        c = MODEL.coefficients(mode, lam1, zeta)
        for i, lam in (("1", lam1), ("2", zeta * lam1)):
            x, psi, wh, wb = fq.coefficients_from_ch_eta(mode, lam, zeta, c["Ch" + i],
                                                         c["eta" + i], int(i))
            w = MODEL.four_quadrant_coefficients(mode, x, psi)
            assert_allclose(w["WH" + i], wh, rtol=1e-11)
            assert_allclose(w["WB" + i], wb, rtol=1e-11)
            assert np.all(np.sign(w["WB" + i]) == (-1.0 if mode == "pump" else 1.0))


# ---------------------------------------------------------------------------------------------
# four-quadrant properties
# ---------------------------------------------------------------------------------------------

def _values(mode, w1, w2, Q):
    r = MODEL.four_quadrant(mode, w1, w2, Q)
    return np.stack([r["h1"], r["h2"], r["tau_h1"], r["tau_h2"]])


def _scale(w1, w2, Q):
    """The size of h [m] and τ [N·m] at (ω1, ω2, Q): N²/(2g) and ρ·A·R·N²."""
    n2 = fq.magnitude2(Q, w1, w2, R, A)
    return np.stack([n2 / (2 * G), n2 / (2 * G), RHO * A * R * n2, RHO * A * R * n2])


@pytest.mark.parametrize("seed", SEEDS)
def test_continuous_across_zero_flow(seed):
    rng = np.random.default_rng(seed)
    w1, w2, _ = any_points(rng, 400)
    w1[:20], w2[:20] = 0.0, rng.uniform(-150, 150, 20)       # one runner at rest
    zero = _values("pump", w1, w2, 0.0)
    scale = _scale(w1, w2, 0.0)
    for eps in (1e-6, 1e-9):
        dq = eps * R * A * np.hypot(w1, w2)
        for q in (dq, -dq):
            jump = np.abs(_values("pump", w1, w2, q) - zero) / scale
            assert jump.max() < 50 * eps                     # O(ε): no step at Q = 0
    # the blend matters: the two branches differ at zero flow by a lot (σ against κ)
    c, u1, u2 = 0.0, MODEL.params.radius_ratio * R * w1, MODEL.params.radius_ratio * R * w2
    p, t = s4.branch_terms(MODEL, "pump", c, u1, u2), s4.branch_terms(MODEL, "turbine", c, u1, u2)
    assert np.median(np.abs(p["dcu1"] - t["dcu1"]) / np.hypot(u1, u2)) > 0.3
    # C¹: the one-sided slopes dh/dQ at Q = 0 and at the band edges agree
    k = slice(20, 60)
    for x_edge in (0.0, s4.BLEND_HALF_WIDTH, -s4.BLEND_HALF_WIDTH):
        q0 = A * R * np.hypot(w1[k], w2[k]) * math.tan(x_edge)
        d = 1e-5 * A * R * np.hypot(w1[k], w2[k])
        f0, fp, fpp = (_values("pump", w1[k], w2[k], q0 + j * d) for j in (0, 1, 2))
        fm, fmm = (_values("pump", w1[k], w2[k], q0 - j * d) for j in (1, 2))
        right = (-3 * f0 + 4 * fp - fpp) / (2 * d)
        left = (3 * f0 - 4 * fm + fmm) / (2 * d)
        slope = _scale(w1[k], w2[k], q0) / (A * R * np.hypot(w1[k], w2[k]))
        assert np.max(np.abs(right - left) / slope) < 1e-3


@pytest.mark.parametrize("seed", SEEDS)
def test_continuous_across_zero_speed(seed):
    rng = np.random.default_rng(seed)
    _, w2, Q = any_points(rng, 300)
    Q[:30] = rng.uniform(-0.5, 0.5, 30)
    w2[:30] = 0.0                                            # standstill with flow
    for mode in MODES:
        base = _values(mode, 0.0, w2, Q)
        scale = _scale(0.0, w2, Q)
        for eps in (1e-4, -1e-4, 1e-7, -1e-7):
            jump = np.abs(_values(mode, eps, w2, Q) - base) / scale
            # ≤ 50·|ε|·R/|c| relative: a first-order change, no jump at ω1 = 0
            bound = 50 * abs(eps) * R / np.maximum(np.abs(Q) / A, 1e-3)
            assert np.all(jump <= bound[None, :] + 1e-13)


@pytest.mark.parametrize("seed", SEEDS)
def test_homogeneous_of_degree_two(seed):
    rng = np.random.default_rng(seed)
    w1, w2, Q = any_points(rng, 500)
    base = _values("pump", w1, w2, Q)
    for k in (0.01, 0.5, 3.0, 10.0):
        assert_allclose(_values("pump", k * w1, k * w2, k * Q), k * k * base, rtol=1e-11,
                        atol=1e-12 * np.max(np.abs(base)) * k * k)


@pytest.mark.parametrize("seed", SEEDS)
def test_frame_symmetry(seed):
    rng = np.random.default_rng(seed)
    w1, w2, Q = any_points(rng, 500)
    p = MODEL.four_quadrant("pump", -w1, -w2, -Q)
    t = MODEL.four_quadrant("turbine", w1, w2, Q)
    for i in ("1", "2"):
        assert_allclose(p["h" + i], t["h" + i], rtol=1e-14, atol=0)
        assert_allclose(p["tau_h" + i], -t["tau_h" + i], rtol=1e-14, atol=0)
    # the same through the shared convention: turbine(x, ψ) = mirror_mode(pump(x, ψ))
    x, psi = fq.direction(Q, w1, w2, R, A)
    cp = MODEL.four_quadrant_coefficients("pump", x, psi)
    xt, pt, _, _ = fq.mirror_mode(x, psi, 0.0, 0.0)
    ct = MODEL.four_quadrant_coefficients("turbine", xt, pt)
    for i in ("1", "2"):
        _, _, wh, wb = fq.mirror_mode(x, psi, cp["WH" + i], cp["WB" + i])
        assert_allclose(ct["WH" + i], wh, rtol=1e-10, atol=1e-12)
        assert_allclose(ct["WB" + i], wb, rtol=1e-10, atol=1e-12)


def test_finite_at_standstill_and_at_zero_flow():
    # standstill with flow, both directions; zero flow with rotation, every sign
    cases = [(0.0, 0.0, q) for q in (0.3, -0.3, 1e-6)] + [
        (w1, w2, 0.0) for w1 in (-120.0, 0.0, 120.0) for w2 in (-110.0, 0.0, 110.0)]
    for mode in MODES:
        for w1, w2, q in cases:
            v = _values(mode, w1, w2, q)
            assert np.all(np.isfinite(v))
            if q == 0.0:
                assert np.all(v[2:] == 0.0)          # the Euler torque vanishes at zero flow
    assert np.all(_values("pump", 0.0, 0.0, 0.0) == 0.0)
    # the coefficients at the poles do not depend on ψ (no rotation, no speed ratio)
    for x in (0.5 * math.pi, -0.5 * math.pi):
        c = MODEL.four_quadrant_coefficients("pump", x, np.linspace(-3.0, 3.0, 7))
        for v in c.values():
            assert np.ptp(v) == 0.0 and np.all(np.isfinite(v))


def test_hand_values_from_the_velocity_triangles():
    # zero flow, ω1 = ω2 = 100 rad/s, pump frame: u = r_m·ω = 0.7·0.138·100 = 9.66 m/s, x = 0,
    # weight ½. tan β_in1 = tan 68.8° = 2.578154, χ = 0.15, σ1 = 0.9687, κ = 0.8099.
    #  pump branch:    c_u1 = (σ1 − χ)·u/(1 + χ) = 0.8187·9.66/1.15 = 6.87708 m/s (no c terms);
    #                  L1 = k_inc1·u² + k_fr1·½(u² + (u − c_u1)²) = 1.7545·93.3156
    #                       + 0.0324·½(93.3156 + 7.7447) = 163.7222 + 1.6372 = 165.3594 m²/s²;
    #                  h1 = (u·c_u1 − L1/2)/g = (66.4326 − 82.6797)/9.81 = −1.656178 m
    #  turbine branch: c_u2 = (u − χ·u)/(1 + χ) = 7.14 m/s leaves runner 2, enters runner 1 as
    #                  −7.14; c_u1 = u (κ·tan β·c = 0); Δc_u1 = −7.14 − 9.66 = −16.8 m/s;
    #                  |w_u,in1| = 16.8, w_u,out1 = 0: L1 = 1.7545·282.24 + 0.0324·½·282.24
    #                  = 495.1901 + 4.5723 = 499.7624 m²/s²;
    #                  h1 = (u·Δc_u1 + L1/2)/g = (−162.288 + 249.8812)/9.81 = 8.928969 m
    #  blend:          h1 = ½(−1.656178 + 8.928969) = 3.636395 m; τ_h1 = 0 (Q = 0)
    hand = MeanlineRPT(R=0.138, A=0.0598, rho=998.0, g=9.81)
    r = hand.four_quadrant("pump", 100.0, 100.0, 0.0)
    assert_allclose(r["h1"], 3.636395, rtol=2e-7)
    assert r["tau_h1"] == 0.0 and r["tau_h2"] == 0.0
    # standstill, Q = 0.3 m³/s pump direction: c = 0.3/0.0598 = 5.016722 m/s, u = 0, x = 90°.
    #  c_u1 = (−tan β_out1 + χ·tan β_in2)·c/(1 + χ) = (−1.308419 + 0.15·2.778271)·5.016722/1.15
    #       = −3.888270 m/s; L1 = k_inc1·(tan β_in1·c)² + k_fr1·(c² + ½·c_u1²) = 294.5624 m²/s²
    #  h1 = −L1/(2g) = −15.01338 m (a locked runner is a resistance);
    #  τ_h1 = −ρ·Q·r_m·c_u1 = −998·0.3·0.0966·(−3.888270) = 112.4567 N·m
    r = hand.four_quadrant("pump", 0.0, 0.0, 0.3)
    assert_allclose(r["h1"], -15.01338, rtol=1e-6)
    assert_allclose(r["tau_h1"], 112.4567, rtol=1e-6)


def test_runaway_direction_has_zero_torque_in_today_s_turbine_model():
    x, psi = s4.runaway_direction(MODEL)
    lam1 = math.cos(psi) / math.tan(x)
    zeta = math.tan(psi)
    # ψ = 48.6°: ζ = 1.135, outside the turbine ζ range, and λ1 = 2.98 > λ1_max(ζ) = 2.86
    lo, hi = MODEL.stability_limits("turbine", zeta)
    assert zeta > ZETA_RANGE["turbine"][1] and lam1 > hi
    cth = MODEL.euler_coefficients("turbine", lam1, zeta)
    assert abs(cth["Cth1"]) < 1e-12 and abs(cth["Cth2"]) < 1e-12


# ---------------------------------------------------------------------------------------------
# the four-quadrant CFD runs
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sets():
    return {s: cfd_result_set(np.random.default_rng(s), model=MODEL, four_quadrant=True)
            for s in SEEDS}


def _pump_frame_directions(runs):
    s = np.where(runs["mode"] == "turbine", -1.0, 1.0)
    # (+ 0.0: no −0.0, whose atan2 would put a standstill run at ψ = −π)
    return fq.direction(s * runs["Q"] + 0.0, s * runs["omega1"] + 0.0,
                        s * runs["omega2"] + 0.0, R, A)


@pytest.mark.parametrize("seed", SEEDS)
def test_line_runs_and_the_stream_are_untouched(sets, seed):
    rng_a, rng_b = np.random.default_rng(seed), np.random.default_rng(seed)
    lines = cfd_result_set(rng_a, model=MODEL)
    full = sets[seed]
    assert list(lines.columns) == COLUMNS
    pd.testing.assert_frame_equal(full.iloc[: len(lines)].drop(columns="region"), lines,
                                  check_exact=True)
    assert (full["region"].iloc[: len(lines)] == "stable").all()
    # the four-quadrant stream does not draw from rng
    cfd_result_set(rng_b, model=MODEL, four_quadrant=True)
    assert rng_a.bit_generator.state == rng_b.bit_generator.state
    g = np.random.default_rng(seed)
    before = g.bit_generator.state
    a, b = four_quadrant_stream(g).random(3), four_quadrant_stream(g).random(3)
    assert g.bit_generator.state == before and np.array_equal(a, b)


@pytest.mark.parametrize("seed", SEEDS)
def test_four_quadrant_runs_layout_and_coverage(sets, seed):
    full = sets[seed]
    runs = full[full["region"] == "four_quadrant"]
    assert full["run_id"].is_unique
    assert all(re.fullmatch(r"[PT]4Q-\d{3}", s) and s[0] == m[0].upper()
               for s, m in zip(runs["run_id"], runs["mode"], strict=True))
    assert 400 <= len(runs) <= 800
    n_t = int((runs["mode"] == "turbine").sum())
    assert abs(2 * n_t - len(runs)) <= 1                     # half in each mode's frame
    assert runs["converged"].all()
    assert np.abs(runs[["omega1", "omega2"]].to_numpy()).max() <= FQ_SPEED_MAX
    assert np.abs(runs["Q"]).max() <= FQ_FLOW_MAX + 1e-12
    assert int((runs["Q"] == 0.0).sum()) >= 10                # exact zero-flow runs
    standstill = (runs["omega1"] == 0.0) & (runs["omega2"] == 0.0)
    assert int(standstill.sum()) == 2 and (runs.loc[standstill, "Q"] != 0.0).all()
    assert np.all(np.isfinite(runs[["h1", "h2", "tau1", "tau2"]].to_numpy()))
    x, psi = _pump_frame_directions(runs)
    zones = pd.Series(fq.zone_of(x, psi)).value_counts()
    frame, excluded = FQ_EXCLUDED_ZONE
    assert frame == "pump" and excluded not in zones.index        # the zone left out
    for zone in ("normal", "reverse_flow", "reverse_both", "counter_rotation"):
        assert zones.get(zone, 0) >= 20, zone
    # nothing inside either mode's stability region (those are the line runs)
    xt, pt, _, _ = fq.mirror_mode(x, psi, 0.0, 0.0)
    assert not s4.in_stability_region(MODEL, "pump", x, psi).any()
    assert not s4.in_stability_region(MODEL, "turbine", xt, pt).any()
    # the sphere is covered: every direction is within 9° of a run or of a line run (except
    # the left-out zone), measured on the unit sphere of (c_m, U1, U2)
    lines = full[full["region"] == "stable"]
    xl, pl = _pump_frame_directions(lines)
    pts = np.concatenate([np.c_[x, psi], np.c_[xl, pl]])
    unit = np.c_[np.sin(pts[:, 0]), np.cos(pts[:, 0]) * np.cos(pts[:, 1]),
                 np.cos(pts[:, 0]) * np.sin(pts[:, 1])]
    probe = np.random.default_rng(99).normal(size=(3000, 3))
    probe /= np.linalg.norm(probe, axis=1)[:, None]
    px, pp = np.arcsin(probe[:, 0]), np.arctan2(probe[:, 2], probe[:, 1])
    probe = probe[fq.zone_of(px, pp) != excluded]
    gap = np.degrees(np.arccos(np.clip(probe @ unit.T, -1.0, 1.0)).min(axis=1))
    assert gap.max() < 9.0


@pytest.mark.parametrize("seed", SEEDS)
def test_four_quadrant_runs_lie_on_today_s_model_where_it_holds(sets, seed):
    """Runs outside the blend band in a mode's normal zone equal today's formulas there
    (C_h, η of MeanlineRPT are polynomials beyond the limits too, eq. 1–3 with SPEC §1 signs),
    read in the columns' convention and mapped between the frames."""
    full = sets[seed]
    runs = full[full["region"] == "four_quadrant"]
    own = runs["mode"].to_numpy()
    s = np.where(own == "turbine", -1.0, 1.0)                # run's frame → pump frame
    x, psi = _pump_frame_directions(runs)
    moving = (runs["omega1"] != 0.0).to_numpy() & (runs["omega2"] != 0.0).to_numpy()
    fwd = (np.cos(psi) > 0) & (np.sin(psi) > 0) & moving     # today's model divides by ω
    back = (np.cos(psi) < 0) & (np.sin(psi) < 0) & moving
    checked = 0
    for mode, sel in (("pump", fwd & (x > s4.BLEND_HALF_WIDTH)),
                      ("turbine", back & (x < -s4.BLEND_HALF_WIDTH))):
        m = 1.0 if mode == "pump" else -1.0                 # pump frame → this mode's frame
        w1, w2, Q = (m * s[sel] * runs[c].to_numpy()[sel] for c in ("omega1", "omega2", "Q"))
        op = MODEL.operating_point(mode, w1, w2, Q)
        size = RHO * A * R * fq.magnitude2(Q, w1, w2, R, A)
        for i, w in (("1", w1), ("2", w2)):
            assert_allclose(runs["h" + i].to_numpy()[sel], op["h" + i], rtol=1e-11)
            # the column is τ_h (turbine run) or −τ_h (pump run) of the run's own frame
            tau_own = np.where(own[sel] == "turbine", 1.0, -1.0) * runs["tau" + i].to_numpy()[sel]
            tau_mode = np.where(own[sel] == mode, 1.0, -1.0) * tau_own
            expected = hy.hydraulic_torque(mode, Q, op["h" + i], op["eta" + i], w, RHO, G)
            assert_allclose(tau_mode, expected, rtol=1e-9, atol=1e-12 * size.max())
        checked += int(sel.sum())
    assert checked >= 100


def test_runs_resolve_the_runaway(sets):
    """Linear interpolation of the runs' WH, WB over (x, ψ) of the turbine frame finds the true
    runaway speed within 2 % (the target of issue 16; without the runaway cluster it is 10–17 %
    off)."""
    for seed in (0, 1):
        full = sets[seed]
        full = full[full["converged"]]
        tau_h = np.where(full["mode"] == "pump", -1.0, 1.0)
        x, psi, wh1, wb1 = fq.coefficients_from_dimensional(
            full["Q"], full["omega1"], full["omega2"], full["h1"], tau_h * full["tau1"], R, A,
            RHO, G)
        _, _, wh2, wb2 = fq.coefficients_from_dimensional(
            full["Q"], full["omega1"], full["omega2"], full["h2"], tau_h * full["tau2"], R, A,
            RHO, G)
        pump = (full["mode"] == "pump").to_numpy()
        xm, pm, _, _ = fq.mirror_mode(x, psi, 0.0, 0.0)
        X, P = np.where(pump, xm, x), np.where(pump, pm, psi)
        WB1, WB2 = np.where(pump, -wb1, wb1), np.where(pump, -wb2, wb2)
        near = (X > 0.05) & (X < 0.5) & (P > 0.3) & (P < 1.3)
        ip = LinearNDInterpolator(np.c_[X[near], P[near]],
                                  np.c_[(wh1 + wh2)[near], WB1[near], WB2[near]])
        for dh in (3.0, 5.0):
            truth = np.array(runaway(fallhead=dh, rig=RIG, model=MODEL, friction=FRICTION))

            def res(z, dh=dh, truth=truth, ip=ip):
                w1, w2, Q = z * truth
                xx, pp = fq.direction(Q, w1, w2, R, A)
                n2 = float(fq.magnitude2(Q, w1, w2, R, A))
                wh, c1, c2 = ip(np.array([[float(xx), float(pp)]]))[0]
                t = RHO * A * R * n2
                (a1, b1), (a2, b2) = FRICTION
                return [(t * c1 - a1 * w1 - b1) / t, (t * c2 - a2 * w2 - b2) / t,
                        (dh - n2 * wh / (2 * G) - float(hy.conduit_head_loss(Q, RIG))) / dh]

            sol = root(res, np.ones(3))
            assert sol.success
            # measured: ≤ 0.6 % on 4 seeds (ω1, ω2), ≤ 0.9 % (Q)
            assert np.max(np.abs(sol.x[:2] - 1.0)) < 0.02


def test_cfd_truth_four_quadrant_entry(sets):
    full = sets[0]
    t = json.loads(json.dumps(cfd_truth(MODEL, full)))
    e = t["four_quadrant"]
    assert t["n_runs"] == 380                                   # the line runs, as before
    assert e["n_runs"] == int((full["region"] == "four_quadrant").sum())
    assert e["n_runs_by_mode"]["pump"] + e["n_runs_by_mode"]["turbine"] == e["n_runs"]
    assert e["excluded_zone"]["frame"] == "pump"
    assert e["excluded_zone"]["zone"] == "reverse_rotation"
    assert e["blend_half_width_deg"] == 6.0
    assert min(e["stability_region_min_x_deg"].values()) > 9.0
    x, psi = s4.runaway_direction(MODEL)
    assert_allclose([e["runaway_direction"]["x_deg"], e["runaway_direction"]["psi_deg"]],
                    np.degrees([x, psi]), rtol=1e-15)
    assert cfd_truth(MODEL)["four_quadrant"]["n_runs"] == 0    # no frame, no runs counted
    assert MeanlineRPT.from_truth(t).params == MODEL.params


# ---------------------------------------------------------------------------------------------
# steady states: the truth of the transients
# ---------------------------------------------------------------------------------------------

def _F(mode, w1, w2, dh, Q):
    """H_drive − h_loss of SPEC §2 with today's model where it holds (independent of truth.py)."""
    r = MODEL.four_quadrant(mode, w1, w2, Q)
    s = 1.0 if mode == "pump" else -1.0
    return s * (float(r["h1"] + r["h2"]) - dh) - float(hy.conduit_head_loss(Q, RIG))


def test_steady_flow_equals_today_s_inside_the_limits():
    for mode, w1, w2, dh in (("pump", 120.0, 114.0, 5.0), ("pump", 140.0, 126.0, 6.0),
                             ("turbine", 100.0, 85.0, 7.0), ("turbine", 90.0, 81.0, 5.0)):
        q = steady_flow_four_quadrant(mode, w1, w2, dh, RIG, MODEL)
        assert_allclose(q, steady_flow(mode, w1, w2, dh, RIG, MODEL), rtol=1e-11)


def test_steady_flow_at_standstill_is_a_resistance():
    # locked runners: h1 + h2 = K·Q|Q| with K from the standstill loss (hand formula of the
    # velocity triangles at u = 0, both branches): Δh = (K + K_conduit)·Q²
    h = MODEL.four_quadrant("turbine", 0.0, 0.0, 1.0)
    k_rpt = float(h["h1"] + h["h2"])
    k_cond = float(hy.conduit_head_loss(1.0, RIG))           # rough pipe: exactly ∝ Q²
    for dh in (2.0, 7.0):
        q = steady_flow_four_quadrant("turbine", 0.0, 0.0, dh, RIG, MODEL)
        assert_allclose(q, math.sqrt(dh / (k_rpt + k_cond)), rtol=1e-10)
        # the pump frame sees the same flow reversed (water runs back through the locked pump)
        assert_allclose(steady_flow_four_quadrant("pump", 0.0, 0.0, dh, RIG, MODEL), -q,
                        rtol=1e-10)


def test_steady_flows_any_signs_and_the_water_column_rule():
    rng = np.random.default_rng(3)
    for _ in range(12):
        w1, w2 = rng.uniform(-157.0, 157.0, 2)
        mode = MODES[rng.integers(2)]
        dh = rng.uniform(1.0, 8.0)
        roots = steady_flows(mode, w1, w2, dh, RIG, MODEL)
        assert len(roots) % 2 == 1                 # F from +∞ to −∞: an odd number of roots
        assert sum(ok for _, ok in roots) == (len(roots) + 1) // 2
        for q, _ in roots:
            assert abs(_F(mode, w1, w2, dh, q)) < 1e-9
    # the pump at 120/114 rad/s, Δh = 5 m: reverse-flow (brake) root, unstable hump, normal point
    roots = steady_flows("pump", 120.0, 114.0, 5.0, RIG, MODEL)
    assert [ok for _, ok in roots] == [True, False, True]
    (q_rev, _), (q_mid, _), (q_norm, _) = roots
    assert q_rev < 0.0 < q_mid < q_norm
    f = steady_flow_four_quadrant
    assert f("pump", 120.0, 114.0, 5.0, RIG, MODEL) == q_norm
    assert f("pump", 120.0, 114.0, 5.0, RIG, MODEL, Q0=0.0) == q_rev      # F(0) < 0
    assert f("pump", 120.0, 114.0, 5.0, RIG, MODEL, Q0=q_mid + 1e-3) == q_norm
    assert f("pump", 120.0, 114.0, 5.0, RIG, MODEL, Q0=q_mid - 1e-3) == q_rev
    assert f("pump", 120.0, 114.0, 5.0, RIG, MODEL, Q0=2.0) == q_norm


def test_runaway_balances_torques_and_conduit():
    for dh in (2.0, 5.0):
        w1, w2, Q = runaway(fallhead=dh, rig=RIG, model=MODEL, friction=FRICTION)
        r = MODEL.four_quadrant("turbine", w1, w2, Q)
        (a1, b1), (a2, b2) = FRICTION
        assert abs(float(r["tau_h1"]) - (a1 * w1 + b1)) < 1e-8
        assert abs(float(r["tau_h2"]) - (a2 * w2 + b2)) < 1e-8
        assert abs(_F("turbine", w1, w2, dh, Q)) < 1e-9
        # beyond the turbine stability region; sensible λ and ζ
        x, psi = fq.direction(Q, w1, w2, R, A)
        assert not s4.in_stability_region(MODEL, "turbine", x, psi)
        lam1, zeta = hy.tip_speed_ratio(w1, Q, R, A), w2 / w1
        lo, hi = MODEL.stability_limits("turbine", zeta)
        assert hi < lam1 < 3.5 and 1.0 < zeta < 1.2
        # the pump frame sees it reversed (where a pump trip ends)
        assert_allclose(runaway("pump", fallhead=dh, rig=RIG, model=MODEL, friction=FRICTION),
                        (-w1, -w2, -Q), rtol=1e-12)
        # friction lowers the runaway speed
        f0 = runaway(fallhead=dh, rig=RIG, model=MODEL)
        assert f0[0] > w1 and f0[1] > w2
    # without friction: the zero-torque direction, its size ∝ √Δh (everything ∝ N², rough pipe)
    a, b = (np.array(runaway(fallhead=dh, rig=RIG, model=MODEL)) for dh in (2.0, 8.0))
    assert_allclose(b, 2.0 * a, rtol=1e-10)
    x, psi = fq.direction(a[2], a[0], a[1], R, A)
    assert_allclose([x, psi], s4.runaway_direction(MODEL), rtol=1e-10)


def test_bad_inputs_are_one_line_errors():
    from rptcal.errors import InputError

    with pytest.raises(InputError, match="fallhead"):
        runaway(fallhead=-1.0, rig=RIG, model=MODEL)
    with pytest.raises(InputError, match="friction"):
        runaway(fallhead=5.0, rig=RIG, model=MODEL, friction=((-1.0, 0.0), (0.0, 0.0)))
    with pytest.raises(InputError, match="non-finite"):
        steady_flows("pump", float("nan"), 100.0, 5.0, RIG, MODEL)
    with pytest.raises(InputError, match="unknown mode"):
        MODEL.four_quadrant("idle", 100.0, 100.0, 0.3)
