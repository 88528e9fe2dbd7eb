"""Coast-downs run every way a rig engineer runs them: release detection and fit gates.

The logs are simulated here exactly (not with the synthetic rig, which takes minutes): the
speed-controlled phases (ramps, holds, driven ramps down) are prescribed speed profiles whose
drive torque is ``τ_f(ω) + J·dω/dt``; the release (a setpoint drop, or a ramp of the torque to 0)
and the free deceleration are integrated with ``solve_ivp`` at rtol 1e-10; the encoder speed is
the count difference of the integrated angle (1024 ppr, quadrature, 1 kHz), as in the rig.
With the true friction eq. (11) is then exact and what is left is the encoder quantisation
(±1.5 rad/s a sample, ~0.05 rad/s after the line fit and the running mean, i.e. ≤ 0.05 % of a
Δω ≥ 60 rad/s); the issue's target 0.5 % is ten times that.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rptcal.friction import LinearFriction
from rptcal.inertia import analyse_coastdowns, coastdown_quality

DT = 1e-3
SUB = 10                     # fine steps per sample
CPR = 4096
QUANTUM = 2 * np.pi / (CPR * DT)


class Shape:
    """One drivetrain's log, phase by phase, on a fine grid (DT/SUB)."""

    def __init__(self, J, alpha, beta):
        self.J, self.f = J, LinearFriction(alpha, beta)
        self.w = [np.zeros(1)]
        self.tau = [np.zeros(1)]
        self.releases: list[float] = []

    @property
    def now(self) -> float:
        return (sum(x.size for x in self.w) - 1) * DT / SUB

    @property
    def speed(self) -> float:
        return float(self.w[-1][-1])

    def _add(self, w, tau):
        self.w.append(np.asarray(w, float))
        self.tau.append(np.asarray(tau, float))

    def ramp(self, target, rate):
        """Speed-controlled cosine ramp to ``target`` with peak acceleration ``rate``."""
        w0 = self.speed
        dur = max(0.2, 0.5 * np.pi * abs(target - w0) / rate)
        n = int(round(dur / DT * SUB))
        x = np.arange(1, n + 1) / n
        w = w0 + (target - w0) * 0.5 * (1 - np.cos(np.pi * x))
        dw = (target - w0) * 0.5 * np.pi / dur * np.sin(np.pi * x)
        self._add(w, self.f(w) + self.J * dw)

    def hold(self, dur):
        n = int(round(dur / DT * SUB))
        if n:
            w = np.full(n, self.speed)
            self._add(w, self.f(w))

    def release(self, ramp=0.0, end=0.0, rest=1.0):
        """Drive torque from the holding torque to 0 (a drop, or linearly over ``ramp`` s),
        then the free deceleration to ``end`` (standstill: held at 0 for ``rest`` s)."""
        tau0 = float(self.f(self.speed))
        t_rel = self.now
        self.releases.append(t_rel + ramp)   # from here the drive torque is exactly 0

        def drive(s):
            return tau0 * max(0.0, 1.0 - s / ramp) if ramp > 0 else 0.0

        def rhs(s, y):
            return [(drive(s) - self.f(float(y[0]))) / self.J]

        def stop(s, y):
            return y[0] - max(end - 5.0, 0.0)
        stop.terminal = True
        w0 = self.speed
        T_max = self.J / self.f.alpha * np.log(1 + self.f.alpha * w0 / self.f.beta) + ramp + 5
        grid = np.arange(1, int(T_max / DT * SUB)) * DT / SUB
        sol = solve_ivp(rhs, (0.0, grid[-1]), [w0], t_eval=grid, rtol=1e-10, atol=1e-10,
                        events=stop, method="DOP853")
        w = np.maximum(sol.y[0], 0.0)
        tau = np.array([drive(s) for s in sol.t])
        self._add(w, tau)
        if end <= 0.0:
            self.hold(rest)

    def drive_impulse_after(self, T0, until):
        """∫ drive torque dt from ``T0`` to ``until`` (0 once released) [N·m·s]."""
        tau = np.concatenate(self.tau)
        t = np.arange(tau.size) * DT / SUB
        sel = (t >= T0) & (t <= until)
        return float(np.sum(tau[sel]) * DT / SUB)

    def log(self, rng):
        """Sampled: time, encoder speed, setpoint (exact) and the raw drive torque."""
        w = np.concatenate(self.w)
        tau = np.concatenate(self.tau)
        theta = np.concatenate(([0.0], np.cumsum(0.5 * (w[1:] + w[:-1])) * DT / SUB))
        theta = theta[::SUB] + rng.uniform(0, 2 * np.pi)
        counts = np.floor(theta * CPR / (2 * np.pi))
        omega = np.diff(counts) * QUANTUM
        t = np.arange(1, counts.size) * DT
        return t, omega, tau[SUB::SUB][: t.size]


