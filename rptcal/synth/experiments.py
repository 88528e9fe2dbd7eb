"""The tests of the synthetic reference rig, simulated and measured: every log of ``rptcal synth``.

One module per kind of test plans its logs (:class:`~rptcal.synth.logspec.LogSpec`):

* :mod:`~rptcal.synth.staircases` — the friction staircases ``friction_*`` (§4.1);
* :mod:`~rptcal.synth.coastdowns` — the coast-downs ``coastdown_*`` (eq. 11);
* :mod:`~rptcal.synth.dtc_map` — the DTC map ``dtc_map`` (§4.2);
* :mod:`~rptcal.synth.torque_steps` — the torque steps ``torquestep_*`` (second inertia method);

from the plan (:mod:`~rptcal.synth.plan`), the reference programs (:mod:`~rptcal.synth.program`)
and the drivetrains (:mod:`~rptcal.synth.drivetrain`). :func:`run_experiments` simulates them
(:mod:`~rptcal.synth.simulation`) and measures them (:mod:`~rptcal.synth.measured_log`) with
the random streams of a seed. The names of those modules are importable from here as well.
"""

from __future__ import annotations

import numpy as np

from rptcal.cores import worker_pool
from rptcal.errors import ComputationError
from rptcal.synth.coastdowns import coastdown_logs
from rptcal.synth.drivetrain import DrivetrainRun, emulator_run, hydraulic_run, sensor_torque
from rptcal.synth.dtc_map import dtc_log
from rptcal.synth.logspec import LogSpec
from rptcal.synth.measured_log import MeasuredLog, measure_log
from rptcal.synth.measurement import MeasurementModel
from rptcal.synth.plan import RELEASE_STYLES, ExperimentPlan
from rptcal.synth.program import Program
from rptcal.synth.rig_model import ReferenceRig
from rptcal.synth.simulation import ProgressFn, SimulationResult, may_use_workers, simulate
from rptcal.synth.staircases import friction_logs
from rptcal.synth.torque_steps import torquestep_logs

__all__ = [
    "ExperimentPlan",
    "Program",
    "DrivetrainRun",
    "SimulationResult",
    "LogSpec",
    "MeasuredLog",
    "simulate",
    "plan_logs",
    "measure_log",
    "run_experiments",
    "LOG_FILES",
    "TORQUESTEP_FILES",
    "RELEASE_STYLES",
    "torquestep_logs",
    "emulator_run",
    "hydraulic_run",
    "sensor_torque",
]

# the names these had when they lived here
_friction_logs = friction_logs
_coastdown_logs = coastdown_logs
_dtc_log = dtc_log

#: The time-series logs written by ``rptcal synth``, in the order they are simulated.
LOG_FILES = (
    "friction_hydraulic.parquet",
    "friction_emulator_im.parquet",
    "friction_emulator_pmsm.parquet",
    "coastdown_hydraulic_1.parquet",
    "coastdown_hydraulic_2.parquet",
    "coastdown_hydraulic_3.parquet",
    "coastdown_emulator_1.parquet",
    "coastdown_emulator_2.parquet",
    "coastdown_emulator_3.parquet",
    "dtc_map.parquet",
)

#: The torque-step acceleration tests (the second inertia method), simulated apart from the
#: logs of :data:`LOG_FILES` so that those stay what they were before the tests existed.
TORQUESTEP_FILES = ("torquestep_hydraulic.parquet", "torquestep_emulator.parquet")

def _side_by_side(specs: list[LogSpec]) -> tuple[list[DrivetrainRun], list[list[int]]]:
    """The runs of the logs as one simulation's columns, and each log's columns."""
    runs: list[DrivetrainRun] = []
    columns = []
    for spec in specs:
        columns.append(list(range(len(runs), len(runs) + len(spec.runs))))
        runs.extend(spec.runs)
    return runs, columns


def plan_logs(rig: ReferenceRig, plan: ExperimentPlan, dt: float) -> list[LogSpec]:
    """Every time-series log of the synthetic datasets, in the order of :data:`LOG_FILES`."""
    logs = [*friction_logs(rig, plan, dt), *coastdown_logs(rig, plan, dt), dtc_log(rig, plan, dt)]
    if tuple(spec.name for spec in logs) != LOG_FILES:  # pragma: no cover - internal invariant
        raise ComputationError("synthetic rig: the planned logs do not match LOG_FILES")
    return logs


