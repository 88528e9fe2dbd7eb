"""Building the four-quadrant tables of one mode (issue #16, item 2; :mod:`rptcal.four_quadrant`).

Every node (x, ψ) of the grid gets WH, WB of both runners, in the mode's frame, from the first
of these that applies (``source`` 0 for the first three, 1 for the last):

1. **the mode's own C_h/η tables**: a node inside the mode's stability limits (both runners,
   :meth:`rptcal.tables.Table2D.inside_array` at λ_i = cot x·(cos ψ, sin ψ)_i, ζ = tan ψ) gets
   the bilinear C_h/η lookup converted with :func:`rptcal.four_quadrant.coefficients_from_ch_eta`,
   so at the limits the four-quadrant lookup agrees with the C_h/η lookup to the interpolation
   error of the grid;
2. **the other mode's tables, mirrored**: a node inside the *other* mode's limits (seen in its
   frame by :func:`rptcal.four_quadrant.mirror_mode`: the antipodal direction, WB reversed) gets
   its converted lookup, if that mode is in the set;
3. **the CFD runs**: the four-quadrant runs of both modes, each seen in this frame,
   interpolated linearly on their Delaunay triangulation on the sphere of directions (the convex
   hull of the unit vectors (c_m, U1, U2)/N: periodic in ψ and single-valued at the poles by
   construction); a node is interpolated only inside a triangle whose edges are each at most
   :data:`MAX_EDGE` (where data are near);
4. **the extension** (every other node, ``source`` = 1): the coefficients are affinity-scaled
   already (h and τ ∝ N² along each direction), so only the dependence on the direction remains
   to be continued from the nearest data:

   * next to the data, linearly: within :data:`PRESET_WIDTH` nodes of a node of steps 1–2 the
     C_h/η tables' own continuation beyond their limits (each ζ line continued linearly, the
     runtime's rule, :func:`rptcal.tables.fill.fill_lines`), and in the ring of nodes next to
     any data the plane fitted through the data nodes around it; so every grid cell holding data
     interpolates the data's own surface, and the four-quadrant lookup at and just inside the
     stability limits follows the C_h/η lookup (the steep high-flow end of the pump
     characteristic would otherwise be blended with a flat fill);
   * everywhere else by the harmonic fill of :mod:`rptcal.tables.harmonic_fill`
     (Laplace–Beltrami on the sphere of directions, the nodes above fixed, periodic in ψ, one
     value per pole): the smoothest continuation, bounded by the data (no invented extremes).

The grid (:func:`default_axes`) is symmetric under x → −x and ψ → ψ ± π, so the pump and the
turbine tables of one set are mirror images node by node (:func:`rptcal.four_quadrant.
mirror_mode`).

Measured accuracy (tests/test_four_quadrant_tables.py)
-----------------------------------------------------
* Normal zones (the shipped synthetic set, no four-quadrant runs): at the stability limits the
  four-quadrant lookup differs from the C_h/η lookup by at most 1.1 % of the runner's largest
  |value| (pump runner 2, whose C_h/η table itself misses the meanline truth by 3.7 % there),
  0.1 % for the other runners; with a 0.5° × 1° grid over the regions up to 4.9 %.
* Four-quadrant runs 7.5° apart (the meanline surrogate, 3 seeds): 0.6…0.8 % (95th percentile),
  at most 2.4 % of the typical magnitude where the tables are data; the turbine's free runaway
  direction within 0.04°, its speed within 1.3 %.
* Size: 155 x × 201 ψ nodes for the synthetic machine, 1.7 MB for the four tables of a bundle.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from rptcal.conventions import MODES
from rptcal.errors import InputError
from rptcal.four_quadrant import ZONES, coefficients_from_ch_eta, mirror_mode, zone_of
from rptcal.tables.fill import fill_lines
from rptcal.tables.four_quadrant import (
    SOURCE_DATA,
    SOURCE_EXTENSION,
    FourQuadrant,
    FourQuadrantTable,
    node_weights,
)
from rptcal.tables.four_quadrant_runs import DirectionPoints, unit_vectors
from rptcal.tables.harmonic_fill import harmonic_fill
from rptcal.tables.lookup import ModeTables, Table2D

__all__ = [
    "MAX_EDGE",
    "STEPS",
    "METHOD",
    "default_axes",
    "FourQuadrantBuild",
    "build_four_quadrant",
]

#: Longest triangle edge on the sphere of directions over which runs are interpolated [rad]:
#: about 2.5 steps of a Suter-type set 7.5° apart, so jittered neighbours and diagonals join
#: (measured on the synthetic set: at 10° gaps open in covered zones and the fill there is 3×
#: less accurate, at 30° triangles start to bridge a zone left without runs).
MAX_EDGE = math.radians(20.0)
#: Half-width of the window of data nodes the linear continuation of the ring is fitted to [nodes].
MARGIN_REACH = 2
#: Width of the band next to the data that takes the C_h/η tables' linear continuation [nodes].
PRESET_WIDTH = 2
#: The steps of the build, by the code recorded per node in :attr:`FourQuadrantBuild.step`.
STEPS = {1: "own C_h/η tables", 2: "other mode's C_h/η tables, mirrored",
         3: "CFD runs (Delaunay)", 4: "extension (harmonic fill)"}
#: The ``method`` attribute of the table groups.
METHOD = ("C_h/eta tables inside the stability limits (the other mode's mirrored); CFD runs "
          "linear on a Delaunay triangulation (edges <= {edge:g} deg); elsewhere extension "
          "(source = 1): harmonic fill on the sphere of directions")


def _segment(a: float, b: float, step: float) -> np.ndarray:
    n = max(1, int(math.ceil((b - a) / step - 1e-9)))
    return np.linspace(a, b, n + 1)


def _axis(lo: float, hi: float, bands: list[tuple[float, float, float]]) -> np.ndarray:
    """Breakpoints from ``lo`` to ``hi`` [deg]: in each piece the finest step of the bands
    ``(a, b, step)`` covering it (the first band must cover [lo, hi])."""
    cuts = sorted({lo, hi, *(min(max(a, lo), hi) for a, _, _ in bands),
                   *(min(max(b, lo), hi) for _, b, _ in bands)})
    pts = [np.array([lo])]
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        if b - a <= 1e-9:
            continue
        step = min(s for (ba, bb, s) in bands if ba <= a + 1e-9 and b <= bb + 1e-9)
        pts.append(_segment(a, b, step)[1:])
    return np.concatenate(pts)


def _outward(a: float, b: float, step: float, lo: float, hi: float) -> tuple[float, float]:
    return (max(lo, math.floor(a / step) * step), min(hi, math.ceil(b / step) * step))


def patch_ranges(mode: str, tables: ModeTables) -> tuple[tuple[float, float], tuple[float, float]]:
    """The (x, ψ) ranges of a mode's stability region in its own frame [deg].

    x = atan(1/(λ1·√(1 + ζ²))) over each ζ line's λ1 limits, ψ = atan ζ over the lines.
    """
    t = tables.runner1.Ch
    zeta = t.zeta
    r = np.hypot(1.0, zeta)
    xs = np.degrees(np.arctan(1.0 / (np.concatenate([t.lambda_min, t.lambda_max])
                                     * np.concatenate([r, r]))))
    ps = np.degrees(np.arctan(zeta))
    return (float(xs.min()), float(xs.max())), (float(ps.min()), float(ps.max()))


def default_axes(tables: Mapping[str, ModeTables] | None = None, *, fine_x: float = 0.25,
                 fine_psi: float = 0.5, medium: float = 2.0, coarse: float = 3.0,
                 pad: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The breakpoints of the four-quadrant tables [rad], fine where the C_h/η tables are.

    Spacings [deg]: ``fine_x`` × ``fine_psi`` over the stability regions of the modes in
    ``tables`` (their ranges of |x| and of ψ mod π, :func:`patch_ranges`, widened by ``pad``
    and rounded outwards to the fine step), where the characteristic is steep (at the pump's
    high-flow limit C_h falls to a third over 4° of x) and where the four-quadrant lookup must
    agree with the C_h/η lookup; ``medium`` for |x| ≤ 30° and in the quadrants of equal-sign
    speeds (0…90° and −180…−90° of ψ, where both modes operate and trips and run-aways pass);
    ``coarse`` elsewhere. ``x`` is symmetric about 0 and the ψ pattern repeats with period π, so
    the mirror x → −x, ψ → ψ ± π maps nodes onto nodes (the pump and turbine tables of one set
    are mirror images node by node).

    Parameters
    ----------
    tables : mapping, optional
        mode → ModeTables (without: no fine bands).
    fine_x, fine_psi, medium, coarse, pad : float
        Spacings and the widening of the fine bands [deg].

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``x`` (−π/2 … π/2) and ``psi`` (−π … π) [rad].
    """
    xb = [(0.0, 90.0, coarse), (0.0, 30.0, medium)]
    pb = [(0.0, 180.0, coarse), (0.0, 90.0, medium)]
    for mode, mt in (tables or {}).items():
        (x0, x1), (p0, p1) = patch_ranges(mode, mt)
        xb.append((*_outward(x0 - pad, x1 + pad, fine_x, 0.0, 90.0), fine_x))
        pb.append((*_outward(p0 - pad, p1 + pad, fine_psi, 0.0, 180.0), fine_psi))
    pos = _axis(0.0, 90.0, xb)
    half = _axis(0.0, 180.0, pb)
    xd = np.concatenate([-pos[::-1], pos[1:]])
    pd = np.concatenate([half[:-1] - 180.0, half])
    return np.radians(xd), np.radians(pd)


