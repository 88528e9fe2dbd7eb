"""The quasi-steady-state (QSS) RPT model of the runtime: λ, ζ → C_h, η → h, τ_h (paper §3.1).

Per step the emulator knows the runner speeds ω1, ω2 and the flow rate Q; this module turns them
into the tip speed ratios (eq. 2) and the speed ratio ζ = ω2/ω1, looks up each runner's head
coefficient C_h and efficiency η in the bundle's 2-D tables (SPEC §4.1; the tables of
:mod:`rptcal.tables`, each runner on its own λ_i axis), and returns the heads (eq. 1 inverted) and
the hydraulic torques (eq. 3) with the signs of SPEC §1::

    turbine:  τ_h = +ρ·g·Q·h·η/ω        (the water drives the runner)
    pump:     τ_h = −ρ·g·Q·h/(η·ω)      (the water loads the runner)

Lookups and stability limits
----------------------------
Inside the stability limits the lookup is the bilinear interpolation of :class:`rptcal.tables.
Table2D` (the same nodes and weights): between two ζ lines the usable λ range is the intersection
of both lines' ranges, on a line it is that line's range. Outside them the runtime must still
produce finite values until its safety layer acts (SPEC §6), so the lookup *holds* the boundary:
ζ is clamped to the table's ζ range and λ to the usable range at that ζ, and the lookup reports
``inside = False``. The emulator counts how long the point stays outside
(:mod:`rptcal.runtime.safety`). For the clamped lookups the NaN nodes of each line (outside its
measured range) are filled with the linear extension of the line's end segments
(:func:`rptcal.tables.fill.fill_lines`, the rule of the MATLAB export too); inside the limits they
carry zero weight, so the values there are exactly the table's.

The per-step functions are kernels (:func:`rptcal.integrator.kernel`) on the flat parameter buffer
of :mod:`rptcal.runtime.lookup`; :class:`rptcal.runtime.conduit.HydraulicSystem` is the
Python-level object that packs and calls them.

Speed context
-------------
Within one emulator step the model is evaluated several times at the same (held) speeds. What
depends on the speeds alone — ζ, both runners' usable λ range, the four-quadrant U and ψ with ψ's
cell, whether the point is inside at the floored flow — is the *speed context*
(:func:`speed_context`), computed once per step; the ``*_at`` kernels (:func:`operating_point_at`,
:func:`heads_at`, and the flow kernels of :mod:`rptcal.runtime.conduit`) take it in place of the
speeds, and the plain kernels (same signatures and results as ever) compute it and call them:
one implementation, the same operations in the same order, so the same bits. The emulator keeps
the step's context in its state buffer (:func:`store_speed_context`, :func:`speed_context_in`),
where the RK4 stages of the water column read it.

Over 600 lines: the QSS model and its speed context are one set of kernels that call each other
both ways (the context needs the tables' usable λ ranges, the plain model kernels compute the
context and call the ``*_at`` ones); in two modules each would import the other.
"""

from __future__ import annotations

import math

import numpy as np

from rptcal.conventions import MODES
from rptcal.errors import InputError
from rptcal.integrator import kernel
from rptcal.runtime.lookup import A_INV, A_N, A_XS, Pack, locate, pack_axis
from rptcal.runtime.rpt4q import (
    four_quadrant_heads_at,
    four_quadrant_point_at,
    four_quadrant_speeds,
    pack_four_quadrant_table,
)
from rptcal.tables.fill import empty_line, fill_lines

__all__ = [
    "RPT_BASE",
    "RPT_SIZE",
    "pack_rpt",
    "pack_runner_table",
    "runner_coefficients",
    "usable_range",
    "heads",
    "operating_point",
    "operating_point_at",
    "heads_at",
    "speed_context",
    "speed_context_near",
    "with_four_quadrant_parts",
    "store_speed_context",
    "speed_context_in",
    "hydraulic_torque",
    "has_four_quadrant",
]

