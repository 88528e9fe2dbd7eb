"""The torque an emulator drive still applies during a coast-down, from its torque sensor."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rptcal.inertia.signals import FrictionModel

__all__ = ["DriveResidual", "drive_residual"]


@dataclass(frozen=True)
class DriveResidual:
    """Torque left acting by an emulator drive during a coast-down (:func:`drive_residual`).

    Attributes
    ----------
    torque : float
        Median residual drive torque over the free deceleration, positive when it drives [N·m].
    u : float
        Its standard uncertainty (scatter over the deceleration, ``J_im`` and the IM friction)
        [N·m].
    J_effect : float
        What it does to eq. (11): ``J_eq11 − J_true = torque·(T − T0)/(ω(T0) − ω(T))``
        [kg·m²].
    """

    torque: float
    u: float
    J_effect: float


def drive_residual(t, omega, tau, T0: float, T: float, friction_im: FrictionModel,
                   J_im: float, *, u_J_im: float = 0.0, u_friction_im: float = 0.0,
                   span: float = 0.5, window: float = 0.05) -> DriveResidual:
    """The torque an emulator IM drive still applies during a coast-down, from its sensor.

    The sensor sits between the IM and the AF-PMSM (SPEC §3.3) and transmits
    ``τ_s = τ_IM − τ_f,IM(ω) − J_IM·dω/dt``, so the IM's own torque is
    ``τ_IM = τ_s + τ_f,IM(ω) + J_IM·dω/dt`` — zero for a drive that is switched off, its torque
    error ``e(0, ω)`` for one merely commanded to 0 N·m. The IM friction table of
    ``fit-friction --component im`` holds the sensor's zero offset with the same sign as the
    coast-down's sensor, so the offset cancels. ``dω/dt``: central differences of the smoothed
    speed over ``span``; the median over ``T0 + span`` … ``T`` is the estimate.

    Parameters
    ----------
    t : array_like
        Time [s].
    omega : array_like
        Encoder speed [rad/s].
    tau : array_like
        Sensor torque ``tauN`` of the coast-down [N·m].
    T0, T : float
        Start and end of the free deceleration [s].
    friction_im : callable
        The IM friction ``τ_f,IM(ω)`` as measured by ``fit-friction --component im`` [N·m].
    J_im : float
        Inertia of the IM side of the sensor [kg·m²].
    u_J_im : float
        Standard uncertainty of ``J_im`` [kg·m²].
    u_friction_im : float
        Standard uncertainty of the IM friction table [N·m].
    span : float
        Differentiation span [s].
    window : float
        Smoothing length of the speed [s].

    Returns
    -------
    DriveResidual
    """
    from rptcal.inertia.signals import _window_samples, smooth_speed
    from rptcal.plateaus import despike

    t = np.asarray(t, dtype=float)
    ws = smooth_speed(t, omega, window)
    x = despike(np.nan_to_num(np.asarray(tau, dtype=float)))
    m = max(1, _window_samples(t, span) // 2)
    i0, i1 = np.searchsorted(t, [T0 + span, T])
    i0, i1 = max(int(i0), m), min(int(i1), t.size - m)
    if i1 - i0 < 4 * m:
        return DriveResidual(float("nan"), float("nan"), float("nan"))
    idx = np.arange(i0, i1)
    a = (ws[idx + m] - ws[idx - m]) / (t[idx + m] - t[idx - m])
    r = x[idx] + np.asarray(friction_im(ws[idx]), dtype=float) + J_im * a
    res = float(np.median(r))
    n_eff = max(1.0, (t[i1 - 1] - t[i0]) / span)         # independent spans of the estimate
    scatter = 1.4826 * float(np.median(np.abs(r - res)))
    u = float(np.sqrt((scatter / np.sqrt(n_eff)) ** 2 + (u_J_im * float(np.median(a))) ** 2
                      + u_friction_im ** 2))
    w0 = float(np.interp(T0, t, ws))
    wT = float(np.interp(T, t, ws))
    effect = res * (T - T0) / (w0 - wT) if w0 > wT else float("nan")
    return DriveResidual(res, u, float(effect))
