"""The emulator runtime and its step API (SPEC §6; paper §2 Fig. 3, §3.1, §4.1, §4.2).

Every sample (Δt = 1 ms by default) the emulator receives the measured runner speeds ω1, ω2 and
returns the torque setpoints τ̂*1, τ̂*2 for the two drives:

1. safety check of the inputs (finite, |ω| ≤ ``omega_max``), :mod:`rptcal.runtime.safety`;
2. the inertia term: the load observer of :mod:`rptcal.runtime.observer` (default) or dω/dt by
   the causal filter of :mod:`rptcal.runtime.derivative`;
3. the flow rate Q: the rigid water column advanced over the sample with the speeds held, or the
   quasi-static solve (:mod:`rptcal.runtime.conduit`);
4. λ1, λ2, ζ → C_h, η from the bundle's tables → h1, h2 → τ_h1, τ_h2, eq. (1)–(3)
   (:mod:`rptcal.runtime.rpt`); after :meth:`Emulator.release` τ_h = 0;
5. eq. (9): τ_r = τ_h + (J_b − J_a)·dω/dt + (τ_fb − τ_fa), in its model-following form with
   the observer (:mod:`rptcal.runtime.correction`);
6. the DTC calibration τ̂* = cal(τ_r, ω), then the drive limits (|τ̂*| ≤ ``torque_max``,
   |dτ̂*/dt| ≤ ``torque_rate_max``) and the λ watchdog; on a fault the last valid setpoint is held
   and ramped to zero and the fault code is raised.

The step is one kernel (:func:`rptcal.runtime.step.emulator_step`, compiled by numba when
present) on two flat buffers: the parameters ``P`` and the state ``S``. The same kernel serves the
real-time :meth:`Emulator.step` and the offline closed loop of :mod:`rptcal.runtime.simulate`.
The parameters are :class:`rptcal.runtime.params.EmulatorParams`, the options
:class:`rptcal.runtime.options.EmulatorOptions`.

>>> emu = Emulator.from_bundle("build/calib-v0001.h5", "pump", fallhead=5.0)  # doctest: +SKIP
>>> emu.reset(120.0, 114.0)                                                   # doctest: +SKIP
>>> tau1, tau2, state = emu.step(120.0, 114.0)                                # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections import namedtuple

import numpy as np

from rptcal.integrator import kernel_buffer
from rptcal.runtime.lookup import Pack
from rptcal.runtime.options import ESTIMATORS, EmulatorOptions, observer_drive_lag
from rptcal.runtime.params import EmulatorParams
from rptcal.runtime.step import (
    EMU_BASE,
    EMULATOR_SIZE,
    ES_SIZE,
    HAVE_SHAFT1,
    HAVE_SHAFT2,
    HAVE_THETA1,
    HAVE_THETA2,
    S_FAULT,
    S_RELEASED,
    emulator_step,
    emulator_step_measured,
    pack_emulator,
    reset_emulator_state,
)

__all__ = [
    "EmulatorParams",
    "EmulatorOptions",
    "EmulatorState",
    "Emulator",
    "EMU_BASE",
    "EMULATOR_SIZE",
    "ES_SIZE",
    "pack_emulator",
    "reset_emulator_state",
    "emulator_step",
    "emulator_step_measured",
    "observer_drive_lag",
    "HAVE_SHAFT1",
    "HAVE_SHAFT2",
    "HAVE_THETA1",
    "HAVE_THETA2",
    "ESTIMATORS",
]

EmulatorState = namedtuple(
    "EmulatorState",
    ["Q", "lambda1", "lambda2", "zeta", "Ch1", "Ch2", "eta1", "eta2", "h1", "h2", "tau_h1",
     "tau_h2", "tau_r1", "tau_r2", "domega1", "domega2", "inside", "fault", "extrapolated"])
EmulatorState.__doc__ = """The emulator's state after a step (SPEC §6), all SI.