@dataclass
class FourQuadrantBuild:
    """The result of building one mode's four-quadrant tables.

    Attributes
    ----------
    mode : str
        The frame.
    four_quadrant : FourQuadrant
        The tables of both runners.
    step : numpy.ndarray
        (n_psi, n_x): the step of :data:`STEPS` that gave each node.
    zone_shares : dict
        ``{zone: share}``: the solid-angle share of each zone's directions that is extended.
    n_runs : int
        Four-quadrant runs used (after merging runs at the same direction).
    duplicates : list of tuple of str
        Labels of the groups of runs at the same direction that were averaged.
    """

    mode: str
    four_quadrant: FourQuadrant
    step: np.ndarray
    zone_shares: dict[str, float] = field(default_factory=dict)
    n_runs: int = 0
    duplicates: list[tuple[str, ...]] = field(default_factory=list)

    @property
    def extended_share(self) -> float:
        """Solid-angle share of all directions that is extended [-]."""
        return self.four_quadrant.runner1.extended_share()


def _continued(rt) -> tuple[Table2D, Table2D]:
    """A runner's C_h, η tables with each ζ line continued linearly beyond its limits (the
    runtime's rule outside the limits, :func:`rptcal.tables.fill.fill_lines`)."""
    lam = rt.Ch.lambda_
    return tuple(Table2D(lam, t.zeta, fill_lines(t.values, lam)) for t in (rt.Ch, rt.eta))


