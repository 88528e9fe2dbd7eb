"""The DTC map of the synthetic datasets (§4.2, Fig. 8).

At each speed of a grid the AF-PMSM holds the speed and the IM drive receives a staircase of
setpoints ``tau_set``; the sensor reads ``τ_A − τ_f,IM − J_IM·dω/dt``.
"""

from __future__ import annotations

from rptcal.synth.drivetrain import emulator_run
from rptcal.synth.logspec import LogSpec
from rptcal.synth.plan import ExperimentPlan
from rptcal.synth.program import Program, ramp_time, samples
from rptcal.synth.rig_model import ReferenceRig

__all__ = ["dtc_log"]


def dtc_log(rig: ReferenceRig, plan: ExperimentPlan, dt: float) -> LogSpec:
    """The DTC map log (module docstring) of ``plan`` on ``rig``, sampled every ``dt`` [s]."""
    p = Program(omega=0.0, tau=0.0)
    p.hold(plan.edge_hold)
    holds = []
    for w in plan.dtc_speeds:
        delta = w - p.values["omega"]
        p.move(max(plan.dtc_speed_ramp, ramp_time(plan, delta)), omega=w)
        p.hold(plan.dtc_settle)
        p.move(plan.dtc_setpoint_ramp, shape="linear", tau=plan.dtc_setpoints[0])
        for tau in plan.dtc_setpoints:
            p.set(tau=tau)
            t0 = p.t
            p.hold(plan.dtc_hold)
            holds.append({"omega": float(w), "tau_set": float(tau), "t_start": round(t0, 9),
                          "t_end": round(p.t, 9)})
        p.move(plan.dtc_setpoint_ramp, shape="linear", tau=0.0)
    p.hold(plan.edge_hold)
    n = samples(p.t, dt) + 1
    prog = p.sample(n, dt)
    runs = [emulator_run(tr, rig, n, pi_actuator="b", bandwidth=plan.dtc_bandwidth,
                         omega_ref=prog["omega"], setpoint_a=prog["tau"], enable_a=True)
            for tr in rig.emulator]
    info = {"kind": "dtc_map", "setup": "emulator", "runners": ["runner1", "runner2"],
            "speeds": [float(w) for w in plan.dtc_speeds],
            "setpoints": [float(v) for v in plan.dtc_setpoints], "holds": holds,
            "measures": "tau = airgap torque - tau_f_im(omega) - J_im*domega/dt "
                        "(the AF-PMSM holds the speed)"}
    return LogSpec(name="dtc_map.parquet", setup="emulator", runs=runs, n_rows=n - 1,
                   with_setpoints=True, info=info)
