"""The conduit of the runtime: head loss (eq. 4–6) and the flow rate (SPEC §2, paper §3.1, Fig. 3).

Given the runner speeds, the QSS RPT model (:mod:`rptcal.runtime.rpt`) gives the runner heads
h1(Q), h2(Q); the conduit between the reservoirs (level difference Δh) then fixes the flow::

    (Σ L_j/(g·A_j))·dQ/dt = H_drive(Q) − h_loss(Q)
    H_drive = h1 + h2 − Δh (pump),   Δh − h1 − h2 (turbine)

with ``h_loss`` the Darcy–Weisbach losses of each segment plus the minor losses (eq. 4–6), exactly
as :func:`rptcal.hydraulics.conduit_head_loss`: ``friction_factor = "rough"`` is eq. (5) as printed
(a constant friction factor per segment, so h_loss = K·Q·|Q|); ``"colebrook"`` solves the full
Colebrook–White equation at each segment's Reynolds number by Newton's method (laminar 64/Re
below Re = 2300), the minor losses referred to the first segment's velocity.

Two flow models (``rig.conduit.water_inertia``):

* rigid water column (default): Q is a state, advanced every step by the project's one
  integrator (:func:`rptcal.integrator.rk4_kernel`) with the speeds held over the step;
* quasi-static: Q is the root of ``H_drive(Q) = h_loss(Q)`` at the current speeds, found by a
  bracketing solve (Illinois regula falsi on the flow range inside the stability limits, warm
  started from the previous Q) that always returns a finite flow: when the balance has no root
  inside the limits it returns the end of the range closest to balance and says so, and the
  emulator's λ watchdog (:mod:`rptcal.runtime.safety`) takes over.

The per-step functions are kernels (:func:`rptcal.integrator.kernel`); :class:`HydraulicSystem` is
the Python object that packs the RPT model and the conduit into a parameter buffer and calls them.
Each kernel at fixed speeds has an ``*_at`` variant that takes the speed context of
:func:`rptcal.runtime.rpt.speed_context` instead of the speeds (computed once for all the
evaluations of a step); the plain kernel computes the context and calls it.
"""

from __future__ import annotations

import math

from rptcal import hydraulics
from rptcal.errors import ComputationError, InputError
from rptcal.integrator import kernel
from rptcal.runtime.lookup import Pack
from rptcal.runtime.rpt import (
    R_AREA,
    R_G,
    R_RADIUS,
    R_TAB1,
    R_TURBINE,
    RPT_BASE,
    RPT_SIZE,
    _flow_limits,
    _flow_limits_at,
    _speeds_only,
    has_four_quadrant,
    heads_at,
    operating_point,
    pack_rpt,
    usable_range,
    with_four_quadrant_parts,
)

__all__ = [
    "CON_BASE",
    "CON_SIZE",
    "HYDRAULIC_SIZE",
    "pack_conduit",
    "pack_hydraulics",
    "head_loss",
    "colebrook_white_factor",
    "flow_balance",
    "flow_balance_at",
    "water_column_derivative",
    "water_column_derivative_at",
    "quasi_static_flow",
    "quasi_static_flow_at",
    "limited_flow",
    "limited_flow_at",
    "four_quadrant_flow",
    "four_quadrant_flow_at",
    "HydraulicSystem",
]

