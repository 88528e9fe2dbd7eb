"""Resampling a scattered set of runs onto ζ lines (linear Delaunay interpolation in (λ1, ζ)).

A set that is not on ζ lines (:mod:`rptcal.tables.lines`) is triangulated (scipy Delaunay) in the
(λ1, ζ) plane, with both coordinates scaled by their range so that the triangles do not depend on
the units' scale. Lines are placed at the multiples of ``zeta_step`` inside the hull's ζ range; the
default step is the typical data spacing in ζ, ``(ζ_max − ζ_min)/√N``, rounded down to 1, 2, 2.5
or 5 × 10^k. On each line the λ1 breakpoints are the points where the line crosses an edge of the
triangulation, with values interpolated linearly along that edge; between two crossings the line
lies in one triangle, where the Delaunay (LinearNDInterpolator) interpolant is linear, so each line
reproduces that interpolant exactly. The stability limits of a line are the hull's λ range on it
(the outermost crossings); λ2 = ζ·λ1 on the line.
"""

from __future__ import annotations

import math

import numpy as np

from rptcal.errors import InputError
from rptcal.tables.lines import MIN_RUNS_PER_LINE
from rptcal.tables.points import VALUE_NAMES, OperatingPoints, ZetaLine

__all__ = ["nice_step", "auto_zeta_step", "resample_scattered"]


def nice_step(x: float) -> float:
    """The largest of 1, 2, 2.5, 5 × 10^k that is ≤ ``x`` (``x`` > 0)."""
    if not (x > 0.0 and math.isfinite(x)):
        raise ValueError(f"nice_step: need a positive finite value, got {x!r}")
    exponent = math.floor(math.log10(x))
    for mantissa in (5.0, 2.5, 2.0, 1.0):
        step = mantissa * 10.0**exponent
        if step <= x * (1.0 + 1e-12):
            return float(f"{step:.12g}")
    return float(f"{10.0 ** (exponent - 1) * 5.0:.12g}")  # pragma: no cover - x in [1, 10)·10^k


def auto_zeta_step(zeta: np.ndarray) -> float:
    """Default ζ step for resampling a scattered set: the typical data spacing in ζ.

    ``nice_step((ζ_max − ζ_min)/√N)``: with N points filling the (λ1, ζ) plane, about √N of them
    lie across the ζ range, so lines at that spacing keep the resolution of the data.

    Parameters
    ----------
    zeta : array_like
        Speed ratios of the runs [-].

    Returns
    -------
    float
        The step [-].
    """
    z = np.asarray(zeta, dtype=float)
    span = float(np.max(z) - np.min(z))
    return nice_step(span / math.sqrt(max(z.size, 1)))


def _edges(simplices: np.ndarray) -> np.ndarray:
    e = np.concatenate([simplices[:, [0, 1]], simplices[:, [1, 2]], simplices[:, [0, 2]]])
    e.sort(axis=1)
    return np.unique(e, axis=0)


