"""Runtime options of the emulator (sample time, estimator, observer design, fault handling).

The defaults of the load observer are here too (docs/inertia-emulation.md §3): its bandwidth with
and without the shaft torque and the drive lag it assumes when the bundle has none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rptcal.errors import InputError

__all__ = ["EmulatorOptions", "ESTIMATORS", "BANDWIDTH_SHAFT", "BANDWIDTH_ANGLE",
           "DEFAULT_DRIVE_LAG", "observer_drive_lag"]

#: Estimators of eq. (9)'s inertia term.
ESTIMATORS = ("observer", "derivative")
#: Default observer bandwidth with the shaft torque [Hz]: the sensor measures the load directly,
#: the angle only anchors it, so the bandwidth is limited by the drive's lag, not by noise.
BANDWIDTH_SHAFT = 16.0
#: Default observer bandwidth from the encoder angle alone [Hz]: the load is then the second
#: difference of a quantised angle, and its noise, ∝ f_o², sets the limit (docs/inertia-emulation.md).
BANDWIDTH_ANGLE = 12.0
#: The drive lag the observer assumes when neither the bundle nor the options give one [s].
DEFAULT_DRIVE_LAG = 4e-3


@dataclass(frozen=True)
class EmulatorOptions:
    """Runtime options of the emulator.

    Parameters
    ----------
    dt : float
        Sample time Δt [s].
    derivative_filter : float
        Time constant T_f of the dω/dt filter (0: plain backward difference), see
        :mod:`rptcal.runtime.derivative` [s].
    lambda_fault_time : float
        How long the operating point may stay outside the stability limits before the emulator
        trips [s].
    fault_ramp_time : float
        Time to ramp a setpoint of ``torque_max`` to zero after a trip (the ramp rate is
        ``torque_max/fault_ramp_time``, at most ``torque_rate_max``) [s].
    estimator : {"observer", "derivative"}
        How eq. (9)'s inertia term is formed: the load observer with the model-following form
        (:mod:`rptcal.runtime.observer`, the default) or the filtered dω/dt of
        :mod:`rptcal.runtime.derivative` (eq. 9 as printed, for comparison).
    observer_bandwidth : float or None
        Bandwidth f_o of the load observer (None: :data:`BANDWIDTH_SHAFT` when the shaft torque
        is used, :data:`BANDWIDTH_ANGLE` from the encoder alone) [Hz].
    encoder_ppr : int
        Pulses per revolution of the encoder whose angle or count-difference speed the emulator
        receives (quadrature, 4·ppr counts); sets the observer's angle noise [-].
    shaft_noise : float
        Standard deviation of the shaft-torque sensor's noise [N·m].
    drive_lag : float or None
        The drives' torque lag used by the observer when the bundle has none identified
        (None: 4 ms, a typical DTC torque response) [s].
    prediction : bool
        Predict the load and the speed for the hydraulic model over the drive's lag and the
        sample hold (``h = T_d + Δt/2``).
    use_shaft_torque : bool
        Use the shaft torque when :meth:`Emulator.step` receives it (and the bundle knows the
        drivetrain's IM/AF-PMSM inertia split).
    """

    dt: float = 1e-3
    derivative_filter: float = 0.02
    lambda_fault_time: float = 0.5
    fault_ramp_time: float = 0.5
    estimator: str = "observer"
    observer_bandwidth: float | None = None
    encoder_ppr: int = 1024
    shaft_noise: float = 0.2
    drive_lag: float | None = None
    prediction: bool = True
    use_shaft_torque: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and 0.0 < self.dt <= 0.1):
            raise InputError(f"dt = {self.dt!r}: must be in (0, 0.1] s")
        for name in ("derivative_filter", "lambda_fault_time", "fault_ramp_time"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise InputError(f"{name} = {v!r}: must be a finite number ≥ 0 s")
        if self.estimator not in ESTIMATORS:
            raise InputError(f"estimator = {self.estimator!r}: expected 'observer' or "
                             "'derivative'")
        if self.observer_bandwidth is not None and not (
                math.isfinite(self.observer_bandwidth) and
                0.0 < self.observer_bandwidth < 0.25 / self.dt):
            raise InputError(f"observer_bandwidth = {self.observer_bandwidth!r}: must be in "
                             f"(0, {0.25 / self.dt:g}) Hz (a quarter of the sample rate)")
        if isinstance(self.encoder_ppr, bool) or int(self.encoder_ppr) != self.encoder_ppr \
                or not 1 <= self.encoder_ppr <= 10**7:
            raise InputError(f"encoder_ppr = {self.encoder_ppr!r}: must be a whole number in "
                             "[1, 10000000]")
        if not (math.isfinite(self.shaft_noise) and self.shaft_noise > 0.0):
            raise InputError(f"shaft_noise = {self.shaft_noise!r}: must be > 0 N·m")
        if self.drive_lag is not None and not (math.isfinite(self.drive_lag)
                                               and 0.0 <= self.drive_lag <= 1.0):
            raise InputError(f"drive_lag = {self.drive_lag!r}: must be in [0, 1] s")


def observer_drive_lag(params, options: EmulatorOptions, index: int) -> float:
    """The drive torque lag the load observer assumes for drivetrain ``index`` (0 or 1) [s].

    The options' ``drive_lag`` if set, else the bundle's identified lag (``/dtc/runner{i}``
    attribute ``drive_lag``, in :class:`rptcal.runtime.params.EmulatorParams`), else
    :data:`DEFAULT_DRIVE_LAG`.
    """
    if options.drive_lag is not None:
        return float(options.drive_lag)
    lag = params.drive_lag[index]
    return float(lag) if lag is not None else DEFAULT_DRIVE_LAG
