"""Tests of eq. (1)–(6) (rptcal.hydraulics), the meanline RPT and the synthetic CFD result set."""

from __future__ import annotations

import json
import math
import re
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from rptcal import hydraulics as hy
from rptcal.errors import ComputationError, ConfigError, InputError
from rptcal.synth.cfd import (
    N_UNCONVERGED,
    RUNS_PER_LINE,
    ZETA_LINES,
    cfd_result_set,
    cfd_truth,
)
from rptcal.synth.meanline import ZETA_RANGE, MeanlineParams, MeanlineRPT, steady_flow

R, A, RHO, G = 0.138, 0.0598, 998.0, 9.81
# the paper's nominal points (§3.1): Q [m³/s], P [W] (both runners), combined η [-]
PAPER_NOMINAL = {"pump": (0.37, 48.3e3, 0.889), "turbine": (0.29, 15.3e3, 0.903)}
MODES = ("pump", "turbine")


def paper_rig(friction_factor: str = "rough") -> SimpleNamespace:
    """The rig of SPEC §2 (Table 1), duck-typed like rptcal.rig.Rig."""
    machine = SimpleNamespace(runner_radius=R, runner_area=A, rho=RHO, g=G, nu=1.0e-6)
    conduit = SimpleNamespace(
        segments=[SimpleNamespace(length=16.05, diameter=0.5)], roughness=0.05e-3,
        friction_factor=friction_factor,
        minor_losses={"entrance": 0.45, "exit": 1.0, "cfd_domain": 5.21, "bend_90": 0.2,
                      "open_close_valve": 0.4, "flow_control_valve": 0.39})
    return SimpleNamespace(machine=machine, conduit=conduit)


@pytest.fixture(scope="module")
def model() -> MeanlineRPT:
    return MeanlineRPT(R=R, A=A, rho=RHO, g=G)


@pytest.fixture(scope="module")
def cfd(model) -> pd.DataFrame:
    return cfd_result_set(np.random.default_rng(0), model=model, R=R, A=A, rho=RHO, g=G)


def derived(frame: pd.DataFrame) -> dict[str, np.ndarray]:
    """λ, ζ, C_h, η from the dimensional columns with eq. (1)–(3) (SPEC §3.2)."""
    out = {"lambda1": hy.tip_speed_ratio(frame["omega1"], frame["Q"], R, A),
           "zeta": frame["omega2"].to_numpy() / frame["omega1"].to_numpy()}
    for i in ("1", "2"):
        out["Ch" + i] = hy.head_coefficient(frame["h" + i], frame["Q"], A, G)
        eta = np.empty(len(frame))
        for mode in MODES:
            sel = (frame["mode"] == mode).to_numpy()
            eta[sel] = hy.efficiency_from_torque(
                mode, frame["tau" + i].to_numpy()[sel], frame["omega" + i].to_numpy()[sel],
                frame["Q"].to_numpy()[sel], frame["h" + i].to_numpy()[sel], RHO, G)
        out["eta" + i] = eta
    return out


# ---------------------------------------------------------------------------------------------
# eq. (1)–(3): hand-computed values (exact arithmetic, so rtol 1e-12 is rounding only)
# ---------------------------------------------------------------------------------------------

def test_head_coefficient_hand_value():
    # c_m = 0.3/0.06 = 5 m/s, ½c_m² = 12.5 m²/s², g·h = 9.81·5 = 49.05 → C_h = 3.924
    assert_allclose(hy.head_coefficient(5.0, 0.3, 0.06, 9.81), 3.924, rtol=1e-12)
    assert_allclose(hy.head_from_coefficient(3.924, 0.3, 0.06, 9.81), 5.0, rtol=1e-12)
    # vectorised: twice the head doubles C_h; twice the flow quarters it
    assert_allclose(hy.head_coefficient([5.0, 10.0, 5.0], [0.3, 0.3, 0.6], 0.06, 9.81),
                    [3.924, 7.848, 0.981], rtol=1e-12)


