"""The four-quadrant RPT model of the runtime: (Q, ω1, ω2) → h, τ_h anywhere (issue #16).

Outside its own stability limits the runtime leaves the C_h, η tables (:mod:`rptcal.runtime.rpt`,
eq. 1–3, which divide by Q and ω) for the bundle's four-quadrant tables WH(x, ψ), WB(x, ψ) of each
runner (:mod:`rptcal.four_quadrant`)::

    N² = c_m² + U1² + U2²,  x = atan2(c_m, √(U1² + U2²)),  ψ = atan2(ω2, ω1)
    h_i = N²·WH_i(x, ψ)/(2g),   τ_hi = ρ·A·R·N²·WB_i(x, ψ)

finite at standstill (N² → 0 gives h, τ → 0 as the affinity laws say), at zero flow and in
reverse flow and rotation. The lookup is bilinear on the (x, ψ) breakpoints; it also reports
whether any node it used is an *extension* (``source`` = 1: outside every CFD run, continued by
``build-tables``), the runtime's warning state, and whether a node is not described at all
(a non-finite value: the runtime's fault state).

Block layout (offsets relative to the block's own offset): ``[off_axis_x, off_axis_psi, off_WH,
off_WB, off_source, n_x, finite]``, the values row-major (n_psi × n_x); ``finite`` is 1.0 when every
WH and WB node is finite (then the lookup need not check them, and the heads alone need neither
WB nor the source flags).
"""

from __future__ import annotations

import math

import numpy as np

from rptcal.errors import InputError
from rptcal.integrator import kernel
from rptcal.runtime.lookup import A_INV, A_XS, Pack, locate, pack_axis

__all__ = ["pack_four_quadrant_table", "four_quadrant_lookup", "four_quadrant_point",
           "four_quadrant_psi", "four_quadrant_speeds", "four_quadrant_lookup_at",
           "four_quadrant_point_at", "four_quadrant_heads_at", "FQ_SIZE"]

Q_AX = 0
Q_AP = 1
Q_WH = 2
Q_WB = 3
Q_SRC = 4
Q_NX = 5
Q_FINITE = 6
FQ_SIZE = 7


def pack_four_quadrant_table(pack: Pack, table, name: str = "runner", like=None) -> int:
    """Append one runner's four-quadrant table to a parameter buffer.

    Parameters
    ----------
    pack : Pack
        The buffer under construction.
    table : rptcal.tables.four_quadrant.FourQuadrantTable
        ``x`` [rad] (n_x), ``psi`` [rad] (n_psi), ``WH``, ``WB`` [-] and ``source`` of shape
        (n_psi, n_x).
    name : str
        For error messages.
    like : (int, FourQuadrantTable), optional
        An earlier block (its offset and table) whose axis blocks this one shares where the
        breakpoints are the same: the lookups of both runners then locate x (and ψ) once
        (:func:`four_quadrant_point_at`).

    Returns
    -------
    int
        Offset of the block.
    """
    x = np.asarray(table.x, dtype=float)
    psi = np.asarray(table.psi, dtype=float)
    shape = (psi.size, x.size)
    arrays = {}
    for key in ("WH", "WB", "source"):
        v = np.asarray(getattr(table, key), dtype=float)
        if v.shape != shape:
            raise InputError(f"{name}: four-quadrant {key} has shape {v.shape}, expected {shape}")
        arrays[key] = v
    if not (x[0] <= -0.5 * math.pi + 1e-9 and x[-1] >= 0.5 * math.pi - 1e-9
            and psi[0] <= -math.pi + 1e-9 and psi[-1] >= math.pi - 1e-9):
        raise InputError(f"{name}: four-quadrant breakpoints must span x = ±90° and ψ = ±180°")
    o = pack.append(np.zeros(FQ_SIZE))
    if like is not None and np.array_equal(np.asarray(like[1].x, dtype=float), x):
        pack.set(o + Q_AX, pack.get(like[0] + Q_AX))
    else:
        pack.set(o + Q_AX, pack_axis(pack, x, f"{name} four-quadrant x"))
    if like is not None and np.array_equal(np.asarray(like[1].psi, dtype=float), psi):
        pack.set(o + Q_AP, pack.get(like[0] + Q_AP))
    else:
        pack.set(o + Q_AP, pack_axis(pack, psi, f"{name} four-quadrant psi"))
    # non-finite nodes (not described) are stored as NaN: the lookup reports them
    pack.set(o + Q_WH, pack.append(arrays["WH"].ravel()))
    pack.set(o + Q_WB, pack.append(arrays["WB"].ravel()))
    pack.set(o + Q_SRC, pack.append(arrays["source"].ravel()))
    pack.set(o + Q_NX, x.size)
    pack.set(o + Q_FINITE, 1.0 if bool(np.all(np.isfinite(arrays["WH"]))
                                       and np.all(np.isfinite(arrays["WB"]))) else 0.0)
    return o


