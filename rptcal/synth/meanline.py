# Over 600 lines: one model (velocity triangles, losses, closed-form stability limits); no clean cut.
"""Meanline model of a contra-rotating axial pump-turbine: the synthetic reference RPT.

The synthetic reference rig needs a CR RPT whose characteristics (paper §3.1, Fig. 4) are known
exactly, so that the tables built from a synthetic CFD result set can be checked against the truth.
This module provides one: a one-dimensional (meanline) model of two contra-rotating axial runners
without guide vanes, written in dimensionless form so that the head coefficients C_h1, C_h2 (eq. 1)
and the hydraulic efficiencies η1, η2 are functions of the tip speed ratio λ1 (eq. 2) and the speed
ratio ζ = ω2/ω1 only (both runners have the tip radius R, so λ2 = ζ·λ1).

Velocity triangles
------------------
All velocities are divided by the mean axial velocity ``c_m = Q/A``. At the mean radius
``r_m = radius_ratio·R`` the blade speed of runner i is ``U_i = u_i/c_m = radius_ratio·λ_i``.
Swirl ``c_u`` and relative tangential velocity ``w_u = c_u − U`` are counted positive in the
direction of rotation of the runner considered. Each blade has a metal angle β from the axial
direction at each of its edges: edge "in" is the leading edge in pump mode, edge "out" the trailing
edge in pump mode (and the leading edge in turbine mode); a relative flow that follows the blade has
``w_u = −tan β`` (per unit axial velocity). Reversing both the flow and the rotation maps a blade
onto itself, so the same angles describe both modes. The runners rotate in opposite directions,
so swirl left by one runner enters the other with the opposite sign: ``c_u,in(next) = −c_u,out``.

Pump mode (runner 1 upstream, no pre-swirl):

* outlet swirl with a slip factor σ (Wiesner/Stodola form): ``c_u,out = σ·U − tan β_out``;
* Euler turbomachine equation ``g·h_th = u·(c_u,out − c_u,in)``, i.e.
  ``C_th = 2·U·(c_u,out − c_u,in)`` as a head coefficient;
* runner 2 receives ``c_u,in2 = −c_u,out1``: the swirl of runner 1 is counter to runner 2's
  rotation, so runner 2 both adds head and removes the swirl (the point of contra-rotation);
* the runners interact through the flow between them: the upstream runner's outlet swirl shifts by
  ``−χ·Δ`` towards what the downstream runner's leading edge accepts (Δ the downstream inlet
  mismatch, χ = ``interaction``), so the upstream runner's characteristic depends on ζ as well.

Turbine mode: the flow is reversed and runner 2 is upstream (runner numbering stays: 1 is
upstream in pump mode); each runner also turns the other way, which is again its own positive
direction. Water enters runner 2 without swirl; the relative flow leaves each runner at its "in"
edge with a turning (deviation) factor κ ≤ 1, ``w_u,out = −κ·tan β_in``, so
``c_u,out = U − κ·tan β_in`` and the extracted head is ``C_th = 2·U·(c_u,in − c_u,out)``; runner 1
receives ``c_u,in1 = −c_u,out2`` (with the same interaction shift of runner 2's outlet swirl).

Losses (as head coefficients, each ≥ 0):

* incidence (shock) loss ``k_inc·Δw_u²``, Δw_u the mismatch between the tangential component of the
  relative inlet velocity and the one the blade's leading edge accepts;
* friction loss ``k_fr·w̄²`` with ``w̄² = ½(w_in² + w_out²)`` the mean square relative velocity
  (``w² = 1 + w_u²`` in units of c_m²).

Pump: ``C_h = C_th − losses``, ``η = C_h/C_th``. Turbine: ``C_h = C_th + losses``, ``η = C_th/C_h``.
The shaft torque magnitude follows from the Euler head, ``τ_i = ρ·Q·g·h_th,i/ω_i``, which is exactly
eq. (3) with these efficiencies (and the definitions of SPEC §3.2).

Every velocity component is linear in λ1 at fixed ζ, so every C_th, loss and C_h is a quadratic
polynomial in λ1 at fixed ζ; :meth:`MeanlineRPT.stability_limits` uses this to find the limits in
closed form.

Stability limits
----------------
Pump mode: at low flow (high λ) a runner stalls when the incidence of its relative inlet flow,
``atan(|w_u,in|) − β``, reaches ``pump_stall_incidence``, and the machine becomes unstable where
the total head h1 + h2 at fixed speeds stops falling with Q (the positive-slope branch of a pump
characteristic); at high flow (low λ) the head of a runner collapses, and the limit is where the
efficiency of a runner falls to ``pump_eta_min`` (``C_h = η_min·C_th > 0``). Turbine mode: at
high λ (towards runaway) a runner stops extracting energy, and the limit is where its efficiency
falls to ``turbine_eta_min`` (or where h1 + h2 stops rising with Q); at low λ the flow separates
when the (negative) incidence reaches ``−turbine_incidence``. Each limit is the most restrictive
of these, combined with a smooth (log-sum-exp) minimum or maximum of width ``limit_smoothing``,
so that the limits are smooth functions of ζ and always on the safe side of every criterion.

Nominal point
-------------
:meth:`MeanlineRPT.nominal` is the best-efficiency point (combined efficiency, see below) on the line
``ζ = *_nominal_zeta`` at the speed ``ω1 = *_nominal_omega1``. Combined efficiency: pump
``ρgQ(h1+h2)/(τ1ω1+τ2ω2)``, turbine its inverse.

The default :class:`MeanlineParams` were tuned once (a small fit, not shipped: differential
evolution then Nelder–Mead, with r_m/R = 0.7, χ = 0.15 and the nominal ζ fixed, and the results
rounded) so that the nominal points come close to the paper's (§3.1): pump Q = 0.37 m³/s,
P = 48.3 kW, η = 88.9 %; turbine Q = 0.29 m³/s, P = 15.3 kW, η = 90.3 %, with R = 0.138 m,
A = 0.0598 m², ρ = 998 kg/m³, g = 9.81 m/s². They give pump Q = 0.3710 m³/s, P = 48.25 kW,
η = 88.89 % at 144.7 rad/s (ζ = 1.00) and turbine Q = 0.2894 m³/s, P = 15.31 kW, η = 90.25 % at
96.4 rad/s (ζ = 0.90), every runner torque below 200 N·m. The parameters are plain data: other
machines are other :class:`MeanlineParams`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from rptcal import hydraulics
from rptcal.errors import ComputationError, InputError

#: Speed-ratio range the model is meant for (the ζ lines of the synthetic CFD set lie inside)
ZETA_RANGE = {"pump": (0.70, 1.15), "turbine": (0.70, 1.00)}


@dataclass(frozen=True)
class MeanlineParams:
    """Geometry, loss coefficients, stability-limit criteria and nominal speeds of the model.

    Parameters
    ----------
    radius_ratio : float
        Mean radius of the velocity triangles over the tip radius, r_m/R [-].
    beta_in1, beta_out1 : float
        Runner 1 blade metal angles from the axial direction at its pump-mode leading ("in") and
        trailing ("out") edges [deg].
    beta_in2, beta_out2 : float
        The same for runner 2 [deg].
    slip1, slip2 : float
        Pump-mode slip factor σ of each runner, ``c_u,out = σ·U − tan β_out`` [-].
    turning1, turning2 : float
        Turbine-mode turning factor κ of each runner, ``w_u,out = −κ·tan β_in`` [-].
    k_inc1, k_inc2 : float
        Incidence loss coefficients, loss ``k_inc·Δw_u²`` [-].
    k_fr1, k_fr2 : float
        Friction loss coefficients, loss ``k_fr·w̄²`` [-].
    interaction : float
        Runner interaction χ: the upstream runner's outlet swirl shifts by ``−χ·Δ`` towards what
        the downstream runner's leading edge accepts, Δ being the downstream inlet mismatch [-].
    pump_stall_incidence : float
        Incidence of the relative inlet flow at which a runner stalls in pump mode [deg].
    pump_eta_min : float
        Runner efficiency at the high-flow pump limit [-].
    turbine_eta_min : float
        Runner efficiency at the high-λ turbine limit [-].
    turbine_incidence : float
        Magnitude of the negative incidence at which the flow separates in turbine mode [deg].
    limit_smoothing : float
        Width of the smooth minimum/maximum that combines the runners' limits [-] (λ units).
    pump_nominal_omega1, turbine_nominal_omega1 : float
        Runner 1 speed of the nominal point [rad/s].
    pump_nominal_zeta, turbine_nominal_zeta : float
        Speed ratio of the nominal point [-].
    """

    radius_ratio: float = 0.7
    beta_in1: float = 68.8
    beta_out1: float = 52.61
    beta_in2: float = 70.22
    beta_out2: float = 63.89
    slip1: float = 0.9687
    slip2: float = 0.8368
    turning1: float = 0.8099
    turning2: float = 0.8099
    k_inc1: float = 1.7545
    k_inc2: float = 2.3111
    k_fr1: float = 0.0324
    k_fr2: float = 0.0242
    interaction: float = 0.15
    pump_stall_incidence: float = 6.0
    pump_eta_min: float = 0.35
    turbine_eta_min: float = 0.35
    turbine_incidence: float = 20.0
    limit_smoothing: float = 0.05
    pump_nominal_omega1: float = 144.7
    pump_nominal_zeta: float = 1.0
    turbine_nominal_omega1: float = 96.4
    turbine_nominal_zeta: float = 0.9

    def to_dict(self) -> dict[str, float]:
        """The parameters as a JSON-serialisable dict (name → float)."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MeanlineParams:
        """Rebuild parameters from :meth:`to_dict`; unknown or missing keys are an error."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        missing = sorted(names - set(d))
        if unknown or missing:
            raise InputError(
                f"meanline parameters: unknown keys {unknown}, missing keys {missing}"
            )
        return cls(**{k: float(d[k]) for k in names})


def _check_mode(mode: str) -> str:
    if mode not in ("pump", "turbine"):
        raise InputError(f"mode {mode!r}: unknown mode, expected 'pump' or 'turbine'")
    return mode


def _soft_max(a: np.ndarray, b: np.ndarray, width: float) -> np.ndarray:
    """Log-sum-exp maximum, ≥ max(a, b) and at most ``width·ln 2`` above it."""
    m = np.maximum(a, b)
    if width <= 0.0:
        return m
    return m + width * np.log(np.exp((a - m) / width) + np.exp((b - m) / width))


def _soft_min(a: np.ndarray, b: np.ndarray, width: float) -> np.ndarray:
    return -_soft_max(-a, -b, width)


def _quadratic(F0, F1, F2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients (a, b, c) of the quadratic a·x² + b·x + c through (0, F0), (1, F1), (2, F2)."""
    a = 0.5 * (F2 - 2.0 * F1 + F0)
    return a, F1 - F0 - a, F0


