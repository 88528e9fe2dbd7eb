"""Four-quadrant (Suter-type) characteristics of the CR RPT: finite at ω → 0 and Q → 0.

The QSS model of the paper (§3.1, eq. 1–3) describes each runner by C_h(λ, ζ) and η(λ, ζ), which
divide by Q (λ = R·ω·A/Q, C_h = 2gh/c_m²) and by ω (τ = ρgQhη/ω): they exist only where the flow
and both speeds are positive. A start-up from standstill, a pump trip with reverse flow and
rotation, or a load rejection to runaway leave that region. Head and torque are homogeneous of
degree two in the velocities (the affinity laws), so they are written over the *direction* of
the velocity vector (c_m, U1, U2), with c_m = Q/A [m/s] and U_i = R·ω_i [m/s]::

    N² = c_m² + U1² + U2²                       [m²/s²]
    x  = atan2(c_m, sqrt(U1² + U2²))  ∈ [−π/2, π/2]   (flow angle; ±π/2: standstill)
    ψ  = atan2(ω2, ω1)                ∈ [−π, π]       (speed-ratio angle, ζ = tan ψ)

    h_i  = N²/(2g) · WH_i(x, ψ)          [m]     (eq. 1 generalised)
    τ_hi = ρ·A·R·N² · WB_i(x, ψ)          [N·m]   (eq. 3 generalised, signed as SPEC §1)

x = ±π/2 is a pole (no rotation, the ratio ψ is undefined and the characteristic must not
depend on it); x = 0 is zero flow, where ψ still tells the speed ratio, so the shut-off head and
torque keep their dependence on ζ. Everything is in the frame of the mode (SPEC §1): Q > 0 in the
mode's flow direction, ω_i > 0 in runner i's normal direction, τ_h > 0 in turbine mode and < 0 in
pump mode in normal operation, h the head rise in pump mode and the head drop in turbine mode.

Inside the region of today's tables (c_m > 0, ω1, ω2 > 0) the coefficients follow from C_h, η::

    sin²x = c_m²/N²,   WH_i = C_h,i·sin²x,
    turbine: WB_i = +C_h,i·η_i·sin²x/(2λ_i),    pump: WB_i = −C_h,i·sin²x/(2·η_i·λ_i)

(τ = ρgQhη/ω = ρ·A·c_m³·C_h·η/(2ω) and ρ·A·R·N²·WB gives the same).

The two modes are one machine seen in two frames: reversing the flow and both rotations maps
the pump frame onto the turbine frame, (c_m, ω1, ω2) → (−c_m, −ω1, −ω2), with the head unchanged
and the torque reversed, i.e. ``x → −x``, ``ψ → ψ ± π``, ``WH → WH``, ``WB → −WB``
(:func:`mirror_mode`). So a pump-mode table's reverse-flow, reverse-rotation zone is the turbine
characteristic.

All functions take numpy arrays (or floats) in SI units.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "ZONES",
    "direction",
    "magnitude2",
    "coefficients_from_ch_eta",
    "coefficients_from_dimensional",
    "dimensional_from_coefficients",
    "ch_eta_from_coefficients",
    "mirror_mode",
    "zone_of",
]

#: Names of the zones of the direction sphere, by the signs of (Q, ω1, ω2) in the mode's frame.
#: The counter-rotating zone (ω1·ω2 < 0) is one zone whatever the sign of Q.
ZONES = {
    "normal": "forward flow, forward rotation (the mode's normal operation)",
    "reverse_flow": "reverse flow, forward rotation (brake / energy dissipation)",
    "reverse_both": "reverse flow, reverse rotation (the other mode's operation)",
    "reverse_rotation": "forward flow, reverse rotation",
    "counter_rotation": "runners turning against each other (ω1·ω2 < 0)",
}


def magnitude2(Q, omega1, omega2, R: float, A: float):
    """N² = (Q/A)² + R²(ω1² + ω2²), the squared velocity scale [m²/s²]."""
    c = np.asarray(Q, dtype=float) / A
    return c * c + R * R * (np.asarray(omega1, dtype=float) ** 2
                            + np.asarray(omega2, dtype=float) ** 2)


def direction(Q, omega1, omega2, R: float, A: float):
    """The direction of (c_m, U1, U2): flow angle x [rad] and speed-ratio angle ψ [rad].

    Parameters
    ----------
    Q : array_like
        Flow rate, signed in the mode's direction [m³/s].
    omega1, omega2 : array_like
        Runner speeds, signed [rad/s].
    R : float
        Runner tip radius [m].
    A : float
        Runner flow area [m²].

    Returns
    -------
    (ndarray, ndarray)
        x ∈ [−π/2, π/2] and ψ ∈ [−π, π] (``atan2`` conventions: ψ = 0 at standstill).
    """
    w1 = np.asarray(omega1, dtype=float)
    w2 = np.asarray(omega2, dtype=float)
    c = np.asarray(Q, dtype=float) / A
    x = np.arctan2(c, R * np.hypot(w1, w2))
    psi = np.arctan2(w2, w1)
    return x, psi


def coefficients_from_ch_eta(mode: str, lambda_, zeta, Ch, eta, runner: int):
    """WH, WB of runner ``runner`` (1 or 2) from today's coefficients at (λ_runner, ζ).

    Parameters
    ----------
    mode : {"pump", "turbine"}
    lambda_ : array_like
        The runner's own tip speed ratio λ_i, eq. (2) [-] (> 0).
    zeta : array_like
        ζ = ω2/ω1 [-] (> 0).
    Ch, eta : array_like
        Head coefficient (eq. 1) and efficiency [-].
    runner : {1, 2}

    Returns
    -------
    (x, psi, WH, WB) : tuple of ndarray
        The direction [rad] and the coefficients [-].
    """
    lam = np.asarray(lambda_, dtype=float)
    z = np.asarray(zeta, dtype=float)
    ch = np.asarray(Ch, dtype=float)
    e = np.asarray(eta, dtype=float)
    lam1 = lam if runner == 1 else lam / z
    lam2 = lam1 * z
    # per unit c_m: U1 = λ1, U2 = λ2
    x = np.arctan2(1.0, np.hypot(lam1, lam2))
    psi = np.arctan2(lam2, lam1)
    s2 = 1.0 / (1.0 + lam1 * lam1 + lam2 * lam2)
    wh = ch * s2
    with np.errstate(divide="ignore", invalid="ignore"):
        if mode == "turbine":
            wb = ch * e * s2 / (2.0 * lam)
        else:
            wb = -ch * s2 / (2.0 * e * lam)
    return x, psi, wh, wb


def coefficients_from_dimensional(Q, omega1, omega2, h, tau, R: float, A: float, rho: float,
                                  g: float):
    """WH, WB from a head [m] and a signed hydraulic torque [N·m] (SPEC §1 signs) at (Q, ω1, ω2).

    Returns ``(x, psi, WH, WB)``; NaN coefficients at N² = 0 (nothing moves).
    """
    n2 = magnitude2(Q, omega1, omega2, R, A)
    x, psi = direction(Q, omega1, omega2, R, A)
    with np.errstate(divide="ignore", invalid="ignore"):
        wh = np.where(n2 > 0.0, 2.0 * g * np.asarray(h, dtype=float) / n2, np.nan)
        wb = np.where(n2 > 0.0, np.asarray(tau, dtype=float) / (rho * A * R * n2), np.nan)
    return x, psi, wh, wb


def dimensional_from_coefficients(Q, omega1, omega2, WH, WB, R: float, A: float, rho: float,
                                  g: float):
    """Head h [m] and signed hydraulic torque τ_h [N·m] from WH, WB at (Q, ω1, ω2)."""
    n2 = magnitude2(Q, omega1, omega2, R, A)
    return n2 * np.asarray(WH, dtype=float) / (2.0 * g), rho * A * R * n2 * np.asarray(WB, dtype=float)


def ch_eta_from_coefficients(mode: str, x, psi, WH, WB, runner: int):
    """Inverse of :func:`coefficients_from_ch_eta` in the normal zone: (λ_runner, ζ, C_h, η).

    Outside the normal zone (c_m ≤ 0 or a speed ≤ 0) the results are NaN.
    """
    x = np.asarray(x, dtype=float)
    psi = np.asarray(psi, dtype=float)
    wh = np.asarray(WH, dtype=float)
    wb = np.asarray(WB, dtype=float)
    normal = (x > 0.0) & (psi > 0.0) & (psi < 0.5 * math.pi)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = 1.0 / np.tan(x)               # |U|/c_m
        lam1 = t * np.cos(psi)
        lam2 = t * np.sin(psi)
        zeta = np.tan(psi)
        s2 = np.sin(x) ** 2
        lam = lam1 if runner == 1 else lam2
        ch = wh / s2
        if mode == "turbine":
            eta = 2.0 * lam * wb / (ch * s2)
        else:
            eta = -ch * s2 / (2.0 * lam * wb)
    nan = np.full(np.broadcast(x, psi).shape, np.nan)
    return (np.where(normal, lam, nan), np.where(normal, zeta, nan), np.where(normal, ch, nan),
            np.where(normal, eta, nan))


def mirror_mode(x, psi, WH, WB):
    """The same characteristic seen from the other mode's frame: x → −x, ψ → ψ ± π (kept in
    [−π, π]), WH → WH, WB → −WB (see the module notes)."""
    x = np.asarray(x, dtype=float)
    psi = np.asarray(psi, dtype=float)
    psi2 = np.where(psi > 0.0, psi - math.pi, psi + math.pi)
    return -x, psi2, np.asarray(WH, dtype=float), -np.asarray(WB, dtype=float)


def zone_of(x, psi):
    """Zone key of :data:`ZONES` for each direction (arrays of str)."""
    x = np.asarray(x, dtype=float)
    psi = np.asarray(psi, dtype=float)
    w1 = np.cos(psi)
    w2 = np.sin(psi)
    counter = (w1 * w2) < 0.0
    forward_rot = (w1 >= 0.0) & (w2 >= 0.0)
    out = np.where(counter, "counter_rotation",
                   np.where(forward_rot,
                            np.where(x > 0.0, "normal", "reverse_flow"),
                            np.where(x > 0.0, "reverse_rotation", "reverse_both")))
    return out