# --- the RPT block of the parameter buffer (at RPT_BASE) ------------------------------------------
RPT_BASE = 0
R_RHO = 0          # ρ [kg/m³]
R_G = 1            # g [m/s²]
R_RADIUS = 2       # R [m]
R_AREA = 3         # A [m²]
R_TURBINE = 4      # 1.0 in turbine mode, 0.0 in pump mode
R_TAB1 = 5         # offset of runner 1's table block
R_TAB2 = 6         # offset of runner 2's table block
R_OMEGA_MIN = 7    # |ω| below which ω is replaced by ±R_OMEGA_MIN in divisions [rad/s]
R_ETA_MIN = 8      # lower bound of η in eq. (3) [-]
R_Q_MIN = 9        # lower bound of Q in eq. (2) [m³/s]
R_FQ1 = 10         # offset of runner 1's four-quadrant block (−1: the bundle has none)
R_FQ2 = 11         # offset of runner 2's four-quadrant block (−1: none)
RPT_SIZE = 12

#: |ω| floor of the divisions ω2/ω1 and ρgQhη/ω [rad/s]; far below any operating speed.
OMEGA_FLOOR = 1e-3
#: η floor of the pump-mode eq. (3) [-]; only reached on a corrupt table.
ETA_FLOOR = 1e-3
#: Q floor of λ = R·ω·A/Q [m³/s]; a smaller or negative flow is outside every table anyway.
Q_FLOOR = 1e-6

# runner table block
T_AXIS_L = 0
T_AXIS_Z = 1
T_CH = 2
T_ETA = 3
T_LO = 4
T_HI = 5
T_NL = 6
T_SIZE = 7

# --- the speed context (speed_context) as kept in a state buffer (store_speed_context) ------------
SC_W1 = 0          # ω1 [rad/s]: the speeds the context is for
SC_W2 = 1          # ω2 [rad/s]
SC_ZETA = 2        # ζ = ω2/floored ω1 [-]
SC_RUNNER = 3      # runner 1's usable_range at ζ (SCR_*); runner 2's follows at + SCR_SIZE
SCR_LO = 0         # lo [-]
SCR_HI = 1         # hi [-]
SCR_J = 2          # the ζ line j
SCR_W = 3          # the weight of line j + 1 [-]
SCR_ZOK = 4        # 1.0: ζ in the table's range (and the lines' ranges overlap)
SCR_SIZE = 5
SC_FQ = 13         # 1.0: the four-quadrant parts below are there (the buffer has 4Q tables)
SC_US = 14         # U = √(U1² + U2²) [m/s]
SC_PSI = 15        # ψ = atan2(ω2, ω1) [rad]
SC_JP1 = 16        # ψ's interval and weight on runner 1's four-quadrant table
SC_V1 = 17
SC_JP2 = 18        # and on runner 2's
SC_V2 = 19
SC_INQ = 20        # 1.0: inside both runners' limits at the floored flow Q_FLOOR (Q ≤ Q_FLOOR)
SC_SIZE = 21


def pack_runner_table(pack: Pack, runner_tables, name: str = "runner") -> int:
    """Append one runner's C_h and η tables (SPEC §4.1) to a parameter buffer.

    Parameters
    ----------
    pack : Pack
        The buffer under construction.
    runner_tables : rptcal.tables.RunnerTables
        The runner's tables (``.Ch`` and ``.eta``, :class:`rptcal.tables.Table2D` on the same
        breakpoints and stability limits).
    name : str
        For error messages.

    Returns
    -------
    int
        Offset of the table block.
    """
    ch, eta = runner_tables.Ch, runner_tables.eta
    if not ch.same_grid(eta):
        raise InputError(f"{name}: the C_h and η tables must share breakpoints and limits")
    lam = np.asarray(ch.lambda_, dtype=float)
    zeta = np.asarray(ch.zeta, dtype=float)
    lo = np.asarray(ch.lambda_min, dtype=float)
    hi = np.asarray(ch.lambda_max, dtype=float)
    values = {}
    for q, tab in (("Ch", ch), ("eta", eta)):
        v = np.asarray(tab.values, dtype=float)
        j = empty_line(v)
        if j is not None:
            raise InputError(f"{name}: {q} line ζ = {zeta[j]:g} has no finite value")
        values[q] = fill_lines(v, lam)
    o = pack.append(np.zeros(T_SIZE))
    pack.set(o + T_AXIS_L, pack_axis(pack, lam, f"{name} lambda"))
    pack.set(o + T_AXIS_Z, pack_axis(pack, zeta, f"{name} zeta"))
    pack.set(o + T_CH, pack.append(values["Ch"]))
    pack.set(o + T_ETA, pack.append(values["eta"]))
    pack.set(o + T_LO, pack.append(lo))
    pack.set(o + T_HI, pack.append(hi))
    pack.set(o + T_NL, lam.size)
    return o


