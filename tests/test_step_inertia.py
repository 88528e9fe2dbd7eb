"""A machine's inertia from the speed steps of its friction staircase (rptcal.friction.step_inertia)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rptcal.friction import FrictionTable, friction_plateaus, step_inertia, table_from_plateaus
from rptcal.io.logs import read_log


def _staircase(J: float, seed: int, *, step: float = 5.24, n: int = 12, hold: float = 2.0,
               ramp: float = 0.4, beta: float = 1.0, alpha: float = 5e-3):
    """A staircase simulated here: cosine speed ramps between plateaus, the sensor reading
    τ_f(ω) + J·dω/dt + 0.2 N·m noise + a few outliers, a 1024-ppr count-difference speed."""
    rng = np.random.default_rng(seed)
    dt = 1e-3
    levels = step * np.arange(1, n + 1)
    t_all, w_all, a_all = [], [], []
    t0 = 0.0
    for i, lv in enumerate(levels):
        prev = levels[i - 1] if i else 0.0
        tr = np.arange(0.0, ramp, dt)
        w = prev + (lv - prev) * 0.5 * (1 - np.cos(np.pi * tr / ramp))
        a = (lv - prev) * 0.5 * np.pi / ramp * np.sin(np.pi * tr / ramp)
        th = np.arange(0.0, hold, dt)
        t_all += [t0 + tr, t0 + ramp + th]
        w_all += [w, np.full(th.size, lv)]
        a_all += [a, np.zeros(th.size)]
        t0 += ramp + hold
    t = np.concatenate(t_all)
    w = np.concatenate(w_all)
    acc = np.concatenate(a_all)
    tau = alpha * w + beta + J * acc + rng.normal(0.0, 0.2, t.size)
    spikes = rng.choice(t.size, 5, replace=False)
    tau[spikes] += rng.uniform(20.0, 60.0, 5)
    q = 2 * math.pi / 4096
    theta = np.concatenate([[0.0], np.cumsum(w[1:] * dt)])
    counts = np.floor(theta / q)
    w_meas = np.concatenate([[w[0]], np.diff(counts) * q / dt])
    return t, w_meas, tau


@pytest.mark.parametrize("J,seed", [(0.56, 0), (0.9, 1), (0.3, 2), (1.4, 3), (0.75, 4)])
def test_step_inertia_recovers_J(J, seed):
    t, w, tau = _staircase(J, seed)
    p = friction_plateaus(t, w, tau)[0]
    assert len(p) >= 10
    lut = table_from_plateaus(p.omega, p.tau, p.n)
    found = step_inertia(t, w, tau, p, FrictionTable(*lut))
    # each step carries J·Δω ≈ 1.6–7 N·m·s against noise of ≈ 0.01 N·m·s and a friction error of
    # ≈ 0.01 N·m over 0.4 s: well below 0.5 % pooled over the steps (observed ≤ 0.2 %)
    assert found.n_steps >= 9
    assert found.J == pytest.approx(J, rel=0.005)
    assert 0 < found.J_std < 0.01 * J


def test_step_inertia_on_the_shipped_emulator_staircases(datasets_dir, truth):
    for comp, key in (("im", "inertia_im"), ("pmsm", "inertia_pmsm")):
        log = read_log(datasets_dir / f"friction_emulator_{comp}.parquet")
        for r in (1, 2):
            p = friction_plateaus(log.t, log[f"omega{r}"], log[f"tau{r}"])[0]
            lut = table_from_plateaus(p.omega, p.tau, p.n)
            found = step_inertia(log.t, log[f"omega{r}"], log[f"tau{r}"], p, FrictionTable(*lut))
            # observed within 0.11 % (the AF-PMSM log includes cogging, zero-mean over a step)
            assert found.J == pytest.approx(truth["rig_model"]["emulator"][f"runner{r}"][key],
                                            rel=0.005)


def test_too_few_steps_give_nan():
    t, w, tau = _staircase(0.5, 0, n=1)
    p = friction_plateaus(t, w, tau)[0]
    found = step_inertia(t, w, tau, p, lambda x: np.zeros_like(np.asarray(x, dtype=float)))
    assert math.isnan(found.J) and found.n_steps < 2
