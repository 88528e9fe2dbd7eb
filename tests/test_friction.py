"""Friction: eq. (10), friction tables, plateau detection and the fits (SPEC §4.2, paper §4.1)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.testing import assert_allclose

from rptcal.errors import ComputationError, InputError
from rptcal.friction import (
    FrictionTable,
    LinearFriction,
    drivetrain_table,
    fit_linear_friction,
    friction_plateaus,
    friction_torque,
    table_from_plateaus,
)
from rptcal.plateaus import (
    despike,
    find_plateaus,
    find_plateaus_with_stats,
    plateau_stats,
    resolution,
    robust_mean,
)

QUANTUM = 2 * np.pi / (4096 * 1e-3)  # speed step of a 1024-ppr quadrature encoder at 1 ms


def staircase(levels, *, hold=3.0, ramp=0.4, dt=1e-3, alpha=0.02, beta=2.0, inertia=0.8,
              noise=0.2, outliers=(), gap=None, seed=1):
    """A friction staircase log: quantised encoder speed, noisy torque with inertia spikes.

    Returns t, omega, tau and the (start, end) time of each hold.
    """
    rng = np.random.default_rng(seed)
    pieces, windows, w_now, t_now = [], [], 0.0, 0.0
    for level in levels:
        n_r = int(round(ramp / dt))
        x = np.arange(n_r) / n_r
        pieces.append(w_now + (level - w_now) * 0.5 * (1 - np.cos(np.pi * x)))
        t_now += ramp
        pieces.append(np.full(int(round(hold / dt)), float(level)))
        windows.append((t_now, t_now + hold))
        t_now += hold
        w_now = level
    w = np.concatenate(pieces)
    t = np.arange(w.size) * dt
    theta = np.cumsum(w) * dt + 0.3
    counts = np.floor(theta / (2 * np.pi) * 4096)
    omega = np.diff(counts, prepend=counts[0] - w[0] * dt * 4096 / (2 * np.pi)) * QUANTUM
    tau = (alpha * w + beta * np.tanh(w / 0.05) + inertia * np.gradient(w, dt)
           + rng.normal(0.0, noise, w.size))
    for i, spike in outliers:
        tau[i] += spike
    t = t + np.clip(rng.normal(0.0, 2e-6, t.size), -8e-6, 8e-6)
    keep = np.ones(t.size, dtype=bool)
    if gap is not None:
        keep[gap[0]:gap[1]] = False
    return t[keep], omega[keep], tau[keep], windows


# --- eq. (10) ----------------------------------------------------------------------------------

def test_eq10_hand_values():
    # Table 2, hydraulic runner 1: α = 2.57e-2 N·m·s, β = 2.49 N·m. τ_f(100) = 2.57 + 2.49 exactly.
    f = LinearFriction(2.57e-2, 2.49)
    assert f(100.0) == pytest.approx(5.06, abs=1e-12)
    assert f(-50.0) == pytest.approx(-(1.285 + 2.49), abs=1e-12)  # odd: brakes either way
    assert f(0.0) == 0.0  # sign(0) = 0
    assert_allclose(f(np.array([100.0, -50.0, 0.0])), [5.06, -3.775, 0.0], atol=1e-12)
    assert f.at(100.0) == f(100.0)
    assert_allclose(friction_torque(np.array([10.0]), 1.0, 2.0), [12.0])


# --- friction tables -----------------------------------------------------------------------------

def test_table_interpolates_and_extrapolates_linearly():
    f = FrictionTable([10.0, 20.0, 40.0], [2.0, 2.2, 2.8])
    # hand values: midpoint of the first segment, and the last segment continued to 50 rad/s
    assert f(15.0) == pytest.approx(2.1, abs=1e-12)
    assert f(50.0) == pytest.approx(2.8 + 0.03 * 10.0, abs=1e-12)
    assert f(0.0) == pytest.approx(2.0 - 0.02 * 10.0, abs=1e-12)
    assert_allclose(f(np.array([0.0, 15.0, 30.0, 50.0])), [1.8, 2.1, 2.5, 3.1], atol=1e-12)
    assert isinstance(f(15.0), float)


@pytest.mark.parametrize("omega, tau, match", [
    ([1.0], [1.0], "at least 2"),
    ([1.0, 1.0], [1.0, 2.0], "strictly increasing"),
    ([2.0, 1.0], [1.0, 2.0], "strictly increasing"),
    ([1.0, 2.0], [1.0], "2 speeds but 1 torques"),
    ([1.0, np.nan], [1.0, 2.0], "non-finite"),
])
def test_table_rejects_bad_breakpoints(omega, tau, match):
    with pytest.raises(InputError, match=match):
        FrictionTable(omega, tau)


_floats = st.floats(-200.0, 200.0, allow_nan=False, allow_infinity=False)


@st.composite
def tables(draw):
    w = np.unique(np.round(draw(st.lists(_floats, min_size=2, max_size=12)), 3))
    if w.size < 2:
        w = np.array([0.0, 1.0])
    tau = np.array(draw(st.lists(st.floats(-5, 5), min_size=w.size, max_size=w.size)))
    return w, tau


@settings(max_examples=60, deadline=None)
@given(tables(), st.lists(_floats, min_size=1, max_size=20))
def test_table_scalar_and_vector_paths_agree(table, points):
    f = FrictionTable(*table)
    x = np.array(points)
    vec = f(x)
    assert_allclose([f.at(v) for v in points], vec, rtol=1e-12, atol=1e-12)
    inside = (x >= f.omega[0]) & (x <= f.omega[-1])
    # inside the breakpoints the table is np.interp
    assert_allclose(vec[inside], np.interp(x[inside], f.omega, f.tau), rtol=1e-9, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(tables(), tables(), st.lists(_floats, min_size=1, max_size=20))
def test_drivetrain_table_is_the_exact_sum(a, b, points):
    # Two piecewise linear tables sum to a piecewise linear one with breakpoints at the union,
    # so the drivetrain table equals the sum everywhere, extrapolation included.
    omega, tau = drivetrain_table(*a, *b)
    x = np.array(points)
    union = np.union1d(a[0], b[0])
    if union[0] < 0.0 and (a[0][0] >= 0.0) != (b[0][0] >= 0.0):
        # one table measured in both rotation directions, the other at ω ≥ 0 only: the one-sided
        # table brakes in reverse rotation too, τ_f(−ω) = −τ_f(ω) (eq. 10 is odd; issue #16),
        # exactly, between the mirrored breakpoints (the sum's own breakpoints)
        def signed(t):
            f = FrictionTable(*t)
            return (lambda w: np.where(w < 0.0, -f(-w), f(w))) if t[0][0] >= 0.0 else f
        # (the Coulomb jump at ω = 0 is spread over the innermost interval (−w_in, w_in))
        one = a[0] if a[0][0] >= 0.0 else b[0]
        w_in = float(np.min(one[one > 0.0])) if np.any(one > 0.0) else 0.0
        x = x[np.abs(x) >= w_in]
        expect = signed(a)(x) + signed(b)(x)
        assert_allclose(FrictionTable(omega, tau)(x), expect, rtol=1e-9, atol=1e-9)
        return
    assert_allclose(omega, union)
    expect = FrictionTable(*a)(x) + FrictionTable(*b)(x)
    assert_allclose(FrictionTable(omega, tau)(x), expect, rtol=1e-9, atol=1e-9)


def test_table_from_plateaus_merges_repeated_speeds():
    w, t = table_from_plateaus([20.0, 10.0, 10.2, 30.0], [3.0, 2.0, 2.4, 4.0], [1, 1, 3, 1],
                               merge_tol=0.5)
    # 10.0 and 10.2 merge, weighted 1:3 → ω = 10.15, τ = 2.3
    assert_allclose(w, [10.15, 20.0, 30.0])
    assert_allclose(t, [2.3, 3.0, 4.0])


# --- the fit of eq. (10) -------------------------------------------------------------------------

def test_fit_recovers_exact_coefficients():
    w = np.array([5.24, 10.48, 20.96, 41.92, 83.84, 157.2])
    fit = fit_linear_friction(w, 0.0257 * w + 2.49)
    assert fit.alpha == pytest.approx(0.0257, rel=1e-12)
    assert fit.beta == pytest.approx(2.49, rel=1e-12)
    assert fit.rmse < 1e-12 and fit.alpha_std < 1e-12 and fit.n == 6


def test_fit_standard_errors_match_the_scatter():
    # With noise σ = 0.01 N·m on 30 plateaus, the standard errors must match the spread of the
    # estimates over many repetitions (within 15 %: 400 repetitions give ~4 % sampling error).
    rng = np.random.default_rng(3)
    w = np.linspace(5.24, 157.2, 30)
    est, errs = [], []
    for _ in range(400):
        fit = fit_linear_friction(w, 0.02 * w + 2.0 + rng.normal(0.0, 0.01, w.size))
        est.append((fit.alpha, fit.beta))
        errs.append((fit.alpha_std, fit.beta_std))
    spread = np.std(est, axis=0, ddof=1)
    assert_allclose(np.mean(errs, axis=0), spread, rtol=0.15)


def test_fit_offset_needs_and_uses_both_directions():
    w = np.r_[np.linspace(5, 150, 10), -np.linspace(5, 150, 10)]
    tau = 0.01 * w + 1.8 * np.sign(w) + 0.07  # a 0.07 N·m sensor zero offset
    plain = fit_linear_friction(w, tau)
    fit = fit_linear_friction(w, tau, offset=True)
    assert fit.offset == pytest.approx(0.07, abs=1e-12)
    assert fit.beta == pytest.approx(1.8, abs=1e-12) and fit.alpha == pytest.approx(0.01)
    assert plain.rmse == pytest.approx(0.07, rel=1e-6)  # without it, the offset is all residual
    with pytest.raises(ComputationError, match="both directions"):
        fit_linear_friction(np.abs(w), tau, offset=True)


def test_robust_loss_resists_a_bad_plateau():
    w = np.linspace(5.24, 157.2, 20)
    tau = 0.02 * w + 2.0
    tau[7] += 1.5  # one plateau spoiled (e.g. a torque transient that was not excluded)
    ols = fit_linear_friction(w, tau)
    rob = fit_linear_friction(w, tau, loss="soft_l1", f_scale=0.01)
    # OLS is pulled by 1.5/20 ≈ 0.075 N·m in β; soft_l1 with a small f_scale stays within 1 %.
    assert abs(ols.beta - 2.0) > 0.03
    assert rob.beta == pytest.approx(2.0, rel=0.01)
    assert rob.alpha == pytest.approx(0.02, rel=0.01)
    assert rob.loss == "soft_l1" and rob.f_scale == 0.01


@pytest.mark.parametrize("w, match", [([10.0, 20.0], "only 2 plateaus"),
                                      ([10.0, 10.0, 10.0], "all at the same speed")])
def test_fit_rejects_too_few_plateaus(w, match):
    with pytest.raises(ComputationError, match=match):
        fit_linear_friction(w, np.ones(len(w)))


def test_fit_rejects_unknown_loss():
    with pytest.raises(InputError, match="unknown loss"):
        fit_linear_friction([1, 2, 3], [1, 2, 3], loss="l3")


# --- robust statistics ---------------------------------------------------------------------------

def test_robust_mean_rejects_outliers_and_keeps_quantised_levels():
    y = np.r_[np.full(99, 2.0), 50.0]
    assert robust_mean(y) == (2.0, 0.0, 99, 1)
    # two-level quantised data (70 % / 30 %): both levels are kept, so the mean is unbiased
    q = np.r_[np.full(700, 10.0), np.full(300, 10.0 + QUANTUM)]
    mean, _, n, rejected = robust_mean(q)
    assert rejected == 0 and n == 1000
    assert mean == pytest.approx(10.0 + 0.3 * QUANTUM, abs=1e-12)
    assert np.isnan(robust_mean(np.full(5, np.nan))[0])


def test_resolution_and_despike():
    rng = np.random.default_rng(0)
    q = np.round(rng.normal(50.0, 1.0, 5000) / QUANTUM) * QUANTUM
    assert resolution(q) == pytest.approx(QUANTUM, rel=1e-9)
    x = np.sin(np.linspace(0, 6, 2000)) + rng.normal(0.0, 0.01, 2000)
    x[500] += 30.0
    clean = despike(x)
    assert abs(clean[500] - np.sin(6 * 500 / 1999)) < 0.05  # replaced by the running median
    assert_allclose(np.delete(clean, 500), np.delete(x, 500))  # noise within 8 σ is untouched


# --- plateau detection ---------------------------------------------------------------------------

def test_find_plateaus_keeps_only_the_steady_parts():
    levels = [5.24 * k for k in (1, 2, 3, 4, 5, -1, -2, -3)]
    t, omega, tau, windows = staircase(levels, hold=5.0, outliers=[(2500, 40.0), (9000, -55.0)],
                                       gap=(13700, 13760))
    plats = find_plateaus(t, (omega, tau))
    # one plateau per hold, plus one where the gap at t = 13.7 s splits the third hold in two
    assert len(plats) == len(levels) + 1
    t_gap = (13.699, 13.761)
    for p in plats:
        inside = [a <= p.t_start and p.t_stop <= b for a, b in windows]
        assert any(inside), (p.t_start, p.t_stop)  # never in a ramp (inertia spike)
        assert not (p.t_start < t_gap[1] and p.t_stop > t_gap[0])  # never across the gap
        w = next(a for a, b in windows if a <= p.t_start <= b)
        assert p.t_start >= w + 0.5  # the settling time is dropped
    # The steady part of an unbroken 5 s hold: 5 s minus the 0.5 s settle, the 0.1 s trim and
    # the filter reach (< 0.2 s) at both ends.
    assert max(p.duration for p in plats) > 4.0


def test_plateau_statistics_resist_outliers():
    levels = [10.48, 20.96, 31.44]
    t, omega, tau, _ = staircase(levels, outliers=[(1900, 45.0)], noise=0.2, alpha=0.02,
                                 beta=2.0)
    plats, (sw, st_) = find_plateaus_with_stats(t, (omega, tau))
    truth = 0.02 * np.array(levels) + 2.0
    # ~2300 samples of σ = 0.2 N·m per plateau: σ_mean ≈ 0.004 N·m; 0.02 N·m is 5 σ
    assert_allclose(st_.mean, truth, atol=0.02)
    assert_allclose(sw.mean, levels, atol=0.01)  # telescoping encoder mean: error ≤ q/N
    assert_allclose(st_.std, 0.2, rtol=0.1)
    assert st_.n_rejected.sum() >= 1  # the 45 N·m spike's block is left out
    # the sample-level statistics agree with the block-level ones
    ss = plateau_stats(tau, plats)
    assert_allclose(ss.mean, st_.mean, atol=0.01)
    assert ss.n_rejected.sum() == 1


@pytest.mark.parametrize("block", [0.02, 0.05])
def test_a_spike_in_a_short_plateau_is_left_out(block):
    # A 1.6-s steady part holds only ~30 blocks of 50 ms; the robust scale of its block means
    # must not be set by the one block with the spike (it would be their 99th percentile).
    levels = [15.72, 62.88]
    t, omega, tau, windows = staircase(levels, hold=2.5, outliers=[(2600, 40.0), (5600, -40.0)])
    plats, (sw, st_) = find_plateaus_with_stats(t, (omega, tau), block=block)
    assert len(plats) == 2 and (st_.n_rejected >= 1).all()
    assert_allclose(st_.mean, 0.02 * np.array(levels) + 2.0, atol=0.02)  # 4 σ of the mean
    assert_allclose(st_.std, 0.2, rtol=0.1)


def test_friction_plateaus_drop_standstill():
    t, omega, tau, _ = staircase([0.0, 10.48, 20.96, 31.44])
    fp, plats = friction_plateaus(t, omega, tau)
    assert len(fp) == 3 and fp.n_slow == 1 and len(plats) == 3
    assert_allclose(fp.omega, [10.48, 20.96, 31.44], atol=0.01)


def test_float32_samples_give_the_float64_results_bit_for_bit():
    # A log read with keep_float32 holds float32 channels; the detector sums them in float64
    # (rptcal.plateaus._block_sums), so it must give exactly what the same values in float64 give.
    levels = [5.24 * k for k in (1, 3, 6, -2)]
    t, omega, tau, _ = staircase(levels, outliers=[(2500, 40.0)], gap=(7000, 7050))
    w32, q32 = omega.astype(np.float32), (tau + 150.0).astype(np.float32)  # a large mean
    p32, (sw32, st32) = find_plateaus_with_stats(t, (w32, q32))
    p64, (sw64, st64) = find_plateaus_with_stats(t, (w32.astype(float), q32.astype(float)))
    assert p32 == p64 and len(p32) >= len(levels)
    for a, b in ((sw32, sw64), (st32, st64)):
        for name in ("mean", "std", "n", "n_rejected", "duration"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # and the std of float32 samples of mean 150 N·m is not lost to cancellation: σ = 0.2
    assert_allclose(st32.std, 0.2, rtol=0.1)
    fp, _ = friction_plateaus(t, w32, q32)
    assert fp.omega.dtype == np.float64 and fp.tau.dtype == np.float64


@given(x=hnp.arrays(np.float32, st.integers(1, 400),
                    elements=st.floats(-1e4, 1e4, width=32)),
       b=st.integers(1, 30))
@settings(max_examples=100, deadline=None)
def test_block_sums_are_the_float64_block_sums(x, b):
    from rptcal.plateaus import _block_sums

    nb = x.size // b
    mean, sumsq = _block_sums(x, b, nb, True)
    ref = x[: nb * b].astype(np.float64).reshape(nb, b)
    assert_allclose(mean, ref.mean(axis=1), rtol=1e-12, atol=1e-9)
    assert_allclose(sumsq, (ref * ref).sum(axis=1), rtol=1e-12, atol=1e-9)
    mean64, sumsq64 = _block_sums(x.astype(np.float64), b, nb, True)
    np.testing.assert_array_equal(mean, mean64)  # the same values give the same bits
    np.testing.assert_array_equal(sumsq, sumsq64)
    assert _block_sums(x, b, nb, False)[1] is None


def test_plateaus_resume_right_after_a_gap_or_missing_values():
    # A hold of 6 s broken by a 50-ms gap (and, in a second log, 50 ms of NaN): the part after
    # the break loses only the settling time, not the reach of the block filters as well.
    t, omega, tau, windows = staircase([20.96], hold=6.0, gap=(3400, 3450))
    plats = find_plateaus(t, (omega, tau))
    assert len(plats) == 2
    after = plats[1]
    t_break = t[3399 + 1]  # the first sample after the gap
    assert t_break + 0.5 <= after.t_start <= t_break + 0.5 + 0.04  # settle + ≤ 2 blocks
    t, omega, tau, _ = staircase([20.96], hold=6.0)
    tau = tau.copy()
    tau[3400:3450] = np.nan
    plats, (sw, st_) = find_plateaus_with_stats(t, (omega, tau))
    assert len(plats) == 2 and np.isfinite(st_.mean).all()
    assert t[3450] + 0.5 <= plats[1].t_start <= t[3450] + 0.5 + 0.04
    assert all(p.stop <= 3400 or p.start >= 3450 for p in plats)  # no plateau holds a NaN


def test_a_step_hidden_in_missing_values_splits_the_plateau():
    # The speed steps while the log has no values (NaN): the values filled in for the filters
    # must not hide the step, so no plateau spans it and the means are those of each side.
    t, omega, tau, _ = staircase([20.96, 31.44], hold=4.0, ramp=0.02)
    t_step = 4.42  # the end of the short ramp
    gone = (t > t_step - 0.3) & (t < t_step + 0.3)
    omega, tau = omega.copy(), tau.copy()
    omega[gone] = np.nan
    tau[gone] = np.nan
    plats, (sw, _) = find_plateaus_with_stats(t, (omega, tau))
    assert len(plats) == 2
    assert_allclose(sw.mean, [20.96, 31.44], atol=0.01)


def test_find_plateaus_errors_and_edge_cases():
    t = np.arange(100) * 1e-3
    with pytest.raises(InputError, match="expected 100 samples"):
        find_plateaus(t, np.zeros(99))
    assert find_plateaus(t[:3], np.zeros(3)) == []
    bad = t.copy()
    bad[50:] -= 0.01
    with pytest.raises(InputError, match="not increasing"):
        find_plateaus(bad, np.zeros(100), block=0.002)
    ramp = np.linspace(0, 100, 100_000)
    assert find_plateaus(np.arange(ramp.size) * 1e-3, ramp) == []  # no plateau in a ramp


# --- the committed synthetic datasets ------------------------------------------------------------

@pytest.fixture(scope="module")
def rig(truth):
    from rptcal.synth.rig_model import ReferenceRig

    return ReferenceRig.from_truth(truth)


@pytest.fixture(scope="module")
def fitted(datasets_dir, tmp_path_factory):
    from rptcal.commands.fit_friction import fit_friction

    out = tmp_path_factory.mktemp("friction")
    hyd = fit_friction([datasets_dir / "friction_hydraulic.parquet"], setup="hydraulic",
                       output=out / "h.h5")
    emu = fit_friction([datasets_dir / "friction_emulator_im.parquet",
                        datasets_dir / "friction_emulator_pmsm.parquet"], setup="emulator",
                       output=out / "e.h5")
    return hyd, emu


@pytest.mark.parametrize("runner", ["runner1", "runner2"])
def test_hydraulic_alpha_beta_recovered(fitted, truth, runner):
    hyd, _ = fitted
    res = hyd[runner]
    true = truth["friction"]["hydraulic"][runner]
    offset = truth["measurement"]["torque_offsets"]["hydraulic"][runner]
    # 59 plateaus of ~2 s, σ = 0.2 N·m: α is determined to ~1e-5 N·m·s (0.05 %); 0.5 % leaves
    # room for the settling tails. β carries the torque sensor's zero offset (≤ 0.08 N·m by the
    # measurement model): the staircase runs in one direction, so offset and β cannot be told
    # apart. Check β = β_true + offset to 0.01 N·m (≈ 3 σ_β from the fit), and the 2 %.
    assert res["alpha"] == pytest.approx(true["alpha"], rel=0.005)
    assert res["beta"] == pytest.approx(true["beta"] + offset, abs=0.01)
    assert res["beta"] == pytest.approx(true["beta"], rel=0.02)
    assert res["n_plateaus"] == len(truth["logs"]["friction_hydraulic.parquet"]["plateaus"])
    assert res["alpha_std"] < 1e-4 and res["beta_std"] < 0.01 and res["rmse"] < 0.02


@pytest.mark.parametrize("runner", ["runner1", "runner2"])
def test_emulator_drivetrain_table_recovered(fitted, rig, runner):
    _, emu = fitted
    res = emu[runner]
    f = FrictionTable(res["lut_omega"], res["lut_tau"])
    w = np.linspace(10.0, 150.0, 1401)
    err = f(w) - rig.true_friction("emulator", runner, "drivetrain", w)
    # Issue target 0.1 N·m. Measured < 0.02: each plateau mean averages ~2000 samples
    # (σ_mean ≈ 0.005 N·m), the IM and PMSM sensor offsets cancel in the sum (opposite signs),
    # and linear interpolation of the γ·ω² term over 5.24 rad/s errs by < 1e-4 N·m. Assert 0.05.
    assert np.abs(err).max() < 0.05
    for comp in ("im", "pmsm"):
        fc = FrictionTable(res[comp]["lut_omega"], res[comp]["lut_tau"])
        err_c = fc(w) - rig.true_friction("emulator", runner, comp, w)
        # each machine's table carries the ±0.08 N·m sensor offset (with its own sign)
        assert np.abs(err_c).max() < 0.12
    # α, β for information: eq. (10) fitted to the table over 10–150 rad/s vs the truth's
    # best linear fit over the same range (the true friction is slightly quadratic): 2 %.
    true_a, true_b = rig.emulator_linear_fit(runner)
    assert res["alpha"] == pytest.approx(true_a, rel=0.02)
    assert res["beta"] == pytest.approx(true_b, rel=0.02)
    assert res["component"] == "im+pmsm" and res["im"]["n_plateaus"] == 60