def pack_rpt(pack: Pack, machine, mode: str, mode_tables) -> None:
    """Fill the RPT block (at :data:`RPT_BASE`) and append both runners' tables.

    Parameters
    ----------
    pack : Pack
        The buffer under construction, with at least ``RPT_BASE + RPT_SIZE`` fixed slots.
    machine : rptcal.rig.Machine
        R [m], A [m²], ρ [kg/m³], g [m/s²].
    mode : {"pump", "turbine"}
        Operating mode.
    mode_tables : rptcal.tables.ModeTables
        The tables of this mode (``.runner1``, ``.runner2``).
    """
    if mode not in MODES:
        raise InputError(f"mode {mode!r}: unknown mode, expected 'pump' or 'turbine'")
    b = RPT_BASE
    pack.set(b + R_RHO, machine.rho)
    pack.set(b + R_G, machine.g)
    pack.set(b + R_RADIUS, machine.runner_radius)
    pack.set(b + R_AREA, machine.runner_area)
    pack.set(b + R_TURBINE, 1.0 if mode == "turbine" else 0.0)
    pack.set(b + R_OMEGA_MIN, OMEGA_FLOOR)
    pack.set(b + R_ETA_MIN, ETA_FLOOR)
    pack.set(b + R_Q_MIN, Q_FLOOR)
    pack.set(b + R_TAB1, pack_runner_table(pack, mode_tables.runner1, f"{mode} runner1"))
    pack.set(b + R_TAB2, pack_runner_table(pack, mode_tables.runner2, f"{mode} runner2"))
    fq = getattr(mode_tables, "four_quadrant", None)
    if fq is None:
        pack.set(b + R_FQ1, -1.0)
        pack.set(b + R_FQ2, -1.0)
    else:
        o1 = pack_four_quadrant_table(pack, fq.runner1, f"{mode} runner1")
        pack.set(b + R_FQ1, o1)
        pack.set(b + R_FQ2, pack_four_quadrant_table(pack, fq.runner2, f"{mode} runner2",
                                                     like=(o1, fq.runner1)))


@kernel
def usable_range(P, ot, zeta):
    """The usable λ range of a runner table at ζ (the stability limits, SPEC §4.1).

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    ot : int
        Offset of the runner's table block.
    zeta : float
        Speed ratio ω2/ω1 [-].

    Returns
    -------
    (float, float, int, float, bool)
        ``lo``, ``hi`` [-] (on a line that line's range, between lines the intersection of both
        ranges), the line index j, the weight w ∈ [0, 1] of line j + 1, and whether ζ lies in
        the table's ζ range. ζ outside is clamped to the nearest line.
    """
    az = int(P[ot + T_AXIS_Z])
    nz = int(P[az + A_N])
    zs = int(P[az + A_XS])
    z_ok = True
    zc = zeta
    if not zc >= P[zs]:
        zc = P[zs]
        z_ok = False
    elif zc > P[zs + nz - 1]:
        zc = P[zs + nz - 1]
        z_ok = False
    j = locate(P, az, zc)
    w = (zc - P[zs + j]) * P[int(P[az + A_INV]) + j]
    olo = int(P[ot + T_LO])
    ohi = int(P[ot + T_HI])
    if w <= 0.0:
        w = 0.0
        lo = P[olo + j]
        hi = P[ohi + j]
    elif w >= 1.0:
        w = 1.0
        lo = P[olo + j + 1]
        hi = P[ohi + j + 1]
    else:
        lo = max(P[olo + j], P[olo + j + 1])
        hi = min(P[ohi + j], P[ohi + j + 1])
        if lo > hi:   # lines whose ranges do not overlap: no usable λ, hold the blend
            lo = P[olo + j] + w * (P[olo + j + 1] - P[olo + j])
            hi = P[ohi + j] + w * (P[ohi + j + 1] - P[ohi + j])
            z_ok = False
    return lo, hi, j, w, z_ok