def _normal_lookup(mode: str, mt: ModeTables, x: np.ndarray, psi: np.ndarray, *,
                   continued: bool = False):
    """(found, values (n, 4)) of the C_h/η tables of ``mt`` at directions in its frame.

    Found: inside both runners' stability limits, or with ``continued`` wherever the lines
    continued linearly beyond their limits give a value (inside the breakpoint ranges).
    """
    values = np.full((x.size, 4), np.nan)
    normal = (x > 0.0) & (x < 0.5 * math.pi) & (psi > 0.0) & (psi < 0.5 * math.pi)
    found = np.zeros(x.size, dtype=bool)
    if not normal.any():
        return found, values
    xs, ps = x[normal], psi[normal]
    t = 1.0 / np.tan(xs)
    lam = (t * np.cos(ps), t * np.sin(ps))
    zeta = np.tan(ps)
    ok = np.ones(xs.size, dtype=bool) if continued else (
        mt.runner1.Ch.inside_array(lam[0], zeta) & mt.runner2.Ch.inside_array(lam[1], zeta))
    vals = np.full((xs.size, 4), np.nan)
    for i, rt in ((1, mt.runner1), (2, mt.runner2)):
        ch_t, eta_t = _continued(rt) if continued else (rt.Ch, rt.eta)
        ch = ch_t.lookup(lam[i - 1], zeta)
        eta = eta_t.lookup(lam[i - 1], zeta)
        with np.errstate(divide="ignore", invalid="ignore"):
            _, _, wh, wb = coefficients_from_ch_eta(mode, lam[i - 1], zeta, ch, eta, i)
        vals[:, i - 1] = wh
        vals[:, i + 1] = wb
    ok &= np.all(np.isfinite(vals), axis=1)
    where = np.flatnonzero(normal)
    found[where[ok]] = True
    values[where[ok]] = vals[ok]
    return found, values


