"""The one fixed-step integrator of rptcal.

Every time-stepping model (the emulator's plant, the hydraulic-setup reference model, the synthetic
reference rig) advances its state with :func:`rk4_step`, so that no two copies of a loop drift apart.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Derivative = Callable[[float, np.ndarray], np.ndarray]


def rk4_step(f: Derivative, t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """Advance ``dx/dt = f(t, x)`` by one classical Runge–Kutta step.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> dx/dt`` with ``x`` a 1-D float array [state units / s].
    t : float
        Time at the start of the step [s].
    x : numpy.ndarray
        State at ``t`` [state units].
    dt : float
        Step [s].

    Returns
    -------
    numpy.ndarray
        State at ``t + dt`` [state units].
    """
    k1 = f(t, x)
    k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1)
    k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def integrate(f: Derivative, x0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Integrate ``dx/dt = f(t, x)`` on the time grid ``t`` with :func:`rk4_step`.

    Parameters
    ----------
    f : callable
        ``f(t, x) -> dx/dt``.
    x0 : numpy.ndarray
        Initial state at ``t[0]``.
    t : numpy.ndarray
        Strictly increasing time grid [s].

    Returns
    -------
    numpy.ndarray
        States, shape ``(len(t), len(x0))``.
    """
    x = np.asarray(x0, dtype=float).copy()
    out = np.empty((len(t), x.size))
    out[0] = x
    for i in range(1, len(t)):
        x = rk4_step(f, float(t[i - 1]), x, float(t[i] - t[i - 1]))
        out[i] = x
    return out