@kernel
def _corner(P, oh, ob, os_, d, w):
    """One node's share of the bilinear lookup: ``(w·WH, w·WB, extension?, described?)``."""
    if not w > 0.0:
        return 0.0, 0.0, False, True
    a = P[oh + d]
    b = P[ob + d]
    if not (math.isfinite(a) and math.isfinite(b)):
        return 0.0, 0.0, P[os_ + d] > 0.5, False
    return w * a, w * b, P[os_ + d] > 0.5, True


@kernel
def four_quadrant_psi(P, o, psi):
    """The ψ part of :func:`four_quadrant_lookup` (it depends on the speeds alone): ψ's interval
    j on the table's ψ axis and its weight v ∈ [0, 1].

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    o : int
        Offset of the runner's four-quadrant block.
    psi : float
        ψ = atan2(ω2, ω1) [rad].

    Returns
    -------
    (int, float)
    """
    ap = int(P[o + Q_AP])
    j = locate(P, ap, psi)
    v = (psi - P[int(P[ap + A_XS]) + j]) * P[int(P[ap + A_INV]) + j]
    return j, min(max(v, 0.0), 1.0)


@kernel
def four_quadrant_speeds(P, o1, o2, omega1, omega2, R):
    """The parts of :func:`four_quadrant_point` that depend on the speeds alone.

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    o1, o2 : int
        Offsets of the runners' four-quadrant blocks.
    omega1, omega2 : float
        Runner speeds, signed [rad/s].
    R : float
        Tip radius [m].

    Returns
    -------
    tuple
        ``(True, U, ψ, j1, v1, j2, v2)``: U = √(U1² + U2²) [m/s], ψ = atan2(ω2, ω1) [rad] and
        ψ's interval and weight on each runner's table (:func:`four_quadrant_psi`); the leading
        True says the parts are there (a buffer without four-quadrant tables has none).
    """
    u1 = R * omega1
    u2 = R * omega2
    us = math.sqrt(u1 * u1 + u2 * u2)
    psi = math.atan2(omega2, omega1)
    j1, v1 = four_quadrant_psi(P, o1, psi)
    if P[o2 + Q_AP] == P[o1 + Q_AP]:     # the runners share the ψ axis
        j2, v2 = j1, v1
    else:
        j2, v2 = four_quadrant_psi(P, o2, psi)
    return True, us, psi, j1, v1, j2, v2


@kernel
def _x_cell(P, ax, x):
    """x's interval i on the x axis block at ``ax`` and its weight u, clamped to [0, 1]."""
    i = locate(P, ax, x)
    u = (x - P[int(P[ax + A_XS]) + i]) * P[int(P[ax + A_INV]) + i]
    return i, min(max(u, 0.0), 1.0)


@kernel
def four_quadrant_lookup_at(P, o, x, j, v):
    """:func:`four_quadrant_lookup` with ψ's interval j and weight v given
    (:func:`four_quadrant_psi`)."""
    i, u = _x_cell(P, int(P[o + Q_AX]), x)
    return _four_quadrant_nodes(P, o, i, u, j, v)


@kernel
def _share(w, a):
    """``w·a`` of a node with weight w > 0, else 0.0 (as :func:`_corner` of a finite node)."""
    return w * a if w > 0.0 else 0.0


@kernel
def _four_quadrant_nodes(P, o, i, u, j, v):
    """The bilinear part of :func:`four_quadrant_lookup` in the cell (i, j) with the weights
    (u, v)."""
    nx = int(P[o + Q_NX])
    k = j * nx + i
    oh = int(P[o + Q_WH]) + k
    ob = int(P[o + Q_WB]) + k
    os_ = int(P[o + Q_SRC]) + k
    if P[o + Q_FINITE] > 0.5:
        # every node is described: the shares of _corner without its checks, the same sums
        w0 = (1.0 - u) * (1.0 - v)
        w1 = u * (1.0 - v)
        w2 = (1.0 - u) * v
        w3 = u * v
        wh = _share(w0, P[oh]) + _share(w1, P[oh + 1]) + _share(w2, P[oh + nx]) \
            + _share(w3, P[oh + nx + 1])
        wb = _share(w0, P[ob]) + _share(w1, P[ob + 1]) + _share(w2, P[ob + nx]) \
            + _share(w3, P[ob + nx + 1])
        ext = ((w0 > 0.0 and P[os_] > 0.5) or (w1 > 0.0 and P[os_ + 1] > 0.5)
               or (w2 > 0.0 and P[os_ + nx] > 0.5) or (w3 > 0.0 and P[os_ + nx + 1] > 0.5))
        return wh, wb, ext, True
    h0, b0, e0, k0 = _corner(P, oh, ob, os_, 0, (1.0 - u) * (1.0 - v))
    h1, b1, e1, k1 = _corner(P, oh, ob, os_, 1, u * (1.0 - v))
    h2, b2, e2, k2 = _corner(P, oh, ob, os_, nx, (1.0 - u) * v)
    h3, b3, e3, k3 = _corner(P, oh, ob, os_, nx + 1, u * v)
    wh = h0 + h1 + h2 + h3
    wb = b0 + b1 + b2 + b3
    ext = e0 or e1 or e2 or e3
    ok = k0 and k1 and k2 and k3
    return wh, wb, ext, ok


