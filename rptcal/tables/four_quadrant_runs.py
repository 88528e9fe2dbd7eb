"""Four-quadrant data points: CFD runs as directions (x, ψ) with WH, WB of both runners.

A steady CFD run at (Q, ω1, ω2) with heads h1, h2 and torques gives one point of each runner's
four-quadrant characteristic (:mod:`rptcal.four_quadrant`): its direction (x, ψ) and its
coefficients WH_i = 2g·h_i/N², WB_i = τ_hi/(ρ·A·R·N²). The CFD columns ``tau1, tau2`` are the
torque in the direction of the mode's normal torque (SPEC §3.2: τ_h in turbine mode, −τ_h in
pump mode), so a normal-operation run reads as positive magnitudes in both modes; here they
become τ_h with the signs of SPEC §1.

Points of one mode can be seen in the other mode's frame (:meth:`DirectionPoints.in_frame`,
:func:`rptcal.four_quadrant.mirror_mode`: the antipodal direction, WB reversed), so the runs of
both modes describe one machine.

Runs at the same direction
--------------------------
Head and torque are homogeneous of degree two in the velocities, so two runs in the same
direction (at different speeds) must have the same coefficients. Two runs whose directions lie
within :data:`DIRECTION_TOL` of each other (the angle between their velocity vectors; 10⁻³ rad
= 0.06°, far below any table spacing, and small enough that the characteristic changes by
well under 1 % of its magnitude between them) are the same direction: if a coefficient differs
by more than :data:`VALUE_RTOL` (2 %) of the larger of both magnitudes and of the set's typical
magnitude (the median |value|; Reynolds-number and convergence differences of a CFD run are
≈ 1 %, a wrong sign or unit is far more), they contradict each other (an error naming both runs);
otherwise they are averaged into one point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rptcal.conventions import MODES
from rptcal.errors import InputError
from rptcal.four_quadrant import (
    coefficients_from_ch_eta,
    coefficients_from_dimensional,
    mirror_mode,
)

__all__ = [
    "DIRECTION_TOL",
    "VALUE_RTOL",
    "DirectionPoints",
    "points_from_runs",
    "points_from_operating",
    "unit_vectors",
    "merge_directions",
]

#: Two runs closer than this angle are at the same direction [rad].
DIRECTION_TOL = 1e-3
#: Largest relative difference of the coefficients of runs at the same direction [-].
VALUE_RTOL = 0.02
#: Names of the coefficient columns of :attr:`DirectionPoints.values`.
COEFFICIENTS = ("WH1", "WH2", "WB1", "WB2")


def unit_vectors(x, psi) -> np.ndarray:
    """The unit velocity directions (c_m, U1, U2)/N of the directions (x, ψ), shape (n, 3)."""
    x = np.asarray(x, dtype=float).ravel()
    psi = np.asarray(psi, dtype=float).ravel()
    c = np.cos(x)
    return np.column_stack([np.sin(x), c * np.cos(psi), c * np.sin(psi)])


@dataclass(frozen=True)
class DirectionPoints:
    """Points of the four-quadrant characteristic of both runners in one mode's frame.

    Attributes
    ----------
    mode : str
        The frame (``pump`` or ``turbine``).
    x, psi : numpy.ndarray
        Directions [rad] (n,).
    values : numpy.ndarray
        (n, 4): WH1, WH2, WB1, WB2 [-].
    labels : tuple of str
        One description per point for messages (``"cfd.csv: row 7 (run_id T-4Q-03)"``).
    """

    mode: str
    x: np.ndarray
    psi: np.ndarray
    values: np.ndarray
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputError(f"unknown mode {self.mode!r} (expected pump or turbine)")
        x = np.asarray(self.x, dtype=float).ravel()
        psi = np.asarray(self.psi, dtype=float).ravel()
        v = np.asarray(self.values, dtype=float).reshape(-1, 4)
        if not (x.size == psi.size == v.shape[0]):
            raise ValueError("direction points: x, psi and values differ in length")
        labels = tuple(self.labels) or tuple(f"point {i + 1}" for i in range(x.size))
        if len(labels) != x.size:
            raise ValueError("direction points: one label per point needed")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "psi", psi)
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "labels", labels)

    def __len__(self) -> int:
        return int(self.x.size)

    def in_frame(self, mode: str) -> DirectionPoints:
        """The same points seen in the frame of ``mode`` (mirrored if it is the other mode)."""
        if mode == self.mode:
            return self
        if mode not in MODES:
            raise InputError(f"unknown mode {mode!r} (expected pump or turbine)")
        x, psi, _, _ = mirror_mode(self.x, self.psi, 0.0, 0.0)
        v = self.values.copy()
        v[:, 2:] *= -1.0
        return DirectionPoints(mode, x, psi, v, self.labels)

    def subset(self, index) -> DirectionPoints:
        """The points at ``index`` (integer array or boolean mask)."""
        idx = np.asarray(index)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        return DirectionPoints(self.mode, self.x[idx], self.psi[idx], self.values[idx],
                               tuple(self.labels[i] for i in idx))

    @staticmethod
    def concat(mode: str, parts: Sequence[DirectionPoints]) -> DirectionPoints:
        """All points of ``parts`` in the frame of ``mode``, in order."""
        seen = [p.in_frame(mode) for p in parts]
        if not seen:
            return DirectionPoints(mode, np.empty(0), np.empty(0), np.empty((0, 4)), ())
        return DirectionPoints(mode, np.concatenate([p.x for p in seen]),
                               np.concatenate([p.psi for p in seen]),
                               np.concatenate([p.values for p in seen]),
                               tuple(lab for p in seen for lab in p.labels))


def points_from_runs(mode: str, Q, omega1, omega2, h1, h2, tau1, tau2, labels: Sequence[str], *,
                     R: float, A: float, rho: float, g: float) -> DirectionPoints:
    """Direction points of dimensional CFD runs of one mode (SPEC §3.2 columns).

    Parameters
    ----------
    mode : {"pump", "turbine"}
        The runs' mode (their frame).
    Q : array_like
        Flow rate, signed in the mode's direction [m³/s].
    omega1, omega2 : array_like
        Runner speeds, signed [rad/s].
    h1, h2 : array_like
        Heads in the mode's sense (rise in pump mode, drop in turbine mode) [m].
    tau1, tau2 : array_like
        Torques in the direction of the mode's normal torque (τ_h turbine, −τ_h pump) [N·m].
    labels : sequence of str
        One per run, for messages.
    R, A, rho, g : float
        Tip radius [m], runner area [m²], density [kg/m³], gravity [m/s²].

    Returns
    -------
    DirectionPoints

    Raises
    ------
    InputError
        A run where nothing moves (Q = ω1 = ω2 = 0: no direction), naming it.
    """
    sign = 1.0 if mode == "turbine" else -1.0
    cols = []
    x = psi = None
    for h, tau in ((h1, tau1), (h2, tau2)):
        x, psi, wh, wb = coefficients_from_dimensional(Q, omega1, omega2, h, sign * np.asarray(
            tau, dtype=float), R, A, rho, g)
        cols.append((np.atleast_1d(wh), np.atleast_1d(wb)))
    values = np.column_stack([cols[0][0], cols[1][0], cols[0][1], cols[1][1]])
    bad = np.flatnonzero(~np.all(np.isfinite(values), axis=1))
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{labels[i]}: Q = omega1 = omega2 = 0: a run at standstill has no "
                         "direction (head and torque coefficients undefined)")
    return DirectionPoints(mode, np.atleast_1d(x), np.atleast_1d(psi), values, tuple(labels))


def points_from_operating(mode: str, points) -> DirectionPoints:
    """Direction points of dimensionless operating points (λ_i, ζ, C_h, η) of one mode.

    Parameters
    ----------
    mode : {"pump", "turbine"}
    points : rptcal.tables.OperatingPoints
        Runs in the normal zone (λ, ζ > 0, 0 < η ≤ 1).

    Returns
    -------
    DirectionPoints
    """
    out = []
    x = psi = None
    for i in (1, 2):
        x, psi, wh, wb = coefficients_from_ch_eta(mode, points.lam(i), points.zeta,
                                                  points.value(i, "Ch"), points.value(i, "eta"),
                                                  i)
        out.append((wh, wb))
    values = np.column_stack([out[0][0], out[1][0], out[0][1], out[1][1]])
    return DirectionPoints(mode, x, psi, values, points.labels)


def _groups(vectors: np.ndarray, tol: float) -> list[list[int]]:
    """Groups of indices whose directions chain within ``tol`` (angle) of each other."""
    from scipy.spatial import cKDTree

    n = vectors.shape[0]
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    if n > 1:
        chord = 2.0 * math.sin(0.5 * tol)
        for a, b in sorted(cKDTree(vectors).query_pairs(chord)):
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return [g for g in groups.values()]


def merge_directions(points: DirectionPoints, *, direction_tol: float = DIRECTION_TOL,
                     value_rtol: float = VALUE_RTOL) -> tuple[DirectionPoints, list[tuple[str, ...]]]:
    """Average runs at the same direction; refuse runs there that contradict each other.

    Parameters
    ----------
    points : DirectionPoints
        The runs (of both modes, in one frame).
    direction_tol : float
        Angle within which two runs are at the same direction [rad].
    value_rtol : float
        Largest difference of a coefficient, relative to the larger magnitude of the two and the
        set's median magnitude of that coefficient [-].

    Returns
    -------
    (DirectionPoints, list of tuple of str)
        One point per direction (the mean of its runs) and the labels of each averaged group.

    Raises
    ------
    InputError
        Two runs at the same direction whose WH or WB differ beyond the tolerance; the message
        names both runs, both directions and both values.
    """
    if len(points) == 0:
        return points, []
    vec = unit_vectors(points.x, points.psi)
    v = points.values
    scale = np.median(np.abs(v), axis=0)
    keep: list[int] = []
    merged_values: list[np.ndarray] = []
    dups: list[tuple[str, ...]] = []
    for g in _groups(vec, direction_tol):
        if len(g) > 1:
            for ia in range(len(g)):
                for ib in range(ia + 1, len(g)):
                    a, b = g[ia], g[ib]
                    tol = value_rtol * np.maximum(np.maximum(np.abs(v[a]), np.abs(v[b])), scale)
                    bad = np.flatnonzero(np.abs(v[a] - v[b]) > tol)
                    if bad.size:
                        k = int(bad[0])
                        name = COEFFICIENTS[k]
                        raise InputError(
                            f"{points.labels[a]} and {points.labels[b]}: four-quadrant runs at the "
                            f"same direction (x = {math.degrees(points.x[a]):.4g}° / "
                            f"{math.degrees(points.x[b]):.4g}°, ψ = "
                            f"{math.degrees(points.psi[a]):.4g}° / "
                            f"{math.degrees(points.psi[b]):.4g}° in the {points.mode} frame) "
                            f"contradict each other: {name} = {v[a, k]:.6g} vs {v[b, k]:.6g} "
                            f"(more than {100 * value_rtol:g} % apart)")
            dups.append(tuple(points.labels[i] for i in g))
        keep.append(g[0])
        merged_values.append(v[g].mean(axis=0))
    idx = np.array(keep, dtype=int)
    out = DirectionPoints(points.mode, points.x[idx], points.psi[idx], np.array(merged_values),
                          tuple(points.labels[i] for i in idx))
    return out, dups
