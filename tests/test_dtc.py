"""Tests of rptcal.dtc: segmentation, error map, inversion, cross-validation, runtime lookups.

The synthetic logs here are simulated from the reference rig's true DTC drive
(:class:`rptcal.synth.rig_model.ReferenceRig`, default parameters), measured like the real rig
(1024-pulse encoder in quadrature, torque noise, outliers, missing values, jitter), so the
calibration can be checked against the true drive. The committed datasets are tested in
tests/test_dtc_cli.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rptcal.dtc import (
    DTCCalibration,
    DTCErrorMap,
    build_error_map,
    cluster_values,
    concat_segments,
    fit_dtc,
    interp_linear,
    invert_error_map,
    steady_segments,
    torque_error,
)
from rptcal.errors import InputError
from rptcal.io.hdf5tree import Node
from rptcal.synth.rig_model import ReferenceRig

RIG = ReferenceRig.default()
SPEEDS = np.array([20.0, 45.0, 70.0, 95.0, 120.0, 150.0])
SETPOINTS = np.arange(-200.0, 201.0, 50.0)
Q_ENC = 2 * np.pi / (4096 * 1e-3)   # encoder speed quantum of a 1024-ppr quadrature encoder


def make_dtc_log(response, speeds=SPEEDS, setpoints=SETPOINTS, *, hold=1.2, ramp_rate=25.0,
                 fs=1000.0, noise=0.2, lag=5e-3, dip=0.6, n_outliers=8, nan_frac=5e-4,
                 gap=True, seed=0):
    """A DTC-map log: at each held speed a staircase of setpoints (reversed every other speed).

    Between the holds the speed ramps at ``ramp_rate`` with zero setpoint. After each step the
    torque follows with a first-order lag plus a decaying coupling oscillation, and the speed
    dips (the AF-PMSM's speed controller rejecting the step). Encoder: the count difference of
    4096 counts/rev per sample. Torque: white noise, ``n_outliers`` spikes of ±40 N·m, NaNs, and
    optionally one gap of 50 missing rows; the speed gets ``n_outliers`` glitches of +300 rad/s.
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / fs
    w_parts, s_parts = [], []
    prev = speeds[0]
    for k, speed in enumerate(speeds):
        if k:
            n = int(abs(speed - prev) / ramp_rate * fs)
            w_parts.append(np.linspace(prev, speed, n))
            s_parts.append(np.zeros(n))
        stairs = setpoints if k % 2 == 0 else setpoints[::-1]
        for s in stairs:
            n = int(hold * fs)
            w_parts.append(np.full(n, float(speed)))
            s_parts.append(np.full(n, float(s)))
        prev = speed
    w_hold = np.concatenate(w_parts)
    tau_set = np.concatenate(s_parts)
    n = tau_set.size
    t = np.arange(n) * dt
    w_dist = np.zeros(n)
    tau_tr = np.zeros(n)
    for i in np.flatnonzero(np.diff(tau_set) != 0.0) + 1:
        step = tau_set[i] - tau_set[i - 1]
        m = slice(i, min(n, i + int(fs)))
        tt = t[m] - t[i]
        w_dist[m] += -dip * step / 100.0 * (tt / 0.05) * np.exp(1 - tt / 0.05)
        tau_tr[m] += -step * np.exp(-tt / lag) + 0.05 * step * np.exp(-tt / 0.08) \
            * np.sin(2 * np.pi * 6.0 * tt)
    w_true = w_hold + w_dist
    tau = response(tau_set, w_true) + tau_tr + rng.normal(0.0, noise, n)
    theta = np.cumsum(w_true) * dt
    counts = np.floor(theta / (Q_ENC * dt))
    omega = np.concatenate(([w_true[0]], np.diff(counts) * Q_ENC))
    spikes = rng.choice(n, n_outliers, replace=False)
    tau[spikes] += rng.choice([-40.0, 40.0], n_outliers)
    omega[rng.choice(n, n_outliers, replace=False)] += 300.0     # encoder glitches
    tau[rng.choice(n, int(nan_frac * n), replace=False)] = np.nan
    t = t + rng.normal(0.0, 2e-6, n).clip(-8e-6, 8e-6)
    keep = np.ones(n, dtype=bool)
    if gap:
        g0 = n // 3
        keep[g0:g0 + 50] = False
    return {"t": t[keep], "omega": omega[keep], "tau_set": tau_set[keep], "tau": tau[keep]}


def true_response(runner):
    return lambda tau_set, omega: RIG.true_drive_torque(runner, tau_set, omega)


@pytest.fixture(scope="module")
def log1():
    return make_dtc_log(true_response(1), seed=1)


@pytest.fixture(scope="module")
def segments1(log1):
    return steady_segments(log1["t"], log1["omega"], log1["tau_set"], log1["tau"],
                           source="synthetic")


@pytest.fixture(scope="module")
def fit1(segments1):
    return fit_dtc(segments1, label="runner1")


# --- helpers -----------------------------------------------------------------------------------

def test_interp_linear_inside_and_extrapolated():
    xp, fp = [0.0, 1.0, 3.0], [0.0, 2.0, 3.0]
    # Inside: plain linear interpolation; beyond: the end segments extended (slopes 2 and 0.5).
    got = interp_linear([0.5, 2.0, -1.0, 5.0], xp, fp)
    np.testing.assert_allclose(got, [1.0, 2.5, -2.0, 4.0], rtol=0, atol=1e-12)


def test_cluster_values_groups_by_gap():
    labels, centers = cluster_values([10.2, 30.0, 9.8, 29.5, 50.0, 10.0], tol=2.0)
    np.testing.assert_array_equal(labels, [0, 1, 0, 1, 2, 0])
    np.testing.assert_allclose(centers, [10.0, 29.75, 50.0], rtol=0, atol=1e-12)


def test_torque_error_sign():
    # ε = τ − τ̂: the sensor reads less than the setpoint → negative error (paper Fig. 8).
    np.testing.assert_allclose(torque_error([98.0, -102.0], [100.0, -100.0]), [-2.0, -2.0])


# --- runtime lookups -------------------------------------------------------------------------------

def _bilinear_fn(x, y):
    return 1.5 - 0.02 * x + 0.3 * y + 1e-3 * x * y


def test_calibration_reproduces_bilinear_function_with_extrapolation():
    # A globally bilinear function is reproduced exactly by bilinear interpolation on any grid,
    # and so by linear extrapolation of the edge cells: the lookup must be exact (round-off).
    tg = np.array([-100.0, -40.0, 0.0, 30.0, 120.0])
    wg = np.array([10.0, 35.0, 80.0, 150.0])
    cal = DTCCalibration(wg, tg, _bilinear_fn(tg[:, None], wg[None, :]))
    rng = np.random.default_rng(3)
    x = rng.uniform(-200.0, 250.0, 400)
    y = rng.uniform(-20.0, 200.0, 400)
    np.testing.assert_allclose(cal.evaluate(x, y), _bilinear_fn(x, y), rtol=0, atol=1e-9)
    scalar = np.array([cal(float(a), float(b)) for a, b in zip(x, y, strict=True)])
    np.testing.assert_allclose(scalar, cal.evaluate(x, y), rtol=0, atol=1e-12)
    assert isinstance(cal(1.0, 50.0), float)
    assert math.isnan(cal(float("nan"), 50.0)) and math.isnan(cal(1.0, float("nan")))


def test_error_map_lookup_and_response():
    tg = np.array([-50.0, 0.0, 50.0])
    wg = np.array([20.0, 60.0])
    err = np.array([[-1.0, -2.0], [-0.5, -1.5], [0.0, -1.0]])
    em = DTCErrorMap(wg, tg, err)
    # Cell centre (25, 40): mean of the four corners −0.5, −1.5, 0.0, −1.0 → −0.75.
    assert em(25.0, 40.0) == pytest.approx(-0.75, abs=1e-12)
    assert em.response(25.0, 40.0) == pytest.approx(24.25, abs=1e-12)
    # Extrapolation along ω at τ̂ = 50: slope −1/40 per rad/s → −1.5 at ω = 80.
    assert em(50.0, 80.0) == pytest.approx(-1.5, abs=1e-12)
    node = Node(attrs={}, datasets={"omega_meas": wg, "tau_set_meas": tg, "error": err})
    assert DTCErrorMap.from_node(node)(25.0, 40.0) == pytest.approx(-0.75, abs=1e-12)


@pytest.mark.parametrize("omega, tau, table, match", [
    ([10.0], [0.0, 1.0], [[0.0], [1.0]], "at least two"),
    ([10.0, 5.0], [0.0, 1.0], [[0.0, 0.0], [1.0, 1.0]], "strictly increasing"),
    ([10.0, 20.0], [0.0, 1.0], [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], "shape"),
    ([10.0, 20.0], [0.0, 1.0], [[0.0, np.nan], [1.0, 1.0]], "non-finite"),
])
def test_calibration_rejects_bad_tables(omega, tau, table, match):
    with pytest.raises(InputError, match=match):
        DTCCalibration(omega, tau, table)


# --- segmentation --------------------------------------------------------------------------------

def test_segments_recover_the_true_steady_torque(segments1):
    seg = segments1
    # Every (speed, setpoint) step of the staircase is found once (the gap may split one).
    assert SPEEDS.size * SETPOINTS.size <= len(seg) <= SPEEDS.size * SETPOINTS.size + 1
    np.testing.assert_allclose(np.sort(np.unique(np.round(seg.tau_set))), SETPOINTS)
    # Speed means: the encoder's 1.53 rad/s quantum averages out over ~700 samples; the held
    # speed is exact in the simulation, 0.05 rad/s allows for the dip tail and quantisation.
    nearest = SPEEDS[np.argmin(np.abs(seg.omega[:, None] - SPEEDS[None, :]), axis=1)]
    np.testing.assert_allclose(seg.omega, nearest, rtol=0, atol=0.05)
    # Torque means against the true drive at the segment's speed: noise 0.2/√700 ≈ 0.008 N·m,
    # plus the 6 Hz coupling oscillation left after 0.5 s (≤ 0.05·400·e^-6.25 ≈ 0.04 N·m).
    truth = RIG.true_drive_torque(1, seg.tau_set, seg.omega)
    np.testing.assert_allclose(seg.tau, truth, rtol=0, atol=0.06)
    assert np.sqrt(np.mean((seg.tau - truth) ** 2)) < 0.02


def test_segments_say_what_was_dropped(log1, segments1):
    d = segments1.dropped
    n_nan = int(np.isnan(log1["tau"]).sum())
    assert d["non_finite"] == n_nan
    assert d["gaps"] == 1
    # The 8 spikes of ±40 N·m (200 σ) fall in segments or transients: those in the averaged
    # part are rejected; a 5-σ rejection of Gaussian noise adds essentially none.
    assert 1 <= d["tau_outliers"] <= 8
    assert 1 <= d["omega_outliers"] <= 8
    assert d["transient"] > 0 and d["moving"] > 0
    text = segments1.dropped_text()
    assert "torque outliers" in text and "settling time" in text


def test_segments_reject_nan_segment(log1):
    tau = log1["tau"].copy()
    # Blank the torque of one whole setpoint step (rows of the 4th step of the first speed).
    steps = np.flatnonzero(np.diff(log1["tau_set"]) != 0) + 1
    a, b = steps[2], steps[3]
    tau[a:b] = np.nan
    with pytest.raises(InputError, match=rf"synthetic: channel 'tau', rows {a + 1}–{b}"
                                         r" \(t = .*\): no finite value in this segment"):
        steady_segments(log1["t"], log1["omega"], log1["tau_set"], tau, source="synthetic")


def test_segments_without_steps_raise():
    t = np.arange(0.0, 0.3, 1e-3)
    with pytest.raises(InputError, match="no steady segment"):
        steady_segments(t, np.full(t.size, 50.0), np.full(t.size, 10.0), np.full(t.size, 9.0),
                        source="short.csv")


# --- error map and inversion ---------------------------------------------------------------------

def _grid_points(err_fn, speeds, setpoints, jitter=0.0, seed=0):
    rng = np.random.default_rng(seed)
    w, s = np.meshgrid(speeds, setpoints)
    w = w.ravel() + rng.uniform(-jitter, jitter, w.size)
    s = s.ravel()
    return w, s, err_fn(s, w)


def test_error_map_resamples_slightly_different_speeds():
    # ε linear in ω and τ̂: the cells, measured at speeds up to ±0.8 rad/s off the hold, must
    # be resampled exactly onto the hold grid (mean of the cluster).
    def err(s, w):
        return -0.5 - 0.01 * w - 0.004 * s
    w, s, e = _grid_points(err, SPEEDS, SETPOINTS, jitter=0.8, seed=2)
    em = build_error_map(w, s, e)
    _, centers = cluster_values(w, 2.0)
    np.testing.assert_allclose(em.omega, centers, rtol=0, atol=1e-12)
    np.testing.assert_allclose(em.error, err(SETPOINTS[:, None], em.omega[None, :]),
                               rtol=0, atol=1e-9)
    assert not em.filled.any() and (em.count == 1).all()


def test_error_map_fills_missing_cells():
    def err(s, w):
        return -1.0 - 0.02 * w + 0.003 * s
    w, s, e = _grid_points(err, SPEEDS, SETPOINTS)
    drop = (s == SETPOINTS[-1]) & (w == SPEEDS[-1])    # top setpoint missing at top speed
    em = build_error_map(w[~drop], s[~drop], e[~drop])
    assert em.filled.sum() == 1 and em.filled[-1, -1]
    # Linear in τ̂, so the extrapolated cell is exact.
    assert em.error[-1, -1] == pytest.approx(err(SETPOINTS[-1], SPEEDS[-1]), abs=1e-9)


def test_error_map_needs_two_setpoints_and_two_speeds():
    w, s, e = _grid_points(lambda s, w: 0 * s - 1.0, SPEEDS, [40.0])
    with pytest.raises(InputError, match=r"runner1: only one torque setpoint \(40 N·m\)"):
        build_error_map(w, s, e, label="runner1")
    w, s, e = _grid_points(lambda s, w: 0 * s - 1.0, [80.0], SETPOINTS)
    with pytest.raises(InputError, match=r"runner1: only one held speed \(80 rad/s\)"):
        build_error_map(w, s, e, label="runner1")


def test_inversion_rejects_non_monotonic_response():
    def err(s, w):
        return -0.01 * w + 0 * s
    w, s, e = _grid_points(err, SPEEDS, SETPOINTS)
    # At 95 rad/s the step 0 → 50 N·m gives 60 N·m less torque: τ falls.
    bad = (w == 95.0) & (s == 50.0)
    e[bad] -= 60.0
    em = build_error_map(w, s, e)
    with pytest.raises(InputError, match=r"runner2: the drive's response is not strictly "
                       r"increasing at ω = 95 rad/s between the setpoints 0 and 50 N·m"):
        invert_error_map(em, label="runner2")


@settings(max_examples=40, deadline=None)
@given(a=st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3),
       b=st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3),
       d=st.floats(-400.0, 400.0))
