"""A machine's inertia from the speed steps of its friction staircase."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rptcal.friction.fit import FrictionPlateaus

__all__ = ["StepInertia", "step_inertia"]


@dataclass(frozen=True)
class StepInertia:
    """The inertia of what a friction staircase characterises, from its speed steps.

    Attributes
    ----------
    J : float
        Least-squares inertia over the steps [kg·m²] (NaN without a usable step).
    J_std : float
        Its standard error from the scatter of the steps [kg·m²].
    n_steps : int
        Steps used.
    """

    J: float
    J_std: float
    n_steps: int


def step_inertia(t, omega, tau, plateaus: FrictionPlateaus, friction) -> StepInertia:
    """Inertia from the speed steps between the plateaus of a friction staircase.

    Between two plateaus the characterised machine is accelerated by the other one, and the sensor
    reads its friction plus its inertia torque, τ = τ_f(ω) + J·dω/dt (SPEC §3.3). Integrated over
    the step, ``∫(τ − τ_f(ω)) dt = J·Δω`` with Δω the difference of the plateau means, so each step
    gives J without differentiating the speed; the friction integral is small next to the inertia
    impulse (a 5.24 rad/s step on 0.5 kg·m² is 2.6 N·m·s, the friction over its ≈ 0.3 s is 1 N·m·s
    and known to a few hundredths). Single-sample torque outliers are replaced by the median of
    their neighbours first (:func:`rptcal.plateaus.despike`, departures above 1 N·m and 8 robust
    standard deviations); a step with a gap or a missing value is left out
    (:func:`rptcal.plateaus.window_ok`) — the same cleaning as the torque-step method
    :func:`rptcal.inertia.torque_step_inertia`, which differentiates where this integrates.

    Parameters
    ----------
    t : array_like
        Time [s].
    omega : array_like
        Speed [rad/s].
    tau : array_like
        Sensor torque, the friction of what is characterised (> 0 for ω > 0) [N·m].
    plateaus : FrictionPlateaus
        The plateaus of this log (:func:`friction_plateaus`), in time order.
    friction : callable
        τ_f(ω) of what is characterised (its fitted table) [N·m].

    Returns
    -------
    StepInertia
    """
    from rptcal.plateaus import despike, window_ok

    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    y = np.asarray(tau, dtype=float)
    order = np.argsort(plateaus.t_start)
    num, den = [], []
    for a, b in zip(order[:-1], order[1:], strict=True):
        t0, t1 = float(plateaus.t_stop[a]), float(plateaus.t_start[b])
        i0, i1 = np.searchsorted(t, [t0, t1])
        if i1 - i0 < 20:
            continue
        ts, ws, ys = t[i0:i1 + 1], w[i0:i1 + 1], y[i0:i1 + 1]
        if not window_ok(ts, ws, ys):
            continue                                   # a gap or a missing value in the step
        dts = np.diff(ts)
        ys = despike(ys, floor=1.0)
        dw = float(plateaus.omega[b] - plateaus.omega[a])
        if abs(dw) < 1.0:
            continue
        excess = ys - np.asarray(friction(ws), dtype=float)
        impulse = float(np.sum(0.5 * (excess[1:] + excess[:-1]) * dts))
        num.append(impulse)
        den.append(dw)
    if len(num) < 2:
        return StepInertia(float("nan"), float("nan"), len(num))
    I = np.asarray(num)
    D = np.asarray(den)
    J = float(np.dot(I, D) / np.dot(D, D))
    res = I - J * D
    J_std = float(np.sqrt(np.sum(res**2) / (len(num) - 1) / np.dot(D, D)))
    return StepInertia(J, J_std, len(num))
