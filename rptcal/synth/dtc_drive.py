"""The DTC drive of an emulator IM (§4.2): lagged air-gap torque with an estimator error.

The air-gap torque of the induction machine follows the setpoint ``τ̂`` with a first-order lag; its
steady value is ``τ̂ + e(τ̂, ω)``, the estimator error ``e`` (Fig. 8's shape) being defined in the
docstring of :mod:`rptcal.synth.rig_model` (which ``truth.json`` names). :func:`estimator_error` is
that formula, written once for numpy arrays and for the simulation kernel of
:mod:`rptcal.synth.simulation` (:data:`estimator_error_kernel`); its elementary functions are
numpy's to the bit (:mod:`rptcal.synth.kernel_math`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from rptcal.errors import ConfigError
from rptcal.integrator import kernel
from rptcal.synth.kernel_math import logaddexp0, sqrt, tanh
from rptcal.synth.machines import FloatRecord

__all__ = ["DtcDrive", "DTC_FIELDS", "estimator_error", "estimator_error_kernel"]


@dataclass(frozen=True)
class DtcDrive(FloatRecord):
    """A variable-frequency drive under direct torque control feeding an induction machine (§4.2).

    The air-gap torque follows ``τ̂ + e(τ̂, ω)`` with a first-order lag ``lag``; ``e`` is the
    estimator error defined in the docstring of :mod:`rptcal.synth.rig_model`
    (:func:`estimator_error`). The fields may also hold equal-length arrays (one drive per
    element, :meth:`stack`) to evaluate many drives at once.

    Parameters
    ----------
    lag : float
        Time constant of the first-order torque response [s].
    torque_scale : float
        τ_ref, the setpoint that maps to ``u = 1`` [N·m].
    smooth : float
        δ, the half-width of the smooth motoring/generating split, in units of ``u`` [-].
    direction_width : float
        ω_s of the smooth direction of rotation ``tanh(ω/ω_s)`` [rad/s].
    offset : float
        e0 [N·m].
    gain_motoring, gain_generating : float
        k_m, k_g: gain error at ``|u| = 1`` [N·m].
    knee_speed : float
        ω_k, above which the error grows linearly with speed [rad/s].
    knee_width : float
        w, the rounding of the knee [rad/s].
    speed_span : float
        Δω: the ramp ``r(ω)`` is 1 at ``ω_k + Δω`` [rad/s].
    speed_offset, speed_motoring, speed_generating : float
        c0, c_m, c_g: slope terms of the high-speed growth, per ``Δω`` [N·m].
    low_speed_scale : float
        ω_q of ``q(ω) = tanh(|ω|/ω_q)`` [rad/s].
    low_offset, low_motoring, low_generating : float
        p0, p_m, p_g of the low-speed shape [N·m].
    """

    lag: float = 4e-3
    torque_scale: float = 200.0
    smooth: float = 0.05
    direction_width: float = 1.0
    offset: float = -0.3
    gain_motoring: float = 0.3
    gain_generating: float = 0.35
    knee_speed: float = 57.6
    knee_width: float = 3.0
    speed_span: float = 100.0
    speed_offset: float = 0.5
    speed_motoring: float = 0.5
    speed_generating: float = 0.75
    low_speed_scale: float = 25.0
    low_offset: float = 0.8
    low_motoring: float = 0.2
    low_generating: float = 1.4
    _where = "dtc"

    def estimator_error(self, tau_set: np.ndarray | float, omega: np.ndarray | float) -> np.ndarray:
        """Steady air-gap torque minus setpoint, ``e(τ̂, ω)`` (:func:`estimator_error`).

        Parameters
        ----------
        tau_set : array_like
            Torque setpoint τ̂ sent to the drive [N·m].
        omega : array_like
            Rotational speed [rad/s].

        Returns
        -------
        numpy.ndarray
            e [N·m], broadcast over the inputs (and over array-valued fields).
        """
        return estimator_error(np.asarray(tau_set, dtype=float), np.asarray(omega, dtype=float),
                               self.params, 0)

    def airgap_torque(self, tau_set: np.ndarray | float, omega: np.ndarray | float) -> np.ndarray:
        """Steady air-gap torque ``τ̂ + e(τ̂, ω)`` [N·m] for setpoint [N·m] and speed [rad/s]."""
        return np.asarray(tau_set, dtype=float) + self.estimator_error(tau_set, omega)

    def setpoint_for(self, tau_airgap: np.ndarray | float, omega: np.ndarray | float,
                     iterations: int = 6) -> np.ndarray:
        """The setpoint whose steady air-gap torque is ``tau_airgap`` (fixed-point inversion).

        Converges because ``|∂e/∂τ̂|`` is small (see :meth:`check_invertible`).

        Parameters
        ----------
        tau_airgap : array_like
            Wanted air-gap torque [N·m].
        omega : array_like
            Speed [rad/s].
        iterations : int
            Fixed-point iterations.

        Returns
        -------
        numpy.ndarray
            Setpoint τ̂ [N·m].
        """
        target = np.asarray(tau_airgap, dtype=float)
        tau = target.copy()
        for _ in range(iterations):
            tau = target - self.estimator_error(tau, omega)
        return tau

    def check_invertible(self, omega_max: float = 200.0, tau_max: float = 300.0,
                         min_slope: float = 0.8) -> float:
        """Check ``∂(τ̂ + e)/∂τ̂ ≥ min_slope`` on a grid over ``|ω| ≤ omega_max``, ``|τ̂| ≤ tau_max``.

        Parameters
        ----------
        omega_max : float
            Speed range [rad/s].
        tau_max : float
            Setpoint range [N·m].
        min_slope : float
            Required minimum slope [-].

        Returns
        -------
        float
            The smallest slope found [-].

        Raises
        ------
        ConfigError
            If the slope falls below ``min_slope`` (the map would not be invertible).
        """
        w = np.linspace(-omega_max, omega_max, 161)[None, :]
        tau = np.linspace(-tau_max, tau_max, 241)[:, None]
        h = 1e-3
        slope = 1.0 + (self.estimator_error(tau + h, w) - self.estimator_error(tau - h, w)) / (2 * h)
        smallest = float(np.min(slope))
        if not smallest >= min_slope:
            raise ConfigError(f"DtcDrive: steady torque slope dτ/dτ̂ falls to {smallest:.3f} "
                              f"(< {min_slope}); the drive map would not be invertible")
        return smallest

    @property
    def params(self) -> tuple:
        """The fields in the order of :data:`DTC_FIELDS` (``p`` of :func:`estimator_error`)."""
        return tuple(getattr(self, name) for name in DTC_FIELDS)

    @classmethod
    def stack(cls, drives: list[DtcDrive]) -> DtcDrive:
        """One drive whose fields are arrays, element ``i`` being ``drives[i]`` (vectorised use)."""
        return cls(**{n: np.array([getattr(d, n) for d in drives], dtype=float)
                      for n in DTC_FIELDS})


#: The parameters of a drive in the order of :class:`DtcDrive`'s fields (``p`` of
#: :func:`estimator_error`).
DTC_FIELDS = tuple(f.name for f in fields(DtcDrive))
(_LAG, _SCALE, _SMOOTH, _DIRECTION, _OFFSET, _GAIN_M, _GAIN_G, _KNEE, _KNEE_W, _SPAN, _SPEED_0,
 _SPEED_M, _SPEED_G, _LOW_SCALE, _LOW_0, _LOW_M, _LOW_G) = (
    DTC_FIELDS.index(name) for name in (
        "lag", "torque_scale", "smooth", "direction_width", "offset", "gain_motoring",
        "gain_generating", "knee_speed", "knee_width", "speed_span", "speed_offset",
        "speed_motoring", "speed_generating", "low_speed_scale", "low_offset", "low_motoring",
        "low_generating"))


def estimator_error(tau, omega, p, o):
    """Steady air-gap torque minus setpoint, ``e(τ̂, ω)`` (:mod:`rptcal.synth.rig_model`).

    One formula for numpy arrays (``p`` a tuple of numbers or arrays, ``o = 0``) and for the
    kernels (``p`` a flat float buffer, floats ``tau``, ``omega``).

    Parameters
    ----------
    tau : float or numpy.ndarray
        Setpoint τ̂ sent to the drive [N·m].
    omega : float or numpy.ndarray
        Rotational speed [rad/s].
    p : sequence of float
        The drive's parameters in the order of :data:`DTC_FIELDS`, from ``p[o]`` on.
    o : int
        Offset of the drive in ``p`` [-].

    Returns
    -------
    float or numpy.ndarray
        e [N·m].
    """
    s = tanh(omega / p[o + _DIRECTION])
    speed = abs(omega)
    u = tau * s / p[o + _SCALE]
    root = sqrt(u * u + p[o + _SMOOTH] * p[o + _SMOOTH])
    up = 0.5 * (u + root)
    un = 0.5 * (root - u)
    z = (speed - p[o + _KNEE]) / p[o + _KNEE_W]
    ramp = p[o + _KNEE_W] * logaddexp0(z) / p[o + _SPAN]
    low = tanh(speed / p[o + _LOW_SCALE])
    inner = (p[o + _OFFSET] - p[o + _GAIN_M] * up - p[o + _GAIN_G] * un
             - ramp * (p[o + _SPEED_0] + p[o + _SPEED_M] * up + p[o + _SPEED_G] * un)
             + low * (p[o + _LOW_0] - p[o + _LOW_M] * up - p[o + _LOW_G] * un))
    return s * inner


#: :func:`estimator_error` compiled for the simulation kernels (floats and a flat buffer).
estimator_error_kernel = kernel(estimator_error)
