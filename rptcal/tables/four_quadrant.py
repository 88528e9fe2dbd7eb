"""Four-quadrant (Suter-type) tables of the CR RPT: WH(x, ψ), WB(x, ψ) per runner (issue #16).

The C_h/η tables (:mod:`rptcal.tables.lookup`, eq. 1–3) exist only where the flow and both
speeds are positive. The four-quadrant tables describe each runner over every *direction* of
the velocity vector (c_m, U1, U2) = (Q/A, R·ω1, R·ω2), with the conventions of
:mod:`rptcal.four_quadrant` (x the flow angle, ψ the speed-ratio angle)::

    h_i  = N²/(2g) · WH_i(x, ψ)          [m]     (eq. 1 generalised)
    τ_hi = ρ·A·R·N² · WB_i(x, ψ)          [N·m]   (eq. 3 generalised, signed as SPEC §1)

so head and torque stay finite at standstill, zero flow and in reverse flow and rotation.

Table layout
------------
Per mode and runner (:class:`FourQuadrantTable`): breakpoints ``x`` [rad] from −π/2 to π/2 and
``psi`` [rad] from −π to π (both ends present with equal values: ψ is periodic), values ``WH``,
``WB`` [-] of shape (n_psi, n_x), rows along ψ (``WH[j, i]`` at ``psi[j]``, ``x[i]``), finite
everywhere, and ``source`` (uint8, same shape): 0 where the value comes from data (the C_h/η
tables, the other mode's mirrored tables, four-quadrant CFD runs), 1 where it is an extension
(see :mod:`rptcal.tables.four_quadrant_build`). At the poles x = ±π/2 nothing rotates, ψ is
undefined and every row holds the same value. The lookup is bilinear on the breakpoints (the
runtime's lookup, :mod:`rptcal.runtime.rpt4q`, does the same arithmetic).

:class:`FourQuadrant` holds both runners of one mode and the zones (:data:`rptcal.four_quadrant.
ZONES`) where extension nodes lie. :func:`table_problems` is the one set of checks of the arrays
(used on construction and by ``bundle validate``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rptcal.errors import InputError
from rptcal.four_quadrant import ZONES, dimensional_from_coefficients, direction, zone_of

__all__ = [
    "FOUR_QUADRANT_DATASETS",
    "SOURCE_DATA",
    "SOURCE_EXTENSION",
    "FourQuadrantTable",
    "FourQuadrant",
    "table_problems",
    "node_weights",
]

#: The datasets of a four-quadrant table group.
FOUR_QUADRANT_DATASETS = ("x", "psi", "WH", "WB", "source")
#: ``source`` values: from data, from the extension.
SOURCE_DATA, SOURCE_EXTENSION = 0, 1
#: Tolerance of the span of the axes (x = ±π/2, ψ = ±π) [rad].
_SPAN_TOL = 1e-9
#: Relative tolerance of the periodic ends and the pole rows (values written equal; this only
#: absorbs a text round trip of a foreign writer) [-].
_EQUAL_RTOL = 1e-12


def _fmt(v: float) -> str:
    return f"{float(v):.6g}"


def _axis_problems(name: str, a: Any, lo: float, hi: float, unit_name: str) -> list[str]:
    arr = np.asarray(a)
    if arr.dtype.kind not in "iuf":
        return [f"'{name}' must be numeric, has type {arr.dtype}"]
    arr = arr.astype(float)
    if arr.ndim != 1 or arr.size < 3:
        return [f"'{name}' must be 1-D with at least 3 breakpoints, has shape {arr.shape}"]
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        return [f"'{name}'[{bad[0]}] = {_fmt(arr[bad[0]])} is not finite"]
    steps = np.flatnonzero(~(np.diff(arr) > 0.0))
    if steps.size:
        i = int(steps[0]) + 1
        return [f"'{name}' is not strictly increasing at [{i}] ({_fmt(arr[i - 1])} then "
                f"{_fmt(arr[i])})"]
    if abs(arr[0] - lo) > _SPAN_TOL or abs(arr[-1] - hi) > _SPAN_TOL:
        return [f"'{name}' spans {_fmt(arr[0])}…{_fmt(arr[-1])} rad, must span "
                f"{unit_name} exactly"]
    return []


def _equal_lines(a: np.ndarray, b: np.ndarray, scale: float) -> bool:
    return bool(np.all(np.abs(a - b) <= _EQUAL_RTOL * max(scale, 1.0)))


def table_problems(x: Any, psi: Any, WH: Any, WB: Any, source: Any) -> list[str]:
    """Problems of the arrays of one four-quadrant table (empty if none).

    Checks: ``x`` and ``psi`` numeric, 1-D, finite, strictly increasing, spanning −π/2…π/2 and
    −π…π; ``WH``, ``WB`` numeric of shape (n_psi, n_x) and finite; the periodic ends (first and
    last ψ row) equal; each pole column (x = ±π/2) constant over ψ; ``source`` integer of the same
    shape with values 0 or 1, periodic and constant at the poles like the values.

    Parameters
    ----------
    x, psi : array_like
        Breakpoints [rad].
    WH, WB : array_like
        Head and torque coefficients [-].
    source : array_like
        0 (data) or 1 (extension) per node.

    Returns
    -------
    list of str
        One line per problem, naming the dataset (and the index).
    """
    problems = _axis_problems("x", x, -0.5 * math.pi, 0.5 * math.pi, "−π/2…π/2")
    problems += _axis_problems("psi", psi, -math.pi, math.pi, "−π…π")
    if problems:
        return problems
    shape = (np.asarray(psi).size, np.asarray(x).size)
    for name, a in (("WH", WH), ("WB", WB), ("source", source)):
        arr = np.asarray(a)
        kinds = "iu" if name == "source" else "iuf"
        if arr.dtype.kind not in kinds:
            problems.append(f"'{name}' must be {'integer' if name == 'source' else 'numeric'}, "
                            f"has type {arr.dtype}")
            continue
        if arr.shape != shape:
            problems.append(f"'{name}' has shape {arr.shape}, expected (n_psi, n_x) = {shape}")
            continue
        arr = arr.astype(float)
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            j, i = (int(k) for k in bad[0])
            problems.append(f"'{name}'[{j}, {i}] = {_fmt(arr[j, i])} is not finite")
            continue
        if name == "source":
            bad = np.argwhere((arr != SOURCE_DATA) & (arr != SOURCE_EXTENSION))
            if bad.size:
                j, i = (int(k) for k in bad[0])
                problems.append(f"'source'[{j}, {i}] = {_fmt(arr[j, i])} is not 0 (data) or 1 "
                                "(extension)")
                continue
        scale = float(np.max(np.abs(arr)))
        if not _equal_lines(arr[0], arr[-1], scale):
            i = int(np.argmax(np.abs(arr[0] - arr[-1])))
            problems.append(f"'{name}': the periodic ends differ at x[{i}] (psi = −π: "
                            f"{_fmt(arr[0, i])}, psi = π: {_fmt(arr[-1, i])})")
        for col, label in ((0, "x = −π/2"), (-1, "x = π/2")):
            pole = arr[:, col]
            if not _equal_lines(pole, np.full_like(pole, pole[0]), scale):
                j = int(np.argmax(np.abs(pole - pole[0])))
                problems.append(f"'{name}': the pole {label} is not constant over psi "
                                f"({_fmt(pole[0])} at psi[0], {_fmt(pole[j])} at psi[{j}])")
    return problems


def _cell(axis: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval index (clamped to the axis) and the clamped fraction in it."""
    k = np.clip(np.searchsorted(axis, v, side="right") - 1, 0, axis.size - 2)
    with np.errstate(invalid="ignore"):
        f = (v - axis[k]) / (axis[k + 1] - axis[k])
    return k, np.clip(np.nan_to_num(f, nan=0.0), 0.0, 1.0)


