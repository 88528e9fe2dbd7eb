"""The second inertia method: torque steps, J = Δτ / Δ(dω/dt), independent of the friction model.

Logs simulated here (RK4 at 0.25 ms): a drivetrain at 40–120 rad/s, speed
control off, its drive torque (first-order lag 1 ms) stepping between ``τ_f(ω0) ± Δ``; the
friction is NOT eq. (10): a Stribeck term and a quadratic (windage) term are added, to show
that the method does not need it. Sensor: offset up to ±0.08 N·m, white noise 0.2 N·m,
0.01 N·m resolution; encoder 1024 ppr. Per step the angle's cubic fits give a(ts±) to
≈ 0.02 rad/s² of Δa ≈ 2Δ/J ≥ 10 rad/s² (0.2 %), the torque means Δτ to 0.015 N·m of
Δ ≥ 5 N·m (0.3 %); over ≥ 10 steps the mean is within ≈ 0.1 %, a fifth of the issue's 0.5 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rptcal.inertia import torque_step_inertia

DT = 1e-3
QUANTUM = 2 * np.pi / (4096 * DT)


def step_log(seed):
    rng = np.random.default_rng(seed)
    J = rng.uniform(0.4, 1.5)
    a, b, g = rng.uniform(0.01, 0.03), rng.uniform(1.5, 3.6), rng.uniform(0, 5e-5)
    s_amp, s_w = rng.uniform(0, 1.0), rng.uniform(1.0, 5.0)

    def fric(w):
        return (a * w + (b + s_amp * math.exp(-(w / s_w) ** 2)) * math.tanh(w / 0.05)
                + g * w * abs(w))

    w0 = rng.uniform(40.0, 120.0)
    delta = rng.uniform(5.0, 20.0)
    period = rng.uniform(0.9, 1.5)
    n_steps = int(rng.integers(10, 16))
    base = fric(w0)
    n = int((n_steps + 1) * period / DT)
    sub, h = 4, DT / 4

    def rhs(w, tq, c):
        return (tq - fric(w)) / J, (c - tq) / 1e-3

    # RK4 at 0.25 ms (error ~h⁴: far below the encoder's 1e-3 rad angle quantum)
    y = [w0, base + delta, 0.0]
    out = np.empty((n, 3))
    for k in range(n):
        out[k] = y
        c = base + (delta if int(k * DT // period) % 2 == 0 else -delta)
        for _ in range(sub):
            w, tq, th = y
            k1 = rhs(w, tq, c)
            k2 = rhs(w + 0.5 * h * k1[0], tq + 0.5 * h * k1[1], c)
            k3 = rhs(w + 0.5 * h * k2[0], tq + 0.5 * h * k2[1], c)
            k4 = rhs(w + h * k3[0], tq + h * k3[1], c)
            y = [w + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
                 tq + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]),
                 th + h / 6 * (w + 2 * (w + 0.5 * h * k1[0]) + 2 * (w + 0.5 * h * k2[0])
                               + w + h * k3[0])]
    t = np.arange(n) * DT

    class sol:  # noqa: N801 - the solve_ivp-like result used below
        y = out.T

    theta = sol.y[2] + rng.uniform(0, 2 * np.pi)
    counts = np.floor(theta * 4096 / (2 * np.pi))
    omega = np.diff(counts, prepend=counts[0] - w0 * DT * 4096 / (2 * np.pi)) * QUANTUM
    tau = np.round(sol.y[1] + rng.uniform(-0.08, 0.08) + rng.normal(0, 0.2, t.size), 2)
    return t, omega, tau, J, n_steps


def test_torque_steps_recover_J_over_20_seeds():
    errs = []
    for seed in range(20):
        t, omega, tau, J, n_steps = step_log(seed)
        res = torque_step_inertia(t, omega, tau)
        assert res.n_steps >= n_steps - 2, (seed, res.n_steps)
        errs.append(res.J / J - 1.0)
        assert res.J == pytest.approx(J, rel=0.005), seed         # issue target 0.5 %
        assert res.J_u < 0.003 * J
        assert abs(res.J - J) < 4 * res.J_u + 1e-4 * J             # honest uncertainty
    print(f"torque-step J errors: max {100 * np.max(np.abs(errs)):.3g} %")


def test_no_steps():
    t = np.arange(0.0, 5.0, DT)
    res = torque_step_inertia(t, np.full(t.size, 50.0), np.full(t.size, 3.0))
    assert res.n_steps == 0 and np.isnan(res.J)
