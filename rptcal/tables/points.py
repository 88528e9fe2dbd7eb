"""Dimensionless operating points of the CR RPT, one per steady run (eq. 1–2), and ζ lines."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["OperatingPoints", "ZetaLine", "POINT_FIELDS", "VALUE_NAMES"]

#: The coefficients of both runners at an operating point
VALUE_NAMES = ("Ch1", "Ch2", "eta1", "eta2")
#: The arrays of :class:`OperatingPoints`, in order
POINT_FIELDS = ("lambda1", "lambda2", "zeta", *VALUE_NAMES)


@dataclass(frozen=True)
class OperatingPoints:
    """Dimensionless operating points of one mode, one per run (eq. 1–2).

    Attributes
    ----------
    lambda1, lambda2 : numpy.ndarray
        Tip speed ratios of runner 1 and 2 [-].
    zeta : numpy.ndarray
        Speed ratio ω2/ω1 [-].
    Ch1, Ch2 : numpy.ndarray
        Head coefficients [-].
    eta1, eta2 : numpy.ndarray
        Hydraulic efficiencies [-].
    labels : tuple of str
        One description per run for messages (``"cfd.csv: row 7 (run_id P-07)"``).
    """

    lambda1: np.ndarray
    lambda2: np.ndarray
    zeta: np.ndarray
    Ch1: np.ndarray
    Ch2: np.ndarray
    eta1: np.ndarray
    eta2: np.ndarray
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = None
        for name in POINT_FIELDS:
            arr = np.asarray(getattr(self, name), dtype=float).ravel()
            object.__setattr__(self, name, arr)
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise ValueError(f"operating points: '{name}' has {arr.size} values, expected {n}")
        labels = tuple(self.labels) if self.labels else tuple(f"run {i + 1}" for i in range(n))
        if len(labels) != n:
            raise ValueError(f"operating points: {len(labels)} labels for {n} runs")
        object.__setattr__(self, "labels", labels)

    def __len__(self) -> int:
        return int(self.zeta.size)

    def lam(self, runner: int) -> np.ndarray:
        """λ of runner 1 or 2 [-]."""
        return self.lambda1 if runner == 1 else self.lambda2

    def value(self, runner: int, quantity: str) -> np.ndarray:
        """``Ch`` or ``eta`` of runner 1 or 2 [-]."""
        return getattr(self, f"{quantity}{runner}")

    def subset(self, index) -> OperatingPoints:
        """The runs at ``index`` (integer array or boolean mask)."""
        idx = np.asarray(index)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        return OperatingPoints(*(getattr(self, n)[idx] for n in POINT_FIELDS),
                               labels=tuple(self.labels[i] for i in idx))

    def as_dict(self) -> dict[str, np.ndarray]:
        """The arrays by name (``lambda1`` … ``eta2``)."""
        return {n: getattr(self, n) for n in POINT_FIELDS}

    @staticmethod
    def concat(parts: Sequence[OperatingPoints]) -> OperatingPoints:
        """The runs of all ``parts``, in order (labels included)."""
        return OperatingPoints(**{n: np.concatenate([getattr(p, n) for p in parts])
                                  for n in POINT_FIELDS},
                               labels=tuple(lab for p in parts for lab in p.labels))


@dataclass(frozen=True)
class ZetaLine:
    """One ζ line: its speed ratio and its points, sorted by λ1.

    Attributes
    ----------
    zeta : float
        The line's speed ratio [-].
    points : OperatingPoints
        The points of the line (after averaging duplicates), sorted by λ1.
    """

    zeta: float
    points: OperatingPoints
