"""The runtime lookups of the DTC calibration: 2-D tables fast enough for a 1 ms loop.

:class:`DTCCalibration` (desired torque, ω → τ̂*) and :class:`DTCErrorMap` (τ̂, ω → ε, the
drive's response for the emulator's plant model) are bilinear tables with linear inter- AND
extrapolation in both axes and a scalar ``__call__`` of about a microsecond.
"""

from __future__ import annotations

from bisect import bisect_right

import numpy as np

from rptcal.errors import InputError
from rptcal.io.hdf5tree import Node

__all__ = ["DTCCalibration", "DTCErrorMap"]


def _axis(name: str, doc: str) -> property:
    """A read-only view of one of a table's arrays under its physical name."""
    return property(lambda self: getattr(self, name), doc=doc)


class _Bilinear:
    """A 2-D table v[i, j] at (x_i, y_j) with bilinear interpolation and linear extrapolation.

    Beyond an axis end the first / last interval of that axis is extended, in both axes at once
    (the bilinear form with fractions outside [0, 1]). The scalar ``_lookup`` works on cached
    Python lists (about a microsecond); ``evaluate`` is the vectorised equivalent. A subclass names
    its arrays in its class statement (``torque=``, ``speed=``, ``values=``: see
    :meth:`__init_subclass__`).
    """

    _x_name = "x"
    _y_name = "y"
    _v_name = "values"

    def __init_subclass__(cls, *, torque: tuple[str, str] | None = None,
                          speed: tuple[str, str] | None = None,
                          values: tuple[str, str] | None = None, **kwargs) -> None:
        """Name a table's arrays: ``(name, doc)`` of the torque axis x, the speed axis y and the
        values; each becomes a read-only property and the dataset name of :meth:`from_node`."""
        super().__init_subclass__(**kwargs)
        for slot, attr, named in (("_xa", "_x_name", torque), ("_ya", "_y_name", speed),
                                  ("_va", "_v_name", values)):
            if named is not None:
                setattr(cls, attr, named[0])
                setattr(cls, named[0], _axis(slot, named[1]))

    def __init__(self, x, y, values) -> None:
        x = np.array(x, dtype=float).ravel()
        y = np.array(y, dtype=float).ravel()
        v = np.array(values, dtype=float)
        for name, axis in ((self._x_name, x), (self._y_name, y)):
            if axis.size < 2:
                raise InputError(f"{type(self).__name__}: '{name}' needs at least two values")
            if not np.isfinite(axis).all() or not (np.diff(axis) > 0).all():
                raise InputError(f"{type(self).__name__}: '{name}' must be finite and strictly "
                                 f"increasing")
        if v.shape != (x.size, y.size):
            raise InputError(f"{type(self).__name__}: '{self._v_name}' has shape {v.shape}, "
                             f"expected ({x.size}, {y.size}) ({self._x_name} × {self._y_name})")
        if not np.isfinite(v).all():
            raise InputError(f"{type(self).__name__}: '{self._v_name}' holds non-finite values")
        for a in (x, y, v):
            a.setflags(write=False)
        self._xa, self._ya, self._va = x, y, v
        self._x = x.tolist()
        self._y = y.tolist()
        self._v = v.tolist()
        self._idx = (1.0 / np.diff(x)).tolist()
        self._idy = (1.0 / np.diff(y)).tolist()
        self._ix_max = x.size - 2
        self._iy_max = y.size - 2

    def _lookup(self, x: float, y: float) -> float:
        xs = self._x
        i = bisect_right(xs, x) - 1
        if i < 0:
            i = 0
        elif i > self._ix_max:
            i = self._ix_max
        ys = self._y
        j = bisect_right(ys, y) - 1
        if j < 0:
            j = 0
        elif j > self._iy_max:
            j = self._iy_max
        fx = (x - xs[i]) * self._idx[i]
        fy = (y - ys[j]) * self._idy[j]
        r0 = self._v[i]
        r1 = self._v[i + 1]
        a = r0[j] + (r0[j + 1] - r0[j]) * fy
        b = r1[j] + (r1[j + 1] - r1[j]) * fy
        return a + (b - a) * fx

    #: ``table(x, y)``: the scalar lookup itself, bound directly to save a call in the 1 ms loop
    #: (``cal(tau_desired, omega)`` → setpoint τ̂* [N·m]; ``emap(tau_set, omega)`` → ε [N·m]).
    __call__ = _lookup

    @classmethod
    def from_node(cls, node: Node):
        """Build from a ``/dtc/runnerN`` group: the datasets named by the class, in the order of
        its constructor (speed axis, torque axis, values)."""
        d = node.datasets
        names = (cls._y_name, cls._x_name, cls._v_name)
        missing = [k for k in names if k not in d]
        if missing:
            raise InputError(f"DTC group: missing dataset '{missing[0]}'")
        return cls(*(d[k] for k in names))

    def evaluate(self, x, y) -> np.ndarray:
        """Vectorised lookup at broadcast arrays ``x``, ``y`` (same as the scalar call)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        xg, yg, v = self._xa, self._ya, self._va
        i = np.clip(np.searchsorted(xg, x, side="right") - 1, 0, xg.size - 2)
        j = np.clip(np.searchsorted(yg, y, side="right") - 1, 0, yg.size - 2)
        fx = (x - xg[i]) / (xg[i + 1] - xg[i])
        fy = (y - yg[j]) / (yg[j + 1] - yg[j])
        a = v[i, j] + (v[i, j + 1] - v[i, j]) * fy
        b = v[i + 1, j] + (v[i + 1, j + 1] - v[i + 1, j]) * fy
        return a + (b - a) * fx


class DTCCalibration(_Bilinear, torque=("tau_target", "Desired-torque breakpoints [N·m]."),
                     speed=("omega", "Speed breakpoints [rad/s]."),
                     values=("tau_setpoint", "Setpoints, (n_tau, n_omega) [N·m].")):
    """The DTC calibration table: (desired torque, ω) → setpoint τ̂* for the drive (paper §4.2).

    Parameters
    ----------
    omega : array_like
        Speed breakpoints, strictly increasing (n_omega) [rad/s].
    tau_target : array_like
        Desired-torque breakpoints, strictly increasing (n_tau) [N·m].
    tau_setpoint : array_like
        Setpoint to send, shape (n_tau, n_omega) [N·m].

    Notes
    -----
    Bilinear interpolation with linear extrapolation in both axes, as the paper's 2-D lookup
    table. ``cal(tau_desired, omega)`` takes Python floats and returns a float in about a
    microsecond; a NaN input gives NaN (the emulator's safety layer handles it).
    """

    def __init__(self, omega, tau_target, tau_setpoint) -> None:
        super().__init__(tau_target, omega, tau_setpoint)


class DTCErrorMap(_Bilinear, torque=("tau_set_meas", "Setpoints [N·m]."),
                  speed=("omega_meas", "Held speeds [rad/s]."),
                  values=("error", "ε, (n_tau, n_omega) [N·m].")):
    """The drive's measured torque error ε(τ̂, ω) = τ − τ̂ (paper Fig. 8), for the plant model.

    Parameters
    ----------
    omega_meas : array_like
        Held speeds, strictly increasing (n_omega) [rad/s].
    tau_set_meas : array_like
        Setpoints, strictly increasing (n_tau) [N·m].
    error : array_like
        ε, shape (n_tau, n_omega) [N·m].

    Notes
    -----
    The emulator's plant model takes the drive's shaft torque as τ = τ̂ + ε(τ̂, ω)
    (:meth:`response`). Bilinear with linear extrapolation in both axes; ``emap(tau_set, omega)``
    is a fast scalar call.
    """

    def __init__(self, omega_meas, tau_set_meas, error) -> None:
        super().__init__(tau_set_meas, omega_meas, error)

    def response(self, tau_set: float, omega: float) -> float:
        """The drive's shaft torque τ = τ̂ + ε(τ̂, ω) [N·m]."""
        return tau_set + self._lookup(tau_set, omega)

