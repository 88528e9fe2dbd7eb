"""Scenario sweeps (SPEC §7.3): a grid or a Monte-Carlo set of closed-loop emulations.

A sweep file (TOML, see ``docs/formats.md``)::

    bundle = "../build/bundles/calib-v0003.h5"   # relative to the sweep file, or absolute
    scenario = "scenarios/pump.toml"             # or a list: one more grid dimension
    plant = "../datasets/plant.toml"             # optional: the emulator rig (emulate --plant)

    [grid]                                       # scenario keys, dotted for tables
    "pmsm1.kp" = [5.0, 10.0, 20.0]
    "pmsm1.ki" = [100.0, 200.0]
    fallhead = [4.0, 5.0]

    [monte_carlo]                                # the bundle's parameters from their uncertainties
    n = 200
    seed = 1
    dtc_residual = 1.0                           # DTC bias, in units of calibrated_rmse [-]
    [monte_carlo.std]                            # optional overrides of the bundle's uncertainties
    J_a = 0.005                                  # [kg·m²], one value or [runner1, runner2]

Runs are the cartesian product scenario × grid × Monte-Carlo draw (the draw innermost, the last
grid key fastest); every grid point gets the same draws. A draw changes only the emulator's
parameters (:class:`rptcal.runtime.emulator.EmulatorParams`: J_a, J_b, τ_fa's α and β, a bias of
the DTC table); the plant (a plant file, else the bundle's nominal rig) and the hydraulic setup
the emulation must follow (the plant file's, else the bundle's nominal J_a, τ_fa) stay the truth.

The package: :mod:`~rptcal.sweep.file` (the sweep file, its checks and the scenario of each grid
point), :mod:`~rptcal.sweep.specs` (the runs and the Monte-Carlo draws),
:mod:`~rptcal.sweep.execute` (one run, the pool, Dask) and :mod:`~rptcal.sweep.table` (the sweep
table).
"""

from __future__ import annotations

from rptcal.sweep.execute import run_one, run_sweep
from rptcal.sweep.file import (
    INPUT_PREFIX,
    MAX_RUNS,
    MC_KEYS,
    MC_PARAMETERS,
    SWEEP_KEYS,
    Sweep,
    load_sweep,
    scenario_keys,
    sweep_from_dict,
)
from rptcal.sweep.specs import check_bundle, run_specs
from rptcal.sweep.table import flatten_summary, rows_frame

__all__ = ["SWEEP_KEYS", "MC_KEYS", "MC_PARAMETERS", "Sweep", "load_sweep", "sweep_from_dict",
           "scenario_keys", "check_bundle", "run_specs", "run_one", "run_sweep", "rows_frame",
           "flatten_summary", "INPUT_PREFIX", "MAX_RUNS"]
