"""Hydraulic relations of the CR RPT and its conduit, eq. (1)–(6) of the paper.

Pure functions on SI numbers and numpy arrays (every function broadcasts its array arguments):

* eq. (1) head coefficient ``C_h = g·h / (½(Q/A)²)`` and its inverse;
* eq. (2) tip speed ratio ``λ = R·ω / (Q/A)`` and its inverse;
* eq. (3) hydraulic torque on a runner with the signs of SPEC §1, and the efficiency that a torque
  measurement implies;
* eq. (4)–(6) conduit losses: Darcy–Weisbach friction with the fully rough Colebrook friction factor
  as printed in the paper (eq. 5) or the full Colebrook–White equation, and minor losses.

Modes are the strings ``"pump"`` and ``"turbine"`` (SPEC §1).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from rptcal.conventions import MODES
from rptcal.errors import ComputationError, ConfigError, InputError

#: Reynolds number below which :func:`colebrook_white` uses the laminar friction factor 64/Re [-]
RE_LAMINAR = 2300.0

_LN10 = math.log(10.0)


def _check_mode(mode: str) -> str:
    if mode not in MODES:
        raise InputError(f"mode {mode!r}: unknown mode, expected 'pump' or 'turbine'")
    return mode


def _float(x: Any) -> np.ndarray | float:
    a = np.asarray(x, dtype=float)
    return a if a.ndim else float(a)


def _axial_velocity(Q, A) -> np.ndarray:
    """Mean axial velocity c_m = Q/A of eq. (1) and (2) [m/s]."""
    return np.asarray(Q, dtype=float) / np.asarray(A, dtype=float)


def _hydraulic_power(Q, h, rho, g) -> np.ndarray:
    """ρ·g·Q·h, the hydraulic power of eq. (3) [W]."""
    return rho * g * np.asarray(Q, dtype=float) * np.asarray(h, dtype=float)


# ---------------------------------------------------------------------------------------------
# eq. (1), (2): dimensionless runner characteristics
# ---------------------------------------------------------------------------------------------

def head_coefficient(h, Q, A, g):
    """Pressure head coefficient of a runner, eq. (1).

    ``C_h = g·h / (½·(Q/A)²)``: the net head divided by the dynamic head of the mean axial velocity.

    Parameters
    ----------
    h : array_like
        Net head across the runner [m].
    Q : array_like
        Flow rate through the RPT, non-zero [m³/s].
    A : float or array_like
        Runner (flow) area [m²].
    g : float
        Gravitational acceleration [m/s²].

    Returns
    -------
    numpy.ndarray or float
        Head coefficient C_h [-].

    Examples
    --------
    >>> round(head_coefficient(5.0, 0.3, 0.06, 9.81), 6)
    3.924
    """
    c_m = _axial_velocity(Q, A)
    return _float(g * np.asarray(h, dtype=float) / (0.5 * c_m**2))


def head_from_coefficient(Ch, Q, A, g):
    """Net head of a runner from its head coefficient, the inverse of eq. (1).

    Parameters
    ----------
    Ch : array_like
        Head coefficient C_h [-].
    Q : array_like
        Flow rate through the RPT [m³/s].
    A : float or array_like
        Runner (flow) area [m²].
    g : float
        Gravitational acceleration [m/s²].

    Returns
    -------
    numpy.ndarray or float
        Net head ``h = C_h·½(Q/A)²/g`` [m].
    """
    c_m = _axial_velocity(Q, A)
    return _float(np.asarray(Ch, dtype=float) * 0.5 * c_m**2 / g)


def tip_speed_ratio(omega, Q, R, A):
    """Tip speed ratio of a runner, eq. (2): ``λ = R·ω / (Q/A)``.

    Parameters
    ----------
    omega : array_like
        Runner speed in its own direction of rotation [rad/s].
    Q : array_like
        Flow rate through the RPT, non-zero [m³/s].
    R : float
        Runner (tip) radius [m].
    A : float
        Runner (flow) area [m²].

    Returns
    -------
    numpy.ndarray or float
        Tip speed ratio λ [-].

    Examples
    --------
    >>> round(tip_speed_ratio(150.0, 0.37, 0.138, 0.0598), 6)
    3.345568
    """
    return _float(R * np.asarray(omega, dtype=float) / _axial_velocity(Q, A))


def flow_from_tip_speed_ratio(lam, omega, R, A):
    """Flow rate that gives a runner the tip speed ratio ``lam``, the inverse of eq. (2).

    Parameters
    ----------
    lam : array_like
        Tip speed ratio λ, non-zero [-].
    omega : array_like
        Runner speed [rad/s].
    R : float
        Runner (tip) radius [m].
    A : float
        Runner (flow) area [m²].

    Returns
    -------
    numpy.ndarray or float
        Flow rate ``Q = A·R·ω/λ`` [m³/s].
    """
    return _float(A * R * np.asarray(omega, dtype=float) / np.asarray(lam, dtype=float))


# ---------------------------------------------------------------------------------------------
# eq. (3): hydraulic torque and efficiency
# ---------------------------------------------------------------------------------------------

def hydraulic_torque(mode, Q, h, eta, omega, rho, g):
    """Hydraulic torque on a runner, eq. (3), signed per SPEC §1.

    The torque is positive in the runner's direction of rotation: in turbine mode the water drives
    the runner, ``τ_h = +ρ·g·Q·h·η/ω`` (eq. 3 as printed); in pump mode the water loads it and the
    efficiency moves to the denominator, ``τ_h = −ρ·g·Q·h/(η·ω)``.

    Parameters
    ----------
    mode : {"pump", "turbine"}
        Operating mode.
    Q : array_like
        Flow rate through the RPT, > 0 in the direction of the mode [m³/s].
    h : array_like
        Net head across the runner, > 0 [m].
    eta : array_like
        Hydraulic efficiency of the runner, 0 < η ≤ 1 [-].
    omega : array_like
        Runner speed in its own direction of rotation, non-zero [rad/s].
    rho : float
        Water density [kg/m³].
    g : float
        Gravitational acceleration [m/s²].

    Returns
    -------
    numpy.ndarray or float
        Hydraulic torque τ_h [N·m].

    Examples
    --------
    >>> round(hydraulic_torque("turbine", 0.29, 3.0, 0.9, 100.0, 998.0, 9.81), 6)
    76.658675
    """
    _check_mode(mode)
    eta = np.asarray(eta, dtype=float)
    omega = np.asarray(omega, dtype=float)
    hydraulic_power = _hydraulic_power(Q, h, rho, g)
    if mode == "turbine":
        return _float(hydraulic_power * eta / omega)
    return _float(-hydraulic_power / (eta * omega))


def efficiency_from_torque(mode, tau_abs, omega, Q, h, rho, g):
    """Hydraulic efficiency that a measured (or simulated) torque magnitude implies.

    The definitions of SPEC §3.2, consistent with eq. (3): ``η_turbine = τ·ω/(ρ·g·Q·h)`` (shaft power
    over hydraulic power) and ``η_pump = ρ·g·Q·h/(τ·ω)`` (hydraulic power over shaft power).

    Parameters
    ----------
    mode : {"pump", "turbine"}
        Operating mode.
    tau_abs : array_like
        Magnitude of the hydraulic torque on the runner [N·m].
    omega : array_like
        Runner speed [rad/s].
    Q : array_like
        Flow rate [m³/s].
    h : array_like
        Net head across the runner [m].
    rho : float
        Water density [kg/m³].
    g : float
        Gravitational acceleration [m/s²].

    Returns
    -------
    numpy.ndarray or float
        Hydraulic efficiency η [-].
    """
    _check_mode(mode)
    shaft_power = np.asarray(tau_abs, dtype=float) * np.asarray(omega, dtype=float)
    hydraulic_power = _hydraulic_power(Q, h, rho, g)
    if mode == "turbine":
        return _float(shaft_power / hydraulic_power)
    return _float(hydraulic_power / shaft_power)


# ---------------------------------------------------------------------------------------------
# eq. (4)–(6): conduit losses
# ---------------------------------------------------------------------------------------------

def colebrook_rough(e_over_D):
    """Darcy friction factor of a fully rough pipe, eq. (5) as printed in the paper.

    ``1/√f = −2·log10(e/(3.7·D))``: the Colebrook–White equation in the limit Re → ∞.

    Parameters
    ----------
    e_over_D : array_like
        Relative roughness e/D, with 0 < e/D < 3.7 [-].

    Returns
    -------
    numpy.ndarray or float
        Darcy friction factor f [-].

    Raises
    ------
    InputError
        If a relative roughness is not in (0, 3.7) (the formula has no finite positive value).

    Examples
    --------
    >>> round(colebrook_rough(1e-4), 6)
    0.01198
    """
    r = np.asarray(e_over_D, dtype=float)
    bad = ~((r > 0.0) & (r < 3.7))
    if np.any(bad):
        raise InputError(
            f"relative roughness e/D = {float(r[bad].ravel()[0])!r}: eq. (5) needs 0 < e/D < 3.7 "
            "(use friction_factor = 'colebrook' for a smooth pipe)"
        )
    return _float((-2.0 * np.log10(r / 3.7)) ** -2)


def colebrook_white(Re, e_over_D):
    """Darcy friction factor from the full Colebrook–White equation, with a laminar branch.

    Turbulent (Re ≥ 2300): the implicit equation ``1/√f = −2·log10(e/(3.7·D) + 2.51/(Re·√f))`` is
    solved for ``x = 1/√f`` by Newton's method, started from the explicit Swamee–Jain
    approximation; ``x ↦ x + 2·log10(a + b·x)`` is increasing and concave, so Newton's iterates
    converge monotonically, in a few steps, to machine precision. Laminar (Re < 2300, the usual
    transition value ``RE_LAMINAR``): the Hagen–Poiseuille value ``f = 64/Re``. The two branches
    are not continuous at the transition (as in the Moody chart, where the transition region is
    not defined).

    Parameters
    ----------
    Re : array_like
        Reynolds number ``|v|·D/ν``, > 0 [-].
    e_over_D : array_like
        Relative roughness e/D, ≥ 0 (0 is a hydraulically smooth pipe) [-].

    Returns
    -------
    numpy.ndarray or float
        Darcy friction factor f [-].

    Raises
    ------
    InputError
        If a Reynolds number is not positive or a relative roughness is negative.
    ComputationError
        If the iteration does not converge (not expected for valid input).

    Examples
    --------
    >>> round(colebrook_white(1e5, 1e-4), 6)
    0.018514
    """
    Re, r = np.broadcast_arrays(np.asarray(Re, dtype=float), np.asarray(e_over_D, dtype=float))
    if not np.all(Re > 0.0):
        raise InputError("Reynolds number: must be > 0 for the Colebrook–White friction factor")
    if not np.all(r >= 0.0):
        raise InputError("relative roughness e/D: must be >= 0")
    f = np.empty(Re.shape)
    laminar = Re < RE_LAMINAR
    f[laminar] = 64.0 / Re[laminar]
    turb = ~laminar
    if np.any(turb):
        Ret, a = Re[turb], r[turb] / 3.7
        b = 2.51 / Ret
        # Swamee–Jain explicit start value
        x = -2.0 * np.log10(a + 5.74 / Ret**0.9)
        for _ in range(50):
            arg = a + b * x
            g_val = x + 2.0 * np.log10(arg)
            dg = 1.0 + 2.0 * b / (arg * _LN10)
            step = g_val / dg
            x = x - step
            if np.all(np.abs(step) <= 1e-14 * np.abs(x)):
                break
        else:
            raise ComputationError("Colebrook–White friction factor: Newton iteration did not converge")
        f[turb] = x**-2
    return _float(f)


def darcy_weisbach_head(f, L, D, v, g):
    """Major (friction) head loss of a pipe segment, eq. (4) for a segment of constant diameter.

    ``h = f·(L/D)·v·|v|/(2g)``: for v > 0 exactly eq. (4); the loss keeps the sign of v so that it
    always opposes the flow.

    Parameters
    ----------
    f : array_like
        Darcy friction factor [-].
    L : array_like
        Segment length [m].
    D : array_like
        Segment diameter [m].
    v : array_like
        Mean flow velocity in the segment [m/s].
    g : float
        Gravitational acceleration [m/s²].

    Returns
    -------
    numpy.ndarray or float
        Head loss [m].

    Examples
    --------
    >>> round(darcy_weisbach_head(0.02, 10.0, 0.5, 2.0, 9.81), 6)
    0.081549
    """
    # eq. (6) with the coefficient k = f·L/D (the same operations in the same order)
    return minor_loss_head(np.asarray(f, dtype=float) * np.asarray(L, dtype=float)
                           / np.asarray(D, dtype=float), v, g)


def minor_loss_head(k_total, v, g):
    """Minor (local) head loss, eq. (6): ``h = Σk·v·|v|/(2g)``, signed like v.

    Parameters
    ----------
    k_total : array_like
        Sum of the minor loss coefficients referred to the velocity ``v`` [-].
    v : array_like
        Reference flow velocity [m/s].
    g : float
        Gravitational acceleration [m/s²].

    Returns
    -------
    numpy.ndarray or float
        Head loss, with the sign of ``v`` [m].

    Examples
    --------
    >>> round(minor_loss_head(7.65, 2.0, 9.81), 6)
    1.559633
    """
    v = np.asarray(v, dtype=float)
    return _float(np.asarray(k_total, dtype=float) * v * np.abs(v) / (2.0 * g))


def _segments(conduit: Any) -> list[tuple[float, float]]:
    segs = getattr(conduit, "segments", None)
    if segs:
        return [(float(s.length), float(s.diameter)) for s in segs]
    return [(float(conduit.length), float(conduit.diameter))]


def conduit_head_loss(Q, rig):
    """Total head loss of the conduit at flow ``Q``, eq. (4)–(6), per segment.

    ``h_loss = Σ_j f_j·(L_j/D_j)·v_j|v_j|/(2g) + Σ_i k_i·v_ref|v_ref|/(2g)`` with ``v_j = Q/(π D_j²/4)``.
    The friction factor of each segment follows ``rig.conduit.friction_factor``: ``"rough"`` is
    eq. (5) as printed (fully rough, independent of Q); ``"colebrook"`` is the full Colebrook–White
    equation at the segment's Reynolds number ``|v_j|·D_j/ν`` (laminar 64/Re below Re 2300), see
    :func:`colebrook_white`. The minor losses (eq. 6) are referred to the velocity ``v_ref`` of the
    first segment, the conduit's reference section (the paper's conduit has one diameter). The
    loss has the sign of Q (it opposes the flow) and is 0 at Q = 0.

    Parameters
    ----------
    Q : array_like
        Flow rate [m³/s].
    rig : rptcal.rig.Rig or duck-typed equivalent
        Uses ``rig.machine.g``, ``rig.machine.nu``, ``rig.conduit.segments`` (each ``.length`` [m]
        and ``.diameter`` [m]; or ``rig.conduit.length`` and ``.diameter`` when there are no
        segments), ``rig.conduit.roughness`` (absolute, [m]), ``rig.conduit.friction_factor``
        (``"rough"`` or ``"colebrook"``) and ``rig.conduit.minor_losses`` (name → k [-]).

    Returns
    -------
    numpy.ndarray or float
        Head loss [m].

    Raises
    ------
    ConfigError
        If the friction factor option is unknown.
    """
    Q = np.asarray(Q, dtype=float)
    g = float(rig.machine.g)
    conduit = rig.conduit
    option = str(conduit.friction_factor)
    if option not in ("rough", "colebrook"):
        raise ConfigError(
            f"rig [conduit] friction_factor = {option!r}: expected 'rough' or 'colebrook'"
        )
    roughness = float(conduit.roughness)
    segments = _segments(conduit)
    total = np.zeros(Q.shape)
    for length, diameter in segments:
        v = Q / (0.25 * math.pi * diameter**2)
        if option == "rough":
            f = colebrook_rough(roughness / diameter)
        else:
            Re = np.abs(v) * diameter / float(rig.machine.nu)
            f = np.zeros(Q.shape)
            moving = Re > 0.0
            if np.any(moving):
                f[moving] = colebrook_white(Re[moving], roughness / diameter)
        total = total + darcy_weisbach_head(f, length, diameter, v, g)
    k_fwd, k_rev = minor_loss_sums(conduit.minor_losses or {})
    v_ref = Q / (0.25 * math.pi * segments[0][1] ** 2)
    total = total + np.where(Q >= 0.0, minor_loss_head(k_fwd, v_ref, g),
                             minor_loss_head(k_rev, v_ref, g))
    return _float(total)


#: Minor-loss names whose fitting changes role when the flow reverses (SPEC §2, eq. 6).
ENTRANCE, EXIT = "entrance", "exit"
#: Optional names of the coefficients of those two ends in reverse flow.
REVERSE_KEYS = {ENTRANCE: "entrance_reverse", EXIT: "exit_reverse"}


def minor_loss_sums(minor: Mapping[str, float]) -> tuple[float, float]:
    """Σk of the minor losses for forward and for reverse flow [-] (eq. 6).

    In reverse flow the conduit's exit becomes its entrance and the entrance its exit, so the two
    coefficients swap their roles: ``entrance_reverse`` (the inlet loss of the former exit) and
    ``exit_reverse`` (the discharge loss of the former entrance) replace ``entrance`` and
    ``exit`` when the map gives them. Without them the ends are taken as alike (the same inlet
    shape, a full discharge loss), and Σk is the same in both directions. The ``*_reverse``
    entries never count in forward flow. Every coefficient is referred to the conduit's reference
    section (the first segment).

    Parameters
    ----------
    minor : mapping of str to float
        Minor loss name → k [-].

    Returns
    -------
    (float, float)
        Σk forward (the mode's flow direction), Σk reverse [-].
    """
    reverse_names = set(REVERSE_KEYS.values())
    fwd = [float(k) for name, k in minor.items() if name not in reverse_names]
    rev = []
    for name, k in minor.items():
        if name in reverse_names:
            continue
        alt = REVERSE_KEYS.get(name)
        rev.append(float(minor[alt]) if alt is not None and alt in minor else float(k))
    return math.fsum(fwd), math.fsum(rev)