def test_tip_speed_ratio_hand_value():
    # R·ω = 0.138·150 = 20.7 m/s, Q/A = 0.37/0.0598 = 6.187291 m/s → λ = 20.7·0.0598/0.37
    lam = 20.7 * 0.0598 / 0.37          # = 3.3455676
    assert_allclose(hy.tip_speed_ratio(150.0, 0.37, 0.138, 0.0598), lam, rtol=1e-12)
    assert_allclose(lam, 3.3455676, rtol=1e-7)
    assert_allclose(hy.flow_from_tip_speed_ratio(lam, 150.0, 0.138, 0.0598), 0.37, rtol=1e-12)


def test_hydraulic_torque_signs_and_values():
    # ρgQh = 998·9.81·0.29·3 = 8517.6306 W; turbine τ = 8517.6306·0.9/100 = 76.6586754 N·m
    # pump τ = −8517.6306/(0.9·100) = −94.6403400 N·m (SPEC §1: the water loads the runner)
    assert_allclose(hy.hydraulic_torque("turbine", 0.29, 3.0, 0.9, 100.0, RHO, G),
                    76.6586754, rtol=1e-12)
    assert_allclose(hy.hydraulic_torque("pump", 0.29, 3.0, 0.9, 100.0, RHO, G),
                    -94.64034, rtol=1e-12)
    assert_allclose(hy.efficiency_from_torque("turbine", 76.6586754, 100.0, 0.29, 3.0, RHO, G),
                    0.9, rtol=1e-12)
    assert_allclose(hy.efficiency_from_torque("pump", 94.64034, 100.0, 0.29, 3.0, RHO, G),
                    0.9, rtol=1e-12)
    with pytest.raises(InputError, match="unknown mode"):
        hy.hydraulic_torque("generator", 0.29, 3.0, 0.9, 100.0, RHO, G)


# ---------------------------------------------------------------------------------------------
# eq. (4)–(6)
# ---------------------------------------------------------------------------------------------

def test_colebrook_rough_hand_value():
    # e/D = 0.05e-3/0.5 = 1e-4: 1/√f = −2·log10(1e-4/3.7) = −2·(−4.5682017) = 9.1364034
    # → f = 1/83.47385 = 0.01197980 (rtol 1e-6: digits carried in the hand computation)
    assert_allclose(hy.colebrook_rough(1e-4), 0.0119798, rtol=1e-6)
    assert_allclose(hy.colebrook_rough([1e-4, 1e-3]),
                    [0.0119798, (2 * math.log10(3.7e3)) ** -2], rtol=1e-6)
    with pytest.raises(InputError, match="e/D"):
        hy.colebrook_rough([1e-4, 0.0])


def test_colebrook_white_solves_the_equation():
    Re = np.logspace(np.log10(2300.0), 8, 40)[:, None]
    r = np.array([0.0, 1e-6, 1e-4, 1e-2, 5e-2])[None, :]
    f = hy.colebrook_white(Re, r)
    residual = 1 / np.sqrt(f) + 2 * np.log10(r / 3.7 + 2.51 / (Re * np.sqrt(f)))
    # Newton to a 1e-14 relative step: the implicit equation holds to rounding
    assert np.max(np.abs(residual)) < 1e-11
    # Moody value, Re = 1e5, e/D = 1e-4: 1/√f = 7.34936 checked by hand in the equation
    # (−2·log10(2.7027e-5 + 2.51·7.34936/1e5) = 7.34936) → f = 0.0185139
    assert_allclose(hy.colebrook_white(1e5, 1e-4), 0.0185139, rtol=1e-5)
    # fully rough limit: at Re = 1e12 the 2.51/(Re√f) term is negligible → eq. (5)
    assert_allclose(hy.colebrook_white(1e12, 1e-3), hy.colebrook_rough(1e-3), rtol=1e-6)
    # laminar branch below Re 2300: 64/Re
    assert_allclose(hy.colebrook_white([100.0, 1000.0, 2299.0], 1e-4),
                    [0.64, 0.064, 64 / 2299.0], rtol=1e-12)
    with pytest.raises(InputError, match="Reynolds"):
        hy.colebrook_white(0.0, 1e-4)