class FourQuadrantTable:
    """WH(x, ψ), WB(x, ψ) of one runner in one mode, bilinear (see the module notes).

    Parameters
    ----------
    x : array_like
        Flow-angle breakpoints, −π/2 … π/2, strictly increasing [rad].
    psi : array_like
        Speed-ratio-angle breakpoints, −π … π, strictly increasing [rad].
    WH, WB : array_like
        Head and torque coefficients, shape (n_psi, n_x), finite [-].
    source : array_like
        0 (data) or 1 (extension) per node, shape (n_psi, n_x).
    name : str
        What the table is (``"pump runner1"``), for messages.

    Raises
    ------
    InputError
        Any problem of :func:`table_problems`.

    Attributes
    ----------
    x, psi, WH, WB : numpy.ndarray
        float64, read-only.
    source : numpy.ndarray
        uint8, read-only.
    """

    __slots__ = ("x", "psi", "WH", "WB", "source", "name")

    def __init__(self, x, psi, WH, WB, source, *, name: str = "") -> None:
        problems = table_problems(x, psi, WH, WB, source)
        if problems:
            raise InputError(f"four-quadrant table {name}: {problems[0]}".replace("  ", " "))
        self.x = np.array(x, dtype=float)
        self.psi = np.array(psi, dtype=float)
        self.WH = np.array(WH, dtype=float)
        self.WB = np.array(WB, dtype=float)
        self.source = np.array(source, dtype=np.uint8)
        for a in (self.x, self.psi, self.WH, self.WB, self.source):
            a.setflags(write=False)
        self.name = str(name)

    @property
    def shape(self) -> tuple[int, int]:
        """(n_psi, n_x)."""
        return self.WH.shape

    def _weights(self, x, psi):
        x, psi = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(psi, dtype=float))
        i, u = _cell(self.x, x)
        j, v = _cell(self.psi, psi)
        return i, j, u, v

    def lookup(self, x, psi) -> tuple[np.ndarray, np.ndarray]:
        """WH, WB at the directions (x, ψ), bilinear; outside the axes the nearest edge.

        Parameters
        ----------
        x : array_like
            Flow angle [rad].
        psi : array_like
            Speed-ratio angle, broadcast against ``x`` [rad].

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            WH [-], WB [-] (floats for scalar input; NaN where x or ψ is not finite).
        """
        i, j, u, v = self._weights(x, psi)
        bad = ~(np.isfinite(np.asarray(x, dtype=float)) & np.isfinite(np.asarray(psi, dtype=float)))
        out = []
        for t in (self.WH, self.WB):
            a = t[j, i] + u * (t[j, i + 1] - t[j, i])
            b = t[j + 1, i] + u * (t[j + 1, i + 1] - t[j + 1, i])
            r = np.where(bad, np.nan, a + v * (b - a))
            out.append(r if r.ndim else float(r))
        return out[0], out[1]

    __call__ = lookup

    def extended(self, x, psi) -> np.ndarray:
        """Whether an extension node (``source`` = 1) carries weight in the lookup at (x, ψ)."""
        i, j, u, v = self._weights(x, psi)
        s = self.source
        ext = np.zeros(np.shape(i), dtype=bool)
        for dj, di, w in ((0, 0, (1 - u) * (1 - v)), (0, 1, u * (1 - v)), (1, 0, (1 - u) * v),
                          (1, 1, u * v)):
            ext |= (w > 0.0) & (s[j + dj, i + di] == SOURCE_EXTENSION)
        return ext

    def dimensional(self, Q, omega1, omega2, *, R: float, A: float, rho: float, g: float):
        """Head [m] and hydraulic torque τ_h [N·m] (SPEC §1 signs) at (Q, ω1, ω2).

        Parameters
        ----------
        Q : array_like
            Flow rate, signed in the mode's direction [m³/s].
        omega1, omega2 : array_like
            Runner speeds, signed [rad/s].
        R, A, rho, g : float
            Tip radius [m], runner area [m²], density [kg/m³], gravity [m/s²].

        Returns
        -------
        (numpy.ndarray, numpy.ndarray)
            h [m] and τ_h [N·m]; 0 at N² = 0.
        """
        x, psi = direction(Q, omega1, omega2, R, A)
        wh, wb = self.lookup(x, psi)
        return dimensional_from_coefficients(Q, omega1, omega2, wh, wb, R, A, rho, g)

    def extended_share(self, zone: str | None = None) -> float:
        """Solid-angle share of the directions (of a zone, or all) whose node is an extension.

        Each node stands for the solid angle of its cell (cos x · Δx · Δψ, half cells at the
        axis ends; the periodic end row counted once).
        """
        w = node_weights(self.x, self.psi)
        sel = np.ones(self.shape, dtype=bool)
        if zone is not None:
            if zone not in ZONES:
                raise KeyError(zone)
            X, PSI = np.meshgrid(self.x, self.psi)
            sel = zone_of(X, PSI) == zone
        tot = float(np.sum(w[sel]))
        return float(np.sum(w[sel & (self.source == SOURCE_EXTENSION)])) / tot if tot else 0.0

    def __repr__(self) -> str:
        n_psi, n_x = self.shape
        share = 100.0 * self.extended_share()
        return (f"FourQuadrantTable({self.name or 'runner'}: {n_x} x × {n_psi} ψ breakpoints, "
                f"{share:.3g} % extended)")


