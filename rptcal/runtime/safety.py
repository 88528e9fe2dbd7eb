"""The emulator's safety layer (SPEC §6): what it never sends, and what it does on a fault.

Every setpoint the emulator returns is finite and within the drive limits of the rig file
(``[limits]``: ``torque_max`` on |τ̂*| and ``torque_rate_max`` on its rate of change). Three
conditions trip it:

``FAULT_NONFINITE`` (1)
    a measured speed, or an intermediate result (Q, τ_h, τ_r, τ̂*), is NaN or infinite;
``FAULT_OVERSPEED`` (2)
    a measured |ω| exceeds ``omega_max``;
``FAULT_LAMBDA`` (4)
    the operating point (λ1, λ2, ζ) stays outside the stability limits of the tables for longer
    than ``lambda_fault_time`` (while outside, and before that time, the lookups hold the
    boundary values, see :mod:`rptcal.runtime.rpt`).

On a trip the fault is latched (the codes of every condition seen are OR-ed) until the emulator is
reset: it holds the last valid setpoint and ramps it to zero torque at the fault ramp rate (never
faster than ``torque_rate_max``); the fault code is part of every step's output. A step whose input
is not finite leaves the model's state (flow, filters) untouched, so no NaN enters it.

Kernels (:func:`rptcal.integrator.kernel`) on floats.
"""

from __future__ import annotations

import math

from rptcal.integrator import kernel

__all__ = [
    "FAULT_NONFINITE",
    "FAULT_OVERSPEED",
    "FAULT_LAMBDA",
    "FAULT_NAMES",
    "fault_names",
    "input_fault",
    "limit_setpoint",
    "ramp_to_zero",
]

FAULT_NONFINITE = 1
FAULT_OVERSPEED = 2
FAULT_LAMBDA = 4
#: Name of each fault bit.
FAULT_NAMES = {FAULT_NONFINITE: "non-finite value", FAULT_OVERSPEED: "overspeed",
               FAULT_LAMBDA: "outside the stability limits"}


def fault_names(code: int) -> list[str]:
    """The conditions in a fault code, e.g. ``[\"overspeed\"]``; empty for 0."""
    return [name for bit, name in FAULT_NAMES.items() if int(code) & bit]


@kernel
def input_fault(omega1, omega2, omega_max):
    """Fault bits of the measured speeds: non-finite, or |ω| above ``omega_max``.

    Parameters
    ----------
    omega1, omega2 : float
        Measured speeds [rad/s].
    omega_max : float
        Trip speed [rad/s].

    Returns
    -------
    int
        0, FAULT_NONFINITE or FAULT_OVERSPEED.
    """
    if not (math.isfinite(omega1) and math.isfinite(omega2)):
        return FAULT_NONFINITE
    if abs(omega1) > omega_max or abs(omega2) > omega_max:
        return FAULT_OVERSPEED
    return 0


@kernel
def limit_setpoint(tau, last, tau_max, step_max):
    """Clamp a setpoint to ±``tau_max`` and its change from ``last`` to ±``step_max``.

    Parameters
    ----------
    tau : float
        Wanted setpoint (finite) [N·m].
    last : float
        Setpoint of the previous step [N·m].
    tau_max : float
        |τ̂*| limit [N·m].
    step_max : float
        Largest change per step, ``torque_rate_max·Δt`` [N·m].

    Returns
    -------
    float
        The setpoint to send [N·m].
    """
    if tau > tau_max:
        tau = tau_max
    elif tau < -tau_max:
        tau = -tau_max
    if tau > last + step_max:
        tau = last + step_max
    elif tau < last - step_max:
        tau = last - step_max
    return tau


@kernel
def ramp_to_zero(last, step):
    """Move the held setpoint ``last`` towards zero by at most ``step`` [N·m]."""
    if last > step:
        return last - step
    if last < -step:
        return last + step
    return 0.0