def test_darcy_weisbach_and_minor_loss_hand_values():
    # f·L/D·v²/(2g) = 0.02·(10/0.5)·4/19.62 = 1.6/19.62 = 0.08154944 m
    assert_allclose(hy.darcy_weisbach_head(0.02, 10.0, 0.5, 2.0, 9.81), 1.6 / 19.62, rtol=1e-12)
    # Σk·v²/(2g) = 7.65·4/19.62 = 1.5596330 m; the loss opposes the flow (odd in v)
    assert_allclose(hy.minor_loss_head(7.65, [2.0, -2.0, 0.0], 9.81),
                    [30.6 / 19.62, -30.6 / 19.62, 0.0], rtol=1e-12)


def test_conduit_head_loss_paper_conduit():
    rig = paper_rig()
    # Q = 0.37 m³/s in D = 0.5 m: v = 0.37/0.1963495 = 1.884395 m/s, v²/2g = 0.1809914 m,
    # f = 0.0119798 (eq. 5), f·L/D = 0.0119798·32.1 = 0.384552, Σk = 7.65 → 8.034552·0.1809914
    v = 0.37 / (math.pi * 0.25**2)
    expected = (0.0119798 * 16.05 / 0.5 + 7.65) * v**2 / (2 * 9.81)
    assert_allclose(expected, 1.45414, rtol=1e-5)
    assert_allclose(hy.conduit_head_loss(0.37, rig), expected, rtol=1e-6)
    q = np.array([0.37, -0.37, 0.0])
    assert_allclose(hy.conduit_head_loss(q, rig), [expected, -expected, 0.0], rtol=1e-6)
    # full Colebrook–White: Re = 1.884395·0.5/1e-6 = 9.42e5, friction from colebrook_white
    cw = paper_rig("colebrook")
    f = hy.colebrook_white(v * 0.5 / 1e-6, 1e-4)
    assert f > hy.colebrook_rough(1e-4)      # a finite Re always adds friction
    assert_allclose(hy.conduit_head_loss(0.37, cw), (f * 32.1 + 7.65) * v**2 / 19.62,
                    rtol=1e-12)
    # two segments: the friction adds per segment, minor losses use the first segment's v
    two = paper_rig()
    two.conduit.segments = [SimpleNamespace(length=10.0, diameter=0.5),
                            SimpleNamespace(length=6.05, diameter=0.4)]
    v2 = 0.37 / (math.pi * 0.2**2)
    expected2 = (hy.colebrook_rough(1e-4) * 20.0 * v**2
                 + hy.colebrook_rough(0.05e-3 / 0.4) * 6.05 / 0.4 * v2**2
                 + 7.65 * v**2) / 19.62
    assert_allclose(hy.conduit_head_loss(0.37, two), expected2, rtol=1e-12)
    bad = paper_rig("moody")
    with pytest.raises(ConfigError, match="friction_factor"):
        hy.conduit_head_loss(0.37, bad)


def test_conduit_head_loss_accepts_rptcal_rig():
    rig_mod = pytest.importorskip("rptcal.rig")
    rig = rig_mod.Rig()
    # the default rig is the paper's conduit: same loss as the duck-typed one (hand value above)
    assert_allclose(hy.conduit_head_loss(0.37, rig), 1.45414, rtol=1e-5)


# ---------------------------------------------------------------------------------------------
# the meanline model
# ---------------------------------------------------------------------------------------------

def test_coefficients_broadcast(model):
    c = model.coefficients("pump", np.linspace(3.0, 3.5, 4)[None, :], np.array([[0.8], [0.9], [1.0]]))
    assert set(c) == {"Ch1", "Ch2", "eta1", "eta2"}
    assert all(v.shape == (3, 4) for v in c.values())
    with pytest.raises(InputError, match="unknown mode"):
        model.coefficients("idle", 3.0, 0.9)