@kernel
def four_quadrant_lookup(P, o, x, psi):
    """WH, WB [-] of one runner at the direction (x, ψ) [rad], bilinear.

    Returns
    -------
    (float, float, bool, bool)
        WH, WB, whether an extension node carries weight (warning) and whether every node with
        weight is described (finite).
    """
    j, v = four_quadrant_psi(P, o, psi)
    return four_quadrant_lookup_at(P, o, x, j, v)


@kernel
def _four_quadrant_heads_nodes(P, o, i, u, j, v):
    """WH and whether described: :func:`_four_quadrant_nodes` without what the heads do not
    need (WB and the extension flags; in a finite table nothing but the four WH nodes)."""
    if P[o + Q_FINITE] > 0.5:
        nx = int(P[o + Q_NX])
        oh = int(P[o + Q_WH]) + j * nx + i
        w0 = (1.0 - u) * (1.0 - v)
        w1 = u * (1.0 - v)
        w2 = (1.0 - u) * v
        w3 = u * v
        return (_share(w0, P[oh]) + _share(w1, P[oh + 1]) + _share(w2, P[oh + nx])
                + _share(w3, P[oh + nx + 1])), True
    wh, wb, ext, ok = _four_quadrant_nodes(P, o, i, u, j, v)
    return wh, ok


@kernel
def _x_cells(P, o1, o2, x):
    """x's cell on both runners' x axes (located once when they share the axis)."""
    ax = int(P[o1 + Q_AX])
    i1 = locate(P, ax, x)               # _x_cell written out (a kernel call that passes P costs
    u1 = (x - P[int(P[ax + A_XS]) + i1]) * P[int(P[ax + A_INV]) + i1]     # more than this)
    u1 = min(max(u1, 0.0), 1.0)
    if int(P[o2 + Q_AX]) == ax:         # the runners share the x axis
        return i1, u1, i1, u1
    i2, u2 = _x_cell(P, int(P[o2 + Q_AX]), x)
    return i1, u1, i2, u2


@kernel
def four_quadrant_heads_at(P, o1, o2, Q, fq, A, g):
    """The heads of :func:`four_quadrant_point_at`: ``(h1, h2, described)`` [m], the same bits
    without the torques."""
    c = Q / A
    us = fq[1]
    n2 = c * c + us * us
    if n2 == 0.0:
        return 0.0, 0.0, True
    x = math.atan2(c, us)
    i1, u1, i2, u2 = _x_cells(P, o1, o2, x)
    wh1, k1 = _four_quadrant_heads_nodes(P, o1, i1, u1, fq[3], fq[4])
    wh2, k2 = _four_quadrant_heads_nodes(P, o2, i2, u2, fq[5], fq[6])
    hs = n2 / (2.0 * g)
    return wh1 * hs, wh2 * hs, k1 and k2


@kernel
def four_quadrant_point_at(P, o1, o2, Q, fq, R, A, rho, g):
    """:func:`four_quadrant_point` with its speed-only parts ``fq`` given
    (:func:`four_quadrant_speeds` of the same speeds, tip radius and blocks)."""
    c = Q / A
    us = fq[1]
    n2 = c * c + us * us
    if n2 == 0.0:
        return 0.0, 0.0, 0.0, 0.0, False, True
    x = math.atan2(c, us)
    i1, u1, i2, u2 = _x_cells(P, o1, o2, x)
    wh1, wb1, e1, k1 = _four_quadrant_nodes(P, o1, i1, u1, fq[3], fq[4])
    wh2, wb2, e2, k2 = _four_quadrant_nodes(P, o2, i2, u2, fq[5], fq[6])
    hs = n2 / (2.0 * g)
    ts = rho * A * R * n2
    return wh1 * hs, wh2 * hs, wb1 * ts, wb2 * ts, e1 or e2, k1 and k2


@kernel
def four_quadrant_point(P, o1, o2, Q, omega1, omega2, R, A, rho, g):
    """Heads and hydraulic torques of both runners from the four-quadrant tables.

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    o1, o2 : int
        Offsets of the runners' four-quadrant blocks.
    Q : float
        Flow rate, signed in the mode's direction [m³/s].
    omega1, omega2 : float
        Runner speeds, signed [rad/s].
    R, A, rho, g : float
        Tip radius [m], runner area [m²], density [kg/m³], gravity [m/s²].

    Returns
    -------
    tuple
        ``(h1, h2, tau_h1, tau_h2, extrapolated, described)``: [m], [N·m] (SPEC §1 signs), and
        the lookup flags of :func:`four_quadrant_lookup` for both runners together.
    """
    fq = four_quadrant_speeds(P, o1, o2, omega1, omega2, R)
    return four_quadrant_point_at(P, o1, o2, Q, fq, R, A, rho, g)
