"""Friction of a drivetrain: eq. (10), friction tables, and their identification from speed plateaus.

Two friction models, both callables ``tau_f = model(omega)`` that accept a float (fast scalar path
for the 1 ms emulator loop) or an array (vectorised), in :mod:`rptcal.friction.models`:

* :class:`LinearFriction` — eq. (10) of the paper, ``tau_f = alpha·omega + sign(omega)·beta``
  (the hydraulic setup, Table 2);
* :class:`FrictionTable` — a 1-D table with linear inter- and extrapolation (the emulator setup:
  one table per machine, and the drivetrain table, their sum, from :func:`drivetrain_table`).

Identification (SPEC §4.2, paper §4.1), in :mod:`rptcal.friction.fit`: :func:`friction_plateaus`
finds the steady part of each speed step of a friction staircase and its mean speed and torque
(:func:`friction_plateau_means`: the means only);
:func:`fit_linear_friction` fits eq. (10) to the plateau means; :func:`table_from_plateaus` makes
the table breakpoints. The emulator drivetrain (IM + AF-PMSM) and its eq. (10) fit with α, β ≥ 0
are resolved in one place, :func:`drivetrain_friction` (:mod:`rptcal.friction.drivetrain`), and
:func:`step_inertia` (:mod:`rptcal.friction.step_inertia`) finds a machine's inertia from the
speed steps of its staircase.

Sign convention (SPEC §1): τ_f is positive when it brakes, i.e. it has the sign of ω.
"""

from __future__ import annotations

# bound now: the submodule of the same name would shadow a name looked up lazily
from rptcal.friction.step_inertia import StepInertia, step_inertia
from rptcal.lazy import lazy_exports

#: name → the module that defines it (imported when the name is first asked for).
_EXPORTS = {
    "DrivetrainFit": "rptcal.friction.drivetrain",
    "DrivetrainFitError": "rptcal.friction.drivetrain",
    "DrivetrainFriction": "rptcal.friction.drivetrain",
    "drivetrain_friction": "rptcal.friction.drivetrain",
    "drivetrain_table": "rptcal.friction.drivetrain",
    "ROBUST_LOSSES": "rptcal.friction.fit",
    "FrictionFit": "rptcal.friction.fit",
    "FrictionPlateaus": "rptcal.friction.fit",
    "fit_linear_friction": "rptcal.friction.fit",
    "friction_plateaus": "rptcal.friction.fit",
    "friction_plateau_means": "rptcal.friction.fit",
    "table_from_plateaus": "rptcal.friction.fit",
    "FrictionTable": "rptcal.friction.models",
    "LinearFriction": "rptcal.friction.models",
    "friction_torque": "rptcal.friction.models",
}


__all__ = [
    "ROBUST_LOSSES",
    "friction_torque",
    "LinearFriction",
    "FrictionTable",
    "drivetrain_table",
    "DrivetrainFit",
    "DrivetrainFitError",
    "DrivetrainFriction",
    "drivetrain_friction",
    "FrictionPlateaus",
    "friction_plateaus",
    "friction_plateau_means",
    "FrictionFit",
    "fit_linear_friction",
    "table_from_plateaus",
    "StepInertia",
    "step_inertia",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, lambda: globals())
