"""The ground truth of the synthetic datasets: the rig-level parts of ``truth.json``, ``plant.toml``.

:func:`ground_truth` gives the true friction, inertia and DTC drive of ``truth.json``;
:func:`plant_text` the true emulator rig as a plant file for ``rptcal emulate --plant``;
:func:`plain` makes any of it JSON-ready.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rptcal.synth.plan import ExperimentPlan
from rptcal.synth.rig_model import LINEAR_FIT_RANGE, ReferenceRig

__all__ = ["plain", "ground_truth", "plant_text"]


def plain(obj: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays become Python numbers and lists."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [plain(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj)
    return obj



def ground_truth(rig: ReferenceRig, plan: ExperimentPlan) -> dict:
    """The rig-level parts of ``truth.json``: friction, inertia and DTC drive.

    Parameters
    ----------
    rig : ReferenceRig
        True physics.
    plan : ExperimentPlan
        The tests (the DTC grid of the ``dtc`` entry is the plan's map grid).

    Returns
    -------
    dict
        ``{"friction", "inertia", "dtc"}``.
    """
    friction: dict[str, dict] = {"hydraulic": {}, "emulator": {}}
    inertia: dict[str, dict] = {"hydraulic": {}, "emulator": {}}
    dtc: dict[str, Any] = {}
    omega = np.asarray(plan.dtc_speeds, dtype=float)
    tau_set = np.asarray(plan.dtc_setpoints, dtype=float)
    for i in (1, 2):
        r = f"runner{i}"
        hyd = rig.hydraulic_drivetrain(i)
        friction["hydraulic"][r] = {"alpha": hyd.friction.alpha, "beta": hyd.friction.beta}
        inertia["hydraulic"][r] = hyd.inertia
        emu = rig.emulator_drivetrain(i)
        alpha, beta = rig.emulator_linear_fit(i)
        friction["emulator"][r] = {"im": emu.friction_im.to_dict(),
                                   "pmsm": emu.friction_pmsm.to_dict(),
                                   "alpha": alpha, "beta": beta,
                                   "fit_range": list(LINEAR_FIT_RANGE)}
        inertia["emulator"][r] = emu.inertia
        sensor = rig.true_drive_torque(i, tau_set[:, None], omega[None, :])
        dtc[r] = {"lag": emu.drive.lag, "drive": emu.drive.to_dict(),
                  "grid": {"omega": omega, "tau_set": tau_set, "sensor_torque": sensor,
                           "error": sensor - tau_set[:, None]}}
    dtc["model"] = ("steady sensor torque tau = tau_set + e(tau_set, omega) - tau_f_im(omega); "
                    "air-gap torque = first-order lag 'lag' of tau_set + e; grid arrays are "
                    "(n_tau_set x n_omega)")
    friction["emulator"]["note"] = ("alpha, beta: best linear fit of im + pmsm over fit_range "
                                    "(for information); each machine: alpha*omega + "
                                    "beta*sign(omega) + gamma*omega*|omega|")
    return plain({"friction": friction, "inertia": inertia, "dtc": dtc})


def plant_text(rig: ReferenceRig, measured: dict, seed: int) -> str:
    """``plant.toml``: the true emulator rig for ``rptcal emulate --plant`` (its drivetrains, the
    drives' true torque response and lag, the encoder and the torque sensors of the DTC-map log)."""
    from rptcal.runtime.plant_file import plant_dict, plant_toml

    offsets = (measured.get("torque_offsets") or {}).get("emulator") or {}
    d = plant_dict(rig, encoder_ppr=int(measured.get("encoder_ppr", 1024)),
                   shaft_noise=float(measured.get("torque_noise_std", 0.0)),
                   offsets=(float(offsets.get("runner1", 0.0)),
                            float(offsets.get("runner2", 0.0))),
                   seed=seed, description=f"synthetic reference rig of rptcal synth, seed {seed}")
    return plant_toml(d)