def node_weights(x: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """The solid angle each node of a (ψ, x) grid stands for [sr] (sums to 4π).

    The cell of node (j, i) spans the midpoints to its neighbours (the axis ends: half cells);
    the last ψ row repeats the first (periodic) and gets no weight.
    """
    x = np.asarray(x, dtype=float)
    psi = np.asarray(psi, dtype=float)
    xm = np.concatenate([[x[0]], 0.5 * (x[1:] + x[:-1]), [x[-1]]])
    band = np.sin(xm[1:]) - np.sin(xm[:-1])           # ∫ cos x dx over each cell
    pm = np.concatenate([[psi[0]], 0.5 * (psi[1:] + psi[:-1]), [psi[-1]]])
    dpsi = np.diff(pm)
    dpsi[0] += dpsi[-1]                                 # the periodic end row joins the first
    dpsi[-1] = 0.0
    return dpsi[:, None] * band[None, :]


@dataclass
class FourQuadrant:
    """The four-quadrant tables of both runners of one mode.

    ``FourQuadrant(runner1, runner2, extrapolated_zones, mode=…, attrs=…)``.

    Attributes
    ----------
    runner1, runner2 : FourQuadrantTable
        The runners' tables, on the same breakpoints.
    extrapolated_zones : tuple of str
        Keys of :data:`rptcal.four_quadrant.ZONES` that hold extension nodes.
    mode : str
        ``pump`` or ``turbine``: the frame of the tables (SPEC §1); ``""`` if not given.
    attrs : dict
        Metadata of the table groups (``method``, ``extended_share_<zone>``…).
    """

    runner1: FourQuadrantTable
    runner2: FourQuadrantTable
    extrapolated_zones: tuple[str, ...] = ()
    mode: str = ""
    attrs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        a, b = self.runner1, self.runner2
        if not (np.array_equal(a.x, b.x) and np.array_equal(a.psi, b.psi)):
            raise InputError(f"{self.mode} four-quadrant tables: the runners' breakpoints differ"
                             .strip())
        if self.mode not in ("", "pump", "turbine"):
            raise InputError(f"four-quadrant tables: unknown mode {self.mode!r} (expected pump or "
                             "turbine)")
        zones = tuple(str(z) for z in self.extrapolated_zones)
        unknown = [z for z in zones if z not in ZONES]
        if unknown:
            raise InputError(f"{self.mode} four-quadrant tables: unknown zone(s) "
                             f"{', '.join(unknown)} (expected {', '.join(ZONES)})".strip())
        self.extrapolated_zones = zones

    def runner(self, i: int | str) -> FourQuadrantTable:
        """The table of runner ``i`` (1, 2, ``"runner1"`` or ``"runner2"``)."""
        key = f"runner{i}" if isinstance(i, int) else str(i)
        if key == "runner1":
            return self.runner1
        if key == "runner2":
            return self.runner2
        raise KeyError(i)

    def dimensional(self, Q, omega1, omega2, *, R: float, A: float, rho: float, g: float):
        """``(h1, h2, tau_h1, tau_h2)`` at (Q, ω1, ω2) in the mode's frame ([m], [N·m])."""
        h1, t1 = self.runner1.dimensional(Q, omega1, omega2, R=R, A=A, rho=rho, g=g)
        h2, t2 = self.runner2.dimensional(Q, omega1, omega2, R=R, A=A, rho=rho, g=g)
        return h1, h2, t1, t2

    @classmethod
    def from_arrays(cls, mode: str, arrays: Mapping[str, Mapping[str, Any]],
                    extrapolated_zones: Sequence[str] = (),
                    attrs: Mapping[str, Any] | None = None) -> FourQuadrant:
        """Both runners from ``{"runner1": {x, psi, WH, WB, source}, "runner2": …}``."""
        tabs = [FourQuadrantTable(*(arrays[r][k] for k in FOUR_QUADRANT_DATASETS),
                                  name=f"{mode} {r}") for r in ("runner1", "runner2")]
        return cls(tabs[0], tabs[1], tuple(extrapolated_zones), mode, dict(attrs or {}))

    def __repr__(self) -> str:
        return (f"FourQuadrant({self.mode or 'mode?'}: {self.runner1!r}, extrapolated zones "
                f"{', '.join(self.extrapolated_zones) or 'none'})")