# --- the conduit block of the parameter buffer (at CON_BASE) --------------------------------------
CON_BASE = RPT_BASE + RPT_SIZE
C_FALLHEAD = 0       # Δh [m]
C_INERTANCE = 1      # Σ L_j/(g·A_j) [s²/m²]
C_WATER_INERTIA = 2  # 1.0: rigid water column, 0.0: quasi-static
C_COLEBROOK = 3      # 1.0: Colebrook–White with Re, 0.0: fully rough eq. (5)
C_KQ = 4             # "rough": h_loss = C_KQ·Q·|Q| [s²/m⁵]
C_KMINOR = 5         # Σk/(2·g·A_1²), minor losses [s²/m⁵]
C_NSEG = 6           # number of segments
C_SEG = 7            # offset of the segment data, 4 values each (see pack_conduit)
C_NU = 8             # kinematic viscosity [m²/s]
C_KQ_REV = 9         # C_KQ for reverse flow (entrance and exit losses swapped) [s²/m⁵]
C_KMINOR_REV = 10    # C_KMINOR for reverse flow [s²/m⁵]
CON_SIZE = 12
#: Size of the fixed RPT + conduit blocks at the start of every runtime parameter buffer.
HYDRAULIC_SIZE = CON_BASE + CON_SIZE

_LN10 = math.log(10.0)
_RE_LAMINAR = float(hydraulics.RE_LAMINAR)
_MAX_SOLVE = 100       # iterations of the bracketing solve (it converges in far fewer)


def pack_conduit(pack: Pack, rig, fallhead: float) -> None:
    """Fill the conduit block (at :data:`CON_BASE`) for a rig and a fallhead.

    Parameters
    ----------
    pack : Pack
        The buffer under construction.
    rig : rptcal.rig.Rig
        The rig: ``machine.g``, ``machine.nu``, the conduit segments, roughness, friction-factor
        option, water-inertia option and minor losses (SPEC §2).
    fallhead : float
        Level difference between the reservoirs Δh [m].
    """
    c = rig.conduit
    g = float(rig.machine.g)
    if not (math.isfinite(fallhead) and fallhead >= 0.0):
        raise InputError(f"fallhead = {fallhead!r}: must be a finite number ≥ 0 m")
    segs = [(float(s.length), float(s.diameter)) for s in c.segments]
    area1 = 0.25 * math.pi * segs[0][1] ** 2
    k_fwd, k_rev = hydraulics.minor_loss_sums(c.minor_losses or {})
    kminor = k_fwd / (2.0 * g * area1**2)
    kminor_rev = k_rev / (2.0 * g * area1**2)
    data = []
    kq = kminor
    kq_rev = kminor_rev
    for length, diameter in segs:
        area = 0.25 * math.pi * diameter**2
        coef = length / (diameter * 2.0 * g)          # f·coef·v|v| is eq. (4) of the segment
        rr = float(c.roughness) / diameter
        data += [coef, area, diameter, rr]
        if c.friction_factor == "rough":
            friction = float(hydraulics.colebrook_rough(rr)) * coef / area**2
            kq += friction
            kq_rev += friction
    b = CON_BASE
    pack.set(b + C_FALLHEAD, fallhead)
    pack.set(b + C_INERTANCE, c.inertance(g))
    pack.set(b + C_WATER_INERTIA, 1.0 if c.water_inertia else 0.0)
    pack.set(b + C_COLEBROOK, 1.0 if c.friction_factor == "colebrook" else 0.0)
    pack.set(b + C_KQ, kq)
    pack.set(b + C_KMINOR, kminor)
    pack.set(b + C_NSEG, len(segs))
    pack.set(b + C_SEG, pack.append(data))
    pack.set(b + C_NU, float(rig.machine.nu))
    pack.set(b + C_KQ_REV, kq_rev)
    pack.set(b + C_KMINOR_REV, kminor_rev)


def pack_hydraulics(pack: Pack, rig, mode: str, fallhead: float, mode_tables) -> None:
    """Fill the RPT and conduit blocks: the hydraulic model shared by every runtime model.

    Parameters
    ----------
    pack : Pack
        The buffer under construction, with at least :data:`HYDRAULIC_SIZE` fixed slots.
    rig : rptcal.rig.Rig
        The rig.
    mode : {"pump", "turbine"}
        Operating mode.
    fallhead : float
        Δh [m].
    mode_tables : rptcal.tables.ModeTables
        The C_h, η tables of the mode.
    """
    pack_rpt(pack, rig.machine, mode, mode_tables)
    pack_conduit(pack, rig, fallhead)


