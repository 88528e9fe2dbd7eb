"""The harmonic (Laplace) fill of a table on the sphere of directions (issue #16, item 2).

A four-quadrant table (:mod:`rptcal.tables.four_quadrant`) lives on the sphere of velocity
directions: latitude x ∈ [−π/2, π/2] (the flow angle), longitude ψ ∈ [−π, π) (periodic), and at
the poles x = ±π/2 one value for every ψ. Where neither the C_h/η tables nor CFD runs give a
value, :func:`harmonic_fill` sets each free node to the discrete harmonic function with the
known nodes fixed: the solution of the Laplace–Beltrami equation

    (1/cos x)·∂/∂x(cos x·∂f/∂x) + (1/cos² x)·∂²f/∂ψ² = 0

on the grid, written in finite volumes (the cell of a node spans the midpoints to its neighbours;
the face between two nodes conducts its length over their distance on the unit sphere), periodic
in ψ and with each pole one node joined to the whole first ring. It is the smoothest
continuation of the data (it minimises the Dirichlet energy ∫|∇f|² over the sphere), each free
value is a weighted mean of its neighbours (maximum principle: the fill never leaves the range of
the data, so it invents no extrema), and it depends on the directions only, not on the grid's
parametrisation near the poles.
"""

from __future__ import annotations

import numpy as np

__all__ = ["harmonic_fill"]


def harmonic_fill(x, psi, values, known) -> np.ndarray:
    """Fill the free nodes of a (ψ, x) table with the harmonic function of the known ones.

    Parameters
    ----------
    x : array_like
        Latitude breakpoints, −π/2 … π/2 inclusive, strictly increasing, ≥ 3 [rad].
    psi : array_like
        Longitude breakpoints, −π … π inclusive (the last row repeats the first), ≥ 3 [rad].
    values : array_like
        (n_psi, n_x) or (n_psi, n_x, k): the known values (anything elsewhere) [unit of f].
    known : array_like of bool
        (n_psi, n_x): where the values are fixed. At least one node must be known. A pole is
        known if any node of its column is (then the mean of its known nodes); a node of the
        last ψ row counts for the first row.

    Returns
    -------
    numpy.ndarray
        The table with every free node filled, the known nodes unchanged, the last ψ row equal
        to the first and each pole column constant.

    Raises
    ------
    ValueError
        No known node, or arrays of the wrong shape.
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    x = np.asarray(x, dtype=float)
    psi = np.asarray(psi, dtype=float)
    vals = np.asarray(values, dtype=float)
    squeeze = vals.ndim == 2
    if squeeze:
        vals = vals[:, :, None]
    kn = np.asarray(known, dtype=bool)
    n_psi, n_x = psi.size, x.size
    if vals.shape[:2] != (n_psi, n_x) or kn.shape != (n_psi, n_x) or n_x < 3 or n_psi < 3:
        raise ValueError(f"harmonic fill: shapes {vals.shape}, {kn.shape} do not match the axes "
                         f"({n_psi}, {n_x})")
    m = n_psi - 1                                  # unique ψ rows
    k = vals.shape[2]
    kn_u = kn[:m].copy()
    kn_u[0] |= kn[m]
    v_u = vals[:m].copy()
    last = kn[m] & ~kn[0]
    v_u[0, last] = vals[m, last]
    if not kn_u.any():
        raise ValueError("harmonic fill: no known node")

    # node numbering: 0 = south pole, 1 = north pole, then the interior (j, i), i = 1 … n_x − 2
    ni = n_x - 2

    def node(j, i):
        return 2 + j * ni + (i - 1)

    n_nodes = 2 + m * ni
    fixed = np.zeros(n_nodes, dtype=bool)
    fval = np.zeros((n_nodes, k))
    for pole, col in ((0, 0), (1, n_x - 1)):
        sel = kn_u[:, col]
        if sel.any():
            fixed[pole] = True
            fval[pole] = v_u[sel, col].mean(axis=0)
    jj, ii = np.meshgrid(np.arange(m), np.arange(1, n_x - 1), indexing="ij")
    idx = node(jj, ii)
    fixed[idx] = kn_u[:, 1:-1]
    fval[idx] = v_u[:, 1:-1]

    dpsi = np.diff(psi)                            # dψ_j between row j and j + 1 (periodic)
    cell_psi = 0.5 * (dpsi + np.roll(dpsi, 1))     # ψ-width of the cell of row j
    dx = np.diff(x)
    xm = 0.5 * (x[1:] + x[:-1])
    cell_x = 0.5 * (x[2:] - x[:-2])                # x-width of the cell of interior column i
    rows, cols, cond = [], [], []

    def add(a, b, c):
        rows.append(np.ravel(a))
        cols.append(np.ravel(b))
        cond.append(np.ravel(c))

    # along x between interior columns i and i + 1 (and the poles with the first/last ring)
    for i in range(1, n_x - 2):
        add(node(np.arange(m), i), node(np.arange(m), i + 1),
            np.cos(xm[i]) * cell_psi / dx[i])
    add(np.zeros(m, dtype=int), node(np.arange(m), 1), np.cos(xm[0]) * cell_psi / dx[0])
    add(np.ones(m, dtype=int), node(np.arange(m), n_x - 2),
        np.cos(xm[-1]) * cell_psi / dx[-1])
    # along ψ between rows j and j + 1 (periodic) in every interior column
    J, I = np.meshgrid(np.arange(m), np.arange(1, n_x - 1), indexing="ij")
    add(node(J, I), node((J + 1) % m, I),
        cell_x[I - 1] / (np.cos(x[I]) * dpsi[J]))
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    w = np.concatenate(cond)
    C = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))),
                      shape=(n_nodes, n_nodes)).tocsr()
    L = sp.diags(np.asarray(C.sum(axis=1)).ravel()) - C
    free = ~fixed
    out = fval.copy()
    if free.any():
        Lff = L[free][:, free].tocsc()
        rhs = -(L[free][:, fixed] @ fval[fixed])
        out[free] = splu(Lff).solve(np.ascontiguousarray(rhs))

    res = np.empty((n_psi, n_x, k))
    res[:m, 1:-1] = out[idx]
    res[:m, 0] = out[0]
    res[:m, -1] = out[1]
    res[m] = res[0]
    # known interior nodes keep their exact values (the solve only touched free nodes)
    return res[:, :, 0] if squeeze else res
