"""The coast-down tests of the synthetic datasets (eq. 11, §4.1).

Each drivetrain is held at its start speed, then its drive is switched off at its T0 (runner 2 a
little after runner 1): ``tau_set`` drops to 0, the drive torque decays with its lag and the
drivetrain decelerates on its friction alone, to standstill (hydraulic) or to about 20 rad/s
(emulator), where the log ends. A seed other than 0 also draws a ramp from standstill, the hold
before each release and the release style (:class:`~rptcal.synth.plan.ExperimentPlan`).
"""

from __future__ import annotations

import math

import numpy as np

from rptcal.synth.drivetrain import emulator_run, hydraulic_run
from rptcal.synth.logspec import LogSpec, run_extras
from rptcal.synth.machines import MachineFriction
from rptcal.synth.plan import ExperimentPlan
from rptcal.synth.program import Program, samples
from rptcal.synth.rig_model import ReferenceRig

__all__ = ["coastdown_logs"]


def _coastdown_time(friction: MachineFriction, inertia: float, w0: float, w1: float) -> float:
    """Upper bound of the time to decelerate from w0 to w1 > 0 (γ ≥ 0 only shortens it) [s]."""
    a, b = friction.alpha, friction.beta
    if a <= 0.0:
        return inertia * (w0 - w1) / b
    return inertia / a * math.log((w0 + b / a) / (w1 + b / a))


def coastdown_logs(rig: ReferenceRig, plan: ExperimentPlan, dt: float) -> list[LogSpec]:
    """The coast-down logs (module docstring): ``coastdown_hydraulic_{1,2,3}``, ``…_emulator_…``.

    Those of ``plan`` on ``rig``, sampled every ``dt`` [s].
    """
    logs = []
    for setup, starts in (("hydraulic", plan.hydraulic_starts),
                          ("emulator", plan.emulator_starts)):
        for test, speeds in enumerate(starts, start=1):
            holds = (plan.coastdown_holds[test - 1] if plan.coastdown_holds else
                     tuple(plan.coastdown_hold + i * plan.coastdown_stagger for i in range(2)))
            styles = plan.release_styles[test - 1] if plan.release_styles else ("drop", "drop")
            ramps = [0.5 * math.pi * w / plan.coastdown_accel if plan.coastdown_accel > 0.0
                     else 0.0 for w in speeds]
            lead = plan.edge_hold if plan.coastdown_accel > 0.0 else 0.0
            # t_rel: the release starts; t0: the free deceleration starts (truth T0)
            t_rel = [lead + ramp + hold for ramp, hold in zip(ramps, holds, strict=True)]
            t0s = [tr + (plan.release_ramp if st == "ramp" else 0.0)
                   for tr, st in zip(t_rel, styles, strict=True)]
            trains = rig.hydraulic if setup == "hydraulic" else rig.emulator
            if setup == "hydraulic":
                stops = [t0 + _coastdown_time(tr.friction, tr.inertia, w, 0.0)
                         for t0, tr, w in zip(t0s, trains, speeds, strict=True)]
                duration = max(stops) + plan.hydraulic_rest
            else:
                stops = [t0 + _coastdown_time(tr.friction, tr.inertia, w, plan.emulator_end_speed)
                         for t0, tr, w in zip(t0s, trains, speeds, strict=True)]
                # a drive left on ("zero") slows the deceleration by its torque error
                duration = max(stops) * (1.5 if "zero" in styles else 1.05) + 1.0
            n = samples(duration, dt) + 1
            t = np.arange(n) * dt
            extras = run_extras(plan, n, dt)
            runs = []
            for tr, w0, t_r, t0, ramp, style in zip(trains, speeds, t_rel, t0s, ramps, styles,
                                                    strict=True):
                held = t < t_r - 1e-9
                f0 = float(tr.friction.torque(w0))
                start = {"omega_ref": w0, "omega0": w0, "torque_a0": f0}
                if ramp > 0.0:
                    p = Program(omega=0.0)
                    p.hold(lead)
                    p.move(ramp, omega=w0)
                    start = {"omega_ref": p.sample(n, dt)["omega"], "omega0": 0.0,
                             "torque_a0": 0.0}
                hold_torque = f0 if setup == "hydraulic" else float(tr.drive.setpoint_for(f0, w0))
                setpoint = 0.0
                if style == "ramp":
                    setpoint = hold_torque * np.clip((t0 - t) / plan.release_ramp, 0.0, 1.0)
                    setpoint = np.where(held, 0.0, setpoint)
                integ = 0.0 if ramp > 0.0 else hold_torque
                if setup == "hydraulic":
                    runs.append(hydraulic_run(tr, rig, n, pi_actuator="a",
                                              bandwidth=plan.staircase_bandwidth, pi_on=held,
                                              integrator0=integ, setpoint_a=setpoint,
                                              **start, **extras))
                else:
                    enable = (True if style == "zero" else
                              t < t0 - 1e-9 if style == "ramp" else held)
                    runs.append(emulator_run(tr, rig, n, pi_actuator="a",
                                             bandwidth=plan.staircase_bandwidth, pi_on=held,
                                             enable_a=enable, integrator0=integ,
                                             setpoint_a=setpoint, **start, **extras))
            info = {
                "kind": "coastdown", "setup": setup, "test": test,
                "runners": ["runner1", "runner2"],
                "omega_start": {f"runner{i + 1}": float(w) for i, w in enumerate(speeds)},
                "T0": {f"runner{i + 1}": round(t0, 9) for i, t0 in enumerate(t0s)},
                "released": "tau_set drops to 0 at T0; the drive torque decays with its lag",
                "T_definition": "T: first sample after T0 at which the true speed is <= omega_T "
                                "(hydraulic: <= 0.01 rad/s, standstill)",
            }
            if plan.release_styles or plan.coastdown_holds or plan.coastdown_accel > 0.0:
                info["released"] = (
                    "per runner (release_style): drop: tau_set steps to 0 at T0 (emulator: the "
                    "IM drive is switched off with it); ramp: tau_set ramps linearly to 0 from "
                    "t_release to T0, then the drive is switched off; zero: the IM drive is "
                    "commanded 0 N·m at T0 and keeps modulating (its torque error acts)")
                info["release_style"] = {f"runner{i + 1}": st for i, st in enumerate(styles)}
                info["t_release"] = {f"runner{i + 1}": round(v, 9) for i, v in enumerate(t_rel)}
                info["hold"] = {f"runner{i + 1}": round(float(v), 9) for i, v in enumerate(holds)}
                if plan.coastdown_accel > 0.0:
                    info["ramp_accel"] = float(plan.coastdown_accel)
            if setup == "hydraulic":
                info["omega_T"] = 0.0
            else:
                info["omega_T"] = 35.0
                info["omega_end"] = float(plan.emulator_end_speed)
            keep = [(min(t_r, t0) - 1.0, t0 + 1.0) for t_r, t0 in zip(t_rel, t0s, strict=True)]
            logs.append(LogSpec(name=f"coastdown_{setup}_{test}.parquet", setup=setup, runs=runs,
                                n_rows=n - 1, with_setpoints=True, info=info, keep_out=keep,
                                end_speed=plan.emulator_end_speed if setup == "emulator"
                                else None))
    return logs
