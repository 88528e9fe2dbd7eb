"""Friction of a drivetrain: eq. (10), friction tables, and their identification from speed plateaus.

Two friction models, both callables ``tau_f = model(omega)`` that accept a float (fast scalar path
for the 1 ms emulator loop) or an array (vectorised), in :mod:`rptcal.friction.models`:

* :class:`LinearFriction` — eq. (10) of the paper, ``tau_f = alpha·omega + sign(omega)·beta``
  (the hydraulic setup, Table 2);
* :class:`FrictionTable` — a 1-D table with linear inter- and extrapolation (the emulator setup:
  one table per machine, and the drivetrain table, their sum, from :func:`drivetrain_table`).

Identification (SPEC §4.2, paper §4.1), in :mod:`rptcal.friction.fit`: :func:`friction_plateaus`
finds the steady part of each speed step of a friction staircase and its mean speed and torque;
:func:`fit_linear_friction` fits eq. (10) to the plateau means; :func:`table_from_plateaus` makes
the table breakpoints. The emulator drivetrain (IM + AF-PMSM) and its eq. (10) fit with α, β ≥ 0
are resolved in one place, :func:`drivetrain_friction` (:mod:`rptcal.friction.drivetrain`), and
:func:`step_inertia` (:mod:`rptcal.friction.step_inertia`) finds a machine's inertia from the
speed steps of its staircase.

Sign convention (SPEC §1): τ_f is positive when it brakes, i.e. it has the sign of ω.
"""

from __future__ import annotations

from rptcal.friction.drivetrain import (
    DrivetrainFit,
    DrivetrainFitError,
    DrivetrainFriction,
    drivetrain_friction,
    drivetrain_table,
)
from rptcal.friction.fit import (
    ROBUST_LOSSES,
    FrictionFit,
    FrictionPlateaus,
    fit_linear_friction,
    friction_plateaus,
    table_from_plateaus,
)
from rptcal.friction.models import FrictionTable, LinearFriction, friction_torque
from rptcal.friction.step_inertia import StepInertia, step_inertia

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
    "FrictionFit",
    "fit_linear_friction",
    "table_from_plateaus",
    "StepInertia",
    "step_inertia",
]