def _quadratic_crossing(F0, F1, F2, rising: bool) -> np.ndarray:
    """Root of the quadratic through (0, F0), (1, F1), (2, F2) where it crosses zero upwards
    (``rising``) or downwards. NaN where there is no such crossing."""
    a, b, c = _quadratic(F0, F1, F2)
    disc = b * b - 4.0 * a * c
    sq = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
    # numerically stable pair of roots
    q = -0.5 * (b + np.where(b >= 0.0, sq, -sq))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = np.where(a != 0.0, q / a, np.nan)
        r2 = np.where(q != 0.0, c / q, np.nan)
    slope1 = 2.0 * a * r1 + b
    slope2 = 2.0 * a * r2 + b
    want = 1.0 if rising else -1.0
    ok1 = np.isfinite(r1) & (want * slope1 > 0.0)
    ok2 = np.isfinite(r2) & (want * slope2 > 0.0)
    return np.where(ok1, r1, np.where(ok2, r2, np.nan))


class MeanlineRPT:
    """The meanline CR RPT: dimensionless characteristics, stability limits, operating points.

    Parameters
    ----------
    params : MeanlineParams, optional
        Model parameters; the tuned defaults when omitted.
    R : float
        Runner tip radius [m].
    A : float
        Runner (flow) area [m²].
    rho : float
        Water density [kg/m³].
    g : float
        Gravitational acceleration [m/s²].
    """

    def __init__(self, params: MeanlineParams | None = None, *, R: float = 0.138,
                 A: float = 0.0598, rho: float = 998.0, g: float = 9.81) -> None:
        self.params = params if params is not None else MeanlineParams()
        self.R = float(R)
        self.A = float(A)
        self.rho = float(rho)
        self.g = float(g)
        p = self.params
        self._rm = p.radius_ratio
        self._t_in = (math.tan(math.radians(p.beta_in1)), math.tan(math.radians(p.beta_in2)))
        self._t_out = (math.tan(math.radians(p.beta_out1)), math.tan(math.radians(p.beta_out2)))

    # -- dimensionless model -------------------------------------------------------------------

    def _terms(self, mode: str, lam1, zeta) -> dict[str, np.ndarray]:
        """Euler head coefficients, loss coefficients and inlet flow tangents per runner."""
        p = self.params
        lam1, zeta = np.broadcast_arrays(np.asarray(lam1, dtype=float),
                                         np.asarray(zeta, dtype=float))
        U1 = self._rm * lam1
        U2 = self._rm * zeta * lam1
        ti1, ti2 = self._t_in
        to1, to2 = self._t_out
        chi = p.interaction
        if mode == "pump":
            # runner 1: no pre-swirl; its outlet swirl (runner-1 frame) is σ1·U1 − tan β_out1,
            # shifted by −χ·Δ2 towards what runner 2's leading edge accepts, where
            # Δ2 = U2 + c_u1 − tan β_in2 is runner 2's inlet mismatch (solved for c_u1)
            cu1 = (p.slip1 * U1 - to1 - chi * (U2 - ti2)) / (1.0 + chi)
            win1, wout1 = U1, U1 - cu1                     # |w_u| at inlet and outlet
            cth1 = 2.0 * U1 * cu1
            inc1 = p.k_inc1 * (win1 - ti1) ** 2
            # runner 2: inlet swirl -cu1 in its own frame
            cu2 = p.slip2 * U2 - to2
            win2, wout2 = U2 + cu1, U2 - cu2
            cth2 = 2.0 * U2 * (cu2 + cu1)
            inc2 = p.k_inc2 * (win2 - ti2) ** 2
        else:
            # runner 2 is upstream: no pre-swirl, its leading edge is its "out" edge; its outlet
            # swirl U2 − κ2·tan β_in2 is shifted by −χ·Δ1, Δ1 = U1 + c_u2 − tan β_out1
            cu2 = (U2 - p.turning2 * ti2 - chi * (U1 - to1)) / (1.0 + chi)
            win2, wout2 = U2, U2 - cu2
            cth2 = 2.0 * U2 * (0.0 - cu2)
            inc2 = p.k_inc2 * (win2 - to2) ** 2
            # runner 1: inlet swirl -cu2 in its own frame
            cin1 = -cu2
            cu1 = U1 - p.turning1 * ti1
            win1, wout1 = U1 - cin1, U1 - cu1
            cth1 = 2.0 * U1 * (cin1 - cu1)
            inc1 = p.k_inc1 * (win1 - to1) ** 2
        fr1 = p.k_fr1 * (1.0 + 0.5 * (win1**2 + wout1**2))
        fr2 = p.k_fr2 * (1.0 + 0.5 * (win2**2 + wout2**2))
        return {"Cth1": cth1, "Cth2": cth2, "L1": inc1 + fr1, "L2": inc2 + fr2,
                "win1": win1, "win2": win2}

    def coefficients(self, mode: str, lambda1, zeta) -> dict[str, np.ndarray]:
        """Head coefficients (eq. 1) and hydraulic efficiencies of both runners.

        Only meaningful inside :meth:`stability_limits` (outside them an efficiency may leave
        (0, 1] or a head coefficient become negative; the values are returned as computed).

        Parameters
        ----------
        mode : {"pump", "turbine"}
            Operating mode.
        lambda1 : array_like
            Tip speed ratio of runner 1, eq. (2) [-].
        zeta : array_like
            Speed ratio ω2/ω1 [-]; broadcast against ``lambda1``.

        Returns
        -------
        dict of numpy.ndarray
            ``Ch1``, ``Ch2`` [-], ``eta1``, ``eta2`` [-].
        """
        _check_mode(mode)
        t = self._terms(mode, lambda1, zeta)
        out: dict[str, np.ndarray] = {}
        with np.errstate(divide="ignore", invalid="ignore"):
            for i in ("1", "2"):
                cth, loss = t["Cth" + i], t["L" + i]
                if mode == "pump":
                    ch = cth - loss
                    eta = ch / cth
                else:
                    ch = cth + loss
                    eta = cth / ch
                out["Ch" + i] = ch
                out["eta" + i] = eta
        return {k: out[k] for k in ("Ch1", "Ch2", "eta1", "eta2")}

    def euler_coefficients(self, mode: str, lambda1, zeta) -> dict[str, np.ndarray]:
        """Euler (theoretical) head coefficients ``Cth1``, ``Cth2`` of both runners [-]."""
        _check_mode(mode)
        t = self._terms(mode, lambda1, zeta)
        return {"Cth1": t["Cth1"], "Cth2": t["Cth2"]}

    def combined_efficiency(self, mode: str, lambda1, zeta) -> np.ndarray:
        """Efficiency of both runners together: pump ``ΣC_h/ΣC_th``, turbine ``ΣC_th/ΣC_h`` [-].

        Equal to ``ρgQ(h1+h2)/(τ1ω1+τ2ω2)`` in pump mode and its inverse in turbine mode.
        """
        _check_mode(mode)
        t = self._terms(mode, lambda1, zeta)
        cth = t["Cth1"] + t["Cth2"]
        loss = t["L1"] + t["L2"]
        with np.errstate(divide="ignore", invalid="ignore"):
            if mode == "pump":
                return (cth - loss) / cth
            return cth / (cth + loss)

    # -- stability limits ------------------------------------------------------------------------

    def _efficiency_crossing(self, mode: str, zeta: np.ndarray, runner: str,
                             eta_min: float, rising: bool) -> np.ndarray:
        """λ1 where runner's efficiency equals ``eta_min`` (a quadratic in λ1 at fixed ζ)."""
        vals = []
        for lam in (0.0, 1.0, 2.0):
            t = self._terms(mode, np.full_like(zeta, lam), zeta)
            cth, loss = t["Cth" + runner], t["L" + runner]
            if mode == "pump":      # C_h − η_min·C_th = (1 − η_min)·C_th − L
                vals.append((1.0 - eta_min) * cth - loss)
            else:                   # C_th − η_min·C_h = (1 − η_min)·C_th − η_min·L
                vals.append((1.0 - eta_min) * cth - eta_min * loss)
        return _quadratic_crossing(*vals, rising=rising)

    def _incidence_crossing(self, mode: str, zeta: np.ndarray, runner: str,
                            flow_angle: float) -> np.ndarray:
        """λ1 where runner's relative inlet flow angle atan(|w_u,in|) equals ``flow_angle`` [rad].

        ``|w_u,in|`` is linear in λ1 at fixed ζ; NaN where it does not vary with λ1.
        """
        w0 = self._terms(mode, np.zeros_like(zeta), zeta)["win" + runner]
        w1 = self._terms(mode, np.ones_like(zeta), zeta)["win" + runner] - w0
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (math.tan(flow_angle) - w0) / w1
        return np.where(w1 > 0.0, lam, np.nan)

    def _slope_limit(self, mode: str, zeta: np.ndarray) -> np.ndarray:
        """λ1 above which the total head h1 + h2 at fixed speeds has the unstable slope.

        At fixed ω1, ω2 the head is ``h ∝ c_m²·C(λ1)`` with ``λ1 ∝ 1/c_m``, so
        ``dh/dQ ∝ 2C − λ1·C' = b·λ1 + 2c`` for ``C = a·λ1² + b·λ1 + c`` (C = C_h1 + C_h2). A pump is
        stable while dh/dQ < 0, a turbine while dh/dQ > 0; +inf where the slope never turns.
        """
        vals = []
        for lam in (0.0, 1.0, 2.0):
            c = self.coefficients(mode, np.full_like(zeta, lam), zeta)
            vals.append(c["Ch1"] + c["Ch2"])
        _, b, c0 = _quadratic(*vals)
        turns = b > 0.0 if mode == "pump" else b < 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(turns, -2.0 * c0 / b, np.inf)

    def stability_limits(self, mode: str, zeta) -> tuple[np.ndarray, np.ndarray]:
        """Stability limits of λ1 as smooth functions of the speed ratio (see the module notes).

        Parameters
        ----------
        mode : {"pump", "turbine"}
            Operating mode.
        zeta : array_like
            Speed ratio ω2/ω1 [-].

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            ``lambda1_min``, ``lambda1_max`` [-], shaped like ``zeta`` (float for a scalar).
        """
        _check_mode(mode)
        p = self.params
        z = np.asarray(zeta, dtype=float)
        scalar = z.ndim == 0
        z = np.atleast_1d(z)
        if mode == "pump":
            # a runner stalls when its inlet incidence atan(|w_u,in|) − β_in reaches i_s
            i_s = math.radians(p.pump_stall_incidence)
            stall1 = self._incidence_crossing(mode, z, "1", math.radians(p.beta_in1) + i_s)
            stall2 = self._incidence_crossing(mode, z, "2", math.radians(p.beta_in2) + i_s)
            lam_max = _soft_min(_soft_min(stall1, stall2, p.limit_smoothing),
                                self._slope_limit(mode, z), p.limit_smoothing)
            low1 = self._efficiency_crossing(mode, z, "1", p.pump_eta_min, rising=True)
            low2 = self._efficiency_crossing(mode, z, "2", p.pump_eta_min, rising=True)
            lam_min = _soft_max(low1, low2, p.limit_smoothing)
        else:
            # the flow separates when the incidence atan(|w_u,in|) − β_out reaches −i_t
            i_t = math.radians(p.turbine_incidence)
            sep1 = self._incidence_crossing(mode, z, "1", math.radians(p.beta_out1) - i_t)
            sep2 = self._incidence_crossing(mode, z, "2", math.radians(p.beta_out2) - i_t)
            lam_min = _soft_max(sep1, sep2, p.limit_smoothing)
            high1 = self._efficiency_crossing(mode, z, "1", p.turbine_eta_min, rising=False)
            high2 = self._efficiency_crossing(mode, z, "2", p.turbine_eta_min, rising=False)
            lam_max = _soft_min(_soft_min(high1, high2, p.limit_smoothing),
                                self._slope_limit(mode, z), p.limit_smoothing)
        if not (np.all(np.isfinite(lam_min)) and np.all(np.isfinite(lam_max))
                and np.all(lam_max > lam_min)):
            raise ComputationError(
                f"meanline model, {mode} mode: no stable λ1 range at some ζ in "
                f"[{z.min():g}, {z.max():g}] (parameters out of their valid range)"
            )
        if scalar:
            return float(lam_min[0]), float(lam_max[0])
        return lam_min, lam_max

    # -- dimensional operating points -------------------------------------------------------------

    def operating_point(self, mode: str, omega1, omega2, Q, R: float | None = None,
                        A: float | None = None, rho: float | None = None,
                        g: float | None = None) -> dict[str, np.ndarray]:
        """Heads, torque magnitudes and efficiencies at given speeds and flow rate.

        Parameters
        ----------
        mode : {"pump", "turbine"}
            Operating mode.
        omega1, omega2 : array_like
            Runner speeds, > 0 [rad/s].
        Q : array_like
            Flow rate, > 0 [m³/s].
        R, A, rho, g : float, optional
            Runner radius [m], runner area [m²], density [kg/m³], gravity [m/s²]; the model's own
            when omitted.

        Returns
        -------
        dict of numpy.ndarray
            ``h1``, ``h2`` [m], ``tau1``, ``tau2`` (torque magnitudes, eq. 3) [N·m], ``eta1``,
            ``eta2`` [-], ``lambda1``, ``lambda2``, ``zeta`` [-], ``Ch1``, ``Ch2`` [-].
        """
        _check_mode(mode)
        R = self.R if R is None else float(R)
        A = self.A if A is None else float(A)
        rho = self.rho if rho is None else float(rho)
        g = self.g if g is None else float(g)
        omega1, omega2, Q = np.broadcast_arrays(np.asarray(omega1, dtype=float),
                                                np.asarray(omega2, dtype=float),
                                                np.asarray(Q, dtype=float))
        lam1 = hydraulics.tip_speed_ratio(omega1, Q, R, A)
        lam2 = hydraulics.tip_speed_ratio(omega2, Q, R, A)
        zeta = omega2 / omega1
        c = self.coefficients(mode, lam1, zeta)
        out: dict[str, Any] = {}
        for i, om in (("1", omega1), ("2", omega2)):
            h = hydraulics.head_from_coefficient(c["Ch" + i], Q, A, g)
            tau = np.abs(hydraulics.hydraulic_torque(mode, Q, h, c["eta" + i], om, rho, g))
            out["h" + i] = h
            out["tau" + i] = tau
        out.update(eta1=c["eta1"], eta2=c["eta2"], lambda1=lam1, lambda2=lam2, zeta=zeta,
                   Ch1=c["Ch1"], Ch2=c["Ch2"])
        return out

    def four_quadrant(self, mode: str, omega1, omega2, Q, R: float | None = None,
                      A: float | None = None, rho: float | None = None,
                      g: float | None = None) -> dict[str, np.ndarray]:
        """Heads and signed hydraulic torques at any signs of flow and speeds (issue 16).

        The four-quadrant surrogate of this model, :func:`rptcal.synth.four_quadrant.four_quadrant`:
        inputs and outputs in the frame of ``mode`` (SPEC §1, §7.1), ``h1``, ``h2`` [m] and
        ``tau_h1``, ``tau_h2`` [N·m] (τ_h > 0 drives the runner); inside the stability limits
        ``h_i`` and ``|tau_h,i|`` equal :meth:`operating_point`'s.
        """
        from rptcal.synth import four_quadrant as fq4

        return fq4.four_quadrant(self, mode, omega1, omega2, Q, R=R, A=A, rho=rho, g=g)

    def four_quadrant_coefficients(self, mode: str, x, psi) -> dict[str, np.ndarray]:
        """Suter-type coefficients ``WH1, WH2, WB1, WB2`` [-] at directions (x, ψ) [rad] of the
        frame of ``mode`` (:func:`rptcal.synth.four_quadrant.four_quadrant_coefficients`)."""
        from rptcal.synth import four_quadrant as fq4

        return fq4.four_quadrant_coefficients(self, mode, x, psi)

    def nominal(self, mode: str) -> dict[str, float]:
        """The nominal point: best combined efficiency on the nominal ζ line at the nominal ω1.

        Returns
        -------
        dict of float
            ``omega1``, ``omega2`` [rad/s], ``Q`` [m³/s], ``h1``, ``h2`` [m], ``tau1``, ``tau2``
            [N·m], ``P`` (shaft power of both runners, τ1ω1 + τ2ω2) [W], ``eta`` (combined) [-],
            and ``lambda1``, ``zeta`` [-].
        """
        _check_mode(mode)
        p = self.params
        omega1 = getattr(p, f"{mode}_nominal_omega1")
        zeta = getattr(p, f"{mode}_nominal_zeta")
        lo, hi = self.stability_limits(mode, zeta)
        res = minimize_scalar(lambda lam: -float(self.combined_efficiency(mode, lam, zeta)),
                              bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-10 * hi})
        lam1 = float(res.x)
        omega2 = zeta * omega1
        Q = float(hydraulics.flow_from_tip_speed_ratio(lam1, omega1, self.R, self.A))
        op = self.operating_point(mode, omega1, omega2, Q)
        P = float(op["tau1"] * omega1 + op["tau2"] * omega2)
        hyd = self.rho * self.g * Q * float(op["h1"] + op["h2"])
        eta = hyd / P if mode == "pump" else P / hyd
        return {"omega1": float(omega1), "omega2": float(omega2), "Q": Q,
                "h1": float(op["h1"]), "h2": float(op["h2"]), "tau1": float(op["tau1"]),
                "tau2": float(op["tau2"]), "P": P, "eta": float(eta), "lambda1": lam1,
                "zeta": float(zeta)}

    # -- (de)serialisation -------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable description: parameters and machine constants."""
        return {"meanline_params": self.params.to_dict(),
                "machine": {"R": self.R, "A": self.A, "rho": self.rho, "g": self.g}}

    @classmethod
    def from_truth(cls, d: dict[str, Any]) -> MeanlineRPT:
        """Rebuild the model from :func:`rptcal.synth.cfd.cfd_truth`'s dict.

        Parameters
        ----------
        d : dict
            The dict of ``cfd_truth`` (keys ``meanline_params`` and ``machine``), or a truth
            document that holds it under the key ``"cfd"``.
        """
        if "meanline_params" not in d and isinstance(d.get("cfd"), dict):
            d = d["cfd"]
        try:
            params = MeanlineParams.from_dict(d["meanline_params"])
            m = d["machine"]
            return cls(params, R=m["R"], A=m["A"], rho=m["rho"], g=m["g"])
        except KeyError as exc:
            raise InputError(f"meanline truth: missing key {exc.args[0]!r}") from None