@kernel
def runner_coefficients(P, ot, lam, zeta):
    """C_h and η of one runner at (λ, ζ), held at the boundary outside the stability limits.

    Parameters
    ----------
    P, ot : buffer, int
        Parameter buffer and the offset of the runner's table block in it.
    lam : float
        The runner's tip speed ratio λ_i, eq. (2) [-].
    zeta : float
        Speed ratio ω2/ω1 [-].

    Returns
    -------
    (float, float, bool)
        C_h [-], η [-], and whether (λ, ζ) lies inside the stability limits.
    """
    r = usable_range(P, ot, zeta)
    lc, inside = _runner_inside(r, lam)
    ch, eta = _runner_lookup(P, ot, r, lc)
    return ch, eta, inside


@kernel
def _runner_inside(r, lam):
    """The range part of :func:`runner_coefficients`: λ clamped to the usable range ``r`` (the
    tuple of :func:`usable_range`) and whether (λ, ζ) is inside the stability limits."""
    lo, hi, j, w, inside = r
    lc = lam
    if not lc >= lo:
        lc = lo
        inside = False
    elif lc > hi:
        lc = hi
        inside = False
    return lc, inside


@kernel
def _runner_cell(P, ot, r, lc):
    """The cell of the lookup part of :func:`runner_coefficients` (``r`` from
    :func:`usable_range`, ``lc`` from :func:`_runner_inside`): λ's weight u in its interval k,
    the offset j·n_λ + k of node (j, k) in the row-major tables and n_λ."""
    al = int(P[ot + T_AXIS_L])
    k = locate(P, al, lc)
    u = (lc - P[int(P[al + A_XS]) + k]) * P[int(P[al + A_INV]) + k]
    nl = int(P[ot + T_NL])
    return u, r[2] * nl + k, nl


@kernel
def _bilinear(P, c, u, w, nl):
    """The bilinear value of the row-major table whose node (j, k) is at ``P[c]``: weight u
    along λ, w towards line j + 1 (that line is not read at w = 0) [-]."""
    c0 = P[c] + u * (P[c + 1] - P[c])
    if w == 0.0:
        return c0
    c1 = P[c + nl] + u * (P[c + nl + 1] - P[c + nl])
    return c0 + w * (c1 - c0)


@kernel
def _runner_ch(P, ot, r, lc):
    """C_h [-] of the lookup part of :func:`runner_coefficients` (see :func:`_runner_cell`)."""
    u, jk, nl = _runner_cell(P, ot, r, lc)
    return _bilinear(P, int(P[ot + T_CH]) + jk, u, r[3], nl)


@kernel
def _runner_lookup(P, ot, r, lc):
    """C_h, η [-]: the lookup part of :func:`runner_coefficients` (see :func:`_runner_cell`)."""
    u, jk, nl = _runner_cell(P, ot, r, lc)
    return (_bilinear(P, int(P[ot + T_CH]) + jk, u, r[3], nl),
            _bilinear(P, int(P[ot + T_ETA]) + jk, u, r[3], nl))


@kernel
def _floored_speed(P, omega):
    """``omega`` [rad/s], or ±OMEGA_FLOOR (the sign of omega, + at 0) when it is smaller, for the
    divisions ω2/ω1 and ρgQhη/ω."""
    wmin = P[RPT_BASE + R_OMEGA_MIN]
    if abs(omega) < wmin:
        return wmin if omega >= 0.0 else -wmin
    return omega