def test_inversion_of_affine_response_is_exact_at_held_speeds(a, b, d):
    # Per speed ε = a_j + b_j·τ̂ (slope 1 + b_j > 0): the response is affine, its inverse
    # (d − a_j)/(1 + b_j) is affine, so the table reproduces it exactly at the held speeds,
    # inside and beyond the measured range.
    speeds = np.array([30.0, 80.0, 140.0])
    setpoints = np.array([-150.0, -60.0, 0.0, 70.0, 150.0])
    av, bv = np.array(a), np.array(b)
    em = build_error_map(*_grid_points(
        lambda s, w: av[np.searchsorted(speeds, w)] + bv[np.searchsorted(speeds, w)] * s,
        speeds, setpoints))
    target, table = invert_error_map(em)
    cal = DTCCalibration(em.omega, target, table)
    for j, w in enumerate(speeds):
        assert cal(d, float(w)) == pytest.approx((d - av[j]) / (1.0 + bv[j]), abs=1e-8)


# --- the whole fit against the true drive -----------------------------------------------------------

def _check_against_truth(fit, runner, friction=None):
    """RMS and max |error| of the calibrated torque inside the measured range and 10 % beyond."""
    lo, hi = fit.tau_range
    wl, wh = fit.omega_range
    d, w = np.meshgrid(np.linspace(1.1 * lo, 1.1 * hi, 161), np.linspace(0.9 * wl, 1.1 * wh, 81))
    tau = RIG.true_drive_torque(runner, fit.calibration.evaluate(d, w), w)
    got = tau + (0.0 if friction is None else friction(w))
    err = got - d
    inside = (d >= lo) & (d <= hi) & (w >= wl) & (w <= wh)
    raw = RIG.true_drive_torque(runner, d, w) + (0.0 if friction is None else friction(w)) - d
    return (float(np.sqrt(np.mean(err[inside] ** 2))), float(np.abs(err[~inside]).max()),
            float(np.sqrt(np.mean(raw[inside] ** 2))))


