"""Inertia from coast-downs: eq. (11), release and end detection, the trajectory fit (SPEC §4.2)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rptcal.errors import ComputationError
from rptcal.friction import FrictionTable, LinearFriction
from rptcal.inertia import (
    analyse_coastdown,
    coastdown_trajectory,
    find_end,
    find_release,
    inertia_eq11,
    smooth_speed,
    unit_trajectory,
)

QUANTUM = 2 * np.pi / (4096 * 1e-3)


def exact_coastdown(t, w0, J, alpha, beta, T0):
    """ω(t) of J·dω/dt = −(α·ω + β) from w0 at T0 (held before), 0 after standstill."""
    tt = np.clip(t - T0, 0.0, None)
    if alpha == 0.0:
        w = w0 - beta * tt / J
    else:
        w = (w0 + beta / alpha) * np.exp(-alpha * tt / J) - beta / alpha
    return np.maximum(w, 0.0)


def coastdown_log(*, w0=150.0, J=0.5, alpha=0.025, beta=2.5, T0=2.0, end=None, dt=1e-3,
                  quantise=True, seed=0):
    """A measured coast-down: encoder speed from the integrated angle, setpoint, sensor torque."""
    rng = np.random.default_rng(seed)
    if end is None:
        stop = T0 + (J / alpha * np.log(1 + alpha * w0 / beta) if alpha else J * w0 / beta)
        end = stop + 1.0
    fine = np.arange(0.0, end, dt / 10)
    w_fine = exact_coastdown(fine, w0, J, alpha, beta, T0)
    theta = np.concatenate(([0.0], np.cumsum(0.5 * (w_fine[1:] + w_fine[:-1])) * dt / 10))
    t = fine[::10]
    th = theta[::10] + 0.4
    if quantise:
        counts = np.floor(th * 4096 / (2 * np.pi))
        omega = np.diff(counts, prepend=counts[0] - w0 * dt * 4096 / (2 * np.pi)) * QUANTUM
    else:
        omega = exact_coastdown(t, w0, J, alpha, beta, T0)
    hold = alpha * w0 + beta
    tau_set = np.where(t < T0, hold, 0.0)
    tau = tau_set + rng.normal(0.0, 0.2, t.size)
    return t, omega, tau_set, tau


# --- eq. (11) by hand ----------------------------------------------------------------------------

def test_eq11_exponential_coastdown():
    # β = 0: ω = ω0·exp(−α t/J), ∫α ω dt = J·(ω0 − ω(T)) exactly; with 10 000 trapezoids over
    # a decay of 1.6 time constants the quadrature error is ~1e-9 relative.
    J, alpha, w0 = 1.46, 0.0101, 150.0
    t = np.linspace(0.0, 230.0, 10_001)
    w = w0 * np.exp(-alpha * t / J)
    got, integral = inertia_eq11(t, w, LinearFriction(alpha, 0.0), 0.0, 230.0)
    assert got == pytest.approx(J, rel=1e-8)
    assert integral == pytest.approx(J * (w0 - w[-1]), rel=1e-8)


def test_eq11_linear_coastdown_by_hand():
    # α = 0: constant friction β = 2 N·m, J = 0.5 kg·m², ω falls 4 rad/s per second:
    # ∫τ_f dt over 10 s = 20 N·m·s, Δω = 40 rad/s, J = 20/40 = 0.5.
    t = np.linspace(0.0, 10.0, 11)
    J, integral = inertia_eq11(t, 100.0 - 4.0 * t, LinearFriction(0.0, 2.0), 0.0, 10.0)
    assert integral == pytest.approx(20.0, abs=1e-12)
    assert J == pytest.approx(0.5, abs=1e-12)


def test_eq11_with_a_table_and_partial_interval():
    # eq. (11) holds on any sub-interval of the free deceleration; a FrictionTable that is
    # exactly α ω + β on its range gives the same J as eq. (10).
    J, alpha, beta = 1.08, 0.0307, 3.59
    t = np.linspace(0.0, 20.0, 20_001)
    w = exact_coastdown(t, 150.0, J, alpha, beta, 0.0)
    table = FrictionTable([0.0, 200.0], [beta, beta + 200.0 * alpha])
    got, _ = inertia_eq11(t, w, table, 3.0, 12.5)
    assert got == pytest.approx(J, rel=1e-7)


def test_eq11_errors():
    t = np.linspace(0, 1, 11)
    with pytest.raises(ComputationError, match="not after"):
        inertia_eq11(t, t, LinearFriction(0, 1), 0.5, 0.5)
    with pytest.raises(ComputationError, match="did not fall"):
        inertia_eq11(t, t, LinearFriction(0, 1), 0.0, 1.0)


# --- the simulated trajectory --------------------------------------------------------------------

def test_unit_trajectory_matches_the_closed_form():
    # RK4 on 4000 steps of dW/ds = −(αW + β): error far below 1e-6 rad/s.
    alpha, beta = 0.0257, 2.49
    s, W = unit_trajectory(LinearFriction(alpha, beta), 160.0, 1.0)
    exact = (160.0 + beta / alpha) * np.exp(-alpha * s) - beta / alpha
    assert_allclose(W, exact, atol=1e-6)
    assert W[-1] <= 1.0 < W[-2]
    with pytest.raises(ComputationError, match="not positive"):
        unit_trajectory(LinearFriction(-0.1, 1.0), 160.0, 1.0)


def test_coastdown_trajectory_scales_with_inertia():
    f = LinearFriction(0.02, 2.0)
    t = np.linspace(0.0, 20.0, 201)
    w = coastdown_trajectory(t, f, 0.8, 120.0, 0.0)
    assert_allclose(w, exact_coastdown(t, 120.0, 0.8, 0.02, 2.0, 0.0), atol=1e-5)


# --- detection and the whole analysis ------------------------------------------------------------

@pytest.mark.parametrize("J, alpha, beta, w_end", [(0.51, 0.0257, 2.49, 0.0),
                                                   (1.46, 0.0101, 1.86, 35.0)])
def test_analyse_quantised_coastdown(J, alpha, beta, w_end):
    t, omega, tau_set, _ = coastdown_log(J=J, alpha=alpha, beta=beta, T0=2.0,
                                         end=None if w_end == 0 else 80.0)
    cd = analyse_coastdown(t, omega, LinearFriction(alpha, beta), torque=tau_set,
                           omega_end=w_end)
    # With the exact friction, eq. (11) is exact; what is left is the ±1.5 rad/s encoder
    # quantisation at the end points, averaged by the 0.2 s line fit and the 50 ms mean to
    # ~0.05 rad/s out of Δω ≥ 115 rad/s (0.05 %); 0.2 % is four times that.
    assert cd.J == pytest.approx(J, rel=0.002)
    assert cd.J_fit == pytest.approx(J, rel=0.002)
    assert cd.T0 == pytest.approx(2.0 + 0.01, abs=0.003)  # release + the 10 ms delay
    assert cd.release_by == "torque"
    expect_T = (J / alpha * np.log((150.0 + beta / alpha) / (max(w_end, 0.5) + beta / alpha))
                + 2.0)
    assert cd.T == pytest.approx(expect_T, abs=0.02)
    assert cd.omega_T == pytest.approx(max(w_end, 0.5), abs=0.1)


def test_release_from_speed_alone_and_given_t0():
    t, omega, _, _ = coastdown_log(J=0.5, alpha=0.025, beta=2.5)
    f = LinearFriction(0.025, 2.5)
    by_speed = analyse_coastdown(t, omega, f)
    assert by_speed.release_by == "speed"
    # the deceleration ratio is a central difference over 0.5 s: it is within 10 % of 1/J
    # about 0.2 s after the release, and half the span is added so the start is never early
    assert 2.0 < by_speed.T0 < 2.6
    assert by_speed.J == pytest.approx(0.5, rel=0.002)
    given = analyse_coastdown(t, omega, f, t0=5.0)  # any later start is also a free coast-down
    assert given.T0 == 5.0 and given.release_by == "given"
    assert given.J == pytest.approx(0.5, rel=0.003)


def test_no_release_and_no_end_are_errors():
    t = np.arange(0.0, 10.0, 1e-3)
    w = np.full(t.size, 100.0)
    ws = smooth_speed(t, w)
    with pytest.raises(ComputationError, match="no release"):
        find_release(t, ws, np.full(t.size, 3.5))  # the drive keeps holding the speed
    with pytest.raises(ComputationError, match="no release"):
        find_release(t, ws)  # and the speed never falls
    t2, omega, tau_set, _ = coastdown_log(J=1.46, alpha=0.0101, beta=1.86, end=30.0)
    with pytest.raises(ComputationError, match="never reaches the end speed 35"):
        analyse_coastdown(t2, omega, LinearFriction(0.0101, 1.86), torque=tau_set,
                          omega_end=35.0)
    with pytest.raises(ComputationError, match="never reaches"):
        find_end(t, ws, 0, 50.0)


def test_smooth_speed_keeps_quantised_mean_at_low_speed():
    # At 0.5 rad/s a 1024-ppr encoder reads 0 or 1.53 rad/s; a running median would round the
    # sparse counts down to 0, the Hampel + running mean keeps the true mean (±q/N).
    t = np.arange(0.0, 5.0, 1e-3)
    counts = np.floor((0.5 * t + 0.1) * 4096 / (2 * np.pi))
    omega = np.diff(counts, prepend=counts[0]) * QUANTUM
    ws = smooth_speed(t, omega, window=0.5)
    assert_allclose(ws[1000:-1000], 0.5, atol=QUANTUM / 500 * 2)


# --- the committed synthetic datasets ------------------------------------------------------------

@pytest.mark.parametrize("setup", ["hydraulic", "emulator"])
def test_inertia_recovered_from_the_datasets(datasets_dir, truth, tmp_path, setup):
    from rptcal.commands.fit_friction import fit_friction
    from rptcal.commands.identify_inertia import identify_inertia

    logs = {"hydraulic": ["friction_hydraulic.parquet"],
            "emulator": ["friction_emulator_im.parquet", "friction_emulator_pmsm.parquet"]}
    fric = tmp_path / "friction.h5"
    fit_friction([datasets_dir / f for f in logs[setup]], setup=setup, output=fric)
    res = identify_inertia([datasets_dir / f"coastdown_{setup}_{i}.parquet" for i in (1, 2, 3)],
                           friction=fric, setup=setup, output=tmp_path / "inertia.h5")
    for runner in ("runner1", "runner2"):
        r = res[runner]
        J_true = truth["inertia"][setup][runner]
        # Issue target 2 %. eq. (11) scales with the friction model: the hydraulic β carries
        # the sensor zero offset (+0.6 % and +1.4 % for this seed), the emulator table is
        # within 0.02 N·m (0.5 %); measured J errors 0.35 %, 0.9 %, 0.05 %, 0.01 %.
        assert r["J"] == pytest.approx(J_true, rel=0.02)
        assert r["J_fit"] == pytest.approx(J_true, rel=0.02)
        assert r["n_tests"] == 3 and len(r["T0"]) == 3 and len(r["T"]) == 3
        assert r["J_std"] < 0.002 * J_true  # the three tests agree to 0.2 %
        t0_true = [truth["logs"][f"coastdown_{setup}_{i}.parquet"]["T0"][runner]
                   for i in (1, 2, 3)]
        # detected release: T0 + 10 ms delay, within the drive's torque lag (≤ 5 ms)
        assert_allclose(r["T0"], np.array(t0_true) + 0.01, atol=0.006)


def test_inertia_method_exact_with_true_friction(datasets_dir, truth):
    # Independent of the friction identification: with the true eq. (10) the method recovers
    # the true J of every hydraulic coast-down to 0.1 % (measured ≤ 0.02 %).
    from rptcal.io.logs import read_log

    log = read_log(datasets_dir / "coastdown_hydraulic_1.parquet")
    for r in (1, 2):
        fr = truth["friction"]["hydraulic"][f"runner{r}"]
        cd = analyse_coastdown(log.t, log[f"omega{r}"], LinearFriction(fr["alpha"], fr["beta"]),
                               torque=log[f"tau_set{r}"])
        assert cd.J == pytest.approx(truth["inertia"]["hydraulic"][f"runner{r}"], rel=1e-3)
        assert cd.J_fit == pytest.approx(truth["inertia"]["hydraulic"][f"runner{r}"], rel=1e-3)


def test_release_from_speed_alone_on_the_datasets(datasets_dir, truth):
    # The emulator's torque sensor keeps reading the AF-PMSM side after the release, so without
    # tau_set the release is taken from the speed: where the deceleration becomes the
    # friction-only one, found ≤ 0.5 s late (the 0.5 s differentiation span: within 10 % after
    # about 0.2 s, plus half the span so it is never early), which eq. (11) does not mind: with
    # the true drivetrain friction J is within 0.1 % (measured ≤ 0.02 %).
    from rptcal.io.logs import read_log
    from rptcal.synth.rig_model import ReferenceRig

    rig = ReferenceRig.from_truth(truth)
    log = read_log(datasets_dir / "coastdown_emulator_2.parquet")
    grid = np.linspace(0.0, 200.0, 401)
    for r in (1, 2):
        table = FrictionTable(grid, rig.true_friction("emulator", r, "drivetrain", grid))
        cd = analyse_coastdown(log.t, log[f"omega{r}"], table, omega_end=35.0)
        t0 = truth["logs"]["coastdown_emulator_2.parquet"]["T0"][f"runner{r}"]
        assert cd.release_by == "speed" and t0 < cd.T0 < t0 + 0.55
        assert cd.J == pytest.approx(truth["inertia"]["emulator"][f"runner{r}"], rel=1e-3)
