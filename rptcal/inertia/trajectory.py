"""The trajectory fit of a coast-down: one simulated unit-inertia deceleration, scaled by J.

``dω/dt = −τ_f(ω)/J`` is autonomous and scales with ``J``, so every trajectory is
``ω(t) = W(s0 + (t − T0)/J)`` with ``W`` the deceleration of a unit inertia, integrated once with
:func:`rptcal.integrator.integrate` (:func:`unit_trajectory`); the fit adjusts ``J`` and the start
``s0`` (i.e. ``ω(T0)``, :func:`fit_coastdown`).
"""

from __future__ import annotations

import numpy as np

from rptcal.errors import ComputationError
from rptcal.inertia.signals import FrictionModel
from rptcal.integrator import integrate

__all__ = ["unit_trajectory", "coastdown_trajectory", "fit_coastdown"]


def unit_trajectory(friction: FrictionModel, omega_top: float, omega_bottom: float,
                    n_steps: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """Deceleration ``W(s)`` of a unit inertia, ``dW/ds = −τ_f(W)``, from ``omega_top`` down.

    Integrated with :func:`rptcal.integrator.integrate` (RK4) on a uniform grid long enough to
    reach ``omega_bottom``.

    Parameters
    ----------
    friction : callable
        ``tau_f = friction(omega)``, positive on ``[omega_bottom, omega_top]`` [N·m].
    omega_top : float
        Initial speed [rad/s].
    omega_bottom : float
        Lowest speed needed, ``0 < omega_bottom < omega_top`` [rad/s].
    n_steps : int
        Integration steps.

    Returns
    -------
    s : numpy.ndarray
        Scaled time ``t/J`` [s/(kg·m²)].
    W : numpy.ndarray
        Speed, strictly decreasing, ending at or below ``omega_bottom`` [rad/s].

    Raises
    ------
    ComputationError
        The friction is not positive over the speed range (the drivetrain would not decelerate).
    """
    grid = np.linspace(omega_bottom, omega_top, 2001)
    tf = np.asarray(friction(grid), dtype=float)
    if not (np.isfinite(tf).all() and tf.min() > 0.0):
        bad = grid[np.argmin(np.where(np.isfinite(tf), tf, -np.inf))]
        raise ComputationError(f"the friction model is not positive at {bad:.4g} rad/s "
                               f"({omega_bottom:.4g}..{omega_top:.4g} rad/s needed): "
                               "the drivetrain would not decelerate")
    s_total = float(np.trapezoid(1.0 / tf, grid))
    s = np.linspace(0.0, 1.05 * s_total, n_steps + 1)

    def rhs(_s: float, x: np.ndarray) -> np.ndarray:
        return np.array([-friction(float(x[0]))])

    W = integrate(rhs, np.array([omega_top]), s)[:, 0]
    below = np.flatnonzero(W <= omega_bottom)
    end = int(below[0]) + 1 if below.size else W.size
    s, W = s[:end], W[:end]
    if not np.all(np.diff(W) < 0.0):
        raise ComputationError("the simulated coast-down is not strictly decreasing")
    return s, W


def _w_of_s(s_grid: np.ndarray, W: np.ndarray, s: np.ndarray) -> np.ndarray:
    return np.interp(s, s_grid, W)


def _s_of_w(s_grid: np.ndarray, W: np.ndarray, w: float) -> float:
    return float(np.interp(w, W[::-1], s_grid[::-1]))


def coastdown_trajectory(t, friction: FrictionModel, J: float, omega0: float, T0: float
                         ) -> np.ndarray:
    """Simulated free deceleration ``J·dω/dt = −τ_f(ω)`` from ``omega0`` at ``T0``.

    Parameters
    ----------
    t : array_like
        Times at which the speed is wanted, ``>= T0`` [s].
    friction : callable
        Friction model [N·m].
    J : float
        Inertia [kg·m²].
    omega0 : float
        Speed at ``T0`` [rad/s].
    T0 : float
        Start [s].

    Returns
    -------
    numpy.ndarray
        Speed at ``t``; constant at the lowest simulated speed after it is reached [rad/s].
    """
    t = np.asarray(t, dtype=float)
    s_grid, W = unit_trajectory(friction, omega0, max(1e-3, 0.01 * omega0))
    return _w_of_s(s_grid, W, (t - T0) / J)


def fit_coastdown(t, omega, friction: FrictionModel, T0: float, *, J0: float, omega0: float,
                  omega_bottom: float) -> tuple[float, float, float]:
    """Least-squares fit of ``J`` and ``ω(T0)`` to a measured free deceleration.

    Parameters
    ----------
    t : array_like
        Sample times of the free deceleration, ``>= T0`` [s].
    omega : array_like
        Measured speed at ``t`` [rad/s].
    friction : callable
        Friction model of the same setup [N·m].
    T0 : float
        Start of the free deceleration [s].
    J0 : float
        Initial guess of the inertia (e.g. eq. 11) [kg·m²].
    omega0 : float
        Initial guess of ``ω(T0)`` [rad/s].
    omega_bottom : float
        Lowest speed in the data (positive) [rad/s].

    Returns
    -------
    J_fit : float
        Fitted inertia [kg·m²].
    omega0_fit : float
        Fitted speed at ``T0`` [rad/s].
    rmse : float
        RMS speed residual [rad/s].
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    ok = np.isfinite(w)
    t, w = t[ok], w[ok]
    top = 1.05 * max(omega0, float(w.max()))
    bottom = max(0.5 * omega_bottom, 1e-3 * top)
    s_grid, W = unit_trajectory(friction, top, bottom)
    return _fit_unit(s_grid, W, t, w, T0, J0, omega0)


def _fit_unit(s_grid: np.ndarray, W: np.ndarray, t: np.ndarray, w: np.ndarray, T0: float,
              J0: float, omega0: float, with_std: bool = False):
    """:func:`fit_coastdown` on a precomputed unit trajectory (``with_std``: also the standard
    error of ``J_fit`` from the residual variance and the Jacobian at the solution)."""
    s0 = _s_of_w(s_grid, W, omega0)
    dt = t - T0

    def residual(p: np.ndarray) -> np.ndarray:
        return _w_of_s(s_grid, W, p[1] + dt / p[0]) - w

    from scipy.optimize import least_squares

    sol = least_squares(residual, np.array([J0, s0]), bounds=([1e-9, 0.0], [np.inf, s_grid[-1]]),
                        x_scale=np.array([J0, max(s0, 1e-3 * s_grid[-1])]), method="trf")
    J_fit, s_fit = float(sol.x[0]), float(sol.x[1])
    rmse = float(np.sqrt(np.mean(sol.fun ** 2)))
    w0_fit = float(_w_of_s(s_grid, W, np.array([s_fit]))[0])
    if not with_std:
        return J_fit, w0_fit, rmse
    J_std = float("nan")
    jac = np.asarray(sol.jac, dtype=float)
    if jac.shape[0] > 2:
        s2 = float(np.sum(sol.fun ** 2)) / (jac.shape[0] - 2)
        try:
            J_std = float(np.sqrt(max(s2 * np.linalg.inv(jac.T @ jac)[0, 0], 0.0)))
        except np.linalg.LinAlgError:
            pass
    return J_fit, w0_fit, rmse, J_std