@kernel
def speed_context(P, omega1, omega2):
    """The parts of the model that depend on the speeds alone, for one pair of speeds.

    Within one emulator step the model is evaluated several times at the same (held) speeds: the
    four RK4 stages of the water column, the iterations of the quasi-static solve, the operating
    point. The ``*_at`` kernels (:func:`operating_point_at`, :func:`heads_at`,
    :func:`rptcal.runtime.conduit.flow_balance_at` …) take this context instead of the speeds;
    the plain ones compute it and call them. The same expressions on the same values, so the
    results are the same bits either way.

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    omega1, omega2 : float
        Runner speeds [rad/s].

    Returns
    -------
    tuple
        ``(ω1, ω2, ζ, range1, range2, fq, inside_floor)``: the speeds, ζ = ω2/ω1 (ω1
        floored), each runner's :func:`usable_range` at ζ,
        :func:`rptcal.runtime.rpt4q.four_quadrant_speeds` when the buffer has four-quadrant
        tables (else ``(False, 0.0, 0.0, 0, 0.0, 0, 0.0)``: a context without them, see
        :func:`speed_context_near`), and whether the point is inside
        both runners' limits at every Q ≤ Q_FLOOR (eq. 2 floors Q there, so that is a
        speed-only fact, the ``inside`` of :func:`_coefficients_at`).
    """
    return _context(P, omega1, omega2, True)


@kernel
def speed_context_near(P, omega1, omega2, Q):
    """:func:`speed_context`, with the four-quadrant parts only when the point is surely outside
    the stability limits at the flow ``Q`` [m³/s] (:func:`_maybe_inside`; the emulator's
    previous flow: where the step's evaluations will most likely be). An evaluation that needs
    the parts and finds them missing computes them (:func:`_four_quadrant_parts`), so the
    results do not depend on the guess."""
    sc = _context(P, omega1, omega2, False)
    if has_four_quadrant(P) and not _maybe_inside(Q, P[RPT_BASE + R_Q_MIN], sc):
        return with_four_quadrant_parts(P, sc)
    return sc


@kernel
def _context(P, omega1, omega2, four_quadrant):
    """:func:`speed_context`; its four-quadrant parts only if ``four_quadrant``."""
    b = RPT_BASE
    zeta = omega2 / _floored_speed(P, omega1)
    r1 = usable_range(P, int(P[b + R_TAB1]), zeta)
    r2 = usable_range(P, int(P[b + R_TAB2]), zeta)
    if four_quadrant and has_four_quadrant(P):
        fq = four_quadrant_speeds(P, int(P[b + R_FQ1]), int(P[b + R_FQ2]), omega1, omega2,
                                  P[b + R_RADIUS])
    else:
        fq = (False, 0.0, 0.0, 0, 0.0, 0, 0.0)
    # _coefficients_at at the floored flow (its expressions, on q = Q_FLOOR)
    q = P[b + R_Q_MIN]
    cm = q / P[b + R_AREA]
    rc = P[b + R_RADIUS] / cm
    lc1, in1 = _runner_inside(r1, rc * omega1)
    lc2, in2 = _runner_inside(r2, rc * omega2)
    return omega1, omega2, zeta, r1, r2, fq, in1 and in2


@kernel
def _speeds_only(P, omega1, omega2):
    """The context of the plain kernels (one evaluation at these speeds): :func:`speed_context`
    without the parts a point inside the limits does not need — the four-quadrant parts are
    computed where they are used (:func:`_four_quadrant_parts`), and the point is taken as maybe
    inside at the floored flow (eq. 2 then decides)."""
    b = RPT_BASE
    zeta = omega2 / _floored_speed(P, omega1)
    r1 = usable_range(P, int(P[b + R_TAB1]), zeta)
    r2 = usable_range(P, int(P[b + R_TAB2]), zeta)
    return omega1, omega2, zeta, r1, r2, (False, 0.0, 0.0, 0, 0.0, 0, 0.0), True


@kernel
def _four_quadrant_parts(P, sc):
    """The four-quadrant parts of the context ``sc``: its own, or computed now (a context of
    :func:`_speeds_only`)."""
    if sc[5][0]:
        return sc[5]
    b = RPT_BASE
    return four_quadrant_speeds(P, int(P[b + R_FQ1]), int(P[b + R_FQ2]), sc[0], sc[1],
                                P[b + R_RADIUS])


@kernel
def with_four_quadrant_parts(P, sc):
    """``sc`` with its four-quadrant parts (computed once for the many evaluations of a solve)."""
    if sc[5][0] or not has_four_quadrant(P):
        return sc
    return sc[0], sc[1], sc[2], sc[3], sc[4], _four_quadrant_parts(P, sc), sc[6]