def steady_flow(mode: str, omega1: float, omega2: float, fallhead: float, rig: Any,
                model: MeanlineRPT) -> float:
    """Steady flow rate of the RPT in its conduit at fixed runner speeds.

    Solves ``h1 + h2 − Δh − h_loss(Q) = 0`` (pump) or ``Δh − h1 − h2 − h_loss(Q) = 0`` (turbine)
    for Q with Brent's method on the flow range that keeps λ1 inside the stability limits at
    ζ = ω2/ω1. Heads come from ``model`` with the rig's R, A, ρ, g; ``h_loss`` is
    :func:`rptcal.hydraulics.conduit_head_loss` (eq. 4–6).

    Parameters
    ----------
    mode : {"pump", "turbine"}
        Operating mode.
    omega1, omega2 : float
        Runner speeds, > 0 [rad/s].
    fallhead : float
        Level difference between the reservoirs Δh [m].
    rig : rptcal.rig.Rig or duck-typed equivalent
        Uses ``rig.machine.runner_radius``, ``runner_area``, ``rho``, ``g`` and the conduit.
    model : MeanlineRPT
        The RPT model.

    Returns
    -------
    float
        Flow rate Q [m³/s].

    Raises
    ------
    ComputationError
        If there is no steady point with λ1 inside the stability limits.
    """
    _check_mode(mode)
    m = rig.machine
    R, A, rho, g = float(m.runner_radius), float(m.runner_area), float(m.rho), float(m.g)
    if not (omega1 > 0.0 and omega2 > 0.0):
        raise InputError(f"steady flow: speeds must be > 0, got omega1={omega1}, omega2={omega2}")
    zeta = omega2 / omega1
    lam_min, lam_max = model.stability_limits(mode, zeta)
    q_lo = float(hydraulics.flow_from_tip_speed_ratio(lam_max, omega1, R, A))
    q_hi = float(hydraulics.flow_from_tip_speed_ratio(lam_min, omega1, R, A))
    sign = 1.0 if mode == "pump" else -1.0

    def balance(Q: float) -> float:
        op = model.operating_point(mode, omega1, omega2, Q, R=R, A=A, rho=rho, g=g)
        h_rpt = float(op["h1"] + op["h2"])
        return sign * (h_rpt - fallhead) - float(hydraulics.conduit_head_loss(Q, rig))

    f_lo, f_hi = balance(q_lo), balance(q_hi)
    if not (f_lo * f_hi <= 0.0):
        raise ComputationError(
            f"steady flow, {mode} mode: no steady point inside the stability limits at "
            f"omega1={omega1:g} rad/s, omega2={omega2:g} rad/s, fallhead={fallhead:g} m "
            f"(Q from {q_lo:.4g} to {q_hi:.4g} m³/s)"
        )
    return float(brentq(balance, q_lo, q_hi, xtol=1e-12, rtol=1e-12))