def test_fit_meets_the_targets_against_the_true_drive(fit1):
    rms_in, max_out, raw = _check_against_truth(fit1, 1)
    # Targets of the issue: 0.1 N·m RMS inside, 0.5 N·m up to 10 % beyond, raw error 1–3 N·m.
    assert rms_in < 0.1
    assert max_out < 0.5
    assert 1.0 < raw < 3.0
    assert 1.0 < fit1.raw_rmse < 3.0
    # Cross-validation (one setpoint out of 9, spaced 50 N·m) must stay well below the raw error
    # and above the in-sample noise floor.
    assert 0.0 < fit1.calibrated_rmse < 0.25
    s = fit1.summary()
    assert set(s) == {"omega_range", "tau_range", "raw_rmse", "calibrated_rmse"}
    assert s["omega_range"][0] == pytest.approx(SPEEDS[0], abs=0.05)
    assert s["omega_range"][1] == pytest.approx(SPEEDS[-1], abs=0.05)


def test_fit_airgap_reference_matches_airgap_truth(segments1):
    def f_im(w):
        return RIG.true_friction("emulator", 1, "im", w)
    fit = fit_dtc(segments1, reference="airgap", friction_im=f_im, label="runner1")
    assert fit.reference == "airgap" and fit.to_node().attrs["reference"] == "airgap"
    # Desired = τ + τ_f,IM: the air-gap torque, here checked with the true IM friction.
    rms_in, max_out, raw = _check_against_truth(fit, 1, friction=f_im)
    assert rms_in < 0.1 and max_out < 0.5
    # The uncalibrated air-gap error is the estimator error alone (about 1 N·m here).
    assert raw > 0.3
    np.testing.assert_allclose(fit.offset, f_im(fit.error_map.omega), rtol=0, atol=1e-12)


