"""The emulator runtime (SPEC §6): the per-step model of the HIL emulator and its closed-loop tests.

One module per concept, every per-step function a *kernel* (:func:`rptcal.integrator.kernel`:
compiled with numba when it is installed, plain Python otherwise — one code path):

* :mod:`~rptcal.runtime.rpt` — QSS RPT model, λ, ζ → C_h, η → h, τ_h (eq. 1–3);
* :mod:`~rptcal.runtime.conduit` — conduit losses (eq. 4–6), water column or quasi-static flow;
* :mod:`~rptcal.runtime.derivative` — the causal dω/dt filter;
* :mod:`~rptcal.runtime.correction` — eq. (9) and the DTC calibration;
* :mod:`~rptcal.runtime.safety` — limits and faults;
* :mod:`~rptcal.runtime.emulator` — :class:`Emulator`, the step API;
* :mod:`~rptcal.runtime.batch` — :class:`EmulatorBatch` (N emulators per kernel call) and the
  batched closed loop of sweeps;
* :mod:`~rptcal.runtime.plant` — emulator-rig plant and hydraulic-setup reference model (kernels);
  :mod:`~rptcal.runtime.plant_params` — their parameter objects; :mod:`~rptcal.runtime.plant_layout`
  — their slots in the closed-loop buffers and the packers;
* :mod:`~rptcal.runtime.scenario`, :mod:`~rptcal.runtime.simulate`, :mod:`~rptcal.runtime.run` —
  ``rptcal emulate``: scenario files, the closed loop offline, its result;
* :mod:`~rptcal.runtime.lookup` — flat parameter buffers and table lookups of the kernels.
"""

from __future__ import annotations

from rptcal.runtime.batch import EmulatorBatch
from rptcal.runtime.conduit import HydraulicSystem
from rptcal.runtime.emulator import Emulator, EmulatorOptions, EmulatorParams, EmulatorState
from rptcal.runtime.plant_params import EmulatorRig, HydraulicSetup, SpeedController
from rptcal.runtime.run import Run
from rptcal.runtime.safety import FAULT_LAMBDA, FAULT_NONFINITE, FAULT_OVERSPEED, fault_names
from rptcal.runtime.scenario import PlantOptions, ProfilePoint, Scenario, load_scenario
from rptcal.runtime.simulate import simulate

__all__ = [
    "Emulator",
    "EmulatorOptions",
    "EmulatorParams",
    "EmulatorState",
    "EmulatorBatch",
    "HydraulicSystem",
    "EmulatorRig",
    "HydraulicSetup",
    "SpeedController",
    "Scenario",
    "ProfilePoint",
    "PlantOptions",
    "load_scenario",
    "simulate",
    "Run",
    "FAULT_NONFINITE",
    "FAULT_OVERSPEED",
    "FAULT_LAMBDA",
    "fault_names",
]
