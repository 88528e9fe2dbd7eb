"""An emulator coast-down with the IM drive merely commanded to 0 N·m (issue 13).

The drive keeps modulating and its estimator error e(0, ω) of the synthetic rig (runner 1
−0.1…0.3 N·m over 35–60 rad/s) keeps acting, so eq. (11) J is biased. Simulated here with the
experiment functions (emulator coast-downs from 60 rad/s to the 35 rad/s end speed, sensor offset
0.05 N·m, noise 0.2 N·m): runner 1 released with ``"zero"``, runner 2 switched off (``"drop"``).
:func:`rptcal.inertia.drive_residual` is checked against the rig's true e(0, ω) and, for the
switched-off drive, against 0; its J effect against eq. (11) J with the true friction minus the
true J. Tolerances: the estimate's scatter over a 16-s deceleration is ≈ 0.01 N·m (sensor noise
and the differentiated speed averaged over ≈ 30 spans), so 0.03 N·m (3σ) for the torque and 25 %
for the J effect, whose denominator is a few % of J.
"""

from __future__ import annotations

import numpy as np
import pytest

from rptcal.friction import FrictionTable
from rptcal.inertia import analyse_coastdown, drive_residual
from rptcal.synth import ExperimentPlan, MeasurementModel, ReferenceRig
from rptcal.synth.experiments import _coastdown_logs, measure_log, simulate

DT = 1e-3


@pytest.fixture(scope="module")
def log():
    rig = ReferenceRig.default()
    plan = ExperimentPlan(emulator_starts=((60.0, 60.0),) * 3, hydraulic_starts=((40.0, 40.0),) * 3,
                          release_styles=(("zero", "drop"),) * 3, coastdown_hold=2.0)
    spec = _coastdown_logs(rig, plan, DT)[3]
    assert spec.setup == "emulator"
    sim = simulate(spec.runs, dt=DT, substeps=4, stop_width=rig.stop_width, torque_limit=235.0,
                   feedback_noise=0.01, rng=np.random.default_rng(3))
    offsets = {"runner1": 0.05, "runner2": -0.04}
    m = measure_log(spec, sim, [0, 1], offsets, MeasurementModel(), np.random.default_rng(4),
                    False, rig.stop_width)
    return rig, m, offsets


def test_commanded_zero_is_detected(log):
    rig, m, offsets = log
    f = m.frame
    t = f["t"].to_numpy()
    grid = np.linspace(0.0, 200.0, 401)
    for i, r in ((0, 1), (1, 2)):
        tr = rig.emulator[i]
        # the IM table as fit-friction --component im measures it: the IM friction minus the
        # sensor offset (the IM staircase logs the sensor with the opposite sign)
        im = FrictionTable(grid, tr.friction_im.torque(grid) - offsets[f"runner{r}"])
        total = FrictionTable(grid, tr.friction.torque(grid))
        cd = analyse_coastdown(t, f[f"omega{r}"], total, torque=f[f"tau_set{r}"],
                               omega_end=35.0)
        res = drive_residual(t, f[f"omega{r}"], f[f"tau{r}"], cd.T0, cd.T, im, tr.inertia_im)
        sel = (t > cd.T0 + 0.5) & (t < cd.T)
        w = f[f"omega{r}"].to_numpy()[sel]
        truth = float(np.median(tr.drive.airgap_torque(0.0, w))) if r == 1 else 0.0
        assert res.torque == pytest.approx(truth, abs=0.03), (r, res, truth)
        bias = cd.J - tr.inertia
        if r == 1:
            assert abs(truth) > 0.05             # the rig's drive error is there to be found
            assert res.J_effect == pytest.approx(bias, rel=0.25), (res, bias)
            assert abs(res.torque) > 3 * res.u
        else:
            assert abs(bias) < 0.005 * tr.inertia
