"""The friction staircases of the synthetic datasets (§4.1, Fig. 6).

Staircases of speed plateaus ``k·5.24`` rad/s held by the speed-controlled machine, with cosine
ramps between them (the inertia spikes ``J·dω/dt`` of the characterised part):

* ``friction_hydraulic``: the AF-PMSM drives each runner drivetrain, up and back down; the logged
  torque is the drive torque ``τ_fa + J_a·dω/dt``.
* ``friction_emulator_im``: the AF-PMSM drives, the IM drive is off; the sensor reads
  ``τ_f,IM + J_IM·dω/dt``, logged with the sign that makes it the IM friction (positive for
  ω > 0); the staircase goes up, then through zero to the same negative speeds.
* ``friction_emulator_pmsm``: the IM (DTC, speed-controlled) drives and the sensor reads
  ``τ_f,PMSM + τ_cog + J_PMSM·dω/dt``; the staircase goes up and back down.
"""

from __future__ import annotations

import numpy as np

from rptcal.synth.drivetrain import emulator_run, hydraulic_run
from rptcal.synth.logspec import LogSpec, run_extras
from rptcal.synth.plan import ExperimentPlan
from rptcal.synth.program import Program, ramp_time, samples
from rptcal.synth.rig_model import ReferenceRig

__all__ = ["staircase", "friction_logs"]


def staircase(plan: ExperimentPlan, levels: np.ndarray) -> tuple[Program, list[dict]]:
    """Speed staircase through ``levels`` from and back to standstill; the plateau windows."""
    p = Program(omega=0.0)
    p.hold(plan.edge_hold)
    plateaus = []
    for level in levels:
        p.move(ramp_time(plan, level - p.values["omega"]), omega=float(level))
        t0 = p.t
        p.hold(plan.plateau_hold)
        plateaus.append({"omega": float(level), "t_start": round(t0, 9), "t_end": round(p.t, 9)})
    p.move(ramp_time(plan, p.values["omega"]), omega=0.0)
    p.hold(plan.edge_hold)
    return p, plateaus


def friction_logs(rig: ReferenceRig, plan: ExperimentPlan, dt: float) -> list[LogSpec]:
    """The friction logs (module docstring): ``friction_hydraulic``, ``…_emulator_im``, ``…_pmsm``.

    Those of ``plan`` on ``rig``, sampled every ``dt`` [s].
    """
    levels = plan.plateau_levels()
    up_down = np.concatenate([levels, levels[-2::-1]])
    both_signs = np.concatenate([levels, -levels])
    logs = []
    for name, setup, component, lv in (
            ("friction_hydraulic.parquet", "hydraulic", "drivetrain", up_down),
            ("friction_emulator_im.parquet", "emulator", "im", both_signs),
            ("friction_emulator_pmsm.parquet", "emulator", "pmsm", up_down)):
        prog, plateaus = staircase(plan, lv)
        n = samples(prog.t, dt) + 1
        ref = prog.sample(n, dt)["omega"]
        tk = np.arange(n) * dt
        pi_on = (~((tk < plan.edge_hold - 1e-9) | (tk > prog.t - plan.edge_hold + 1e-9))
                 if plan.edge_drive_off else True)
        extras = run_extras(plan, n, dt)
        runs = []
        for i in range(2):
            if setup == "hydraulic":
                runs.append(hydraulic_run(rig.hydraulic[i], rig, n, pi_actuator="a",
                                          bandwidth=plan.staircase_bandwidth, omega_ref=ref,
                                          pi_on=pi_on, **extras))
            else:
                drives_pmsm = component == "im"
                runs.append(emulator_run(rig.emulator[i], rig, n,
                                         pi_actuator="b" if drives_pmsm else "a",
                                         bandwidth=plan.staircase_bandwidth, omega_ref=ref,
                                         enable_a=not drives_pmsm, pi_on=pi_on, **extras))
        driving = {"hydraulic": "pmsm", "im": "pmsm", "pmsm": "im"}[
            "hydraulic" if setup == "hydraulic" else component]
        info = {
            "kind": "friction", "setup": setup, "component": component,
            "runners": ["runner1", "runner2"], "driving_machine": driving,
            "plateau_speeds": [p["omega"] for p in plateaus], "plateaus": plateaus,
            "measures": {"hydraulic": "tau_fa(omega) + J_a*domega/dt (whole drivetrain)",
                         "im": "tau_f_im(omega) + J_im*domega/dt (sign: IM friction > 0 "
                               "for omega > 0)",
                         "pmsm": "tau_f_pmsm(omega) + cogging + J_pmsm*domega/dt"}[
                "hydraulic" if setup == "hydraulic" else component],
        }
        logs.append(LogSpec(name=name, setup=setup, runs=runs, n_rows=n - 1,
                            torque_sign=-1.0 if component == "im" else 1.0, info=info))
    return logs
