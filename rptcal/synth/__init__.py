"""The synthetic reference rig: simulated test logs and CFD runs with a known ground truth.

Nothing here is measured. :func:`generate` simulates the tests of the paper's §4.1–4.2 on a model rig
whose parameters are known exactly (:class:`ReferenceRig`, after Table 2 and Fig. 6, 8), measures them
as the paper's acquisition would (:mod:`rptcal.synth.measurement`), adds a steady CFD result set of a
model pump-turbine (:mod:`rptcal.synth.cfd`), and writes the files plus ``truth.json`` so that every
calibration stage can be checked against the truth.

Files written into the output folder: ``cfd_runs.parquet``, ``friction_hydraulic.parquet``,
``friction_emulator_im.parquet``, ``friction_emulator_pmsm.parquet``,
``coastdown_hydraulic_{1,2,3}.parquet``, ``coastdown_emulator_{1,2,3}.parquet``,
``dtc_map.parquet``, ``torquestep_hydraulic.parquet``, ``torquestep_emulator.parquet`` (the
torque-step acceleration tests of the second inertia method), ``rig.toml`` (the default rig),
``plant.toml`` and ``truth.json``.

Test shapes drawn from the seed (:func:`vary`): seed 0 draws nothing and gives the shapes of
:class:`ExperimentPlan` ``()`` and :class:`MeasurementModel` ``()`` as they were before the
draws existed (so the shipped ``datasets/`` stay valid); every other seed draws the hold before
each release (0–10 s), the ramp rates, the release style, the bound of the sensor offsets, a
Stribeck term and a slow drift of the friction (listed in ``truth.json["variation"]``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rptcal import __version__
from rptcal.errors import InputError
from rptcal.io.atomic import atomic_write_text, ensure_can_write
from rptcal.io.tables import write_table
from rptcal.rig import load_rig
from rptcal.synth.experiments import LOG_FILES, TORQUESTEP_FILES, ExperimentPlan, run_experiments
from rptcal.synth.measurement import MeasurementModel
from rptcal.synth.rig_model import (
    LINEAR_FIT_RANGE,
    ReferenceRig,
    true_drive_torque,
    true_dtc_error,
    true_friction,
)

__all__ = [
    "OUTPUT_FILES",
    "ExperimentPlan",
    "MeasurementModel",
    "ReferenceRig",
    "generate",
    "ground_truth",
    "true_drive_torque",
    "true_dtc_error",
    "true_friction",
    "vary",
]

#: Every file :func:`generate` writes, in the order it writes them.
OUTPUT_FILES = ("cfd_runs.parquet", *LOG_FILES, *TORQUESTEP_FILES, "rig.toml", "plant.toml",
                "truth.json")

#: ``progress(stage, done, total)``: stage ``"simulate"`` (samples) or ``"write"`` (files).
ProgressFn = Callable[[str, int, int], None]


def _plain(obj: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays become Python numbers and lists."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_plain(v) for v in obj.tolist()]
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
    return _plain({"friction": friction, "inertia": inertia, "dtc": dtc})


def vary(plan: ExperimentPlan, measurement: MeasurementModel, rng: np.random.Generator
         ) -> tuple[ExperimentPlan, MeasurementModel, dict]:
    """Draw the test shapes of a seed other than 0 (seed 0 keeps the plan as it is).

    Drawn, uniformly: the peak acceleration of the ramp from standstill to each coast-down's
    start speed (10–60 rad/s²) and of the staircases' ramps (15–60 rad/s²); the hold at the
    start speed before each release (0–10 s, per coast-down and runner); the release style per
    coast-down and runner (``"drop"``: setpoint to 0, in the emulator with the drive switched
    off; ``"ramp"``: a linear ramp of the setpoint to 0 over 0.2–2 s, then drive off); the
    standstill at the ends of the staircases (3–5 s, with the driving machine's speed control
    off, so that ``fit-friction`` takes the sensor's zero from it); the bound of the sensor
    offsets (0.05–0.5 N·m); a Stribeck term of every machine's friction (amplitude 0–50 % of
    β, width 0.2–0.6 rad/s: far below the lowest plateau, so the truth α, β stay those of
    eq. 10); and a linear drift of every friction torque
    over each log (−0.3 … +0.3 %, centred on the log's middle, so the log's mean friction is the
    truth). The release style ``"zero"`` (the IM drive merely commanded to 0 N·m, its torque
    error acting) is not drawn: it is a mistake ``identify-inertia`` detects, not a shape whose
    inertia can be recovered.

    Parameters
    ----------
    plan : ExperimentPlan
        The plan to vary (its speeds and durations otherwise kept).
    measurement : MeasurementModel
        The acquisition to vary (the offset bound).
    rng : numpy.random.Generator
        The seed's random source of the shapes.

    Returns
    -------
    plan : ExperimentPlan
    measurement : MeasurementModel
    drawn : dict
        The drawn values (``truth.json["variation"]``).
    """
    from dataclasses import replace

    def u(lo, hi):
        return round(float(rng.uniform(lo, hi)), 6)

    styles = tuple(tuple(str(rng.choice(("drop", "ramp"))) for _ in range(2)) for _ in range(3))
    drawn = {
        "coastdown_accel": u(10.0, 60.0), "max_accel": u(15.0, 60.0),
        "coastdown_holds": tuple((u(0.0, 10.0), u(0.0, 10.0)) for _ in range(3)),
        "release_styles": styles, "release_ramp": u(0.2, 2.0), "edge_hold": u(3.0, 5.0),
        "stribeck": (u(0.0, 0.5), u(0.2, 0.6)), "friction_drift": u(-0.003, 0.003),
        "edge_drive_off": True,
    }
    offset_max = u(0.05, 0.5)
    return (replace(plan, **drawn), replace(measurement, torque_offset_max=offset_max),
            _plain({**drawn, "torque_offset_max": offset_max}))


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


def _cfd():
    """The CFD result-set generator (imported late: its own module, its own author)."""
    from rptcal.synth import cfd

    return cfd


def generate(outdir: str | os.PathLike, *, seed: int = 0, force: bool = False,
             plan: ExperimentPlan | None = None, rig: ReferenceRig | None = None,
             measurement: MeasurementModel | None = None,
             progress: ProgressFn | None = None,
             before_write: Callable[[], None] | None = None) -> dict:
    """Write the synthetic reference datasets, their rig file and their ground truth.

    Parameters
    ----------
    outdir : str or path-like
        Output folder (created if missing).
    seed : int
        Seed of every random stream; the same seed gives identical files. Seeds other than 0
        also draw the test shapes (:func:`vary`); seed 0 keeps ``plan`` and ``measurement``.
    force : bool
        Replace existing files. Without it, an existing output file is refused before anything
        is written.
    plan : ExperimentPlan, optional
        The tests (default :class:`ExperimentPlan` ``()``; :meth:`ExperimentPlan.quick` is short).
    rig : ReferenceRig, optional
        True physics (default :meth:`ReferenceRig.default`).
    measurement : MeasurementModel, optional
        The acquisition (default :class:`MeasurementModel` ``()``).
    progress : callable, optional
        ``progress(stage, done, total)``.
    before_write : callable, optional
        Called once, after the simulation and right before the first file is written (the
        command records its output marker there).

    Returns
    -------
    dict
        ``{"files": [written paths], "truth": truth}`` (``truth`` as in ``truth.json``).

    Raises
    ------
    OutputExistsError
        An output file exists and ``force`` is false (nothing is written).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed {seed!r}: expected an integer >= 0")
    seed = int(seed)
    out = Path(outdir)
    paths = [out / name for name in OUTPUT_FILES]
    for path in paths:  # refuse before any work or any write
        ensure_can_write(path, force=force)

    plan = ExperimentPlan() if plan is None else plan
    rig = ReferenceRig.default() if rig is None else rig
    measurement = MeasurementModel() if measurement is None else measurement
    root = np.random.SeedSequence(seed)
    cfd_seed, log_seed = root.spawn(2)
    variation: dict | None = None
    if seed != 0:   # seed 0: the shapes as they were before the draws (the shipped datasets)
        plan, measurement, variation = vary(plan, measurement,
                                            np.random.default_rng(root.spawn(1)[0]))
    cfd = _cfd()
    # the CFD set is made with the machine constants of the rig file written beside it, so that
    # build-tables with that rig file recovers the model's λ and C_h exactly
    from rptcal.synth.meanline import MeanlineRPT

    m = load_rig(None).machine
    cfd_model = MeanlineRPT(R=m.runner_radius, A=m.runner_area, rho=m.rho, g=m.g)
    cfd_frame = cfd.cfd_result_set(np.random.default_rng(cfd_seed), model=cfd_model)

    def sim_progress(done: int, total: int) -> None:
        if progress is not None:
            progress("simulate", done, total)

    logs, measured = run_experiments(rig, plan, measurement, log_seed, progress=sim_progress)

    truth = {
        "seed": seed,
        "generator": __version__,
        "rig_model": rig.to_truth(),
        **ground_truth(rig, plan),
        "cfd": _plain(cfd.cfd_truth(model=cfd_model, frame=cfd_frame)),
        "measurement": _plain(measured),
        "logs": {"cfd_runs.parquet": {"kind": "cfd", "rows": int(len(cfd_frame)),
                                      "channels": [str(c) for c in cfd_frame.columns]},
                 **{log.name: _plain(log.info) for log in logs}},
        "plan": plan.to_dict(),
        "variation": variation,
    }
    text = json.dumps(_plain(truth), indent=2, sort_keys=True, allow_nan=False) + "\n"

    written: list[str] = []

    def wrote(path: Path) -> None:
        written.append(str(path))
        if progress is not None:
            progress("write", len(written), len(paths))

    if before_write is not None:
        before_write()
    write_table(cfd_frame, out / "cfd_runs.parquet", force=force)
    wrote(out / "cfd_runs.parquet")
    for log in logs:
        write_table(log.frame, out / log.name, force=force)
        wrote(out / log.name)
    atomic_write_text(out / "rig.toml", load_rig(None).to_toml(), force=force)
    wrote(out / "rig.toml")
    atomic_write_text(out / "plant.toml", plant_text(rig, measured, seed), force=force)
    wrote(out / "plant.toml")
    atomic_write_text(out / "truth.json", text, force=force)
    wrote(out / "truth.json")
    return {"files": written, "truth": json.loads(text)}