@kernel
def colebrook_white_factor(Re, rr):
    """Darcy friction factor from the Colebrook–White equation (as hydraulics.colebrook_white).

    Parameters
    ----------
    Re : float
        Reynolds number, ≥ 0 [-] (0 gives 0; below 2300 the laminar 64/Re).
    rr : float
        Relative roughness e/D [-].

    Returns
    -------
    float
        f [-].
    """
    if Re <= 0.0:
        return 0.0
    if Re < _RE_LAMINAR:
        return 64.0 / Re
    a = rr / 3.7
    b = 2.51 / Re
    x = -2.0 * math.log10(a + 5.74 / Re**0.9)
    for _ in range(50):
        arg = a + b * x
        step = (x + 2.0 * math.log10(arg)) / (1.0 + 2.0 * b / (arg * _LN10))
        x = x - step
        if abs(step) <= 1e-14 * abs(x):
            break
    return 1.0 / (x * x)


@kernel
def head_loss(P, Q):
    """Conduit head loss at flow Q, eq. (4)–(6), signed like Q (the entrance and exit losses
    swap in reverse flow, :func:`rptcal.hydraulics.minor_loss_sums`).

    Parameters
    ----------
    P : buffer
        Parameter buffer (conduit block).
    Q : float
        Flow rate [m³/s].

    Returns
    -------
    float
        h_loss [m].
    """
    b = CON_BASE
    rev = Q < 0.0
    if P[b + C_COLEBROOK] < 0.5:
        return P[b + (C_KQ_REV if rev else C_KQ)] * Q * abs(Q)
    total = P[b + (C_KMINOR_REV if rev else C_KMINOR)] * Q * abs(Q)
    nu = P[b + C_NU]
    o = int(P[b + C_SEG])
    for s in range(int(P[b + C_NSEG])):
        coef = P[o + 4 * s]
        v = Q / P[o + 4 * s + 1]
        re = abs(v) * P[o + 4 * s + 2] / nu
        total += colebrook_white_factor(re, P[o + 4 * s + 3]) * coef * v * abs(v)
    return total


@kernel
def flow_balance(P, Q, omega1, omega2):
    """``H_drive(Q) − h_loss(Q)``, the head that accelerates the water column [m].

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    Q : float
        Flow rate [m³/s].
    omega1, omega2 : float
        Runner speeds [rad/s].

    Returns
    -------
    (float, bool)
        The head balance [m] and whether both runners are inside their stability limits.
    """
    return flow_balance_at(P, Q, _speeds_only(P, omega1, omega2))


@kernel
def flow_balance_at(P, Q, sc):
    """:func:`flow_balance` with the speed context ``sc`` of the speeds
    (:func:`rptcal.runtime.rpt.speed_context`)."""
    h1, h2, inside = heads_at(P, Q, sc)
    dh = P[CON_BASE + C_FALLHEAD]
    if P[RPT_BASE + R_TURBINE] > 0.5:
        drive = dh - h1 - h2
    else:
        drive = h1 + h2 - dh
    return drive - head_loss(P, Q), inside


@kernel
def water_column_derivative(t, S, xo, P, do):
    """Rigid water column: state ``[Q, ω1, ω2]`` with the speeds held over the step.

    ``dQ/dt = (H_drive − h_loss)/(Σ L_j/(g·A_j))`` (SPEC §2); ``dω/dt = 0`` (zero-order hold of the
    measured speeds). The derivative signature of :func:`rptcal.integrator.rk4_kernel`.
    """
    water_column_derivative_at(S, xo, P, do, _speeds_only(P, S[xo + 1], S[xo + 2]))