@kernel
def store_speed_context(S, o, sc):
    """Keep a :func:`speed_context` in ``S[o:o + SC_SIZE]`` (slots ``SC_*``)."""
    S[o + SC_W1] = sc[0]
    S[o + SC_W2] = sc[1]
    S[o + SC_ZETA] = sc[2]
    for i in range(2):
        r = sc[3] if i == 0 else sc[4]
        q = o + SC_RUNNER + i * SCR_SIZE
        S[q + SCR_LO] = r[0]
        S[q + SCR_HI] = r[1]
        S[q + SCR_J] = float(r[2])
        S[q + SCR_W] = r[3]
        S[q + SCR_ZOK] = 1.0 if r[4] else 0.0
    fq = sc[5]
    S[o + SC_FQ] = 1.0 if fq[0] else 0.0
    S[o + SC_US] = fq[1]
    S[o + SC_PSI] = fq[2]
    S[o + SC_JP1] = float(fq[3])
    S[o + SC_V1] = fq[4]
    S[o + SC_JP2] = float(fq[5])
    S[o + SC_V2] = fq[6]
    S[o + SC_INQ] = 1.0 if sc[6] else 0.0


@kernel
def _same_speed(a, b):
    """a and b are the same speed bit for bit as far as the model can tell (−0.0 ≠ +0.0, which
    atan2 tells apart; NaN is never the same)."""
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


@kernel
def speed_context_in(P, S, o, omega1, omega2):
    """The :func:`speed_context` of (ω1, ω2), from ``S[o:o + SC_SIZE]`` when it holds that of
    these very speeds, else computed and kept there.

    The caller keeps the slots valid: it stores a context (:func:`store_speed_context`) before
    the first use, so that zeroed slots are never taken for the context of zero speeds.
    """
    if _same_speed(S[o + SC_W1], omega1) and _same_speed(S[o + SC_W2], omega2):
        fq = (S[o + SC_FQ] > 0.5, S[o + SC_US], S[o + SC_PSI], int(S[o + SC_JP1]),
              S[o + SC_V1], int(S[o + SC_JP2]), S[o + SC_V2])
        a = o + SC_RUNNER
        c = a + SCR_SIZE
        r1 = (S[a + SCR_LO], S[a + SCR_HI], int(S[a + SCR_J]), S[a + SCR_W], S[a + SCR_ZOK] > 0.5)
        r2 = (S[c + SCR_LO], S[c + SCR_HI], int(S[c + SCR_J]), S[c + SCR_W], S[c + SCR_ZOK] > 0.5)
        return S[o + SC_W1], S[o + SC_W2], S[o + SC_ZETA], r1, r2, fq, S[o + SC_INQ] > 0.5
    sc = speed_context(P, omega1, omega2)
    store_speed_context(S, o, sc)
    return sc


@kernel
def _maybe_inside(Q, q_min, sc):
    """False when the point is outside the stability limits whatever eq. (2) gives at Q: ζ
    outside a runner's table, or Q at or below the floor ``q_min`` and outside there (the context
    says); then ``inside`` of :func:`_coefficients_at` is False and its values are not needed."""
    if not (sc[3][4] and sc[4][4]):
        return False
    return Q > q_min or sc[6]


@kernel
def _coefficients_at(P, Q, sc):
    """Eq. (2) at (Q, ω1, ω2) with the speed context ``sc``, the common part of
    :func:`heads_at` and :func:`operating_point_at`: ``(q, c_m, λ1, λ2, λc1, λc2, inside)``
    with q the floored flow [m³/s], c_m = q/A [m/s] and λc the λ clamped to each runner's
    usable range (the C_h, η lookups follow where they are used)."""
    b = RPT_BASE
    q = Q if Q > P[b + R_Q_MIN] else P[b + R_Q_MIN]
    cm = q / P[b + R_AREA]
    rc = P[b + R_RADIUS] / cm
    lam1 = rc * sc[0]
    lam2 = rc * sc[1]
    lc1, in1 = _runner_inside(sc[3], lam1)
    lc2, in2 = _runner_inside(sc[4], lam2)
    return q, cm, lam1, lam2, lc1, lc2, in1 and in2


