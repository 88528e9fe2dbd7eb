"""Direct torque control (DTC) calibration: the drive's torque error map and its inverse.

The ABB drives of the emulator convert a torque setpoint τ̂ into switching states with DTC, whose
torque estimator is imperfect: the shaft torque read by the torque sensor is
``τ = τ̂ + ε(τ̂, ω)`` with an error ε that depends on the setpoint and the speed (paper §4.2,
Fig. 8). A DTC-map test holds a grid of speeds with the AF-PMSM and sends a staircase of setpoints
at each; the calibration

1. finds the steady segments of such a log (one setpoint at one held speed, the drive's transient
   after each step dropped) and takes robust means of (ω, τ̂, τ) per segment — the step detector
   of :mod:`rptcal.plateaus` (:func:`steady_segments`, re-exported here);
2. clusters the segment means onto the grid of held speeds and the grid of setpoints and forms the
   measured error map ε = τ − τ̂ (:func:`build_error_map`, :mod:`rptcal.dtc.map`);
3. inverts the response per speed into a calibration table that maps the desired torque and ω to
   the setpoint τ̂* the drive must receive (:func:`invert_error_map`,
   :mod:`rptcal.dtc.inversion`), for the desired torque being the shaft (sensor) torque τ or the
   air-gap torque τ + τ_f,IM(ω) (SPEC §4.3);
4. estimates the calibrated error by cross-validation, leaving one setpoint out
   (:func:`fit_dtc` does 2–4, :mod:`rptcal.dtc.crossval`).

The runtime objects :class:`DTCCalibration` (desired torque, ω → τ̂*) and :class:`DTCErrorMap`
(τ̂, ω → ε, the drive's response for the emulator's plant model) are 2-D tables with linear
inter- AND extrapolation in both axes and a scalar ``__call__`` fast enough for a 1 ms loop
(:mod:`rptcal.dtc.lookup`). :func:`identify_drive_lag` (:mod:`rptcal.dtc.lag`) finds the drive's
torque lag from the setpoint steps of the same log.

Signs follow SPEC §1: τ̂ and τ are positive when they drive the runner; ω > 0 in the runner's own
direction. A segment *motors* when τ̂·ω ≥ 0 and *generates* otherwise.
"""

from __future__ import annotations

from rptcal.lazy import lazy_exports

#: name → the module that defines it (imported when the name is first asked for).
_EXPORTS = {
    "REFERENCES": "rptcal.conventions",
    "DTCFit": "rptcal.dtc.crossval",
    "fit_dtc": "rptcal.dtc.crossval",
    "invert_error_map": "rptcal.dtc.inversion",
    "DriveLag": "rptcal.dtc.lag",
    "identify_drive_lag": "rptcal.dtc.lag",
    "DTCCalibration": "rptcal.dtc.lookup",
    "DTCErrorMap": "rptcal.dtc.lookup",
    "MeasuredErrorMap": "rptcal.dtc.map",
    "build_error_map": "rptcal.dtc.map",
    "cluster_values": "rptcal.dtc.map",
    "interp_linear": "rptcal.dtc.map",
    "torque_error": "rptcal.dtc.map",
    "DEFAULT_OMEGA_TOL": "rptcal.plateaus.steps",
    "DEFAULT_SETTLE": "rptcal.plateaus.steps",
    "DEFAULT_TAU_TOL": "rptcal.plateaus.steps",
    "SteadySegments": "rptcal.plateaus.steps",
    "concat_segments": "rptcal.plateaus.steps",
    "steady_segments": "rptcal.plateaus.steps",
}


__all__ = [
    "DEFAULT_SETTLE",
    "DEFAULT_OMEGA_TOL",
    "DEFAULT_TAU_TOL",
    "REFERENCES",
    "SteadySegments",
    "MeasuredErrorMap",
    "DTCFit",
    "DTCCalibration",
    "DTCErrorMap",
    "interp_linear",
    "cluster_values",
    "torque_error",
    "steady_segments",
    "concat_segments",
    "build_error_map",
    "invert_error_map",
    "fit_dtc",
    "DriveLag",
    "identify_drive_lag",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, lambda: globals())