@kernel
def water_column_derivative_at(S, xo, P, do, sc):
    """:func:`water_column_derivative` with the speed context ``sc`` of the state's speeds
    ``S[xo + 1]``, ``S[xo + 2]`` (bit for bit, :func:`rptcal.runtime.rpt.speed_context_in`)."""
    bal, inside = flow_balance_at(P, S[xo], sc)
    S[do] = bal / P[CON_BASE + C_INERTANCE]
    S[do + 1] = 0.0
    S[do + 2] = 0.0


@kernel
def quasi_static_flow(P, omega1, omega2, q_guess):
    """Flow rate with ``H_drive(Q) = h_loss(Q)`` at fixed speeds: a solve that never fails.

    The solve inside the stability limits (:func:`limited_flow`); where it finds no root there
    and the buffer has four-quadrant tables, :func:`four_quadrant_flow` (signed Q).

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    omega1, omega2 : float
        Runner speeds [rad/s].
    q_guess : float
        Warm start, e.g. the previous flow [m³/s].

    Returns
    -------
    (float, bool)
        Q [m³/s] (always finite) and whether it is a root at a described point.
    """
    return quasi_static_flow_at(P, _speeds_only(P, omega1, omega2), q_guess)


@kernel
def quasi_static_flow_at(P, sc, q_guess):
    """:func:`quasi_static_flow` with the speed context ``sc`` of the speeds
    (:func:`rptcal.runtime.rpt.speed_context`)."""
    q, ok = limited_flow_at(P, sc, q_guess)
    if ok or not has_four_quadrant(P):
        return q, ok
    return four_quadrant_flow_at(P, with_four_quadrant_parts(P, sc), q_guess)


@kernel
def limited_flow(P, omega1, omega2, q_guess):
    """Flow rate with ``H_drive(Q) = h_loss(Q)`` inside the stability limits: never fails.

    The root is bracketed by the flow range in which both runners are inside their stability
    limits and refined by the Illinois variant of regula falsi, first in a narrow bracket around
    ``q_guess`` when that brackets the root (the previous step's flow, so a step costs a few
    evaluations). Without a sign change over the range (no steady point inside the limits) the end
    of the range with the smaller imbalance is returned with ``ok = False``.

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    omega1, omega2 : float
        Runner speeds [rad/s].
    q_guess : float
        Warm start, e.g. the previous flow; ignored when not inside the range [m³/s].

    Returns
    -------
    (float, bool)
        Q [m³/s] (always finite and > 0) and whether it is a root inside the limits.
    """
    return limited_flow_at(P, _speeds_only(P, omega1, omega2), q_guess)


@kernel
def limited_flow_at(P, sc, q_guess):
    """:func:`limited_flow` with the speed context ``sc`` of the speeds
    (:func:`rptcal.runtime.rpt.speed_context`)."""
    omega1 = sc[0]
    omega2 = sc[1]
    q_lo, q_hi = _flow_limits_at(P, sc)
    if not q_lo <= q_hi:
        # the two runners' ranges do not overlap at this ζ: use runner 1's range alone
        w1 = omega1 if abs(omega1) > 1e-3 else 1e-3
        lo, hi, j, w, zok = usable_range(P, int(P[RPT_BASE + R_TAB1]), omega2 / w1)
        ar = P[RPT_BASE + R_AREA] * P[RPT_BASE + R_RADIUS] * abs(w1)
        q_lo = ar / hi
        q_hi = ar / lo
        if not (q_lo > 0.0 and q_lo <= q_hi and q_hi < math.inf):
            q = q_guess if (q_guess > 0.0 and q_guess < math.inf) else 1e-6
            return q, False
    f_lo, i_lo = flow_balance_at(P, q_lo, sc)
    f_hi, i_hi = flow_balance_at(P, q_hi, sc)
    if f_lo == 0.0:
        return q_lo, True
    if f_hi == 0.0:
        return q_hi, True
    if not f_lo * f_hi < 0.0:
        if abs(f_lo) <= abs(f_hi) or not math.isfinite(f_hi):
            return q_lo, False
        return q_hi, False
    a, fa, c, fc = q_lo, f_lo, q_hi, f_hi
    if q_guess > q_lo and q_guess < q_hi:
        d = 1e-3 * q_guess
        g0 = q_guess - d if q_guess - d > q_lo else q_lo
        g1 = q_guess + d if q_guess + d < q_hi else q_hi
        f0, i0 = flow_balance_at(P, g0, sc)
        f1, i1 = flow_balance_at(P, g1, sc)
        if f0 * f1 <= 0.0:
            a, fa, c, fc = g0, f0, g1, f1
        elif f0 * fa > 0.0:
            a, fa = g1, f1
        else:
            c, fc = g0, f0
        if fa == 0.0:
            return a, True
        if fc == 0.0:
            return c, True
    return _illinois(P, a, fa, c, fc, sc), True