def _tables_lookup(mode: str, tables: Mapping[str, ModeTables], x: np.ndarray, psi: np.ndarray,
                   *, continued: bool = False):
    """Steps 1 and 2 at the directions (x, ψ) of ``mode``'s frame: ``(step, values (n, 4))``,
    step 1 (own tables), 2 (the other mode's, mirrored) or 0 (neither)."""
    step = np.zeros(x.size, dtype=np.uint8)
    values = np.full((x.size, 4), np.nan)
    if mode in tables:
        found, vals = _normal_lookup(mode, tables[mode], x, psi, continued=continued)
        values[found] = vals[found]
        step[found] = 1
    other = MODES[1 - MODES.index(mode)]
    if other in tables:
        mx, mp, _, _ = mirror_mode(x, psi, 0.0, 0.0)
        found, vals = _normal_lookup(other, tables[other], mx, mp, continued=continued)
        found &= step == 0
        vals[:, 2:] *= -1.0
        values[found] = vals[found]
        step[found] = 2
    return step, values


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors (rows) [rad]."""
    return 2.0 * np.arcsin(np.clip(0.5 * np.linalg.norm(a - b, axis=-1), 0.0, 1.0))


def _delaunay(points: DirectionPoints, x: np.ndarray, psi: np.ndarray, want: np.ndarray,
              max_edge: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of ``points`` at the grid nodes ``want`` (see the module notes).

    The triangulation is the Delaunay triangulation on the sphere of directions: the convex hull
    of the unit vectors (with the origin added, so that runs covering less than a hemisphere
    still triangulate; facets through the origin are dropped). A node's ray from the origin
    meets one facet; its value is the linear blend of the facet's corners by the barycentric
    coordinates of the hit point, if every edge between corners of non-zero weight is at most
    ``max_edge``. Periodic in ψ and single-valued at the poles by construction.

    Returns ``(got, values)``: the nodes interpolated (n_psi, n_x) and their values (…, 4).
    """
    from scipy.spatial import ConvexHull, QhullError

    n_psi, n_x = psi.size, x.size
    got = np.zeros((n_psi, n_x), dtype=bool)
    out = np.full((n_psi, n_x, 4), np.nan)
    if len(points) < 3:
        return got, out
    vec = unit_vectors(points.x, points.psi)
    try:
        hull = ConvexHull(np.vstack([vec, np.zeros((1, 3))]))
    except QhullError:          # all runs on one great circle: no triangle to interpolate in
        return got, out
    s = hull.simplices
    keep = np.all(s < len(points), axis=1)          # facets through the origin are not data
    s = s[keep]
    normals, offsets = hull.equations[keep, :3], -hull.equations[keep, 3]
    if not s.size:
        return got, out
    corners = vec[s]                                # (n_facets, 3 corners, 3)
    inv = np.linalg.inv(np.transpose(corners, (0, 2, 1)))
    # edge k is the one opposite corner k
    edges = np.column_stack([_angle(corners[:, 1], corners[:, 2]),
                             _angle(corners[:, 2], corners[:, 0]),
                             _angle(corners[:, 0], corners[:, 1])])
    short = edges <= max_edge
    jj, ii = np.nonzero(want)
    q = unit_vectors(x[ii], psi[jj])
    facet = np.empty(q.shape[0], dtype=int)
    scale = 1.0 / np.maximum(offsets, 1e-300)
    for c0 in range(0, q.shape[0], 2048):           # the facet the ray leaves the hull through
        facet[c0:c0 + 2048] = np.argmax((q[c0:c0 + 2048] @ normals.T) * scale, axis=1)
    w = np.einsum("nij,nj->ni", inv[facet], q)
    inside = np.all(w >= -1e-12 * np.abs(w).sum(axis=1, keepdims=True), axis=1)
    w = np.clip(w, 0.0, None)
    w /= np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
    # a node on an edge (or a corner) is fixed by that edge alone: only the edges between
    # corners of non-zero weight must be short (the same value whichever facet is named)
    need = w > 1e-9
    matters = np.column_stack([need[:, 1] & need[:, 2], need[:, 2] & need[:, 0],
                               need[:, 0] & need[:, 1]])
    ok = inside & np.all(short[facet] | ~matters, axis=1)
    vals = np.einsum("nk,nkq->nq", w[ok], points.values[s[facet[ok]]])
    got[jj[ok], ii[ok]] = True
    out[jj[ok], ii[ok]] = vals
    return got, out


