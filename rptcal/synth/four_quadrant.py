"""The meanline CR RPT in four quadrants: head and torque at any signs of flow and speeds.

:class:`rptcal.synth.meanline.MeanlineRPT` describes the machine per unit axial velocity
(``U = r_m·λ/R``), so it exists only where Q > 0 and both speeds are > 0. This module writes the
*same* velocity triangles in homogeneous dimensional velocities, in the **pump frame** (SPEC §1:
Q > 0 and ω_i > 0 in pump operation)::

    c = Q/A  [m/s],   u_i = r_m·ω_i = radius_ratio·R·ω_i  [m/s]

so that they are finite everywhere, including standstill (u = 0) and zero flow (c = 0), and uses
the shared four-quadrant conventions of :mod:`rptcal.four_quadrant` (x, ψ, WH, WB, zones).

What is physical
----------------
Each flow direction has its branch of the meanline model; in a branch every swirl component is a
linear form in (c, u1, u2) (the ``tan β`` terms of the blade angles multiply c) and every loss a
quadratic form (incidence ``k_inc·Δw_u²``, friction ``k_fr·(c² + ½(w_in² + w_out²))``).

* **Pump branch** (forward flow, runner 1 upstream): slip σ at the pump-"out" edges, the runner
  interaction χ, exactly :meth:`MeanlineRPT._terms` in pump mode multiplied by c.
* **Turbine branch** (reverse flow, runner 2 upstream): turning κ at the pump-"in" edges, today's
  turbine model mapped into the pump frame by (c, u) → (−c, −u) with the head unchanged and the
  torque reversed (:func:`rptcal.four_quadrant.mirror_mode`). Its forms being linear and
  quadratic, the mapped branch is the turbine formulas evaluated at the pump-frame (c, u) as they
  stand (the two sign changes cancel).

With the swirl change ``Δc_u,i = c_u(pump-out edge) − c_u(pump-in edge)`` of runner i (each
runner's swirl counted in its own pump direction of rotation) and its loss ``L_i`` [m²/s²]::

    h_i  = (u_i·Δc_u,i − s·L_i/2)/g          [m]    pump-frame head rise (s = +1 pump branch,
                                                      −1 turbine branch: the loss always
                                                      dissipates, ρ·|Q|·L_i/2 ≥ 0)
    τ_hi = −ρ·Q·r_m·Δc_u,i                  [N·m]  pump-frame hydraulic torque (SPEC §1)

This is eq. (1)–(3) of the paper with the model's C_h = C_th ∓ L (C_th = 2·U·Δc_u per unit c_m²)
and η: ``ρ·g·Q·h_th/ω = ρ·Q·r_m·Δc_u`` (Euler), with no division by ω or Q, so the torque is
finite at standstill (a locked runner in a flow feels ``ρ·Q·r_m·Δc_u ∝ Q²``, its head is a pure
loss) and zero at zero flow (the Euler torque; the model has no disc-friction or recirculation
power at shut-off).

What is a modelling choice
--------------------------
* **The blend across zero flow.** The two branches differ at c = 0 (slip σ against turning κ),
  so they are blended with a C¹ smoothstep of the flow angle x (SPEC's x = atan2(c, R·|ω|)):
  weight 1 for the pump branch at x ≥ +:data:`BLEND_HALF_WIDTH` (6°), 0 at x ≤ −6°, ½ at zero
  flow. Both modes' stability regions lie at |x| ≥ 10° (pump) and ≥ 12.7° (turbine), where the
  weight is exactly 1 (or 0) and the model is exactly today's (to rounding).
* **Reverse rotation.** The slip and turning laws (``c_u,out = σ·u − c·tan β_out``,
  ``w_u,out = −κ·c·tan β_in``) are used as they stand for negative speeds and for counter-rotating
  runners; nothing in the meanline model changes its form there, but no data backs it.
* **Standstill.** At u = 0 the laws give a finite swirl and torque (the fixed blades turn the
  flow); x = ±90° lies outside the blend band, so one branch holds there.

The surrogate is continuous everywhere, degree-2 homogeneous (h, τ scale with k² when
(Q, ω1, ω2) scale with k > 0) and has the frame symmetry
pump(−Q, −ω1, −ω2) = turbine(Q, ω1, ω2) with h equal and τ reversed.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rptcal import four_quadrant as fq
from rptcal.errors import InputError

if TYPE_CHECKING:
    from rptcal.synth.meanline import MeanlineRPT

__all__ = [
    "BLEND_HALF_WIDTH",
    "BLEND_HALF_WIDTH_DEG",
    "branch_terms",
    "pump_weight",
    "pump_frame",
    "four_quadrant",
    "four_quadrant_coefficients",
    "in_stability_region",
    "runaway_direction",
]

#: Half width of the band of flow angles |x| in which the two branches are blended [deg]
BLEND_HALF_WIDTH_DEG = 6.0
#: The same [rad]
BLEND_HALF_WIDTH = math.radians(BLEND_HALF_WIDTH_DEG)


def _mode(mode: str) -> str:
    from rptcal.synth.meanline import _check_mode

    return _check_mode(mode)


def branch_terms(model: MeanlineRPT, branch: str, c, u1, u2) -> dict[str, np.ndarray]:
    """Swirl changes and losses of one branch in the pump frame.

    Parameters
    ----------
    model : MeanlineRPT
        Provides the blade angles, slip, turning, interaction and loss coefficients.
    branch : {"pump", "turbine"}
        ``"pump"``: runner 1 upstream (forward flow); ``"turbine"``: today's turbine model mapped
        into the pump frame (reverse flow). Either formula holds for any signs of (c, u1, u2).
    c : array_like
        Axial velocity Q/A, pump direction > 0 [m/s].
    u1, u2 : array_like
        Mean-radius blade speeds r_m·ω_i, pump direction > 0 [m/s].

    Returns
    -------
    dict of numpy.ndarray
        ``dcu1``, ``dcu2``: Δc_u,i = c_u(pump-out edge) − c_u(pump-in edge) [m/s];
        ``L1``, ``L2``: losses (incidence + friction) [m²/s²]; ``win1``, ``win2``: the linear
        forms of the tangential relative velocity at each runner's leading edge in the
        branch's flow direction (its magnitude in normal operation) [m/s].
    """
    p = model.params
    c, u1, u2 = np.broadcast_arrays(np.asarray(c, dtype=float), np.asarray(u1, dtype=float),
                                    np.asarray(u2, dtype=float))
    ti1, ti2 = model._t_in
    to1, to2 = model._t_out
    chi = p.interaction
    if branch == "pump":
        # MeanlineRPT._terms, pump mode, times c (U·c = u, tan β·c)
        cu1 = (p.slip1 * u1 - to1 * c - chi * (u2 - ti2 * c)) / (1.0 + chi)
        win1, wout1 = u1, u1 - cu1
        d1 = cu1
        inc1 = p.k_inc1 * (win1 - ti1 * c) ** 2
        cu2 = p.slip2 * u2 - to2 * c
        win2, wout2 = u2 + cu1, u2 - cu2
        d2 = cu2 + cu1
        inc2 = p.k_inc2 * (win2 - ti2 * c) ** 2
    elif branch == "turbine":
        # MeanlineRPT._terms, turbine mode, times c; (cu_in − cu_out) of the turbine frame is
        # Δc_u of the pump frame after (c, u) → (−c, −u) (both signs change: linear forms)
        cu2 = (u2 - p.turning2 * ti2 * c - chi * (u1 - to1 * c)) / (1.0 + chi)
        win2, wout2 = u2, u2 - cu2
        d2 = -cu2
        inc2 = p.k_inc2 * (win2 - to2 * c) ** 2
        cin1 = -cu2
        cu1 = u1 - p.turning1 * ti1 * c
        win1, wout1 = u1 - cin1, u1 - cu1
        d1 = cin1 - cu1
        inc1 = p.k_inc1 * (win1 - to1 * c) ** 2
    else:
        raise InputError(f"branch {branch!r}: expected 'pump' or 'turbine'")
    c2 = c * c
    fr1 = p.k_fr1 * (c2 + 0.5 * (win1**2 + wout1**2))
    fr2 = p.k_fr2 * (c2 + 0.5 * (win2**2 + wout2**2))
    return {"dcu1": d1, "dcu2": d2, "L1": inc1 + fr1, "L2": inc2 + fr2, "win1": win1,
            "win2": win2}


def pump_weight(x) -> np.ndarray:
    """Weight of the pump branch at the pump-frame flow angle x [rad]: C¹ smoothstep [-].

    1 for x ≥ :data:`BLEND_HALF_WIDTH`, 0 for x ≤ −BLEND_HALF_WIDTH, ½ at x = 0, and
    ``w(x) + w(−x) = 1``.
    """
    t = np.clip((np.asarray(x, dtype=float) + BLEND_HALF_WIDTH) / (2.0 * BLEND_HALF_WIDTH),
                0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _constants(model: MeanlineRPT, R, A, rho, g) -> tuple[float, float, float, float]:
    return (model.R if R is None else float(R), model.A if A is None else float(A),
            model.rho if rho is None else float(rho), model.g if g is None else float(g))


def pump_frame(model: MeanlineRPT, omega1, omega2, Q, R: float | None = None,
               A: float | None = None, rho: float | None = None,
               g: float | None = None) -> dict[str, np.ndarray]:
    """Heads and hydraulic torques in the pump frame at any signed (ω1, ω2, Q).

    Parameters
    ----------
    model : MeanlineRPT
        The RPT.
    omega1, omega2 : array_like
        Runner speeds, pump direction > 0 [rad/s].
    Q : array_like
        Flow rate, pump direction > 0 [m³/s].
    R, A, rho, g : float, optional
        Runner radius [m], area [m²], density [kg/m³], gravity [m/s²]; the model's own when
        omitted.

    Returns
    -------
    dict of numpy.ndarray
        ``h1``, ``h2``: head rise in the pump direction [m]; ``tau_h1``, ``tau_h2``: hydraulic
        torque, positive in the runner's pump direction of rotation (SPEC §1) [N·m]; ``x``
        (pump-frame flow angle) [rad] and ``weight`` (of the pump branch) [-].
    """
    R, A, rho, g = _constants(model, R, A, rho, g)
    omega1, omega2, Q = np.broadcast_arrays(np.asarray(omega1, dtype=float),
                                            np.asarray(omega2, dtype=float),
                                            np.asarray(Q, dtype=float))
    r_m = model.params.radius_ratio * R
    c = Q / A
    u1, u2 = r_m * omega1, r_m * omega2
    x, _ = fq.direction(Q, omega1, omega2, R, A)
    w = pump_weight(x)
    out: dict[str, Any] = {"x": x, "weight": w}
    pump = branch_terms(model, "pump", c, u1, u2)
    turb = branch_terms(model, "turbine", c, u1, u2)
    for i, u in (("1", u1), ("2", u2)):
        h_p = (u * pump["dcu" + i] - 0.5 * pump["L" + i]) / g
        h_t = (u * turb["dcu" + i] + 0.5 * turb["L" + i]) / g
        t_p = -rho * Q * r_m * pump["dcu" + i]
        t_t = -rho * Q * r_m * turb["dcu" + i]
        # exactly one branch outside the blend band (no 0·x rounding there)
        out["h" + i] = np.where(w >= 1.0, h_p, np.where(w <= 0.0, h_t, w * h_p + (1.0 - w) * h_t))
        out["tau_h" + i] = np.where(w >= 1.0, t_p,
                                    np.where(w <= 0.0, t_t, w * t_p + (1.0 - w) * t_t))
    return out


def four_quadrant(model: MeanlineRPT, mode: str, omega1, omega2, Q, R: float | None = None,
                  A: float | None = None, rho: float | None = None,
                  g: float | None = None) -> dict[str, np.ndarray]:
    """Heads and hydraulic torques of both runners in the frame of ``mode`` (SPEC §1, §7.1).

    Parameters
    ----------
    model : MeanlineRPT
        The RPT.
    mode : {"pump", "turbine"}
        The frame of the inputs and outputs: Q > 0 in the mode's flow direction, ω_i > 0 in the
        mode's direction of rotation of runner i.
    omega1, omega2 : array_like
        Runner speeds, signed [rad/s].
    Q : array_like
        Flow rate, signed [m³/s].
    R, A, rho, g : float, optional
        Machine constants; the model's own when omitted.

    Returns
    -------
    dict of numpy.ndarray
        ``h1``, ``h2`` [m]: head rise (pump) or head drop (turbine) in the mode's flow
        direction; ``tau_h1``, ``tau_h2`` [N·m]: hydraulic torque, positive when it drives the
        runner in the mode's direction (> 0 in normal turbine operation, < 0 in normal pump
        operation). Inside a mode's stability limits ``h_i`` and ``|tau_h,i|`` equal
        :meth:`MeanlineRPT.operating_point`'s ``h_i`` and ``tau_i``.
    """
    _mode(mode)
    s = 1.0 if mode == "pump" else -1.0
    w1, w2, q = (s * np.asarray(v, dtype=float) for v in (omega1, omega2, Q))
    pf = pump_frame(model, w1, w2, q, R=R, A=A, rho=rho, g=g)
    return {"h1": pf["h1"], "h2": pf["h2"], "tau_h1": np.asarray(s * pf["tau_h1"]),
            "tau_h2": np.asarray(s * pf["tau_h2"])}


def four_quadrant_coefficients(model: MeanlineRPT, mode: str, x, psi) -> dict[str, np.ndarray]:
    """Suter-type coefficients WH_i, WB_i (:mod:`rptcal.four_quadrant`) at directions (x, ψ).

    Parameters
    ----------
    model : MeanlineRPT
        The RPT (its own R, A, ρ, g).
    mode : {"pump", "turbine"}
        Frame of the directions and the coefficients.
    x : array_like
        Flow angle atan2(c_m, R·|ω|) ∈ [−π/2, π/2] [rad].
    psi : array_like
        Speed-ratio angle atan2(ω2, ω1) [rad].

    Returns
    -------
    dict of numpy.ndarray
        ``WH1``, ``WH2``, ``WB1``, ``WB2`` [-] with h_i = N²·WH_i/(2g),
        τ_h,i = ρ·A·R·N²·WB_i, N² = c_m² + R²(ω1² + ω2²).
    """
    x, psi = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(psi, dtype=float))
    R, A, rho, g = model.R, model.A, model.rho, model.g
    # the unit vector N = 1 m/s of the direction
    Q = A * np.sin(x)
    pole = np.abs(np.abs(x) - 0.5 * math.pi) < 1e-15        # standstill: exactly no rotation
    speed = np.where(pole, 0.0, np.cos(x)) / R
    omega1, omega2 = speed * np.cos(psi), speed * np.sin(psi)
    r = four_quadrant(model, mode, omega1, omega2, Q)
    out = {}
    for i in ("1", "2"):
        _, _, wh, wb = fq.coefficients_from_dimensional(Q, omega1, omega2, r["h" + i],
                                                        r["tau_h" + i], R, A, rho, g)
        out["WH" + i], out["WB" + i] = wh, wb
    return {k: out[k] for k in ("WH1", "WH2", "WB1", "WB2")}


def in_stability_region(model: MeanlineRPT, mode: str, x, psi, *, margin: float = 0.0) -> np.ndarray:
    """Whether each direction (x, ψ) of ``mode``'s frame lies in that mode's stability region.

    The region of today's tables: ζ = tan ψ in ``ZETA_RANGE[mode]`` and λ1 = cos ψ/tan x within
    :meth:`MeanlineRPT.stability_limits` at that ζ.

    Parameters
    ----------
    model : MeanlineRPT
        The RPT.
    mode : {"pump", "turbine"}
        The frame and the mode whose region is meant.
    x, psi : array_like
        Directions [rad].
    margin : float
        Widening of the region on every side: the ζ range by ``margin`` [-] and the λ1 range by
        ``margin`` relative to its width [-].

    Returns
    -------
    numpy.ndarray of bool
    """
    from rptcal.synth.meanline import ZETA_RANGE

    _mode(mode)
    x, psi = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(psi, dtype=float))
    z_lo, z_hi = ZETA_RANGE[mode]
    normal = (x > 0.0) & (psi > 0.0) & (psi < 0.5 * math.pi)
    zeta = np.where(normal, np.tan(np.where(normal, psi, 0.5)), np.nan)
    inside = normal & (zeta >= z_lo - margin) & (zeta <= z_hi + margin)
    out = np.zeros(x.shape, dtype=bool)
    if np.any(inside):
        zi = np.clip(zeta[inside], z_lo, z_hi)
        lo, hi = model.stability_limits(mode, zi)
        width = hi - lo
        lam1 = np.cos(psi[inside]) / np.tan(x[inside])
        out[inside] = (lam1 >= lo - margin * width) & (lam1 <= hi + margin * width)
    return out


def runaway_direction(model: MeanlineRPT) -> tuple[float, float]:
    """The direction (x, ψ) [rad] of the turbine frame where both hydraulic torques vanish.

    In turbine operation (the turbine branch) Δc_u,1 and Δc_u,2 are linear forms in
    (c, u1, u2); both vanish on one line through the origin, the frictionless runaway of both
    runners (a load rejection with no braking). Found by solving the 2×2 system at c = 1.
    """
    p = model.params
    ti1, ti2 = model._t_in
    to1, _ = model._t_out
    chi = p.interaction
    # turbine frame, per unit c: Δc_u2 = 0 ⇔ u2 − χ·u1 = κ2·tan β_in2 − χ·tan β_out1;
    # Δc_u1 = 0 with c_u2 = 0 ⇔ u1 = κ1·tan β_in1
    u1 = p.turning1 * ti1
    u2 = p.turning2 * ti2 - chi * to1 + chi * u1
    r = p.radius_ratio
    lam1, lam2 = u1 / r, u2 / r            # tip speed ratios R·ω/c_m
    return math.atan2(1.0, math.hypot(lam1, lam2)), math.atan2(lam2, lam1)