@kernel
def _illinois(P, a, fa, c, fc, sc):
    """The root of the flow balance in [a, c], f(a)·f(c) < 0 (a < c), by the Illinois variant of
    regula falsi at the speed context ``sc``; returns the last iterate [m³/s]."""
    side = 0
    x = 0.5 * (a + c)
    for _ in range(_MAX_SOLVE):
        x_old = x
        x = (a * fc - c * fa) / (fc - fa)
        if not (x > a and x < c):
            x = 0.5 * (a + c)
        fx, ix = flow_balance_at(P, x, sc)
        if fx == 0.0:
            return x
        if fx * fc > 0.0:
            c, fc = x, fx
            if side == -1:
                fa = 0.5 * fa
            side = -1
        else:
            a, fa = x, fx
            if side == 1:
                fc = 0.5 * fc
            side = 1
        if abs(c - a) <= 1e-13 * max(abs(a), abs(c)) or abs(x - x_old) <= 1e-15 * abs(x):
            break
    return x


@kernel
def four_quadrant_flow(P, omega1, omega2, q_guess):
    """Steady flow ``H_drive(Q) = h_loss(Q)`` at fixed speeds with the four-quadrant model.

    Q is signed; from ``q_guess`` (0 when not finite) the bracket grows in the direction the
    water column would move (the sign of the balance, dQ/dt ∝ H_drive − h_loss), so the root
    found is the one the rigid water column settles to from there, then Illinois refines it.

    Returns
    -------
    (float, bool)
        Q [m³/s] and whether a root was bracketed at a described point.
    """
    return four_quadrant_flow_at(P, with_four_quadrant_parts(P, _speeds_only(P, omega1, omega2)),
                                 q_guess)


@kernel
def four_quadrant_flow_at(P, sc, q_guess):
    """:func:`four_quadrant_flow` with the speed context ``sc`` of the speeds
    (:func:`rptcal.runtime.rpt.speed_context`)."""
    omega1 = sc[0]
    omega2 = sc[1]
    q0 = q_guess if math.isfinite(q_guess) else 0.0
    f0, ok0 = flow_balance_at(P, q0, sc)
    if f0 == 0.0 or not math.isfinite(f0):
        return q0, ok0 and math.isfinite(f0)
    b = RPT_BASE
    speed = math.sqrt(omega1 * omega1 + omega2 * omega2)
    step = 0.05 * P[b + R_AREA] * P[b + R_RADIUS] * (speed if speed > 1.0 else 1.0)
    sign = 1.0 if f0 > 0.0 else -1.0
    # no flow faster than 100× the free-fall velocity of the fallhead (or of 1 m): beyond, the
    # characteristic has no balance (a corrupt table); keep the warm start and say so
    dh = P[CON_BASE + C_FALLHEAD]
    q_cap = 100.0 * P[b + R_AREA] * math.sqrt(2.0 * P[b + R_G] * (dh if dh > 1.0 else 1.0))
    a, fa = q0, f0
    for _ in range(_MAX_SOLVE):
        c = a + sign * step
        if abs(c) > q_cap:
            return q0, False
        fc, okc = flow_balance_at(P, c, sc)
        if not math.isfinite(fc):
            return a, False
        if fc == 0.0:
            return c, okc
        if fc * fa < 0.0:
            if c < a:
                return _illinois(P, c, fc, a, fa, sc), okc
            return _illinois(P, a, fa, c, fc, sc), okc
        a, fa = c, fc
        step = 2.0 * step
    return a, False