@pytest.mark.parametrize("mode", MODES)
def test_physical_inside_limits_on_dense_grid(model, mode):
    """0 < η ≤ 1 and C_h > 0 strictly everywhere inside the limits, not only on the ζ lines."""
    zeta = np.linspace(*ZETA_RANGE[mode], 91)
    lo, hi = model.stability_limits(mode, zeta)
    assert np.all(hi > lo)
    lam = lo + (hi - lo) * np.linspace(0.0, 1.0, 201)[:, None]
    c = model.coefficients(mode, lam, zeta)
    for i in ("1", "2"):
        assert np.all(c["Ch" + i] > 0.0)
        assert np.all(c["eta" + i] > 0.0) and np.all(c["eta" + i] <= 1.0)
    # each limit is on the safe side of its criterion: every runner's efficiency at the
    # high-flow pump edge / the high-λ turbine edge is at least the criterion value
    edge = lo if mode == "pump" else hi
    eta_min = model.params.pump_eta_min if mode == "pump" else model.params.turbine_eta_min
    ce = model.coefficients(mode, edge, zeta)
    assert np.all(np.minimum(ce["eta1"], ce["eta2"]) >= eta_min - 1e-12)
    # and the criterion is the active one: the log-sum-exp smoothing moves a limit by at most
    # width·ln 2 past the runners' own limits, so one step of that size further out some
    # runner is below the criterion
    shift = model.params.limit_smoothing * math.log(2.0) + 1e-9
    beyond = lo - shift if mode == "pump" else hi + shift
    cb = model.coefficients(mode, beyond, zeta)
    assert np.all(np.minimum(cb["eta1"], cb["eta2"]) <= eta_min)


@pytest.mark.parametrize("mode", MODES)
def test_head_flow_slope_is_stable_inside_limits(model, mode):
    """At fixed speeds, d(h1+h2)/dQ < 0 (pump) / > 0 (turbine) inside the limits."""
    zeta = np.linspace(*ZETA_RANGE[mode], 19)
    lo, hi = model.stability_limits(mode, zeta)
    omega1 = 120.0
    lam = lo + (hi - lo) * np.linspace(0.0, 1.0, 101)[:, None]
    Q = hy.flow_from_tip_speed_ratio(lam, omega1, R, A)
    op = model.operating_point(mode, omega1, zeta * omega1, Q)
    h = op["h1"] + op["h2"]
    slope = np.diff(h, axis=0) / np.diff(Q, axis=0)
    assert np.all(slope < 0.0) if mode == "pump" else np.all(slope > 0.0)


@pytest.mark.parametrize("mode", MODES)
def test_lambda_range_varies_with_zeta(model, mode):
    lo, hi = model.stability_limits(mode, np.asarray(ZETA_LINES[mode]))
    # "visibly": the range moves by more than 10 % of its mean over the lines
    centre = 0.5 * (lo + hi)
    assert np.ptp(centre) > 0.1 * centre.mean()
    # smooth in ζ: second differences on a fine grid are tiny compared with the first
    z = np.linspace(*ZETA_RANGE[mode], 201)
    for lim in model.stability_limits(mode, z):
        d1, d2 = np.abs(np.diff(lim)), np.abs(np.diff(lim, 2))
        assert d2.max() < 0.1 * d1.max()


def test_pump_curves_more_non_linear_than_turbine(model):
    """Fig. 4: C_h strongly non-linear in λ in pump mode, milder in turbine mode."""
    def non_linearity(mode):
        worst = []
        for zeta in ZETA_LINES[mode]:
            lo, hi = model.stability_limits(mode, zeta)
            lam = np.linspace(lo, hi, 60)
            c = model.coefficients(mode, lam, zeta)
            dev = []
            for k in ("Ch1", "Ch2"):
                fit = np.polyval(np.polyfit(lam, c[k], 1), lam)
                dev.append(np.max(np.abs(c[k] - fit)) / np.ptp(c[k]))
            worst.append(max(dev))
        return min(worst)
    pump, turbine = non_linearity("pump"), non_linearity("turbine")
    # largest deviation from the best straight line as a fraction of the curve's range, worst
    # runner per line, least curved line: measured 0.090 (pump) and 0.033 (turbine); a straight
    # line gives 0, and 5 % of the range is clearly visible on a plot
    assert pump > 0.05
    assert turbine < 0.6 * pump