def run_experiments(rig: ReferenceRig, plan: ExperimentPlan, model: MeasurementModel,
                    seed: np.random.SeedSequence, progress: ProgressFn | None = None
                    ) -> tuple[list[MeasuredLog], dict]:
    """Simulate and measure every log of the synthetic datasets.

    Parameters
    ----------
    rig : ReferenceRig
        True physics.
    plan : ExperimentPlan
        The tests.
    model : MeasurementModel
        The acquisition.
    seed : numpy.random.SeedSequence
        Root of every random stream (the same seed gives identical logs).
    progress : callable, optional
        ``progress(done, total)`` during the simulation (in samples).

    Returns
    -------
    logs : list of MeasuredLog
        In the order of :data:`LOG_FILES`, then :data:`TORQUESTEP_FILES`.
    measurement : dict
        ``truth.json["measurement"]`` (acquisition parameters, sensor offsets, outliers, gaps).

    Notes
    -----
    The logs of :data:`LOG_FILES` are simulated together and measured with the random streams
    they had before the torque-step tests were added; the torque-step tests are simulated
    apart, with streams spawned after those, so a seed's earlier logs are unchanged.
    """
    sim_seed, offset_seed, gap_seed, *log_seeds = seed.spawn(3 + len(LOG_FILES))
    step_sim_seed, step_gap_seed, *step_seeds = seed.spawn(2 + len(TORQUESTEP_FILES))
    dt = model.dt
    specs = plan_logs(rig, plan, dt)
    step_specs = torquestep_logs(rig, plan, dt)
    runs, columns = _side_by_side(specs)
    step_runs, step_columns = _side_by_side(step_specs)
    n_main = max(r.n_samples for r in runs)
    n_total = n_main + max(r.n_samples for r in step_runs)

    def main_progress(done: int, total: int) -> None:
        if progress is not None:
            progress(done, n_total)

    def step_progress(done: int, total: int) -> None:
        if progress is not None:
            progress(n_main + done, n_total)

    sim = simulate(runs, dt=dt, substeps=plan.substeps, stop_width=rig.stop_width,
                   torque_limit=plan.torque_limit, feedback_noise=plan.feedback_noise,
                   rng=np.random.default_rng(sim_seed), progress=main_progress)
    step_sim = simulate(step_runs, dt=dt, substeps=plan.substeps, stop_width=rig.stop_width,
                        torque_limit=plan.torque_limit, feedback_noise=plan.feedback_noise,
                        rng=np.random.default_rng(step_sim_seed), progress=step_progress)
    off_rng = np.random.default_rng(offset_seed)
    offsets = {setup: {f"runner{i}": round(float(off_rng.uniform(-model.torque_offset_max,
                                                                 model.torque_offset_max)), 6)
                       for i in (1, 2)} for setup in ("hydraulic", "emulator")}
    gap_rng = np.random.default_rng(gap_seed)
    with_gap = gap_rng.random(len(specs)) < 0.5
    if not with_gap.any():
        with_gap[int(gap_rng.integers(len(specs)))] = True
    step_gap = np.random.default_rng(step_gap_seed).random(len(step_specs)) < 0.5
    jobs = [(spec, sim, cols, s, g)
            for spec, cols, s, g in zip(specs, columns, log_seeds, with_gap, strict=True)]
    jobs += [(spec, step_sim, cols, s, g)
             for spec, cols, s, g in zip(step_specs, step_columns, step_seeds, step_gap,
                                         strict=True)]

    def measure(job) -> MeasuredLog:
        spec, result, cols, s, g = job
        return measure_log(spec, result, cols, offsets[spec.setup], model,
                           np.random.default_rng(s), bool(g), rig.stop_width)

    # each log has its own random stream: the worker threads measure them side by side
    logs = list(worker_pool().map(measure, jobs) if may_use_workers() else map(measure, jobs))
    measurement = {
        **model.to_dict(),
        "torque_offsets": offsets,
        "speed_feedback_noise": float(plan.feedback_noise),
        "outliers": {log.name: log.outliers for log in logs},
        "gaps": {log.name: log.gap for log in logs},
        "notes": ("t: nominal k*dt + jitter, 1 us resolution; omega: encoder count difference "
                  "over the nominal dt; tau: sensor + offset + white noise, 0.01 N*m "
                  "resolution; outliers are single-sample spikes added to tau; a gap is a run of "
                  "missing rows. Truth times (T0, plateaus, holds) are nominal times."),
    }
    return logs, measurement