@kernel
def hydraulic_torque(P, Q, h, eta, omega):
    """Eq. (3) with the signs of SPEC §1, guarded against ω → 0 and η → 0.

    Parameters
    ----------
    P : buffer
        Parameter buffer (RPT block: ρ, g, mode).
    Q : float
        Flow rate [m³/s].
    h : float
        Net head of the runner [m].
    eta : float
        Hydraulic efficiency [-].
    omega : float
        Runner speed [rad/s].

    Returns
    -------
    float
        τ_h [N·m]: turbine ``+ρgQhη/ω``, pump ``−ρgQh/(ηω)``.
    """
    b = RPT_BASE
    w = _floored_speed(P, omega)
    power = P[b + R_RHO] * P[b + R_G] * Q * h
    if P[b + R_TURBINE] > 0.5:
        return power * eta / w
    e = eta if eta > P[b + R_ETA_MIN] else P[b + R_ETA_MIN]
    return -power / (e * w)


@kernel
def has_four_quadrant(P):
    """Whether the buffer holds four-quadrant tables (a bundle of schema ≥ 1.1)."""
    return P[RPT_BASE + R_FQ1] >= 0.0


@kernel
def _four_quadrant_at(P, Q, sc):
    """h1, h2 [m], τ_h1, τ_h2 [N·m], extrapolated, described from the four-quadrant tables."""
    b = RPT_BASE
    return four_quadrant_point_at(P, int(P[b + R_FQ1]), int(P[b + R_FQ2]), Q,
                                  _four_quadrant_parts(P, sc), P[b + R_RADIUS], P[b + R_AREA],
                                  P[b + R_RHO], P[b + R_G])


@kernel
def heads(P, Q, omega1, omega2):
    """Net heads of both runners at (Q, ω1, ω2): eq. (2) → tables → eq. (1) inverted.

    Inside the stability limits (or without four-quadrant tables) from the C_h tables; outside
    them from the four-quadrant tables (:mod:`rptcal.runtime.rpt4q`), with Q and ω signed.

    Parameters
    ----------
    P, Q, omega1, omega2
        As for :func:`operating_point`: the parameter buffer, the flow rate [m³/s] and the runner
        speeds [rad/s].

    Returns
    -------
    (float, float, bool)
        h1, h2 [m] and whether the point is described: inside both runners' stability limits,
        or covered by the four-quadrant tables.
    """
    return heads_at(P, Q, _speeds_only(P, omega1, omega2))


@kernel
def heads_at(P, Q, sc):
    """:func:`heads` with the :func:`speed_context` ``sc`` of the speeds."""
    if _maybe_inside(Q, P[RPT_BASE + R_Q_MIN], sc) or not has_four_quadrant(P):
        q, cm, lam1, lam2, lc1, lc2, inside = _coefficients_at(P, Q, sc)
        if inside or not has_four_quadrant(P):
            b = RPT_BASE
            ch1 = _runner_ch(P, int(P[b + R_TAB1]), sc[3], lc1)
            ch2 = _runner_ch(P, int(P[b + R_TAB2]), sc[4], lc2)
            dyn = 0.5 * cm * cm / P[b + R_G]
            return ch1 * dyn, ch2 * dyn, inside
    b = RPT_BASE
    return four_quadrant_heads_at(P, int(P[b + R_FQ1]), int(P[b + R_FQ2]), Q,
                                  _four_quadrant_parts(P, sc), P[b + R_AREA], P[b + R_G])


@kernel
def _ratio(a, b):
    """a/b, NaN when b = 0 (a reported quantity that does not exist there)."""
    if b == 0.0:
        return math.nan
    return a / b