def test_fit_airgap_needs_friction(segments1):
    with pytest.raises(InputError, match="airgap needs the IM friction"):
        fit_dtc(segments1, reference="airgap", label="runner1")


def test_cross_validation_estimates_the_true_calibrated_error(fit1):
    # The CV error at each point predicts what the left-out calibration makes the true drive
    # do: compare with the truth evaluated at the CV setpoint (same points, same tables).
    seg = fit1.segments
    ok = np.isfinite(fit1.cv_setpoint)
    assert ok.all()
    true_cv = RIG.true_drive_torque(1, fit1.cv_setpoint, seg.omega) - fit1.desired
    # Both contain the same interpolation error; they differ by the segment noise (≈0.01 N·m)
    # and the linearisation of the slope, hence 0.05 N·m.
    np.testing.assert_allclose(fit1.cv_error, true_cv, rtol=0, atol=0.05)


def test_node_layout(fit1):
    node = fit1.to_node()
    n_tau, n_w = fit1.tau_target.size, fit1.error_map.omega.size
    assert node.datasets["tau_setpoint"].shape == (n_tau, n_w)
    assert node.datasets["error"].shape == (SETPOINTS.size, n_w)
    np.testing.assert_allclose(np.diff(node.datasets["tau_target"]),
                               np.diff(node.datasets["tau_target"])[0], rtol=1e-9)
    cal = DTCCalibration.from_node(node)
    assert cal(12.0, 77.0) == fit1.calibration(12.0, 77.0)


