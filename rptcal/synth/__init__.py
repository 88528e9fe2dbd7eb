"""The synthetic reference rig: simulated test logs and CFD runs with a known ground truth.

Nothing here is measured. :func:`generate` simulates the tests of the paper's §4.1–4.2 on a model rig
whose parameters are known exactly (:class:`ReferenceRig`, after Table 2 and Fig. 6, 8), measures them
as the paper's acquisition would (:mod:`rptcal.synth.measurement`), adds a steady CFD result set of a
model pump-turbine (:mod:`rptcal.synth.cfd`: runs on ζ lines inside the stability limits and
four-quadrant runs outside them, :mod:`rptcal.synth.four_quadrant`), and writes the files plus
``truth.json`` so that every calibration stage can be checked against the truth.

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

Modules: the true physics (:mod:`~rptcal.synth.rig_model`, built from
:mod:`~rptcal.synth.machines` and :mod:`~rptcal.synth.dtc_drive`); the tests
(:mod:`~rptcal.synth.experiments`: the plan, the programs, the drivetrains, one module per kind of
test, the simulation kernel and the measured logs); the acquisition
(:mod:`~rptcal.synth.measurement`); the CFD set (:mod:`~rptcal.synth.cfd`,
:mod:`~rptcal.synth.meanline`); the shapes a seed draws (:mod:`~rptcal.synth.variation`) and the
ground truth (:mod:`~rptcal.synth.truth`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from concurrent import futures
from pathlib import Path

import numpy as np

from rptcal import __version__
from rptcal.cores import worker_pool
from rptcal.errors import InputError
from rptcal.io.atomic import atomic_write_text, ensure_can_write
from rptcal.io.tables import write_table
from rptcal.rig import load_rig
from rptcal.synth.experiments import LOG_FILES, TORQUESTEP_FILES, ExperimentPlan, run_experiments
from rptcal.synth.measurement import MeasurementModel
from rptcal.synth.rig_model import (
    ReferenceRig,
    true_drive_torque,
    true_dtc_error,
    true_friction,
)
from rptcal.synth.simulation import may_use_workers
from rptcal.synth.truth import ground_truth, plain, plant_text
from rptcal.synth.variation import vary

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


class _Inline(futures.Executor):
    """Runs each task at once in this thread (where the worker threads may not be waited for)."""

    def submit(self, fn, /, *args, **kwargs) -> futures.Future:
        future: futures.Future = futures.Future()
        future.set_result(fn(*args, **kwargs))
        return future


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
    # the line runs and, from their own stream, the four-quadrant runs (issue 16): the line runs
    # and every other dataset stay what they were for the same seed
    cfd_frame = cfd.cfd_result_set(np.random.default_rng(cfd_seed), model=cfd_model,
                                   four_quadrant=True)

    def sim_progress(done: int, total: int) -> None:
        if progress is not None:
            progress("simulate", done, total)

    logs, measured = run_experiments(rig, plan, measurement, log_seed, progress=sim_progress)

    truth = {
        "seed": seed,
        "generator": __version__,
        "rig_model": rig.to_truth(),
        **ground_truth(rig, plan),
        "cfd": plain(cfd.cfd_truth(model=cfd_model, frame=cfd_frame)),
        "measurement": plain(measured),
        "logs": {"cfd_runs.parquet": {"kind": "cfd", "rows": int(len(cfd_frame)),
                                      "channels": [str(c) for c in cfd_frame.columns]},
                 **{log.name: plain(log.info) for log in logs}},
        "plan": plan.to_dict(),
        "variation": variation,
    }
    text = json.dumps(plain(truth), indent=2, sort_keys=True, allow_nan=False) + "\n"

    written: list[str] = []

    def wrote(path: Path) -> None:
        written.append(str(path))
        if progress is not None:
            progress("write", len(written), len(paths))

    if before_write is not None:
        before_write()
    # the tables are independent files: the worker threads write them (pyarrow compresses
    # without the GIL) while this thread makes the plant file; they are reported in file order
    tables = [("cfd_runs.parquet", cfd_frame), *((log.name, log.frame) for log in logs)]
    pool = worker_pool() if may_use_workers() else _Inline()
    jobs = [pool.submit(write_table, frame, out / name, force=force) for name, frame in tables]
    try:
        plant = plant_text(rig, measured, seed)
        for (name, _), job in zip(tables, jobs, strict=True):
            job.result()
            wrote(out / name)
    except BaseException:
        for job in jobs:         # after an error no further file is started
            job.cancel()
        futures.wait(jobs)
        raise
    atomic_write_text(out / "rig.toml", load_rig(None).to_toml(), force=force)
    wrote(out / "rig.toml")
    atomic_write_text(out / "plant.toml", plant, force=force)
    wrote(out / "plant.toml")
    atomic_write_text(out / "truth.json", text, force=force)
    wrote(out / "truth.json")
    return {"files": written, "truth": json.loads(text)}

