"""Rotational inertia from coast-down tests: eq. (11) and a trajectory fit as a cross-check.

A coast-down (SPEC §3.3, paper §4.1) brings a drivetrain to speed, removes the drive torque at
``T0`` and lets friction alone decelerate it, to standstill (hydraulic setup) or past
``omega_end`` = 35 rad/s (emulator setup, where the AF-PMSM's cogging torque would disturb the
end). With no hydraulic or machine torque, eq. (7) reduces to ``J·dω/dt = −τ_f(ω)`` and its
integral from ``T0`` to ``T`` is eq. (11)::

    J·[ω(T0) − ω(T)] = ∫_{T0}^{T} τ_f(ω(t)) dt

:func:`analyse_coastdown` finds ``T0`` and ``T``, evaluates eq. (11) with a given friction model
(:class:`rptcal.friction.LinearFriction` or :class:`rptcal.friction.FrictionTable`) and fits the
measured ``ω(t)`` with the simulated deceleration as a cross-check (``J_fit``).

The fit needs one simulation only: ``dω/dt = −τ_f(ω)/J`` is autonomous and scales with ``J``,
so every trajectory is ``ω(t) = W(s0 + (t − T0)/J)`` with ``W`` the deceleration of a unit inertia,
integrated once with :func:`rptcal.integrator.integrate`; the fit adjusts ``J`` and the start
``s0`` (i.e. ``ω(T0)``).

Modules: :mod:`~rptcal.inertia.signals` (smoothed speed, noise, deceleration ratio),
:mod:`~rptcal.inertia.release` (the coast-downs of a log, release ``T0`` and end ``T``),
:mod:`~rptcal.inertia.eq11` (eq. 11), :mod:`~rptcal.inertia.coastdown` (the analysis of a
coast-down),
:mod:`~rptcal.inertia.trajectory` (the unit-inertia deceleration and the fit ``J_fit``),
:mod:`~rptcal.inertia.gates` (the fit-quality gate), :mod:`~rptcal.inertia.torque_step`
(``J = Δτ/Δ(dω/dt)`` from torque steps) and :mod:`~rptcal.inertia.drive_residual` (the torque an
emulator drive still applies during a coast-down).
"""

from __future__ import annotations

# bound now: the submodule of the same name would shadow a name looked up lazily
from rptcal.inertia.drive_residual import DriveResidual, drive_residual
from rptcal.lazy import lazy_exports

#: name → the module that defines it (imported when the name is first asked for: the emulator's
#: run summary needs eq. (11) only, not the coast-down detection and fits).
_EXPORTS = {
    "Coastdown": "rptcal.inertia.coastdown",
    "analyse_coastdown": "rptcal.inertia.coastdown",
    "analyse_coastdowns": "rptcal.inertia.coastdown",
    "inertia_eq11": "rptcal.inertia.eq11",
    "J_DIFF_LIMITS": "rptcal.inertia.gates",
    "RMSE_RATIO_LIMITS": "rptcal.inertia.gates",
    "START_DEV_LIMITS": "rptcal.inertia.gates",
    "coastdown_quality": "rptcal.inertia.gates",
    "Release": "rptcal.inertia.release",
    "find_coastdowns": "rptcal.inertia.release",
    "find_end": "rptcal.inertia.release",
    "find_release": "rptcal.inertia.release",
    "FrictionModel": "rptcal.inertia.signals",
    "smooth_speed": "rptcal.inertia.signals",
    "TorqueStepInertia": "rptcal.inertia.torque_step",
    "torque_step_inertia": "rptcal.inertia.torque_step",
    "coastdown_trajectory": "rptcal.inertia.trajectory",
    "fit_coastdown": "rptcal.inertia.trajectory",
    "unit_trajectory": "rptcal.inertia.trajectory",
}

__all__ = [
    "Coastdown",
    "smooth_speed",
    "Release",
    "find_coastdowns",
    "find_release",
    "find_end",
    "inertia_eq11",
    "unit_trajectory",
    "fit_coastdown",
    "coastdown_trajectory",
    "analyse_coastdown",
    "analyse_coastdowns",
    "coastdown_quality",
    "RMSE_RATIO_LIMITS",
    "J_DIFF_LIMITS",
    "START_DEV_LIMITS",
    "TorqueStepInertia",
    "torque_step_inertia",
    "DriveResidual",
    "drive_residual",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, lambda: globals())