def _dilate(mask: np.ndarray) -> np.ndarray:
    """``mask`` grown by one node in each of the 8 directions (periodic along the rows)."""
    near = np.zeros_like(mask)
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            sh = np.roll(mask, dj, axis=0)
            if di:
                sh = np.roll(sh, di, axis=1)
                sh[:, 0 if di > 0 else -1] = False
            near |= sh
    return near


def _margin(x: np.ndarray, psi: np.ndarray, values: np.ndarray, known: np.ndarray,
            preset: np.ndarray | None = None, reach: int = MARGIN_REACH
            ) -> tuple[np.ndarray, np.ndarray]:
    """The ring of free nodes next to the data, continued linearly from the data.

    A free node within :data:`PRESET_WIDTH` nodes of a known node takes its value from
    ``preset`` where that is finite (the C_h/η tables' own linear continuation beyond their
    limits, which keeps the corners of the cells at a limit on the tables' own surface even where
    the region of both runners is thinner than a cell); else a free node with a known node among
    its 8 neighbours (the ring) takes the value
    at its position of the plane fitted (least squares, in the local tangent coordinates x and
    cos x·ψ) through the known nodes within ``reach`` nodes of it in both directions (ψ
    periodic), provided they do not lie on one line; else it stays free. So every grid cell that
    holds data has its free corners on the data's own linear continuation, and a lookup inside
    the data region is a second-order interpolation of the data, not a blend with the (flatter)
    harmonic fill.

    Returns ``(got, values)`` of the ring nodes.
    """
    n_psi, n_x = known.shape
    m = n_psi - 1
    kn = known[:m]
    v = values[:m]
    near = _dilate(kn)
    ring = near & ~kn
    ring[:, [0, -1]] = False
    got = np.zeros((n_psi, n_x), dtype=bool)
    out = np.full(values.shape, np.nan)
    if preset is not None:
        band = near
        for _ in range(PRESET_WIDTH - 1):
            band = _dilate(band)
        band &= ~kn
        band[:, [0, -1]] = False
        pre = band & np.all(np.isfinite(preset[:m]), axis=-1)
        got[:m][pre] = True
        out[:m][pre] = preset[:m][pre]
        ring &= ~pre
    for j, i in zip(*np.nonzero(ring), strict=True):
        rows = np.arange(j - reach, j + reach + 1) % m
        cols = np.arange(max(i - reach, 0), min(i + reach, n_x - 1) + 1)
        sub = kn[np.ix_(rows, cols)]
        if sub.sum() < 3:
            continue
        jj, ii = np.nonzero(sub)
        dps = (psi[:m][rows[jj]] - psi[j] + math.pi) % (2 * math.pi) - math.pi
        dx = x[cols[ii]] - x[i]
        M = np.column_stack([np.ones(jj.size), dx, np.cos(x[i]) * dps])
        sv = np.linalg.svd(M, compute_uv=False)
        if sv[-1] <= 1e-6 * sv[0]:
            continue
        coef, *_ = np.linalg.lstsq(M, v[rows[jj], cols[ii]], rcond=None)
        got[j, i] = True
        out[j, i] = coef[0]
    got[m] = got[0]
    out[m] = out[0]
    return got, out


