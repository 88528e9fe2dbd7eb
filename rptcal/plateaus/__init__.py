"""Plateau (steady segment) detection in rig logs and robust per-plateau statistics.

A *plateau* is a stretch of a log during which one or more signals are held constant: the speed
steps of a friction characterisation (SPEC §3.3, paper §4.1) or the (speed, torque-setpoint) cells
of a DTC map (paper §4.2). This package is the one place that finds them, with two front ends
over the same signal helpers:

* the block detector (:mod:`rptcal.plateaus.blocks`): :func:`find_plateaus` finds the steady part
  of each plateau from the steadiness of the signals themselves (block means, Hampel filter,
  running range against a tolerance estimated from the noise); :func:`find_plateaus_with_stats`
  also gives an outlier-resistant mean and spread of each signal over them — the friction
  staircases of ``fit-friction``;
* the step detector (:mod:`rptcal.plateaus.steps`): :func:`steady_segments` cuts a log at the
  steps of a setpoint channel, at arrivals at a new speed hold and at gaps, drops the settling
  time and the speed changes, and takes robust means of (ω, τ̂, τ) per segment — the DTC maps of
  ``calibrate-dtc``.

Both use the helpers of :mod:`rptcal.plateaus.filters` (:func:`resolution`, the running median of
5 :func:`running_median5` and :func:`despike`, :func:`runs`, :func:`window_ok`, also used by the
step methods of :mod:`rptcal.friction` and :mod:`rptcal.inertia`). :func:`plateau_stats` and
:func:`robust_mean` (:mod:`rptcal.plateaus.stats`) give the robust statistics of any other
signal over plateaus: the robust centre is the median, the robust scale the larger of
1.4826·MAD and (q99 − q1)/4.653; values farther than ``reject`` scales from the centre are
outliers.
"""

from __future__ import annotations

from rptcal.plateaus.blocks import Plateau, find_plateaus, find_plateaus_with_stats
from rptcal.plateaus.blocks import _block_sums as _block_sums  # (tests import it)
from rptcal.plateaus.filters import (
    GAP_DEFAULT,
    as_samples,
    despike,
    resolution,
    running_median5,
    running_range,
    runs,
    window_ok,
)
from rptcal.plateaus.stats import PlateauStats, plateau_stats, robust_mean
from rptcal.plateaus.steps import (
    DEFAULT_OMEGA_TOL,
    DEFAULT_SETTLE,
    DEFAULT_TAU_TOL,
    SteadySegments,
    concat_segments,
    dropped_text,
    steady_segments,
)

#: The former private names of the filters (tests import them).
_running_median5 = running_median5
_running_range = running_range

__all__ = ["Plateau", "PlateauStats", "find_plateaus", "find_plateaus_with_stats",
           "plateau_stats", "robust_mean", "resolution", "despike", "as_samples", "GAP_DEFAULT",
           "window_ok", "runs", "running_median5", "running_range",
           "DEFAULT_SETTLE", "DEFAULT_OMEGA_TOL", "DEFAULT_TAU_TOL", "SteadySegments",
           "concat_segments", "dropped_text", "steady_segments"]