def resample_scattered(points: OperatingPoints, zeta_step: float | None = None, *,
                       mode: str = "") -> tuple[list[ZetaLine], float]:
    """Resample a scattered set onto ζ lines by linear Delaunay interpolation in (λ1, ζ).

    Parameters
    ----------
    points : OperatingPoints
        The runs (duplicates already averaged), not on ζ lines.
    zeta_step : float, optional
        Spacing of the lines; lines lie at the multiples of the step inside the hull's ζ range.
        Default: :func:`auto_zeta_step` [-].
    mode : str
        For messages.

    Returns
    -------
    lines : list of ZetaLine
        The resampled lines (at least 2, each with at least 3 λ points) [-].
    step : float
        The ζ step used [-].

    Raises
    ------
    InputError
        Fewer than 3 runs, runs that are collinear (no 2D hull), or fewer than 2 lines inside
        the hull at this step.

    Notes
    -----
    See the module documentation: the λ1 points of a line are its crossings with the edges of the
    triangulation, so each line holds the Delaunay interpolant exactly; the λ range of a line is the
    hull's. λ2 = ζ·λ1 on each line.
    """
    from scipy.spatial import Delaunay, QhullError

    n = len(points)
    who = f"{mode} mode: " if mode else ""
    if n < 3:
        raise InputError(f"{who}{n} run{'' if n == 1 else 's'}, neither on ζ lines nor "
                         "resamplable (a scattered set needs at least 3 runs)")
    lam1, zeta = points.lambda1, points.zeta
    span_l, span_z = float(np.ptp(lam1)), float(np.ptp(zeta))
    if not (span_l > 0.0 and span_z > 0.0):
        raise InputError(f"{who}the {n} runs are neither on ζ lines nor resamplable (all at one "
                         f"{'λ1' if span_l == 0 else 'ζ'}; no 2D hull)")
    scaled = np.column_stack([(lam1 - lam1.min()) / span_l, (zeta - zeta.min()) / span_z])
    try:
        tri = Delaunay(scaled)
    except QhullError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "qhull failed"
        raise InputError(f"{who}the {n} runs are neither on ζ lines nor resamplable "
                         f"(Delaunay triangulation failed: {first})") from None
    edges = _edges(tri.simplices)
    step = float(zeta_step) if zeta_step is not None else auto_zeta_step(zeta)
    if not (step > 0.0 and math.isfinite(step)):
        raise InputError(f"--zeta-step must be a positive number, got {zeta_step!r}")
    z_lo, z_hi = float(zeta.min()), float(zeta.max())
    k0 = math.ceil(z_lo / step - 1e-9)
    k1 = math.floor(z_hi / step + 1e-9)
    za, zb = zeta[edges[:, 0]], zeta[edges[:, 1]]
    la, lb = lam1[edges[:, 0]], lam1[edges[:, 1]]
    vals = {name: points.as_dict()[name] for name in VALUE_NAMES}
    lines: list[ZetaLine] = []
    for k in range(k0, k1 + 1):
        zl = float(f"{k * step:.12g}")
        if not (z_lo <= zl <= z_hi):
            continue
        crossing = (np.minimum(za, zb) <= zl) & (np.maximum(za, zb) >= zl) & (za != zb)
        w = (zl - za[crossing]) / (zb[crossing] - za[crossing])
        lam = la[crossing] + w * (lb[crossing] - la[crossing])
        cols = {}
        for name, v in vals.items():
            va, vb = v[edges[crossing, 0]], v[edges[crossing, 1]]
            cols[name] = va + w * (vb - va)
        flat = (za == zl) & (zb == zl)           # an edge lying on the line: its two vertices
        if np.any(flat):
            ends = np.unique(edges[flat].ravel())
            lam = np.concatenate([lam, lam1[ends]])
            for name, v in vals.items():
                cols[name] = np.concatenate([cols[name], v[ends]])
        if lam.size == 0:
            continue
        order = np.argsort(lam, kind="stable")
        lam = lam[order]
        cols = {name: c[order] for name, c in cols.items()}
        keep = np.concatenate([[True], np.diff(lam) > 1e-12 * span_l])
        lam = lam[keep]
        cols = {name: c[keep] for name, c in cols.items()}
        if lam[-1] - lam[0] <= 1e-9 * span_l:
            continue                              # the line only touches the hull
        while lam.size < MIN_RUNS_PER_LINE:       # a line across one triangle: add midpoints
            i = int(np.argmax(np.diff(lam)))
            mid = 0.5 * (lam[i] + lam[i + 1])
            lam = np.insert(lam, i + 1, mid)
            cols = {name: np.insert(c, i + 1, 0.5 * (c[i] + c[i + 1])) for name, c in cols.items()}
        pts = OperatingPoints(lambda1=lam, lambda2=zl * lam, zeta=np.full(lam.size, zl),
                              labels=tuple(f"resampled ζ={zl:g} #{i + 1}" for i in range(lam.size)),
                              **cols)
        lines.append(ZetaLine(zl, pts))
    if len(lines) < 2:
        raise InputError(f"{who}the scattered runs span ζ = {z_lo:.6g}…{z_hi:.6g}, which holds "
                         f"fewer than 2 lines at the ζ step {step:g}; give a smaller --zeta-step")
    return lines, step