def test_concat_segments_pools_logs(segments1):
    both = concat_segments([segments1, segments1])
    assert len(both) == 2 * len(segments1)
    assert both.sources == ["synthetic", "synthetic"]
    assert set(both.source.tolist()) == {0, 1}
    assert both.dropped["non_finite"] == 2 * segments1.dropped["non_finite"]


# --- figures ---------------------------------------------------------------------------------------

def test_figures(fit1):
    import io

    from rptcal.report.dtc_plot import (
        plot_calibration_check,
        plot_dtc_summary,
        plot_torque_error,
    )
    em = fit1.error_map
    fig = plot_torque_error(em.omega, em.tau_set, em.error, filled=em.filled)
    ax_m, ax_g = fig.axes[:2]

    def setpoint_lines(ax):
        return [ln for ln in ax.get_lines()
                if ln.get_linestyle() == "-" and len(ln.get_xdata()) == em.omega.size]
    # Fig. 8: one line per setpoint, τ̂ ≥ 0 in the motoring panel (5 of 9), τ̂ < 0 generating.
    assert len(setpoint_lines(ax_m)) == int((SETPOINTS >= 0).sum())
    assert len(setpoint_lines(ax_g)) == int((SETPOINTS < 0).sum())
    d = np.array([10.0, -50.0])
    fig = plot_calibration_check(d, d + 1.0, d + 0.01, omega=[50.0, 60.0])
    top, bottom = fig.axes[:2]
    # Fig. 10: three series on top; the deviations below are 1.0 and 0.01 N·m.
    assert sorted(ln.get_marker() for ln in top.get_lines() if ln.get_marker() != "None") \
        == [".", "o", "x"]
    devs = sorted(float(np.mean(ln.get_ydata())) for ln in bottom.get_lines()
                  if len(ln.get_ydata()) == 2 and ln.get_marker() in ("x", "."))
    np.testing.assert_allclose(devs, [0.01, 1.0], atol=1e-12)
    fig = plot_dtc_summary({"runner1": fit1, "runner2": fit1})
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    assert buf.getvalue()[:4] == b"\x89PNG"