@kernel
def operating_point(P, Q, omega1, omega2):
    """The QSS RPT model at one instant: λ, ζ → C_h, η → h, τ_h of both runners.

    Inside both runners' stability limits, or when the buffer has no four-quadrant tables, the
    C_h, η tables (eq. 1–3; outside the limits held at the boundary, Q floored at a tiny positive
    value). Otherwise the four-quadrant tables (:mod:`rptcal.runtime.rpt4q`) with Q and ω
    signed; λ, ζ, C_h and η are then reported as derived from h and τ_h (NaN where they do
    not exist: λ and C_h at Q = 0, ζ at ω1 = 0, η where h·Q·ω = 0).

    Parameters
    ----------
    P : buffer
        Parameter buffer (RPT block and tables).
    Q : float
        Flow rate, > 0 in the direction of the mode [m³/s].
    omega1, omega2 : float
        Runner speeds [rad/s].

    Returns
    -------
    tuple
        ``(lambda1, lambda2, zeta, Ch1, Ch2, eta1, eta2, h1, h2, tau_h1, tau_h2, described,
        extrapolated)``: λ [-], ζ [-], C_h [-], η [-], h [m] (eq. 1), τ_h [N·m] (eq. 3);
        whether the point is described (inside both runners' stability limits, or covered by
        the four-quadrant tables) and whether the four-quadrant lookup used an extension node.
    """
    return operating_point_at(P, Q, _speeds_only(P, omega1, omega2))


@kernel
def operating_point_at(P, Q, sc):
    """:func:`operating_point` with the :func:`speed_context` ``sc`` of the speeds."""
    b = RPT_BASE
    omega1 = sc[0]
    omega2 = sc[1]
    if _maybe_inside(Q, P[RPT_BASE + R_Q_MIN], sc) or not has_four_quadrant(P):
        q, cm, lam1, lam2, lc1, lc2, inside = _coefficients_at(P, Q, sc)
        if inside or not has_four_quadrant(P):
            ch1, eta1 = _runner_lookup(P, int(P[b + R_TAB1]), sc[3], lc1)
            ch2, eta2 = _runner_lookup(P, int(P[b + R_TAB2]), sc[4], lc2)
            dyn = 0.5 * cm * cm / P[b + R_G]
            h1 = ch1 * dyn
            h2 = ch2 * dyn
            t1 = hydraulic_torque(P, q, h1, eta1, omega1)
            t2 = hydraulic_torque(P, q, h2, eta2, omega2)
            return lam1, lam2, sc[2], ch1, ch2, eta1, eta2, h1, h2, t1, t2, inside, False
    h1, h2, t1, t2, ext, ok = _four_quadrant_at(P, Q, sc)
    c = Q / P[b + R_AREA]
    R = P[b + R_RADIUS]
    dyn = 0.5 * c * c / P[b + R_G]
    power = P[b + R_RHO] * P[b + R_G] * Q
    if P[b + R_TURBINE] > 0.5:
        eta1 = _ratio(t1 * omega1, power * h1)
        eta2 = _ratio(t2 * omega2, power * h2)
    else:
        eta1 = _ratio(power * h1, -t1 * omega1)
        eta2 = _ratio(power * h2, -t2 * omega2)
    return (_ratio(R * omega1, c), _ratio(R * omega2, c), _ratio(omega2, omega1),
            _ratio(h1, dyn), _ratio(h2, dyn), eta1, eta2, h1, h2, t1, t2, ok, ext)


@kernel
def _flow_limits(P, omega1, omega2):
    """The flow range ``(Q_low, Q_high)`` [m³/s] in which both runners are inside their
    stability limits at these speeds; NaN, NaN when the two runners' ranges do not overlap."""
    return _flow_limits_at(P, _speeds_only(P, omega1, omega2))


@kernel
def _flow_limits_at(P, sc):
    """:func:`_flow_limits` with the :func:`speed_context` ``sc`` of the speeds."""
    b = RPT_BASE
    hi1 = sc[3][1]
    lo1 = sc[3][0]
    hi2 = sc[4][1]
    lo2 = sc[4][0]
    ar = P[b + R_AREA] * P[b + R_RADIUS]
    # λ_i = A·R·ω_i/Q, so λ_max gives the lowest flow
    q_lo = max(ar * sc[0] / hi1, ar * sc[1] / hi2)
    q_hi = min(ar * sc[0] / lo1, ar * sc[1] / lo2)
    if not q_lo <= q_hi:
        return math.nan, math.nan
    return q_lo, q_hi