@pytest.mark.parametrize("mode", MODES)
def test_nominal_point_near_paper(model, mode):
    n = model.nominal(mode)
    Q, P, eta = PAPER_NOMINAL[mode]
    # the tuning aimed within ~5 % of each of the paper's numbers
    assert_allclose(n["Q"], Q, rtol=0.05)
    assert_allclose(n["P"], P, rtol=0.05)
    assert_allclose(n["eta"], eta, rtol=0.05)
    assert max(n["omega1"], n["omega2"]) <= 157.0
    assert max(n["tau1"], n["tau2"]) <= 200.0
    # self-consistency: P = τ1ω1 + τ2ω2 and η from the heads (SPEC §3.2)
    assert_allclose(n["P"], n["tau1"] * n["omega1"] + n["tau2"] * n["omega2"], rtol=1e-12)
    hyd = RHO * G * n["Q"] * (n["h1"] + n["h2"])
    assert_allclose(n["eta"], hyd / n["P"] if mode == "pump" else n["P"] / hyd, rtol=1e-12)
    # it is the best-efficiency point of its line
    lam = n["lambda1"] * np.array([0.98, 1.0, 1.02])
    eta_line = model.combined_efficiency(mode, lam, n["zeta"])
    assert eta_line[1] >= eta_line.max() - 1e-12


