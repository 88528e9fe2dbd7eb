"""The torque-step tests of the synthetic datasets (the second inertia method).

Simulated apart from the other logs (:data:`rptcal.synth.experiments.TORQUESTEP_FILES`), so
that a seed's earlier logs stay what they were before these tests existed.
"""

from __future__ import annotations

import numpy as np

from rptcal.synth.drivetrain import emulator_run, hydraulic_run
from rptcal.synth.logspec import LogSpec, run_extras
from rptcal.synth.plan import ExperimentPlan
from rptcal.synth.program import Program, ramp_time, samples
from rptcal.synth.rig_model import ReferenceRig

__all__ = ["torquestep_logs"]


def torquestep_logs(rig: ReferenceRig, plan: ExperimentPlan, dt: float) -> list[LogSpec]:
    """The torque-step logs of :data:`~rptcal.synth.experiments.TORQUESTEP_FILES` (inertia method 2).

    At each speed of ``plan.torquestep_speeds`` the drive that holds the speed (hydraulic: the
    AF-PMSM of each runner drivetrain; emulator: the AF-PMSM, with the IM drive off) holds it
    for ``torquestep_hold``, then leaves speed control and commands a square wave of torque
    about the holding torque ``τ_f(ω)``: ``+Δ`` for half a period, ``∓Δ`` for whole periods,
    then the holding torque again for ``torquestep_hold`` (open loop), so that ``dω/dt``
    changes by ``±Δ/J`` or ``±2Δ/J`` at each step while the speed stays within
    ``±Δ·period/(2J)`` of the plateau; then speed control takes over and moves to the next
    speed. ``tau_setN`` is the command of the stepping drive (which follows it with its
    current-loop lag); ``tauN`` is the sensor: hydraulic, the drive torque on the runner
    drivetrain; emulator, the torque the idle IM transmits, ``−τ_f,IM − J_IM·dω/dt``.
    """
    p = Program(omega=0.0, tau=0.0, open=0.0)
    p.hold(plan.edge_hold)
    steps, segments = [], []
    half, delta = 0.5 * plan.torquestep_period, plan.torquestep_delta
    for w in plan.torquestep_speeds:
        p.move(ramp_time(plan, w - p.values["omega"]), omega=float(w))
        p.hold(plan.torquestep_hold)
        t_open = p.t
        levels = [+1.0] + [(-1.0) ** k for k in range(1, 2 * plan.torquestep_cycles)] + [0.0]
        durations = [half] + [2 * half] * (2 * plan.torquestep_cycles - 1) + [
            plan.torquestep_hold]
        # the last square-wave level lasts half a period, so the speed returns to the plateau
        durations[-2] = half
        for level, dur in zip(levels, durations, strict=True):
            p.set(tau=level, open=1.0)
            steps.append({"omega": float(w), "t": round(p.t, 9), "level": level})
            p.hold(dur)
        p.set(tau=0.0, open=0.0)
        segments.append({"omega": float(w), "t_open": round(t_open, 9), "t_close": round(p.t, 9)})
    p.move(ramp_time(plan, p.values["omega"]), omega=0.0)
    p.hold(plan.edge_hold)
    n = samples(p.t, dt) + 1
    prog = p.sample(n, dt)
    opened = prog["open"] > 0.5
    ref = prog["omega"]
    extras = run_extras(plan, n, dt)
    logs = []
    for setup in ("hydraulic", "emulator"):
        runs = []
        for i in range(2):
            if setup == "hydraulic":
                tr = rig.hydraulic[i]
                base = np.asarray(tr.friction.torque(ref), dtype=float)
                cmd = np.where(opened, base + delta * prog["tau"], 0.0)
                runs.append(hydraulic_run(tr, rig, n, pi_actuator="a",
                                          bandwidth=plan.staircase_bandwidth, omega_ref=ref,
                                          pi_on=~opened, setpoint_a=cmd, **extras))
            else:
                tr = rig.emulator[i]
                base = np.asarray(tr.friction.torque(ref), dtype=float)
                cmd = np.where(opened, base + delta * prog["tau"], 0.0)
                runs.append(emulator_run(tr, rig, n, pi_actuator="b",
                                         bandwidth=plan.staircase_bandwidth, omega_ref=ref,
                                         pi_on=~opened, setpoint_b=cmd, enable_a=False,
                                         **extras))
        trains = rig.hydraulic if setup == "hydraulic" else rig.emulator
        info = {"kind": "torque_steps", "setup": setup, "runners": ["runner1", "runner2"],
                "speeds": [float(w) for w in plan.torquestep_speeds], "delta": float(delta),
                "period": float(plan.torquestep_period), "steps": steps, "open_loop": segments,
                "J": {f"runner{i + 1}": float(tr.inertia) for i, tr in enumerate(trains)},
                "stepping_drive": "pmsm",
                "measures": ("tau_set: torque command of the AF-PMSM drive of each drivetrain "
                             "(holding torque tau_f(omega_plateau) +- delta while open loop); "
                             + ("tau: the drive torque on the runner drivetrain"
                                if setup == "hydraulic" else
                                "tau: the torque the idle IM transmits, -tau_f_im - "
                                "J_im*domega/dt"))}
        keep = [(st["t"] - 0.6, st["t"] + 0.6) for st in steps]
        logs.append(LogSpec(name=f"torquestep_{setup}.parquet", setup=setup, runs=runs,
                            n_rows=n - 1, with_setpoints=True, info=info, keep_out=keep,
                            setpoint_of="a" if setup == "hydraulic" else "b"))
    return logs