Q [m³/s]; lambda1, lambda2, zeta [-]; Ch1, Ch2 [-]; eta1, eta2 [-]; h1, h2 [m]; tau_h1, tau_h2
(eq. 3) [N·m]; tau_r1, tau_r2 (eq. 9, before the DTC map) [N·m]; domega1, domega2 (filtered dω/dt)
[rad/s²]; inside (the operating point is described: both runners inside the stability limits,
or covered by the bundle's four-quadrant tables) [bool]; fault (latched fault code of
:mod:`rptcal.runtime.safety`, 0 when healthy) [int]; extrapolated (the warning state: the
four-quadrant lookup used nodes that ``build-tables`` extended beyond every CFD run) [bool].
After a non-finite input the model values are
those of the last valid step."""

_new_state = tuple.__new__


class Emulator:
    """The emulator runtime for a real (or simulated) 1 kHz loop.

    Parameters
    ----------
    params : EmulatorParams
        Tables, friction, inertia, DTC calibration and rig.
    options : EmulatorOptions, optional
        Sample time, derivative filter, λ fault time, fault ramp (defaults when omitted).
    **kwargs
        Individual options, overriding ``options`` (``dt=``, ``derivative_filter=``…).

    Notes
    -----
    Call :meth:`reset` with the speeds at the start, then :meth:`step` once per sample. The
    emulator trips (holds and ramps the setpoints to zero, raises ``state.fault``) on a non-finite
    input or result, on overspeed, and when the operating point stays outside the stability limits
    for ``lambda_fault_time``; a trip is latched until :meth:`reset`. :attr:`backend` says whether
    the step kernel is compiled (numba) or interpreted.
    """

    def __init__(self, params: EmulatorParams, options: EmulatorOptions | None = None,
                 **kwargs) -> None:
        if options is None:
            options = EmulatorOptions(**kwargs)
        elif kwargs:
            options = EmulatorOptions(**{**options.__dict__, **kwargs})
        self.params = params
        self.options = options
        pack = Pack(EMULATOR_SIZE)
        pack_emulator(pack, params, options)
        self.P = pack.buffer()
        self.S = kernel_buffer(np.zeros(ES_SIZE))
        self._started = False

    @classmethod
    def from_bundle(cls, path: str | os.PathLike, mode: str, fallhead: float,
                    options: EmulatorOptions | None = None, **kwargs) -> Emulator:
        """An emulator from a parameter bundle (SPEC §5, §6).

        Parameters
        ----------
        path : path
            The bundle file (loaded and verified with :func:`rptcal.bundle.load`).
        mode : {"pump", "turbine"}
            Operating mode.
        fallhead : float
            Δh [m].
        options : EmulatorOptions, optional
            Runtime options.
        **kwargs
            Individual options (``dt=``, ``derivative_filter=``, ``lambda_fault_time=``,
            ``fault_ramp_time=``).

        Returns
        -------
        Emulator
        """
        from rptcal.bundle import load

        params = EmulatorParams.from_bundle(load(path), mode, fallhead)
        return cls(params, options, **kwargs)

    @property
    def backend(self) -> str:
        """``"numba"`` or ``"python"``: how the step kernel runs."""
        from rptcal.integrator import kernel_backend

        return kernel_backend()

    def reset(self, omega1: float, omega2: float, *, bumpless: bool = False) -> bool:
        """Start (or restart after a fault) at the measured speeds.

        Parameters
        ----------
        omega1, omega2 : float
            Measured speeds now [rad/s].
        bumpless : bool
            Let the first setpoint jump to its value without the rate limit (for a loop that
            starts in steady state, e.g. a simulation); default: ramp up from zero.

        Returns
        -------
        bool
            Whether the speeds give a steady flow inside the stability limits.
        """
        self._started = True
        return reset_emulator_state(self.P, self.S, omega1, omega2, bumpless=bumpless)

    def step(self, omega1: float, omega2: float, *, tau_shaft1: float | None = None,
             tau_shaft2: float | None = None, theta1: float | None = None,
             theta2: float | None = None) -> tuple[float, float, EmulatorState]:
        """One sample: measurements → DTC-calibrated, limited torque setpoints.

        Parameters
        ----------
        omega1, omega2 : float
            Measured runner speeds (the encoder's count difference over the last sample)
            [rad/s].
        tau_shaft1, tau_shaft2 : float, optional
            Shaft torques of the sensors between each IM and its AF-PMSM, positive when the IM
            drives the AF-PMSM (the sign of τ_r); used by the load observer when the bundle knows
            the drivetrain's inertia split [N·m].
        theta1, theta2 : float, optional
            Encoder angles, wrapped or unwrapped (the runtime unwraps); without them the angle
            is the running sum of the speeds [rad].

        Returns
        -------
        (float, float, EmulatorState)
            ``tau_set1``, ``tau_set2`` [N·m] (always finite, within the drive limits) and the
            model's state. A non-finite optional input is a fault like a non-finite speed.
        """
        if not self._started:
            self.reset(omega1, omega2)
        have = 0
        s1 = s2 = t1 = t2 = 0.0
        if tau_shaft1 is not None:
            have |= HAVE_SHAFT1
            s1 = float(tau_shaft1)
        if tau_shaft2 is not None:
            have |= HAVE_SHAFT2
            s2 = float(tau_shaft2)
        if theta1 is not None:
            have |= HAVE_THETA1
            t1 = float(theta1)
        if theta2 is not None:
            have |= HAVE_THETA2
            t2 = float(theta2)
        if have:
            r = emulator_step_measured(self.P, self.S, float(omega1), float(omega2), s1, s2, t1,
                                       t2, have)
        else:
            r = emulator_step(self.P, self.S, float(omega1), float(omega2))
        return r[0], r[1], _new_state(EmulatorState, r[2:])

    def release(self) -> None:
        """Set τ_h to zero from the next step on (the coast-down test of paper §5)."""
        self.S[S_RELEASED] = 1.0

    @property
    def fault(self) -> int:
        """The latched fault code (0: healthy), see :mod:`rptcal.runtime.safety`."""
        return int(self.S[S_FAULT])