@pytest.mark.parametrize("mode", MODES)
def test_operating_point_consistent_with_eq3(model, mode):
    omega = {"1": 130.0, "2": 117.0}
    op = model.operating_point(mode, omega["1"], omega["2"], 0.33)
    assert_allclose(op["zeta"], 0.9, rtol=1e-15)
    assert_allclose(op["lambda2"], 0.9 * op["lambda1"], rtol=1e-15)
    cth = model.euler_coefficients(mode, op["lambda1"], op["zeta"])
    for i in ("1", "2"):
        tau = hy.hydraulic_torque(mode, 0.33, op["h" + i], op["eta" + i], omega[i], RHO, G)
        assert_allclose(op["tau" + i], abs(tau), rtol=1e-12)
        # Euler: τ·ω = ρ·Q·g·h_th, with the model's Euler head coefficient
        h_th = hy.head_from_coefficient(cth["Cth" + i], 0.33, A, G)
        assert_allclose(op["tau" + i] * omega[i], RHO * G * 0.33 * h_th, rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# the CFD result set
# ---------------------------------------------------------------------------------------------

def test_cfd_set_layout(cfd):
    assert list(cfd.columns) == ["run_id", "mode", "omega1", "omega2", "Q", "h1", "h2", "tau1",
                                 "tau2", "converged"]
    n_total = sum(len(ZETA_LINES[m]) * RUNS_PER_LINE[m] for m in MODES)
    assert len(cfd) == n_total == 380
    assert cfd["run_id"].is_unique
    assert all(re.fullmatch(r"[PT]-\d\.\d\d-\d\d", s) for s in cfd["run_id"])
    assert cfd["converged"].dtype == bool
    assert int((~cfd["converged"]).sum()) == N_UNCONVERGED
    assert 4 <= N_UNCONVERGED <= 8
    assert set(cfd["mode"]) == set(MODES)
    for mode in MODES:
        sub = cfd[cfd["mode"] == mode]
        zeta = sub["omega2"] / sub["omega1"]
        # ω2 = ζ·ω1 exactly (to rounding)
        nearest = np.asarray(ZETA_LINES[mode])[np.abs(zeta.to_numpy()[:, None]
                                                      - np.asarray(ZETA_LINES[mode])).argmin(1)]
        assert_allclose(zeta, nearest, rtol=1e-12)
        assert len(set(np.round(zeta, 6))) == len(ZETA_LINES[mode])
    assert cfd[["omega1", "omega2"]].to_numpy().max() <= 157.0
    assert cfd["omega1"].min() >= 90.0
    assert np.ptp(cfd["omega1"]) > 40.0          # the runs do not share one speed
    assert (cfd[["Q", "h1", "h2", "tau1", "tau2"]] > 0).all().all()


def test_cfd_converged_runs_lie_on_the_model(model, cfd):
    ok = cfd[cfd["converged"]]
    d = derived(ok)
    for mode in MODES:
        sel = (ok["mode"] == mode).to_numpy()
        c = model.coefficients(mode, d["lambda1"][sel], d["zeta"][sel])
        for k in ("Ch1", "Ch2", "eta1", "eta2"):
            # exactly on the model: only floating-point rounding through eq. (1)–(3)
            assert_allclose(d[k][sel], c[k], rtol=1e-10, err_msg=f"{mode} {k}")
    for k in ("eta1", "eta2"):
        assert np.all((d[k] > 0) & (d[k] <= 1))
    for k in ("Ch1", "Ch2"):
        assert np.all(d[k] > 0)


def test_cfd_unconverged_runs_are_off_the_model(model, cfd):
    bad = cfd[~cfd["converged"]]
    d = derived(bad)
    for j in range(len(bad)):
        mode = bad["mode"].iloc[j]
        c = model.coefficients(mode, d["lambda1"][j], d["zeta"][j])
        dev = max(abs(d[k][j] / c[k] - 1) for k in ("Ch1", "Ch2", "eta1", "eta2"))
        # perturbed by 4–12 % in heads and torques: at least 3 % off in some coefficient
        assert dev > 0.03


def test_cfd_lambda_ranges_equal_stability_limits(model, cfd):
    ok = cfd[cfd["converged"]].copy()
    d = derived(ok)
    ok["lambda1"], ok["zeta_line"] = d["lambda1"], np.round(d["zeta"], 2)
    for (mode, zeta), line in ok.groupby(["mode", "zeta_line"]):
        lo, hi = model.stability_limits(mode, zeta)
        lam = np.sort(line["lambda1"].to_numpy())
        # the limits themselves are runs (rounding through Q = A·R·ω/λ and back)
        assert_allclose([lam[0], lam[-1]], [lo, hi], rtol=1e-12)
        gaps = np.diff(lam)
        assert np.all(gaps > 0)
        # interior runs jittered: not a uniform grid
        assert np.std(gaps) > 0.05 * np.mean(gaps)


def test_cfd_set_is_deterministic(cfd, model):
    again = cfd_result_set(np.random.default_rng(0), model=model)
    pd.testing.assert_frame_equal(cfd, again)
    other = cfd_result_set(np.random.default_rng(1), model=model)
    assert not np.allclose(other["omega1"], cfd["omega1"])


def test_cfd_truth_round_trip(model, cfd):
    truth = cfd_truth(model, cfd)
    text = json.dumps(truth)                       # JSON-serialisable as it is
    back = json.loads(text)
    assert back["n_runs"] == len(cfd)
    assert back["n_unconverged"] == N_UNCONVERGED
    assert sorted(back["unconverged_run_ids"]) == sorted(cfd.loc[~cfd["converged"], "run_id"])
    assert back["zeta_lines"]["pump"] == list(ZETA_LINES["pump"])
    for wrapped in (back, {"cfd": back, "other": 1}):
        rebuilt = MeanlineRPT.from_truth(wrapped)
        assert rebuilt.params == model.params
        for mode in MODES:
            lam = np.linspace(2.0, 4.0, 7)[:, None]
            z = np.asarray(ZETA_LINES[mode])
            a, b = rebuilt.coefficients(mode, lam, z), model.coefficients(mode, lam, z)
            for k in a:
                assert_allclose(a[k], b[k], rtol=0, atol=0)
            lo, hi = rebuilt.stability_limits(mode, z)
            assert_allclose(lo, back["stability_limits"][mode]["lambda1_min"], rtol=1e-15)
            assert_allclose(hi, back["stability_limits"][mode]["lambda1_max"], rtol=1e-15)
            assert rebuilt.nominal(mode) == pytest.approx(back["nominal"][mode], rel=1e-12)
    with pytest.raises(InputError, match="missing"):
        MeanlineRPT.from_truth({"machine": back["machine"]})
    params = dict(back["meanline_params"], typo=1.0)
    with pytest.raises(InputError, match="typo"):
        MeanlineParams.from_dict(params)


# ---------------------------------------------------------------------------------------------
# steady operating points in the paper's conduit
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", MODES)
def test_steady_flow_balance(model, mode):
    rig = paper_rig()
    n = model.nominal(mode)
    hl = hy.conduit_head_loss(n["Q"], rig)
    sign = 1.0 if mode == "pump" else -1.0
    fallhead = n["h1"] + n["h2"] - sign * hl      # the fallhead whose steady point is nominal
    Q = steady_flow(mode, n["omega1"], n["omega2"], fallhead, rig, model)
    assert_allclose(Q, n["Q"], rtol=1e-9)       # brentq to 1e-12; the balance is smooth in Q
    # another fallhead: the balance of SPEC §2 holds at the returned Q
    fh = fallhead + sign * 0.3
    Q2 = steady_flow(mode, n["omega1"], n["omega2"], fh, rig, model)
    op = model.operating_point(mode, n["omega1"], n["omega2"], Q2)
    balance = sign * (op["h1"] + op["h2"] - fh) - hy.conduit_head_loss(Q2, rig)
    assert abs(balance) < 1e-9
    lo, hi = model.stability_limits(mode, n["zeta"])
    assert lo <= op["lambda1"] <= hi
    with pytest.raises(ComputationError, match="no steady point"):
        steady_flow(mode, n["omega1"], n["omega2"], fallhead + sign * 50.0, rig, model)


# ---------------------------------------------------------------------------------------------
# round trips (hypothesis)
# ---------------------------------------------------------------------------------------------

_pos = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False, allow_infinity=False)


