"""The drive's torque lag (and the IM-side inertia) from the setpoint steps of a DTC-map log."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from rptcal.dtc import identify_drive_lag


def _dtc_steps(lag: float, J_im: float, J_pm: float, seed: int, *, kp: float, ki: float,
               levels=(-60.0, -30.0, 0.0, 30.0, 60.0), omega0: float = 50.0, hold: float = 0.8):
    """A DTC-map-like test, simulated independently of rptcal's runtime: the AF-PMSM holds the
    speed with a PI (at 1 kHz, on a noisy speed), the IM drive's torque follows a staircase of
    setpoints through a first-order lag (setpoint of sample k acting from k on), the sensor reads
    x − J_im·dω/dt plus 0.2 N·m noise, the encoder (1024 ppr) gives count differences."""
    rng = np.random.default_rng(seed)
    dt, sub = 1e-3, 20
    h = dt / sub
    J = J_im + J_pm
    q = 2 * math.pi / 4096
    seq = [lv for lv in levels for _ in range(1)] * 3
    n = int(len(seq) * hold / dt)
    u = np.repeat(seq, int(hold / dt))[:n]
    theta, w, x, integ = 0.0, omega0, 0.0, 0.0
    count = math.floor(theta / q)
    rows = []
    tm = 0.0
    for k in range(n):
        acc = (x - tm) / J
        meas_w = w + rng.normal(0.0, 0.01)
        e = omega0 - meas_w
        integ += ki * e * dt
        u_pi = kp * e + integ
        tau_s = x - J_im * acc + rng.normal(0.0, 0.2)
        new = math.floor(theta / q)
        rows.append((k * dt, (new - count) * q / dt, tau_s, u[k]))
        count = new
        tm_target = -u_pi
        for _ in range(sub):                       # the drive and the shaft over the sample
            x += (u[k] - x) * (1 - math.exp(-h / lag))
            tm += (tm_target - tm) * (1 - math.exp(-h / 1e-3))
            a = (x - tm) / J
            theta += w * h + 0.5 * a * h * h
            w += a * h
    t, om, tau, ts = (np.array(c) for c in zip(*rows, strict=True))
    return t, ts, tau, om


@pytest.mark.parametrize("lag,J_im,J_pm,seed,kp,ki", [
    (0.004, 0.90, 0.56, 0, 73.0, 912.0),     # the shipped rig's drive 1 and its DTC controller
    (0.002, 0.60, 0.80, 1, 40.0, 500.0),     # a faster drive, more inertia beyond the sensor
    (0.007, 1.20, 0.40, 2, 120.0, 2000.0),   # a slower one, a stiffer speed controller
])
def test_lag_and_im_inertia_are_recovered(lag, J_im, J_pm, seed, kp, ki):
    t, tau_set, tau, omega = _dtc_steps(lag, J_im, J_pm, seed, kp=kp, ki=ki)
    found = identify_drive_lag(t, tau_set, tau, omega)
    assert found.n_steps >= 10
    # the fit window (150 ms) and the encoder's quantisation leave a few percent: observed
    # ≤ 3 % on these rigs and +2.4 % / +1.5 % on the shipped data, so 8 % and 6 % here
    assert found.lag == pytest.approx(lag, rel=0.08)
    assert found.J_im == pytest.approx(J_im, rel=0.06)
    assert found.lag_std > 0


def test_shipped_dtc_map_gives_the_true_lags(datasets_dir, truth):
    d = pd.read_parquet(datasets_dir / "dtc_map.parquet")
    for r in (1, 2):
        drive = truth["rig_model"]["emulator"][f"runner{r}"]
        found = identify_drive_lag(d["t"], d[f"tau_set{r}"], d[f"tau{r}"], d[f"omega{r}"])
        assert found.n_steps > 200
        # observed +2.4 % and +1.5 % (4.10 and 5.08 ms for 4 and 5 ms)
        assert found.lag == pytest.approx(drive["drive"]["lag"], rel=0.05)
        assert found.J_im == pytest.approx(drive["inertia_im"], rel=0.02)


def test_no_step_gives_nan():
    t = np.arange(0.0, 2.0, 1e-3)
    found = identify_drive_lag(t, np.zeros_like(t), np.zeros_like(t), np.full_like(t, 50.0))
    assert math.isnan(found.lag) and found.n_steps == 0
