"""One machine of the synthetic reference rig: its friction and its cogging torque.

The true physics of :mod:`rptcal.synth.rig_model` is built from these: the friction of a
drivetrain or machine ``τ_f = α·ω + β·sign(ω) + γ·ω·|ω|`` (eq. 10 with ``γ = 0``) and the cogging
torque of an AF-PMSM ``A·sin(N·θ + φ)``. :class:`FloatRecord` gives every float-only parameter
record of the rig (these two and :class:`rptcal.synth.dtc_drive.DtcDrive`) its ``to_dict`` and
``from_dict``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from rptcal.errors import ConfigError, InputError

__all__ = ["LINEAR_FIT_RANGE", "FloatRecord", "MachineFriction", "Cogging"]

#: Speed range of the "for information" linear fit of the emulator drivetrain friction [rad/s].
LINEAR_FIT_RANGE = (10.0, 150.0)


def _smooth_sign(omega: np.ndarray, width: float | None) -> np.ndarray:
    if width is None or width <= 0.0:
        return np.sign(omega)
    return np.tanh(omega / width)


def _floats(obj: Any, where: str) -> dict[str, float]:
    """The dataclass fields of ``obj`` as plain floats (for JSON)."""
    out = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
            out[f.name] = float(value)
        else:  # pragma: no cover - only float fields are serialised this way
            raise ConfigError(f"{where}: field '{f.name}' is not a number")
    return out


def _from_floats(cls, d: Any, where: str):
    """Rebuild a float-only dataclass from a mapping, rejecting unknown or missing keys."""
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected a table of numbers, got {type(d).__name__}")
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(d) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in d:
            if f.default is not dataclasses.MISSING:
                continue
            raise ConfigError(f"{where}: missing key '{f.name}'")
        value = d[f.name]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}.{f.name}: expected a number, got {value!r}")
        kwargs[f.name] = float(value)
    return cls(**kwargs)


class FloatRecord:
    """Mixin of a frozen dataclass whose fields are all numbers: plain-float (JSON) round trip.

    ``_where`` names the record in the messages of :meth:`from_dict` when no ``where`` is given.
    """

    _where = "record"

    def to_dict(self) -> dict[str, float]:
        """The fields as plain floats."""
        return _floats(self, type(self).__name__)

    @classmethod
    def from_dict(cls, d: dict, where: str | None = None):
        """Inverse of :meth:`to_dict` (unknown, missing or non-numeric keys: ``ConfigError``)."""
        return _from_floats(cls, d, cls._where if where is None else where)


# --------------------------------------------------------------------------------------------
# friction and cogging of one machine
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MachineFriction(FloatRecord):
    """Friction torque of one machine or drivetrain, ``α·ω + β·sign(ω) + γ·ω·|ω|``.

    With ``gamma = 0`` this is eq. (10) of the paper.

    Parameters
    ----------
    alpha : float
        Viscous coefficient α [N·m·s].
    beta : float
        Static (Coulomb) coefficient β [N·m].
    gamma : float
        Quadratic (windage) coefficient γ [N·m·s²].
    """

    alpha: float
    beta: float
    gamma: float = 0.0
    _where = "friction"

    def __post_init__(self) -> None:
        for name in ("alpha", "beta", "gamma"):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value < 0.0:
                raise ConfigError(f"MachineFriction: '{name}' must be finite and >= 0, "
                                  f"got {value!r}")

    def torque(self, omega: np.ndarray | float, smooth_width: float | None = None) -> np.ndarray:
        """Friction torque, positive when braking a positive speed (eq. 10 plus ``γ·ω·|ω|``).

        Parameters
        ----------
        omega : array_like
            Rotational speed [rad/s].
        smooth_width : float or None
            If given, ``sign(ω)`` is replaced by ``tanh(ω/smooth_width)`` (the simulation's
            regularisation near standstill) [rad/s].

        Returns
        -------
        numpy.ndarray
            Friction torque [N·m].
        """
        w = np.asarray(omega, dtype=float)
        return self.alpha * w + self.beta * _smooth_sign(w, smooth_width) + self.gamma * w * np.abs(w)

    def __add__(self, other: MachineFriction) -> MachineFriction:
        return MachineFriction(self.alpha + other.alpha, self.beta + other.beta,
                               self.gamma + other.gamma)

    def linear_fit(self, omega_min: float = LINEAR_FIT_RANGE[0],
                   omega_max: float = LINEAR_FIT_RANGE[1]) -> tuple[float, float]:
        """Least-squares ``α·ω + β`` over a uniform speed grid (the emulator's "for information" fit).

        Parameters
        ----------
        omega_min, omega_max : float
            Speed range, both > 0 [rad/s].

        Returns
        -------
        tuple of float
            ``(alpha, beta)`` [N·m·s], [N·m].
        """
        if not 0.0 < omega_min < omega_max:
            raise InputError(f"linear_fit: need 0 < omega_min < omega_max, got "
                             f"{omega_min}, {omega_max}")
        w = np.linspace(omega_min, omega_max, 1401)
        slope, intercept = np.polyfit(w, self.torque(w), 1)
        return float(f"{slope:.12g}"), float(f"{intercept:.12g}")


@dataclass(frozen=True)
class Cogging(FloatRecord):
    """Cogging torque of an AF-PMSM, ``A·sin(N·θ + φ)``, zero mean over a revolution.

    Parameters
    ----------
    amplitude : float
        A [N·m].
    periods_per_rev : float
        N, cogging periods per mechanical revolution [-].
    phase : float
        φ [rad].
    """

    amplitude: float = 0.0
    periods_per_rev: float = 0.0
    phase: float = 0.0
    _where = "cogging"

    def __post_init__(self) -> None:
        if self.amplitude < 0.0 or self.periods_per_rev < 0.0:
            raise ConfigError("Cogging: 'amplitude' and 'periods_per_rev' must be >= 0")

    def torque(self, theta: np.ndarray | float) -> np.ndarray:
        """Cogging torque at shaft angle ``theta`` [rad] → [N·m] (positive braking)."""
        th = np.asarray(theta, dtype=float)
        return self.amplitude * np.sin(self.periods_per_rev * th + self.phase)
