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
off_WB, off_source, n_x]``, the values row-major (n_psi × n_x).
"""

from __future__ import annotations

import math

import numpy as np

from rptcal.errors import InputError
from rptcal.integrator import kernel
from rptcal.runtime.lookup import A_INV, A_XS, Pack, locate, pack_axis

__all__ = ["pack_four_quadrant_table", "four_quadrant_lookup", "four_quadrant_point",
           "FQ_SIZE"]

Q_AX = 0
Q_AP = 1
Q_WH = 2
Q_WB = 3
Q_SRC = 4
Q_NX = 5
FQ_SIZE = 6


def pack_four_quadrant_table(pack: Pack, table, name: str = "runner") -> int:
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
    pack.set(o + Q_AX, pack_axis(pack, x, f"{name} four-quadrant x"))
    pack.set(o + Q_AP, pack_axis(pack, psi, f"{name} four-quadrant psi"))
    # non-finite nodes (not described) are stored as NaN: the lookup reports them
    pack.set(o + Q_WH, pack.append(arrays["WH"].ravel()))
    pack.set(o + Q_WB, pack.append(arrays["WB"].ravel()))
    pack.set(o + Q_SRC, pack.append(arrays["source"].ravel()))
    pack.set(o + Q_NX, x.size)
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
def four_quadrant_lookup(P, o, x, psi):
    """WH, WB [-] of one runner at the direction (x, ψ) [rad], bilinear.

    Returns
    -------
    (float, float, bool, bool)
        WH, WB, whether an extension node carries weight (warning) and whether every node with
        weight is described (finite).
    """
    ax = int(P[o + Q_AX])
    ap = int(P[o + Q_AP])
    i = locate(P, ax, x)
    j = locate(P, ap, psi)
    u = (x - P[int(P[ax + A_XS]) + i]) * P[int(P[ax + A_INV]) + i]
    v = (psi - P[int(P[ap + A_XS]) + j]) * P[int(P[ap + A_INV]) + j]
    u = min(max(u, 0.0), 1.0)
    v = min(max(v, 0.0), 1.0)
    nx = int(P[o + Q_NX])
    k = j * nx + i
    oh = int(P[o + Q_WH]) + k
    ob = int(P[o + Q_WB]) + k
    os_ = int(P[o + Q_SRC]) + k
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
    c = Q / A
    u1 = R * omega1
    u2 = R * omega2
    us = math.sqrt(u1 * u1 + u2 * u2)
    n2 = c * c + us * us
    if n2 == 0.0:
        return 0.0, 0.0, 0.0, 0.0, False, True
    x = math.atan2(c, us)
    psi = math.atan2(omega2, omega1)
    wh1, wb1, e1, k1 = four_quadrant_lookup(P, o1, x, psi)
    wh2, wb2, e2, k2 = four_quadrant_lookup(P, o2, x, psi)
    hs = n2 / (2.0 * g)
    ts = rho * A * R * n2
    return wh1 * hs, wh2 * hs, wb1 * ts, wb2 * ts, e1 or e2, k1 and k2
