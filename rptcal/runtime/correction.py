"""Eq. (9): the runner torque the emulator must apply, and the DTC map that delivers it.

The hydraulic setup (a) and the emulator setup (b) obey (paper §4.1, SPEC §1)::

    J_a·dω/dt = τ_h − τ_m − τ_fa          (7)
    J_b·dω/dt = τ_r − τ_m − τ_fb          (8)
    ⇒ τ_r = τ_h + (J_b − J_a)·dω/dt + (τ_fb − τ_fa)      (9)

so that the emulator drivetrain, driven by τ_r, accelerates like the hydraulic one under the same
AF-PMSM torque τ_m. τ_fa is eq. (10) with the hydraulic setup's α, β; τ_fb is the emulator
drivetrain's friction table, and *which* friction it counts follows the bundle's DTC reference
(SPEC §4.3, §6; ``/friction/emulator/runner{i}`` attribute ``eq9_friction``): with a ``shaft``
calibration the drive already delivers the wanted torque at the torque sensor, so τ_fb is only the
AF-PMSM beyond the sensor; with ``airgap`` (or no calibration) it is the whole drivetrain.

The wanted torque τ_r then goes through the DTC calibration table (paper §4.2): τ̂* = cal(τ_r, ω),
the setpoint the drive must receive to produce τ_r (identity without a calibration).

Kernels (:func:`rptcal.integrator.kernel`) on floats and the parameter buffer.
"""

from __future__ import annotations

from rptcal.integrator import kernel
from rptcal.runtime.lookup import lookup1d, lookup2d_odd

__all__ = ["linear_friction", "friction_table_torque", "runner_torque", "model_following_torque",
           "calibrated_setpoint"]


@kernel
def linear_friction(alpha, beta, omega):
    """Eq. (10): ``τ_f = α·ω + sign(ω)·β`` (sign(0) = 0), positive when braking.

    Parameters
    ----------
    alpha : float
        Viscous coefficient [N·m·s].
    beta : float
        Static coefficient [N·m].
    omega : float
        Speed [rad/s].

    Returns
    -------
    float
        τ_f [N·m].
    """
    if omega > 0.0:
        return alpha * omega + beta
    if omega < 0.0:
        return alpha * omega - beta
    return 0.0


@kernel
def friction_table_torque(P, o, omega):
    """Friction from a 1-D table (linear inter- and extrapolation, SPEC §4.2).

    A table measured at positive speeds only (flag ``odd`` of the block) is extended as an odd
    function, ``τ_f(−ω) = −τ_f(ω)``, so that it always brakes.

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    o : int
        Offset of the 1-D table block.
    omega : float
        Speed [rad/s].

    Returns
    -------
    float
        τ_f [N·m].
    """
    if P[o + 3] > 0.5:
        if omega > 0.0:
            return lookup1d(P, o, omega)
        if omega < 0.0:
            return -lookup1d(P, o, -omega)
        return 0.0
    return lookup1d(P, o, omega)


@kernel
def runner_torque(tau_h, J_a, J_b, domega, tau_fb, tau_fa):
    """Eq. (9): ``τ_r = τ_h + (J_b − J_a)·dω/dt + (τ_fb − τ_fa)``.

    Parameters
    ----------
    tau_h : float
        Hydraulic torque, eq. (3) [N·m].
    J_a, J_b : float
        Inertia of the hydraulic and of the emulator drivetrain [kg·m²].
    domega : float
        Acceleration estimate [rad/s²].
    tau_fb, tau_fa : float
        Friction of the emulator and of the hydraulic drivetrain [N·m].

    Returns
    -------
    float
        τ_r [N·m].
    """
    return tau_h + (J_b - J_a) * domega + (tau_fb - tau_fa)


@kernel
def model_following_torque(tau_h, J_a, J_b, tau_load, tau_fb, tau_fa):
    """Eq. (9) in model-following form: ``τ_r = τ_L + (J_b/J_a)·(τ_h − τ_L + τ_fb − τ_fa)``.

    With the emulator drivetrain's ``J_b·dω/dt = τ_r − τ_L`` (τ_L: every torque on the shaft but
    the drive's, i.e. τ_m + τ_fb) this is eq. (9) with J_b·dω/dt written as τ_r − τ_L, so that
    it needs the load τ_L (from :mod:`rptcal.runtime.observer`) instead of a differentiated speed.

    Parameters
    ----------
    tau_h : float
        Hydraulic torque, eq. (3) [N·m].
    J_a, J_b : float
        Inertia of the hydraulic and of the emulator drivetrain [kg·m²].
    tau_load : float
        Load torque estimate τ_L (predicted over the drive's lag) [N·m].
    tau_fb, tau_fa : float
        Friction of the emulator and of the hydraulic drivetrain [N·m].

    Returns
    -------
    float
        τ_r [N·m].
    """
    return tau_load + (J_b / J_a) * (tau_h - tau_load + tau_fb - tau_fa)


@kernel
def calibrated_setpoint(P, o, tau_r, omega):
    """The DTC-calibrated setpoint τ̂* = cal(τ_r, ω) (paper §4.2); ``o < 0``: no calibration.

    A map measured in the forward direction only is mirrored into reverse rotation: the drive's
    error is odd, e(τ, −ω) = −e(−τ, ω), so cal(τ, −ω) = −cal(−τ, ω).

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    o : int
        Offset of the 2-D calibration table (desired torque × ω → setpoint), or −1.
    tau_r : float
        Wanted torque [N·m].
    omega : float
        Speed [rad/s].

    Returns
    -------
    float
        τ̂* [N·m].
    """
    if o < 0:
        return tau_r
    return lookup2d_odd(P, o, tau_r, omega)