@given(h=_pos, Q=_pos, A=st.floats(0.01, 1.0), omega=_pos)
@settings(max_examples=60, deadline=None)
def test_eq1_eq2_inverses_round_trip(h, Q, A, omega):
    # each inverse undoes its function to rounding (a few ulps through 3 multiplications)
    Ch = hy.head_coefficient(h, Q, A, G)
    assert_allclose(hy.head_from_coefficient(Ch, Q, A, G), h, rtol=1e-13)
    lam = hy.tip_speed_ratio(omega, Q, R, A)
    assert_allclose(hy.flow_from_tip_speed_ratio(lam, omega, R, A), Q, rtol=1e-13)


@given(eta=st.floats(0.05, 1.0), h=_pos, Q=_pos, omega=_pos, mode=st.sampled_from(MODES))
@settings(max_examples=60, deadline=None)
def test_eq3_torque_efficiency_round_trip(eta, h, Q, omega, mode):
    tau = hy.hydraulic_torque(mode, Q, h, eta, omega, RHO, G)
    assert (tau > 0) == (mode == "turbine")       # SPEC §1 signs
    assert_allclose(hy.efficiency_from_torque(mode, abs(tau), omega, Q, h, RHO, G), eta,
                    rtol=1e-13)


@given(scale=st.lists(st.floats(0.97, 1.03), min_size=4, max_size=4))
@settings(max_examples=20, deadline=None)
def test_params_round_trip_through_json(scale):
    base = MeanlineParams()
    p = MeanlineParams(**dict(base.to_dict(), k_inc1=base.k_inc1 * scale[0],
                              k_fr2=base.k_fr2 * scale[1], beta_in2=base.beta_in2 * scale[2],
                              interaction=base.interaction * scale[3]))
    m = MeanlineRPT(p, R=0.14, A=0.06, rho=1000.0, g=9.8)
    back = MeanlineRPT.from_truth(json.loads(json.dumps(m.to_dict())))
    assert back.params == p
    assert (back.R, back.A, back.rho, back.g) == (0.14, 0.06, 1000.0, 9.8)
