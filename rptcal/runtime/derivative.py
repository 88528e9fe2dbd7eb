"""The causal speed derivative dω/dt of eq. (9): a filtered backward difference.

Eq. (9) needs the acceleration of each runner, which the emulator only knows through the measured
speed. The runtime differentiates the speed samples and smooths the result with two cascaded
first-order low-pass sections (a critically damped second-order filter), each of time constant
T_f/2 and discretised exactly for the sample time Δt::

    r_k = (ω_k − ω_(k−1))/Δt
    s_k = a·s_(k−1) + (1 − a)·r_k
    d_k = a·d_(k−1) + (1 − a)·s_k,          a = exp(−Δt/(T_f/2))

(T_f = 0 gives the plain backward difference). It is causal and its gain never exceeds that of
the exact derivative (|D(e^{iθ})| ≤ |θ|/Δt: each section has a gain ≤ 1), so the inertia
correction (J_b − J_a)·dω/dt can never over-compensate and destabilise the emulated drivetrain (the
loop gain is at most (J_b − J_a)/J_b < 1). Its delay is

    delay = Δt·(2a/(1 − a) + ½) ≈ T_f            (low-frequency group delay)

e.g. 19.5 ms for T_f = 20 ms at Δt = 1 ms: the backward difference contributes Δt/2, each section
a·Δt/(1 − a). A ramp of slope c is followed with the constant lag ``delay`` and the estimate
converges to c exactly. The second section matters with an encoder: the speed from counts per
sample jumps by one count per sample (2π/4096/1 ms = 1.53 rad/s for 1024 pulses/rev), whose
derivative is a train of ±1500 rad/s² spikes; one section of 20 ms leaves about 30 rad/s² RMS of it,
two sections of 10 ms about 4 rad/s². The scenario option ``plant.derivative_filter`` sets T_f.
"""

from __future__ import annotations

import math

from rptcal.errors import InputError
from rptcal.integrator import kernel

__all__ = ["filter_coefficient", "filter_delay", "filtered_derivative"]


def filter_coefficient(dt: float, time_constant: float) -> float:
    """The pole ``a = exp(−Δt/(T_f/2))`` of each of the two sections of the derivative filter.

    Parameters
    ----------
    dt : float
        Sample time Δt, > 0 [s].
    time_constant : float
        Filter time constant T_f, ≥ 0 (0: no filtering) [s].

    Returns
    -------
    float
        a ∈ [0, 1) [-].
    """
    if not (dt > 0.0 and math.isfinite(dt)):
        raise InputError(f"derivative filter: dt = {dt!r} must be a positive number of seconds")
    if not (time_constant >= 0.0 and math.isfinite(time_constant)):
        raise InputError(f"derivative filter: time constant = {time_constant!r} must be ≥ 0 s")
    return math.exp(-2.0 * dt / time_constant) if time_constant > 0.0 else 0.0


def filter_delay(dt: float, time_constant: float) -> float:
    """The low-frequency group delay of the derivative estimate, ``Δt·(2a/(1 − a) + ½)`` [s].

    Parameters
    ----------
    dt : float
        Sample time [s].
    time_constant : float
        Filter time constant T_f [s].

    Returns
    -------
    float
        Delay [s].
    """
    a = filter_coefficient(dt, time_constant)
    return dt * (2.0 * a / (1.0 - a) + 0.5)


@kernel
def filtered_derivative(s_prev, d_prev, omega, omega_prev, dt, a):
    """One step of the filtered backward difference (two first-order sections).

    Parameters
    ----------
    s_prev : float
        Previous output of the first section [rad/s²].
    d_prev : float
        Previous estimate (output of the second section) [rad/s²].
    omega : float
        Speed sample now [rad/s].
    omega_prev : float
        Previous speed sample [rad/s].
    dt : float
        Sample time [s].
    a : float
        Pole of each section, from :func:`filter_coefficient` [-].

    Returns
    -------
    (float, float)
        The first section's output and the dω/dt estimate [rad/s²].
    """
    s = a * s_prev + (1.0 - a) * (omega - omega_prev) / dt
    return s, a * d_prev + (1.0 - a) * s
