"""One drivetrain in one synthetic test: its physics and its control program.

A drivetrain is two rigid parts joined by the torque sensor: part A (the induction machine of the
emulator setup, or, in the hydraulic setup, the driving machine's air gap, massless and frictionless)
and part B (the AF-PMSM of the emulator setup, or the whole runner drivetrain of the hydraulic setup,
``J_a`` and ``τ_fa``). Each part may carry an actuator torque, positive when it drives::

    (J_A + J_B)·dω/dt = τ_A + τ_B − τ_f,A(ω) − τ_f,B(ω) − τ_cog,B(θ)        (eq. 7/8 with τ_h = 0)
    dτ_A/dt = (τ_A* − τ_A)/T_A,   dτ_B/dt = (τ_B* − τ_B)/T_B,   dθ/dt = ω

with ``sign(ω)`` of the friction replaced by ``tanh(ω/0.05 rad/s)`` so that a coast-down comes to
rest at ω = 0. Actuator A of the emulator setup is the IM under DTC: its target is the steady
air-gap torque ``τ̂ + e(τ̂, ω)`` while the drive modulates and 0 once it is switched off; the
AF-PMSM drives (actuator B, and actuator A of the hydraulic setup) follow their reference with the
current-loop lag. The sensor transmits ``τ_s = τ_A − τ_f,A(ω) − J_A·dω/dt`` from A to B.

:class:`DrivetrainRun` holds the parameters of both parts and the per-sample program of the
test (speed reference, speed control on/off, setpoints, drive enable); :func:`hydraulic_run` and
:func:`emulator_run` make one from a drivetrain of :class:`~rptcal.synth.rig_model.ReferenceRig`.
:mod:`rptcal.synth.simulation` advances the equations above; :func:`sensor_torque` is the true
torque of the sensor from the simulated signals.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rptcal.synth.rig_model import (
    Cogging,
    DtcDrive,
    EmulatorDrivetrain,
    HydraulicDrivetrain,
    MachineFriction,
    ReferenceRig,
)

__all__ = ["DrivetrainRun", "hydraulic_run", "emulator_run", "sensor_torque"]

_NO_FRICTION = MachineFriction(0.0, 0.0, 0.0)


@dataclass
class DrivetrainRun:
    """One drivetrain in one test: its physics and its control program (module docstring).

    Parameters
    ----------
    inertia_a, inertia_b : float
        Inertia of part A and part B [kg·m²].
    friction_a, friction_b : MachineFriction
        Friction of each part.
    cogging_b : Cogging
        Cogging torque of part B.
    lag_a, lag_b : float
        Actuator time constants [s].
    dtc : DtcDrive or None
        Actuator A is this DTC drive (else a current-controlled drive with lag ``lag_a``).
    pi_actuator : {"a", "b"}
        The actuator the speed controller drives.
    bandwidth : float
        ω_n of the speed controller [rad/s].
    omega_ref : numpy.ndarray
        Speed reference per sample [rad/s].
    pi_on : numpy.ndarray of bool
        Speed control active per sample.
    setpoint_a : numpy.ndarray
        Command of actuator A per sample when the speed controller does not drive it [N·m].
    enable_a : numpy.ndarray of bool
        The DTC drive modulates (else its torque decays to 0).
    omega0, torque_a0, torque_b0, integrator0 : float
        Initial speed [rad/s], actuator torques and controller integrator [N·m].
    setpoint_b : numpy.ndarray or None
        Command of actuator B per sample when the speed controller does not drive it (None: 0,
        an idle AF-PMSM) [N·m].
    stribeck : (float, float)
        Stribeck term of both parts' friction: relative amplitude ``s`` and width ``ω_s``; each
        part's Coulomb term becomes ``β·(1 + s·exp(−(ω/ω_s)²))·sign(ω)`` [-], [rad/s].
    drift : float
        Slow (temperature) drift of both parts' friction: the whole friction torque is scaled
        by ``1 + drift·(t − drift_t0)`` [1/s].
    drift_t0 : float
        Time at which the drift scale is 1 (the middle of the log: the log's mean friction is
        the nominal one) [s].
    """

    inertia_a: float
    inertia_b: float
    friction_a: MachineFriction
    friction_b: MachineFriction
    cogging_b: Cogging
    lag_a: float
    lag_b: float
    dtc: DtcDrive | None
    pi_actuator: str
    bandwidth: float
    omega_ref: np.ndarray
    pi_on: np.ndarray
    setpoint_a: np.ndarray
    enable_a: np.ndarray
    omega0: float = 0.0
    torque_a0: float = 0.0
    torque_b0: float = 0.0
    integrator0: float = 0.0
    setpoint_b: np.ndarray | None = None
    stribeck: tuple[float, float] = (0.0, 1.0)
    drift: float = 0.0
    drift_t0: float = 0.0

    def part_friction(self, part: str, omega: np.ndarray, t: np.ndarray | float | None,
                      stop_width: float) -> np.ndarray:
        """True friction torque of part ``"a"`` or ``"b"`` with the Stribeck term and the drift.

        Parameters
        ----------
        part : {"a", "b"}
            The part.
        omega : array_like
            Speed [rad/s].
        t : array_like, float or None
            Time (for the drift; None: no drift) [s].
        stop_width : float
            Smooth sign width of the simulation [rad/s].

        Returns
        -------
        numpy.ndarray
            Friction torque, positive when braking a positive speed [N·m].
        """
        fr = self.friction_a if part == "a" else self.friction_b
        w = np.asarray(omega, dtype=float)
        tau = fr.torque(w, stop_width)
        amp, width = self.stribeck
        if amp:
            tau = tau + fr.beta * amp * np.exp(-(w / width) ** 2) * np.tanh(w / stop_width)
        if self.drift and t is not None:
            tau = tau * (1.0 + self.drift * (np.asarray(t, dtype=float) - self.drift_t0))
        return tau

    @property
    def inertia(self) -> float:
        """Total inertia [kg·m²]."""
        return float(self.inertia_a + self.inertia_b)

    @property
    def friction(self) -> MachineFriction:
        """Total friction."""
        return self.friction_a + self.friction_b

    @property
    def n_samples(self) -> int:
        """Samples of the program [-]."""
        return int(self.omega_ref.size)


def hydraulic_run(tr: HydraulicDrivetrain, rig: ReferenceRig, n: int, **program) -> DrivetrainRun:
    """A hydraulic-setup drivetrain driven by its AF-PMSM (actuator A, massless air gap)."""
    return DrivetrainRun(inertia_a=0.0, inertia_b=tr.inertia, friction_a=_NO_FRICTION,
                         friction_b=tr.friction, cogging_b=Cogging(), lag_a=rig.pmsm_torque_lag,
                         lag_b=rig.pmsm_torque_lag, dtc=None, **_program(n, **program))


def emulator_run(tr: EmulatorDrivetrain, rig: ReferenceRig, n: int, **program) -> DrivetrainRun:
    """An emulator-setup drivetrain: IM under DTC (A), sensor, AF-PMSM with cogging (B)."""
    return DrivetrainRun(inertia_a=tr.inertia_im, inertia_b=tr.inertia_pmsm,
                         friction_a=tr.friction_im, friction_b=tr.friction_pmsm,
                         cogging_b=tr.cogging, lag_a=tr.drive.lag, lag_b=rig.pmsm_torque_lag,
                         dtc=tr.drive, **_program(n, **program))


def _program(n: int, *, pi_actuator: str, bandwidth: float, omega_ref, pi_on=True,
             setpoint_a=0.0, enable_a=True, omega0: float = 0.0, torque_a0: float = 0.0,
             torque_b0: float = 0.0, integrator0: float = 0.0, setpoint_b=0.0,
             stribeck: tuple[float, float] = (0.0, 1.0), drift: float = 0.0,
             drift_t0: float = 0.0) -> dict:
    def arr(v, dtype):
        a = np.asarray(v, dtype=dtype)
        return np.full(n, a, dtype=dtype) if a.ndim == 0 else a[:n].copy()
    return {"pi_actuator": pi_actuator, "bandwidth": float(bandwidth),
            "omega_ref": arr(omega_ref, float), "pi_on": arr(pi_on, bool),
            "setpoint_a": arr(setpoint_a, float), "enable_a": arr(enable_a, bool),
            "omega0": float(omega0), "torque_a0": float(torque_a0),
            "torque_b0": float(torque_b0), "integrator0": float(integrator0),
            "setpoint_b": arr(setpoint_b, float),
            "stribeck": (float(stribeck[0]), float(stribeck[1])), "drift": float(drift),
            "drift_t0": float(drift_t0)}


def sensor_torque(run: DrivetrainRun, theta: np.ndarray, omega: np.ndarray, torque_a: np.ndarray,
                  torque_b: np.ndarray, stop_width: float, t: np.ndarray | None = None
                  ) -> np.ndarray:
    """True torque transmitted by the sensor from part A to part B, ``τ_A − τ_f,A − J_A·dω/dt``.

    Parameters
    ----------
    run : DrivetrainRun
        The drivetrain.
    theta, omega : numpy.ndarray
        Shaft angle [rad] and speed [rad/s].
    torque_a, torque_b : numpy.ndarray
        Actuator torques [N·m].
    stop_width : float
        Smooth sign width of the simulation [rad/s].
    t : numpy.ndarray or None
        Sample times, for the friction drift of :class:`DrivetrainRun` [s].

    Returns
    -------
    numpy.ndarray
        Sensor torque [N·m].
    """
    fa = run.part_friction("a", omega, t, stop_width)
    total = fa + run.part_friction("b", omega, t, stop_width) + run.cogging_b.torque(theta)
    domega = (torque_a + torque_b - total) / run.inertia
    return torque_a - fa - run.inertia_a * domega
