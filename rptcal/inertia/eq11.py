"""Eq. (11): a drivetrain's inertia from the friction integral of a free deceleration.

With no hydraulic or machine torque, eq. (7) reduces to ``J·dω/dt = −τ_f(ω)``; its integral from
``T0`` to ``T`` gives ``J·[ω(T0) − ω(T)] = ∫ τ_f(ω(t)) dt``. The coast-down analysis
(:mod:`rptcal.inertia.coastdown`) finds ``T0`` and ``T``; the emulator's run summary applies the
same equation to a whole run (:mod:`rptcal.runtime.run`), which is why it is a module of its own:
the summary imports it without the coast-down detection and fits.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rptcal.errors import ComputationError

if TYPE_CHECKING:
    from rptcal.inertia.signals import FrictionModel

__all__ = ["inertia_eq11"]


def inertia_eq11(t, omega, friction: FrictionModel, T0: float, T: float, *,
                 omega_T0: float | None = None, omega_T: float | None = None
                 ) -> tuple[float, float]:
    """Inertia by eq. (11): ``J = ∫_{T0}^{T} τ_f(ω) dt / (ω(T0) − ω(T))``.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    omega : array_like
        Speed during the free deceleration (smoothed if noisy) [rad/s].
    friction : callable
        ``tau_f = friction(omega)`` for arrays, positive braking [N·m].
    T0, T : float
        Start and end of the free deceleration, ``T0 < T`` [s].
    omega_T0, omega_T : float or None
        Speed at ``T0`` and ``T``; interpolated from ``omega`` when not given [rad/s].

    Returns
    -------
    J : float
        Inertia [kg·m²].
    integral : float
        ``∫ τ_f dt`` (trapezoidal rule) [N·m·s].

    Raises
    ------
    ComputationError
        ``T <= T0``, or the speed did not fall (``ω(T0) <= ω(T)``).

    Examples
    --------
    A linear coast-down under constant friction β: ω = ω0 − β·t/J.

    >>> t = np.linspace(0.0, 10.0, 1001)
    >>> J, _ = inertia_eq11(t, 100.0 - 2.0 * t / 0.5, lambda w: 2.0 + 0.0 * w, 0.0, 10.0)
    >>> round(J, 9)
    0.5
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    if not T > T0:
        raise ComputationError(f"eq. (11): end T={T:.6g} s is not after the start T0={T0:.6g} s")
    inside = (t > T0) & (t < T)
    w0 = float(np.interp(T0, t, w)) if omega_T0 is None else float(omega_T0)
    w1 = float(np.interp(T, t, w)) if omega_T is None else float(omega_T)
    tt = np.concatenate(([T0], t[inside], [T]))
    ww = np.concatenate(([w0], w[inside], [w1]))
    integral = float(np.trapezoid(np.asarray(friction(ww), dtype=float), tt))
    if not w0 > w1:
        raise ComputationError(f"eq. (11): the speed did not fall between T0 and T "
                               f"({w0:.4g} → {w1:.4g} rad/s)")
    return integral / (w0 - w1), integral