class HydraulicSystem:
    """The RPT in its conduit: the QSS model and the conduit packed for the runtime kernels.

    Parameters
    ----------
    rig : rptcal.rig.Rig
        Machine constants and the conduit (SPEC §2).
    mode : {"pump", "turbine"}
        Operating mode.
    fallhead : float
        Level difference Δh between the reservoirs [m].
    mode_tables : rptcal.tables.ModeTables
        The C_h, η tables of the mode (``TableSet[mode]``).

    Notes
    -----
    The methods are thin Python wrappers around the kernels the emulator runs every step, for
    checks and for choosing operating points; they take and return Python floats.
    """

    def __init__(self, rig, mode: str, fallhead: float, mode_tables) -> None:
        pack = Pack(HYDRAULIC_SIZE)
        pack_hydraulics(pack, rig, mode, float(fallhead), mode_tables)
        self.rig = rig
        self.mode = mode
        self.fallhead = float(fallhead)
        self.P = pack.buffer()

    def head_loss(self, Q: float) -> float:
        """Conduit head loss at Q, eq. (4)–(6) [m]."""
        return float(head_loss(self.P, float(Q)))

    def balance(self, Q: float, omega1: float, omega2: float) -> float:
        """``H_drive(Q) − h_loss(Q)`` at the given speeds [m]."""
        return float(flow_balance(self.P, float(Q), float(omega1), float(omega2))[0])

    def operating_point(self, Q: float, omega1: float, omega2: float) -> dict[str, float]:
        """λ, ζ, C_h, η, h, τ_h of both runners at (Q, ω1, ω2) (see rpt.operating_point).

        Returns
        -------
        dict
            ``lambda1, lambda2, zeta, Ch1, Ch2, eta1, eta2, h1, h2, tau_h1, tau_h2`` (floats) and
            ``inside`` (bool).
        """
        names = ("lambda1", "lambda2", "zeta", "Ch1", "Ch2", "eta1", "eta2", "h1", "h2",
                 "tau_h1", "tau_h2")
        r = operating_point(self.P, float(Q), float(omega1), float(omega2))
        out: dict = {n: float(v) for n, v in zip(names, r[:11], strict=True)}
        out["inside"] = bool(r[11])
        out["extrapolated"] = bool(r[12])
        return out

    def flow_limits(self, omega1: float, omega2: float) -> tuple[float, float]:
        """Flow range inside both runners' stability limits at these speeds [m³/s]."""
        lo, hi = _flow_limits(self.P, float(omega1), float(omega2))
        return float(lo), float(hi)

    def steady_flow(self, omega1: float, omega2: float, *, strict: bool = True) -> float:
        """The quasi-static flow at fixed speeds (the steady state of the water column).

        Parameters
        ----------
        omega1, omega2 : float
            Runner speeds [rad/s].
        strict : bool
            Raise when there is no steady point inside the stability limits; otherwise return
            the runtime's fallback (the end of the range closest to balance).

        Returns
        -------
        float
            Q [m³/s].

        Raises
        ------
        ComputationError
            With ``strict``, when no steady point lies inside the stability limits.
        """
        q, ok = quasi_static_flow(self.P, float(omega1), float(omega2), 0.0)
        if strict and not ok:
            raise ComputationError(
                f"{self.mode} mode, fallhead {self.fallhead:g} m: no steady flow inside the "
                f"stability limits at omega1 = {omega1:g} rad/s, omega2 = {omega2:g} rad/s")
        return float(q)
