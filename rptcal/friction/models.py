"""The friction models: eq. (10) and the 1-D friction table, both fast scalar callables.

Two friction models, both callables ``tau_f = model(omega)`` that accept a float (fast scalar path
for the 1 ms emulator loop) or an array (vectorised):

* :class:`LinearFriction` — eq. (10) of the paper, ``tau_f = alpha·omega + sign(omega)·beta``
  (the hydraulic setup, Table 2);
* :class:`FrictionTable` — a 1-D table with linear inter- and extrapolation (the emulator setup:
  one table per machine, and the drivetrain table, their sum,
  :func:`rptcal.friction.drivetrain_table`).

Sign convention (SPEC §1): τ_f is positive when it brakes, i.e. it has the sign of ω.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from rptcal.errors import InputError

__all__ = ["friction_torque", "LinearFriction", "FrictionTable"]


def friction_torque(omega, alpha: float, beta: float):
    """Friction torque of eq. (10): viscous plus static (Coulomb) friction.

    Parameters
    ----------
    omega : float or array_like
        Rotational speed [rad/s].
    alpha : float
        Viscous friction coefficient [N·m·s].
    beta : float
        Static friction coefficient [N·m].

    Returns
    -------
    float or numpy.ndarray
        ``alpha·omega + sign(omega)·beta``, positive when braking (SPEC §1) [N·m].

    Notes
    -----
    Eq. (10) of Truijen et al.: τ_f = α·ω + sign(ω)·β; sign(0) = 0.

    Examples
    --------
    >>> round(friction_torque(100.0, 2.57e-2, 2.49), 6)
    5.06
    """
    if isinstance(omega, (float, int)):
        w = float(omega)
        return alpha * w + (beta if w > 0.0 else -beta if w < 0.0 else 0.0)
    w = np.asarray(omega, dtype=float)
    return alpha * w + np.sign(w) * beta


@dataclass(frozen=True)
class LinearFriction:
    """Eq. (10) as a callable: ``tau_f = alpha·omega + sign(omega)·beta``.

    Parameters
    ----------
    alpha : float
        Viscous friction coefficient [N·m·s].
    beta : float
        Static friction coefficient [N·m].
    """

    alpha: float
    beta: float

    def __call__(self, omega):
        """Friction torque at ``omega`` [rad/s] → [N·m] (float in, float out; array in, array out)."""
        return friction_torque(omega, self.alpha, self.beta)

    def at(self, omega: float) -> float:
        """Scalar friction torque [N·m] at ``omega`` [rad/s] (no numpy overhead)."""
        w = float(omega)
        return self.alpha * w + (self.beta if w > 0.0 else -self.beta if w < 0.0 else 0.0)


class FrictionTable:
    """A 1-D friction table τ_f(ω) with linear interpolation and linear extrapolation.

    Outside the breakpoints the first (last) segment is continued, so the table is defined for
    every speed, as the emulator runtime needs (SPEC §4.2).

    Parameters
    ----------
    omega : array_like
        Breakpoints, strictly increasing, at least two [rad/s].
    tau : array_like
        Friction torque at the breakpoints [N·m].

    Raises
    ------
    InputError
        Fewer than two breakpoints, different lengths, non-finite values, or breakpoints not
        strictly increasing.

    Examples
    --------
    >>> f = FrictionTable([10.0, 20.0, 40.0], [2.0, 2.2, 2.8])
    >>> round(f(15.0), 6), round(f(50.0), 6)
    (2.1, 3.1)
    >>> f(np.array([0.0, 30.0]))
    array([1.8, 2.5])
    """

    __slots__ = ("omega", "tau", "slope", "_w", "_t", "_s")

    def __init__(self, omega, tau) -> None:
        w = np.array(omega, dtype=float).ravel()
        t = np.array(tau, dtype=float).ravel()
        if w.size != t.size:
            raise InputError(f"friction table: {w.size} speeds but {t.size} torques")
        if w.size < 2:
            raise InputError(f"friction table: needs at least 2 breakpoints, got {w.size}")
        if not (np.isfinite(w).all() and np.isfinite(t).all()):
            raise InputError("friction table: non-finite breakpoint or torque")
        if not np.all(np.diff(w) > 0.0):
            i = int(np.flatnonzero(np.diff(w) <= 0.0)[0])
            raise InputError(f"friction table: breakpoints not strictly increasing at index "
                             f"{i + 1} ({w[i + 1]!r} after {w[i]!r})")
        w.flags.writeable = False
        t.flags.writeable = False
        self.omega = w
        self.tau = t
        s = np.diff(t) / np.diff(w)
        s.flags.writeable = False
        self.slope = s
        self._w = w.tolist()
        self._t = t.tolist()
        self._s = s.tolist()

    def __repr__(self) -> str:
        return (f"FrictionTable({self.omega.size} breakpoints, "
                f"{self.omega[0]:.4g}..{self.omega[-1]:.4g} rad/s)")

    def __len__(self) -> int:
        return int(self.omega.size)

    def at(self, omega: float) -> float:
        """Scalar friction torque [N·m] at ``omega`` [rad/s] (bisection on Python floats)."""
        w = float(omega)
        i = bisect.bisect_right(self._w, w) - 1
        last = len(self._s) - 1
        if i < 0:
            i = 0
        elif i > last:
            i = last
        return self._t[i] + self._s[i] * (w - self._w[i])

    def __call__(self, omega):
        """Friction torque at ``omega`` [rad/s] → [N·m] (float in, float out; array in, array out)."""
        if isinstance(omega, (float, int)):
            return self.at(omega)
        w = np.asarray(omega, dtype=float)
        i = np.searchsorted(self.omega, w, side="right") - 1
        np.clip(i, 0, self.slope.size - 1, out=i)
        return self.tau[i] + self.slope[i] * (w - self.omega[i])