def build_four_quadrant(mode: str, tables: Mapping[str, ModeTables], *,
                        runs: DirectionPoints | None = None,
                        x: np.ndarray | None = None, psi: np.ndarray | None = None,
                        max_edge: float = MAX_EDGE) -> FourQuadrantBuild:
    """The four-quadrant tables of both runners of ``mode`` (see the module notes).

    Parameters
    ----------
    mode : {"pump", "turbine"}
        The frame of the tables.
    tables : mapping
        mode → ModeTables: the C_h/η tables of the modes in the set (``mode`` itself need not be
        among them: then only steps 2–4 apply).
    runs : DirectionPoints, optional
        The four-quadrant CFD runs of both modes (in any frame; merged, see
        :func:`rptcal.tables.four_quadrant_runs.merge_directions`).
    x, psi : numpy.ndarray, optional
        Breakpoints [rad]; :func:`default_axes` of ``tables`` when omitted.
    max_edge : float
        Longest triangle edge of step 3 on the sphere of directions [rad].

    Returns
    -------
    FourQuadrantBuild

    Raises
    ------
    InputError
        Unknown mode, or no data at all (no C_h/η tables and no runs).
    """
    if mode not in MODES:
        raise InputError(f"unknown mode {mode!r} (expected pump or turbine)")
    if x is None or psi is None:
        x, psi = default_axes(tables)
    x = np.asarray(x, dtype=float)
    psi = np.asarray(psi, dtype=float)
    X, P = np.meshgrid(x, psi)
    flat_x, flat_p = X.ravel(), P.ravel()
    shape = X.shape
    values = np.full(shape + (4,), np.nan)
    step = np.zeros(shape, dtype=np.uint8)

    st, vals = _tables_lookup(mode, tables, flat_x, flat_p)   # steps 1 and 2
    step[...] = st.reshape(shape)
    values[...] = vals.reshape(shape + (4,))
    n_runs = 0 if runs is None else len(runs)
    data = DirectionPoints.concat(mode, [runs] if n_runs else [])
    got, vals = _delaunay(data, x, psi, step == 0, max_edge)  # step 3
    got &= step == 0
    values[got] = vals[got]
    step[got] = 3
    # one node per direction: the periodic end row joins the first, a pole column is one node
    data_node = step > 0
    if not data_node.any():
        raise InputError(f"{mode} four-quadrant tables: no C_h/η tables and no four-quadrant runs "
                         "to build from")
    take = data_node[-1] & ~data_node[0]
    values[0, take] = values[-1, take]
    step[0, take] = step[-1, take]
    step[-1] = step[0]
    for col in (0, -1):
        at = step[:, col] > 0
        if at.any():
            values[:, col] = values[at, col].mean(axis=0)
            step[:, col] = step[at, col].max()
    data_node = step > 0
    _, cont = _tables_lookup(mode, tables, flat_x, flat_p, continued=True)
    ring, vals = _margin(x, psi, values, data_node,           # step 4: the ring next to the data
                         preset=cont.reshape(shape + (4,)))
    values[ring] = vals[ring]
    filled = harmonic_fill(x, psi, np.nan_to_num(values), data_node | ring)   # and the rest
    src = np.where(data_node, SOURCE_DATA, SOURCE_EXTENSION).astype(np.uint8)
    step = np.where(data_node, step, 4).astype(np.uint8)
    zones = zone_of(X, P)
    w = node_weights(x, psi)
    shares = {}
    for z in ZONES:
        sel = zones == z
        tot = float(w[sel].sum())
        shares[z] = float(w[sel & (src == SOURCE_EXTENSION)].sum()) / tot if tot else 0.0
    extrapolated = tuple(z for z in ZONES if shares[z] > 0.0)
    attrs = {"method": METHOD.format(edge=math.degrees(max_edge)), "n_runs": int(n_runs),
             **{f"extended_share_{z}": shares[z] for z in ZONES}}
    tabs = [FourQuadrantTable(x, psi, filled[:, :, i], filled[:, :, i + 2], src,
                              name=f"{mode} runner{i + 1}") for i in (0, 1)]
    fq = FourQuadrant(tabs[0], tabs[1], extrapolated, mode=mode, attrs=attrs)
    return FourQuadrantBuild(mode, fq, step, shares, n_runs)