def draw(seed, *, torque_kind, holds=(0.0, 10.0), n_coastdowns=1, end=0.0):
    rng = np.random.default_rng(seed)
    J = rng.uniform(0.4, 1.5)
    alpha, beta = rng.uniform(0.01, 0.03), rng.uniform(1.5, 3.6)
    s = Shape(J, alpha, beta)
    s.hold(rng.uniform(0.5, 2.0))
    for _ in range(n_coastdowns):
        top = rng.uniform(100.0, 160.0)
        s.ramp(top, rng.uniform(10.0, 40.0))
        s.hold(rng.uniform(*holds))
        if rng.random() < 0.5:                         # a driven ramp down before the release
            s.ramp(top - rng.uniform(5.0, 30.0), rng.uniform(3.0, 15.0))
            s.hold(rng.uniform(0.0, 2.0))
        s.release(ramp=rng.choice([0.0, rng.uniform(0.2, 1.0)]), end=end,
                  rest=rng.uniform(1.0, 3.0))
        if end > 0.0:
            s.hold(0.0)
    t, omega, tau = s.log(rng)
    if torque_kind == "setpoint":
        channel = tau
    elif torque_kind == "sensor":                       # offset and noise at zero torque
        channel = np.round(tau + rng.uniform(-0.08, 0.08) + rng.normal(0, 0.2, tau.size), 2)
    else:
        channel = None
    return s, t, omega, channel


SEEDS = range(20)


@pytest.mark.parametrize("torque_kind", ["setpoint", "sensor", "none"])
def test_any_hold_ramp_and_release_style(torque_kind):
    errors, late = [], []
    for seed in SEEDS:
        s, t, omega, tau = draw(seed, torque_kind=torque_kind)
        (cd,) = analyse_coastdowns(t, omega, s.f, torque=tau)
        err = cd.J / s.J - 1.0
        errors.append(err)
        late.append(cd.T0 - s.releases[0])
        # never early: an early start puts drive torque into eq. (11) (the issue's +21 %); a
        # sensor's noise hides the last ~0.1 N·m of a torque ramp, whose impulse must stay
        # below 0.05 % of J·Δω
        impulse = s.drive_impulse_after(cd.T0, s.releases[0])
        assert impulse < 5e-4 * s.J * (cd.omega_T0 - cd.omega_T), (seed, impulse)
        assert abs(err) < 0.005, (seed, err, cd.release_how)        # issue target 0.5 %
        assert abs(cd.J_fit / s.J - 1.0) < 0.005, (seed, cd.J_fit, s.J)
        assert coastdown_quality(cd)[0] == "good", (seed, coastdown_quality(cd))
        assert cd.release_by == ("speed" if torque_kind == "none" else "torque")
    # torque: within the 10 ms delay + half the 50 ms smoothing; speed: ≤ 0.5 s span
    assert max(late) < (0.06 if torque_kind != "none" else 0.6), late
    print(torque_kind, f"max |J err| {100 * np.max(np.abs(errors)):.3g} %")


def test_emulator_end_speed_and_several_coastdowns_in_one_log():
    for seed in range(20, 40):
        s, t, omega, tau = draw(seed, torque_kind=["setpoint", "sensor", "none"][seed % 3],
                                n_coastdowns=3, end=35.0 if seed % 2 else 0.0,
                                holds=(0.0, 4.0))
        cds = analyse_coastdowns(t, omega, s.f, torque=tau, omega_end=35.0 if seed % 2 else 0.0)
        assert len(cds) == 3, (seed, [c.T0 for c in cds])
        for cd, t_rel in zip(cds, s.releases, strict=True):
            assert cd.T0 < t_rel + 0.6
            impulse = s.drive_impulse_after(cd.T0, t_rel)      # not early (as above)
            assert impulse < 5e-4 * s.J * (cd.omega_T0 - cd.omega_T), (seed, impulse)
            assert cd.J == pytest.approx(s.J, rel=0.005), (seed, cd.release_how)


def test_an_injected_wrong_release_is_caught_every_time():
    # T0 given 2 s before the true release: eq. (11) integrates the friction over the hold or
    # ramp (drive torque it takes for friction), the trajectory cannot follow a held speed
    for seed in SEEDS:
        s, t, omega, tau = draw(seed, torque_kind="setpoint", holds=(2.5, 10.0))
        (cd,) = analyse_coastdowns(t, omega, s.f, t0=s.releases[0] - 2.0)
        level, reasons = coastdown_quality(cd)
        assert level == "bad", (seed, reasons, cd.rmse_ratio, cd.J_diff)
        assert any("release too early" in r for r in reasons), (seed, reasons)
